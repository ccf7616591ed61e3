"""Messages <-> core values. The only place that knows both sides.

States are rows of :mod:`formation_core.dynamics` (quaternion x, y, z, w, the order of
the ROS messages); times are integer nanoseconds of simulation time. The hot paths
(odometry, commands, consensus samples, the state broadcast) are encoded by patching a
pre-serialised CDR template and decoded straight from the bytes (``layouts``): the same
bytes rclpy's serialisation gives, at a fraction of the cost.
"""

from __future__ import annotations

import struct
from array import array
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TransformStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from formation_core.controller import LeaderInput, Sample
from formation_core.conventions import WORLD_FRAME, body_frame
from formation_core.dynamics import ANGULAR_VELOCITY, POSITION, QUATERNION, STATE_SIZE, VELOCITY
from formation_core.edge_book import Held
from formation_core.events import Event as CoreEvent
from formation_core.fleet import Status
from formation_core.formation import ShapeChange
from formation_core.law import RATE, W
from formation_core.leader import CentroidOutput
from formation_core.paper_law import PAPER_SHARES, RATE_CHANGE, YAW, YAW_RATE
from formation_core.rotation import body_to_world_row, world_to_body
from formation_core.timing import LEADER_LAG, NS_PER_S
from formation_core.tracking import TrackingMode
from formation_core.tuning import GainChange
from formation_interfaces.msg import (
    CentroidInput,
    ConsensusState,
    Event,
    FormationChange,
    GainsChange,
    SharedState,
    VehicleStates,
)
from formation_ros import layouts as L
from tf2_msgs.msg import TFMessage


def stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of integer nanoseconds."""
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def stamp_ns(time_msg: Time) -> int:
    """A builtin_interfaces/Time as integer nanoseconds."""
    return int(time_msg.sec) * NS_PER_S + int(time_msg.nanosec)


# -- raw CDR ---------------------------------------------------------------------------------
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


def _doubles_offset(data: bytes, strings: int) -> int:
    """Byte offset of the first double after the header stamp and ``strings`` strings."""
    offset = 8
    for _ in range(strings):
        offset = (offset + 4 + _U32.unpack_from(data, 4 + offset)[0] + 3) & ~3
    return 4 + ((offset + 7) & ~7)


def _stamp_of(data: bytes) -> int:
    if data[1] != 1:
        raise ValueError('only little-endian CDR is decoded here')
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * NS_PER_S + nsec


class _Template:
    """A serialized message whose stamp and doubles are patched in place (rclpy publishes
    serialized bytes as they are)."""

    def __init__(self, msg, layout: L.Layout | None) -> None:
        """``layout`` None: the doubles are a float64 sequence after the header's one string."""
        self.data = bytearray(serialize_message(msg))
        if self.data[1] != 1:
            raise ValueError('expected little-endian CDR')
        self.doubles_at = _sequence_offset(bytes(self.data), 1)[1] if layout is None \
            else _doubles_offset(bytes(self.data), layout.strings)

    def stamped(self, ns: int) -> bytearray:
        out = bytearray(self.data)
        _STAMP.pack_into(out, 4, int(ns // NS_PER_S), int(ns % NS_PER_S))
        return out


# -- odometry: the vehicle's own state, simulator -> its agent ---------------------------------
def odometry(agent: str, state: np.ndarray, ns: int) -> Odometry:
    """Odometry of one state row (13,): pose in ``world``, twist in ``<agent>/base_link``."""
    msg = Odometry()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = body_frame(agent)
    pos, ori = msg.pose.pose.position, msg.pose.pose.orientation
    pos.x, pos.y, pos.z = (float(v) for v in state[POSITION])
    ori.x, ori.y, ori.z, ori.w = (float(v) for v in state[QUATERNION])
    body_velocity = world_to_body(state[QUATERNION], state[VELOCITY])
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in body_velocity)
    ang.x, ang.y, ang.z = (float(v) for v in state[ANGULAR_VELOCITY])
    return msg


_ODOM_DOUBLES = struct.Struct(f'<{L.ODOMETRY.doubles}d')


class OdometryEncoder:
    """CDR bytes of :func:`odometry` for one agent, without building the message."""

    _POSE = struct.Struct('<7d')
    _TWIST = struct.Struct('<6d')

    def __init__(self, agent: str) -> None:
        rest = np.zeros(STATE_SIZE)
        rest[QUATERNION.stop - 1] = 1.0
        self._template = _Template(odometry(agent, rest, 0), L.ODOMETRY)

    def encode(self, state: np.ndarray, ns: int, body_velocity: np.ndarray | None = None) -> bytes:
        """``body_velocity`` (3,) [m/s] may be given when it is computed for all vehicles at once."""
        out = self._template.stamped(ns)
        at = self._template.doubles_at
        if body_velocity is None:
            body_velocity = world_to_body(state[QUATERNION], state[VELOCITY])
        self._POSE.pack_into(out, at + 8 * L.ODOMETRY_POSITION.start, *state[POSITION],
                             *state[QUATERNION])
        self._TWIST.pack_into(out, at + 8 * L.ODOMETRY_LINEAR.start, *body_velocity,
                              *state[ANGULAR_VELOCITY])
        return bytes(out)


assert (POSITION.start, VELOCITY.start, QUATERNION.start, ANGULAR_VELOCITY.start) == (0, 3, 6, 10)


def parse_odometry(data: bytes) -> tuple[int, np.ndarray]:
    """Stamp [ns] and state row (13,) (world velocity) of an Odometry's CDR bytes (built in
    the state's column order, asserted above)."""
    ns = _stamp_of(data)
    values = _ODOM_DOUBLES.unpack_from(data, _doubles_offset(data, L.ODOMETRY.strings))
    q = values[L.ODOMETRY_ORIENTATION]
    state = np.array(values[L.ODOMETRY_POSITION]
                     + (*body_to_world_row(q, values[L.ODOMETRY_LINEAR]), *q)
                     + values[L.ODOMETRY_ANGULAR])
    return ns, state


# -- commands: agent -> simulator ----------------------------------------------------------------
def wrench(agent: str, thrust: float, torque: np.ndarray, ns: int) -> WrenchStamped:
    """Command: ``force = (0, 0, F)`` [N] and ``torque`` [N·m], body frame ``<agent>/base_link``."""
    msg = WrenchStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = body_frame(agent)
    msg.wrench.force.z = float(thrust)
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


_WRENCH = struct.Struct(f'<{L.WRENCH.doubles}d')


class WrenchEncoder:
    """CDR bytes of :func:`wrench` for one agent."""

    def __init__(self, agent: str) -> None:
        self._template = _Template(wrench(agent, 0.0, np.zeros(3), 0), L.WRENCH)

    def encode(self, thrust: float, torque: np.ndarray, ns: int) -> bytes:
        """CDR bytes of a command: thrust [N] along body z, torque (3,) [N m], stamped ``ns`` [ns]."""
        out = self._template.stamped(ns)
        _WRENCH.pack_into(out, self._template.doubles_at, 0.0, 0.0, float(thrust), *torque.tolist())
        return bytes(out)


def parse_wrench(data: bytes) -> tuple[int, float, np.ndarray]:
    """Stamp [ns], thrust (force.z) [N] and torque (3,) [N·m] of a WrenchStamped's CDR bytes."""
    values = _WRENCH.unpack_from(data, _doubles_offset(data, L.WRENCH.strings))
    return _stamp_of(data), values[L.WRENCH_THRUST], np.array(values[L.WRENCH_TORQUE])


# -- consensus samples: agent -> its out-neighbours and the leader -------------------------------
_CONSENSUS = struct.Struct(f'<{L.CONSENSUS.doubles}d?')


class ConsensusEncoder:
    """CDR bytes of a formation_interfaces/ConsensusState of one sample."""

    def __init__(self) -> None:
        msg = ConsensusState()
        msg.header.frame_id = WORLD_FRAME
        self._template = _Template(msg, L.CONSENSUS)

    def encode(self, sample: Sample, ns: int) -> bytes:
        """CDR bytes of ``sample`` stamped ``ns`` [ns]."""
        return self.encode_held(sample.held(), ns)

    def encode_held(self, held: Held, ns: int) -> bytes:
        """:meth:`encode` of the paper law's sample as an edge holds it (PAPER_SHARES order,
        the message's: asserted below)."""
        out = self._template.stamped(ns)
        _CONSENSUS.pack_into(out, self._template.doubles_at, *held.values.tolist(), *held.position,
                             held.flying)
        return bytes(out)


def _sequence_offset(data: bytes, strings: int) -> tuple[int, int]:
    """Length and byte offset of the first element of a float64 sequence that follows the
    header stamp and ``strings`` strings."""
    offset = 8
    for _ in range(strings):
        offset = (offset + 4 + _U32.unpack_from(data, 4 + offset)[0] + 3) & ~3
    count = _U32.unpack_from(data, 4 + offset)[0]
    return count, 4 + ((offset + 4 + 7) & ~7)


class SampleCodec:
    """How the samples of a law go on the consensus topic: the paper's law as
    formation_interfaces/ConsensusState (its fields by name), any other law as
    formation_interfaces/SharedState, its values with the names the law declares
    (formation_core.law). Both are encoded by patching a template and decoded from the bytes."""

    def __init__(self, shares: tuple[str, ...]) -> None:
        self.shares = tuple(shares)
        self.paper = self.shares == PAPER_SHARES
        self.msg_type: type = ConsensusState if self.paper else SharedState
        self.type_name = f'formation_interfaces/msg/{self.msg_type.__name__}'
        if self.paper:
            self._paper = ConsensusEncoder()
            return
        msg = SharedState()
        msg.header.frame_id = WORLD_FRAME
        msg.values, msg.names = [0.0] * len(self.shares), list(self.shares)
        self._shared = _Template(msg, None)
        self._packing = struct.Struct(f'<{len(self.shares) + 2}d?')

    def encode(self, held: Held, ns: int) -> bytes:
        """CDR bytes of ``held`` stamped ``ns`` [ns]."""
        if self.paper:
            return self._paper.encode_held(held, ns)
        out = self._shared.stamped(ns)
        self._packing.pack_into(out, self._shared.doubles_at, *held.values.tolist(), *held.position,
                                held.flying)
        return bytes(out)

    def parse(self, data: bytes, period_ns: int) -> Held:
        """The sample in the bytes (its tick from the stamp); ValueError for a sample of
        another law (other values)."""
        if self.paper:
            return parse_consensus_held(data, period_ns)
        count, at = _sequence_offset(data, 1)
        if count != len(self.shares):
            raise ValueError(f'a sample of {count} values, where this law shares {len(self.shares)}')
        v = self._packing.unpack_from(data, at)
        return Held(int(round(_stamp_of(data) / period_ns)), np.array(v[:count]), (v[count], v[count + 1]),
                    bool(v[count + 2]))


# ConsensusState's doubles are the paper law's shared values in their order, then the position
assert (L.CONSENSUS_W, L.CONSENSUS_RATE, L.CONSENSUS_RATE_CHANGE, L.CONSENSUS_YAW, L.CONSENSUS_YAW_RATE,
        L.CONSENSUS_POSITION) == (W, RATE, RATE_CHANGE, YAW, YAW_RATE,
                                  slice(len(PAPER_SHARES), len(PAPER_SHARES) + 2))


def parse_consensus_held(data: bytes, period_ns: int) -> Held:
    """:func:`parse_consensus` as the edge book holds it (no Sample in between)."""
    v = _CONSENSUS.unpack_from(data, _doubles_offset(data, L.CONSENSUS.strings))
    return Held(int(round(_stamp_of(data) / period_ns)), np.array(v[:len(PAPER_SHARES)]),
                v[L.CONSENSUS_POSITION], bool(v[L.CONSENSUS_FLYING]))


def parse_consensus(data: bytes, period_ns: int) -> Sample:
    """The sample in a ConsensusState's CDR bytes (its tick from the stamp)."""
    return Sample.of(parse_consensus_held(data, period_ns))


# -- the leader's input ---------------------------------------------------------------------------
TRACKING_MODE_CODES: dict[str, int] = {TrackingMode.PAPER: CentroidInput.MODE_PAPER,
                                       TrackingMode.PAPER_FEEDFORWARD: CentroidInput.MODE_PAPER_FEEDFORWARD,
                                       TrackingMode.CONSENSUS: CentroidInput.MODE_CONSENSUS}


def centroid_message(mode: str, out: CentroidOutput, ns: int) -> CentroidInput:
    """The leader's message of the tick at ``ns`` (fields: CentroidInput.msg)."""
    msg = CentroidInput()
    msg.mode = TRACKING_MODE_CODES[mode]
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.u_x, msg.u_y = (float(v) for v in out.u_cm)
    msg.w_centroid_x, msg.w_centroid_y = (float(v) for v in out.w_centroid)
    msg.w_reference_x, msg.w_reference_y = (float(v) for v in out.w_reference)
    msg.w_reference_rate_x, msg.w_reference_rate_y = (float(v) for v in out.w_reference_rate)
    msg.saturated = out.saturated
    return msg


_CENTROID = struct.Struct(f'<{L.CENTROID_INPUT.doubles}d?')


class CentroidEncoder:
    """CDR bytes of :func:`centroid_message` for one tracking mode (the leader node's
    message every tick, without building it)."""

    def __init__(self, mode: str) -> None:
        zero = np.zeros(2)
        out = CentroidOutput(0, zero, zero, zero, zero, False, np.zeros((5, 3)), 0)
        self._template = _Template(centroid_message(mode, out, 0), L.CENTROID_INPUT)

    def encode(self, out: CentroidOutput, ns: int) -> bytes:
        """CDR bytes of ``out`` stamped ``ns`` [ns]."""
        data = self._template.stamped(ns)
        _CENTROID.pack_into(data, self._template.doubles_at, *out.u_cm, *out.w_centroid,
                            *out.w_reference, *out.w_reference_rate, bool(out.saturated))
        return bytes(data)


def parse_centroid(data: bytes, period_ns: int) -> tuple[int, LeaderInput]:
    """The tick a CentroidInput's CDR bytes are stamped with, and the core's LeaderInput of
    them (for that tick plus LEADER_LAG): u_CM [m/s^4], the reference's w and its rate."""
    tick = int(round(_stamp_of(data) / period_ns))
    v = _CENTROID.unpack_from(data, _doubles_offset(data, L.CENTROID_INPUT.strings))
    return tick, LeaderInput(np.array(v[0:2]), np.array(v[4:6]), np.array(v[6:8]), tick + LEADER_LAG)


_POSITION = struct.Struct('<3d')


class ReferenceEncoder:
    """CDR bytes of :func:`reference_pose`."""

    def __init__(self) -> None:
        self._template = _Template(reference_pose(np.zeros(3), 0), L.POSE)

    def encode(self, position: np.ndarray, ns: int) -> bytes:
        """CDR bytes of the reference ``position`` (3,) [m] stamped ``ns`` [ns]."""
        data = self._template.stamped(ns)
        _POSITION.pack_into(data, self._template.doubles_at, *(float(v) for v in position))
        return bytes(data)


def formation_message(sequence: int, agents: Sequence[str], change: ShapeChange, ns: int) -> FormationChange:
    """The announcement of an accepted shape change (stamped when it was accepted, ns)."""
    msg = FormationChange(sequence=sequence, agents=list(agents),
                          offsets=[float(v) for v in change.offsets.ravel()], start=change.start,
                          duration=change.duration)
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


def gains_message(sequence: int, change: GainChange, ns: int) -> GainsChange:
    """The announcement of an accepted gain change (stamped when it was accepted, ns)."""
    msg = GainsChange(sequence=sequence, start=change.start, names=[k for k, _ in change.values],
                      values=[float(v) for _, v in change.values])
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    return msg


def gain_change(msg: GainsChange) -> GainChange:
    """The core's GainChange of an announcement."""
    return GainChange.of(msg.start, msg.names, msg.values)


def reference_pose(position: np.ndarray, ns: int) -> PoseStamped:
    """The centroid reference x^d [m] as a pose in ``world`` (identity orientation)."""
    msg = PoseStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    msg.pose.orientation.w = 1.0
    return msg


# -- events and vehicle status ----------------------------------------------------------------
def event(e: CoreEvent, period_ns: int) -> Event:
    """The Event message of a core event, stamped with its tick (``period_ns`` [ns] per tick)."""
    msg = Event()
    msg.header.stamp = stamp(e.tick * period_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.level, msg.source, msg.kind, msg.agent, msg.detail = e.level, e.source, e.kind, e.agent, e.detail
    return msg


_STATUS_LEVEL = {Status.FLYING: DiagnosticStatus.OK, Status.FAILSAFE: DiagnosticStatus.WARN,
                 Status.CRASHED: DiagnosticStatus.ERROR}


def vehicle_status(agent: str, status: Status, ns: int, detail: str = '') -> DiagnosticArray:
    """``/<agent>/status``: what the vehicle's own autopilot says about it, from ``ns`` on."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = body_frame(agent)
    msg.status = [DiagnosticStatus(level=_STATUS_LEVEL[status], name=agent, hardware_id=agent,
                                   message=status.name.lower() + (f': {detail}' if detail else ''),
                                   values=[KeyValue(key='status', value=str(int(status)))])]
    return msg


def parse_vehicle_status(msg: DiagnosticArray) -> tuple[int, Status]:
    """(stamp [ns], status) of a vehicle's status message."""
    values = {kv.key: kv.value for kv in msg.status[0].values}
    return stamp_ns(msg.header.stamp), Status(int(values['status']))


# -- the simulator's ground-truth broadcast and the 3D view ------------------------------------
def vehicle_states(agents: list[str], states: np.ndarray, status: np.ndarray, ns: int) -> VehicleStates:
    """Every vehicle's true state (N, 13) at one tick."""
    msg = VehicleStates()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.agents = list(agents)
    msg.position = array('d', states[:, POSITION].ravel())
    msg.velocity = array('d', states[:, VELOCITY].ravel())
    msg.orientation = array('d', states[:, QUATERNION].ravel())
    msg.angular_velocity = array('d', states[:, ANGULAR_VELOCITY].ravel())
    msg.status = bytes(np.asarray(status, dtype=np.uint8))
    return msg


class VehicleStatesEncoder:
    """CDR bytes of :func:`vehicle_states` for a fixed list of agents."""

    def __init__(self, agents: list[str]) -> None:
        n = len(agents)
        rest = np.zeros((n, STATE_SIZE))
        rest[:, QUATERNION.stop - 1] = 1.0
        self._template = _Template(vehicle_states(agents, rest, np.zeros(n, dtype=np.uint8), 0),
                                   L.Layout(0, 0))
        self._n = n
        _, self._starts, self._status_at = L.states_offsets(bytes(self._template.data))

    def encode(self, states: np.ndarray, status: np.ndarray, ns: int) -> bytes:
        """CDR bytes of every vehicle's state (N, 13) and status (N,) stamped ``ns`` [ns]."""
        out = self._template.stamped(ns)
        buffer = np.frombuffer(out, dtype=np.uint8)
        for at, columns in zip(self._starts, L.STATE_ARRAYS, strict=True):
            block = np.ascontiguousarray(states[:, columns], dtype='<f8').view(np.uint8).ravel()
            buffer[at:at + len(block)] = block
        buffer[self._status_at:self._status_at + self._n] = np.asarray(status, dtype=np.uint8)
        return bytes(out)


def vehicle_markers(agents: list[str], positions: np.ndarray, edges: list[tuple[int, int]],
                    ns: int) -> MarkerArray:
    """Spheres and names of the vehicles and lines of the graph edges, in ``world``."""
    out = MarkerArray()
    when = stamp(ns)
    for i, agent in enumerate(agents):
        x, y, z = (float(v) for v in positions[i])
        for kind, mtype, scale, dz in (('vehicles', Marker.SPHERE, 0.12, 0.0),
                                       ('labels', Marker.TEXT_VIEW_FACING, 0.12, 0.15)):
            m = Marker(ns=kind, id=i, type=mtype, action=Marker.ADD)
            m.header.stamp, m.header.frame_id = when, WORLD_FRAME
            m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, z + dz
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            m.color.r, m.color.g, m.color.b, m.color.a = (0.1, 0.4, 0.9, 1.0) if dz == 0 else (1.0,) * 4
            if mtype == Marker.TEXT_VIEW_FACING:
                m.text = agent
            out.markers.append(m)
    lines = Marker(ns='edges', id=0, type=Marker.LINE_LIST, action=Marker.ADD)
    lines.header.stamp, lines.header.frame_id = when, WORLD_FRAME
    lines.pose.orientation.w = 1.0
    lines.scale.x = 0.015
    lines.color.r, lines.color.g, lines.color.b, lines.color.a = 0.6, 0.6, 0.6, 0.8
    for a, b in edges:
        for k in (a, b):
            p = Point()
            p.x, p.y, p.z = (float(v) for v in positions[k])
            lines.points.append(p)
    out.markers.append(lines)
    return out


def transform(agent: str, state: np.ndarray, ns: int) -> TransformStamped:
    """world -> ``<agent>/base_link`` of a state row (13,)."""
    msg = TransformStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = body_frame(agent)
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = (float(v) for v in state[POSITION])
    r.x, r.y, r.z, r.w = (float(v) for v in state[QUATERNION])
    return msg


ROTOR_JOINTS = ('rotor1', 'rotor2', 'rotor3', 'rotor4')
"""the joint names of /<agent>/motors, in formation_core.rotors' order"""


def motor_state(agent: str, speeds: np.ndarray, ns: int) -> JointState:
    """A vehicle's rotor speeds ``(4,)`` [rad/s] at simulation time ``ns`` as JointState
    velocities, frame ``<agent>/base_link``."""
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = body_frame(agent)
    msg.name = list(ROTOR_JOINTS)
    msg.velocity = [float(v) for v in speeds]
    return msg


def tf_message(agents: list[str], states: np.ndarray, ns: int) -> TFMessage:
    """/tf of every vehicle: world -> ``<agent>/base_link`` from the states (N, 13)."""
    return TFMessage(transforms=[transform(agent, states[i], ns) for i, agent in enumerate(agents)])
