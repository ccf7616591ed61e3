"""Where the numbers sit in the messages formation encodes and decodes from raw CDR.

The hot paths (nodes, recorder, log reader) skip rclpy's (de)serialisation: a message of
these types is a header stamp, a few strings, then doubles. A layout names how many
strings follow the stamp and which doubles mean what, so that no offset is written twice.
No rclpy here: the log reader uses it too.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from formation_core.dynamics import ANGULAR_VELOCITY, POSITION, QUATERNION, VELOCITY


@dataclass(frozen=True)
class Layout:
    """``strings`` strings after the header stamp, then ``doubles`` float64s."""

    strings: int
    doubles: int


ODOMETRY = Layout(strings=2, doubles=7 + 36 + 6)
"""nav_msgs/Odometry: frame_id, child_frame_id; pose, its covariance, twist (the twist
covariance after it is never read)"""
ODOMETRY_POSITION = slice(0, 3)
"""world ENU [m]"""
ODOMETRY_ORIENTATION = slice(3, 7)
"""quaternion x, y, z, w"""
ODOMETRY_LINEAR = slice(43, 46)
"""body-frame velocity [m/s] (after the 36 pose covariance entries)"""
ODOMETRY_ANGULAR = slice(46, 49)
"""body rates [rad/s]"""

WRENCH = Layout(strings=1, doubles=6)
"""geometry_msgs/WrenchStamped: force x, y, z, torque x, y, z"""
WRENCH_THRUST = 2
WRENCH_TORQUE = slice(3, 6)

POSE = Layout(strings=1, doubles=7)
"""geometry_msgs/PoseStamped: position, orientation"""

CENTROID_INPUT = Layout(strings=1, doubles=8)
"""formation_interfaces/CentroidInput: u, w_centroid, w_reference, w_reference_rate (x, y each)"""

CONSENSUS = Layout(strings=1, doubles=10)
"""formation_interfaces/ConsensusState: w, rate, rate_change, yaw, yaw_rate, x, y; then
the bool flying"""
CONSENSUS_W = slice(0, 2)
CONSENSUS_RATE = slice(2, 4)
CONSENSUS_RATE_CHANGE = slice(4, 6)
CONSENSUS_YAW = 6
CONSENSUS_YAW_RATE = 7
CONSENSUS_POSITION = slice(8, 10)
CONSENSUS_FLYING = 10

FIXED = {
    'nav_msgs/msg/Odometry': ODOMETRY,
    'geometry_msgs/msg/WrenchStamped': WRENCH,
    'geometry_msgs/msg/PoseStamped': POSE,
    'formation_interfaces/msg/CentroidInput': CENTROID_INPUT,
    'formation_interfaces/msg/ConsensusState': CONSENSUS,
}
"""Every fixed-layout type, by name."""

STATE_ARRAYS = (POSITION, VELOCITY, QUATERNION, ANGULAR_VELOCITY)
"""formation_interfaces/VehicleStates: the state columns of its four arrays, in message order"""
_U32 = struct.Struct('<I')


def states_offsets(data: bytes | memoryview) -> tuple[tuple[str, ...], list[int], int]:
    """Of a VehicleStates' CDR bytes: the agent names, the byte offset of each of the four
    arrays' first double, and the offset of the status bytes (all from the start of the
    message, its 4-byte encapsulation header included). Every message of one run has the
    same names, so the same offsets."""
    body = memoryview(data)[4:]
    offset = 8
    offset = (offset + 4 + _U32.unpack_from(body, offset)[0] + 3) & ~3
    (count,) = _U32.unpack_from(body, offset)
    offset += 4
    names = []
    for _ in range(count):
        (length,) = _U32.unpack_from(body, offset)
        names.append(bytes(body[offset + 4:offset + 3 + length]).decode())
        offset = (offset + 4 + length + 3) & ~3
    starts = []
    for columns in STATE_ARRAYS:
        offset = (offset + 3) & ~3
        offset = (offset + 4 + 7) & ~7
        starts.append(4 + offset)
        offset += 8 * count * (columns.stop - columns.start)
    offset = (offset + 3) & ~3
    return tuple(names), starts, 4 + offset + 4
