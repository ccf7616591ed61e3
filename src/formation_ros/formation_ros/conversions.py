"""Messages <-> core arrays. The only place that knows both layouts.

States are rows of :mod:`formation_core.dynamics` (quaternion x, y, z, w, the order of
the ROS messages); times are integer nanoseconds of simulation time.
"""

from __future__ import annotations

import struct
from array import array

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from formation_core.conventions import WORLD_FRAME, body_frame
from formation_interfaces.msg import CentroidInput, Event, VehicleStates
from formation_core.rotation import quat_to_matrix


def stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of integer nanoseconds."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_ns(time_msg: Time) -> int:
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def odometry(agent: str, state: np.ndarray, ns: int) -> Odometry:
    """Odometry of one state row (13,): pose in ``world``, twist in ``<agent>/base_link``."""
    msg = Odometry()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = body_frame(agent)
    pos, ori = msg.pose.pose.position, msg.pose.pose.orientation
    pos.x, pos.y, pos.z = (float(v) for v in state[0:3])
    ori.x, ori.y, ori.z, ori.w = (float(v) for v in state[6:10])
    body_velocity = quat_to_matrix(state[6:10]).T @ state[3:6]
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in body_velocity)
    ang.x, ang.y, ang.z = (float(v) for v in state[10:13])
    return msg


def state_from_odometry(msg: Odometry) -> np.ndarray:
    """State row (13,) of an Odometry (inverse of :func:`odometry`)."""
    pos, ori = msg.pose.pose.position, msg.pose.pose.orientation
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    state = np.empty(13)
    state[0:3] = (pos.x, pos.y, pos.z)
    state[6:10] = (ori.x, ori.y, ori.z, ori.w)
    state[3:6] = quat_to_matrix(state[6:10]) @ np.array((lin.x, lin.y, lin.z))
    state[10:13] = (ang.x, ang.y, ang.z)
    return state


def wrench(agent: str, thrust: float, torque: np.ndarray, ns: int) -> WrenchStamped:
    """Command: ``force = (0, 0, F)`` [N] and ``torque`` [N·m], body frame ``<agent>/base_link``."""
    msg = WrenchStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = body_frame(agent)
    msg.wrench.force.z = float(thrust)
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


TRACKING_MODE_CODES = {'paper': CentroidInput.MODE_PAPER,
                       'paper_feedforward': CentroidInput.MODE_PAPER_FEEDFORWARD,
                       'consensus': CentroidInput.MODE_CONSENSUS}


def centroid_message(mode: str, u_cm: np.ndarray, w_centroid: np.ndarray, w_reference: np.ndarray,
                     w_reference_rate: np.ndarray, saturation: float, ns: int) -> CentroidInput:
    """The leader's message of the tick at ``ns`` (fields: CentroidInput.msg)."""
    msg = CentroidInput()
    msg.mode = TRACKING_MODE_CODES[mode]
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.u_x, msg.u_y = float(u_cm[0]), float(u_cm[1])
    msg.w_centroid_x, msg.w_centroid_y = float(w_centroid[0]), float(w_centroid[1])
    msg.w_reference_x, msg.w_reference_y = float(w_reference[0]), float(w_reference[1])
    msg.w_reference_rate_x = float(w_reference_rate[0])
    msg.w_reference_rate_y = float(w_reference_rate[1])
    msg.saturated = mode != 'consensus' and bool(np.any(np.abs(w_reference - w_centroid) > saturation))
    return msg


def event(level: int, source: str, kind: str, agent: str, detail: str, ns: int) -> Event:
    msg = Event()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.level, msg.source, msg.kind, msg.agent, msg.detail = level, source, kind, agent, detail
    return msg


def reference_pose(position: np.ndarray, ns: int) -> PoseStamped:
    """The centroid reference x^d [m] as a pose in ``world`` (identity orientation)."""
    msg = PoseStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    msg.pose.orientation.w = 1.0
    return msg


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


def vehicle_states(agents: list[str], states: np.ndarray, status: np.ndarray, ns: int) -> VehicleStates:
    """The broadcast of every vehicle's state (N, 13) at one tick."""
    msg = VehicleStates()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.agents = list(agents)
    msg.position = array('d', states[:, 0:3].ravel())
    msg.velocity = array('d', states[:, 3:6].ravel())
    msg.orientation = array('d', states[:, 6:10].ravel())
    msg.angular_velocity = array('d', states[:, 10:13].ravel())
    msg.status = bytes(np.asarray(status, dtype=np.uint8))
    return msg


_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')


class VehicleStatesView:
    """A VehicleStates message decoded straight from its CDR bytes (little endian).

    ``stamp_ns``, ``agents`` (tuple of names), ``states (N, 13)``, ``status (N,)``;
    about 10 µs for 16 vehicles, against about 100 µs for rclpy's deserialisation.
    """

    __slots__ = ('stamp_ns', 'agents', 'states', 'status')

    def __init__(self, data: bytes) -> None:
        if data[1] != 1:
            raise ValueError('VehicleStates: only little-endian CDR is decoded here')
        body = memoryview(data)[4:]
        sec, nsec = _STAMP.unpack_from(body, 0)
        self.stamp_ns = sec * 1_000_000_000 + nsec
        offset = 8
        (length,) = _U32.unpack_from(body, offset)
        offset = (offset + 4 + length + 3) & ~3
        (count,) = _U32.unpack_from(body, offset)
        offset += 4
        names = []
        for _ in range(count):
            (length,) = _U32.unpack_from(body, offset)
            names.append(bytes(body[offset + 4:offset + 3 + length]).decode())
            offset = (offset + 4 + length + 3) & ~3
        self.agents = tuple(names)
        states = np.empty((count, 13))
        for columns, width in ((slice(0, 3), 3), (slice(3, 6), 3), (slice(6, 10), 4),
                               (slice(10, 13), 3)):
            offset = (offset + 3) & ~3
            (size,) = _U32.unpack_from(body, offset)
            offset = (offset + 4 + 7) & ~7
            states[:, columns] = np.frombuffer(body, dtype='<f8', count=size,
                                               offset=offset).reshape(count, width)
            offset += 8 * size
        offset = (offset + 3) & ~3
        (size,) = _U32.unpack_from(body, offset)
        self.status = np.frombuffer(body, dtype=np.uint8, count=size, offset=offset + 4).copy()
        self.states = states

    def rows(self, names: tuple[str, ...]) -> np.ndarray:
        """Row indices of ``names`` (KeyError naming an agent the broadcast lacks)."""
        try:
            return np.array([self.agents.index(n) for n in names], dtype=np.intp)
        except ValueError:
            missing = [n for n in names if n not in self.agents]
            raise KeyError(f'no state for {", ".join(missing)} in the broadcast') from None


def _doubles_offset(data: bytes, strings: int) -> int:
    """Byte offset of the first double after the header stamp and ``strings`` strings."""
    offset = 8
    for _ in range(strings):
        offset = (offset + 4 + _U32.unpack_from(data, 4 + offset)[0] + 3) & ~3
    return 4 + ((offset + 7) & ~7)


class _Template:
    """A serialized message whose stamp and doubles are patched in place: the hot-path
    publishers send these bytes (rclpy publishes serialized bytes as they are), the same
    bytes rclpy's serialisation gives, at a fraction of the cost."""

    def __init__(self, msg, strings: int) -> None:
        self.data = bytearray(serialize_message(msg))
        if self.data[1] != 1:
            raise ValueError('expected little-endian CDR')
        self.doubles_at = _doubles_offset(bytes(self.data), strings)

    def stamped(self, ns: int) -> bytearray:
        out = bytearray(self.data)
        _STAMP.pack_into(out, 4, int(ns // 1_000_000_000), int(ns % 1_000_000_000))
        return out


class OdometryEncoder:
    """CDR bytes of :func:`odometry` for one agent, without building the message."""

    _POSE = struct.Struct('<7d')
    _TWIST = struct.Struct('<6d')

    def __init__(self, agent: str) -> None:
        self._template = _Template(odometry(agent, np.array([0.0] * 9 + [1.0, 0, 0, 0]), 0), 2)

    def encode(self, state: np.ndarray, ns: int, body_velocity: np.ndarray | None = None) -> bytes:
        """``body_velocity`` (3,) [m/s] may be given when it is computed for all vehicles at once."""
        out = self._template.stamped(ns)
        at = self._template.doubles_at
        if body_velocity is None:
            body_velocity = quat_to_matrix(state[6:10]).T @ state[3:6]
        self._POSE.pack_into(out, at, *state[0:3], *state[6:10])
        self._TWIST.pack_into(out, at + 43 * 8, *body_velocity, *state[10:13])
        return bytes(out)


class WrenchEncoder:
    """CDR bytes of :func:`wrench` for one agent."""

    _VALUES = struct.Struct('<6d')

    def __init__(self, agent: str) -> None:
        self._template = _Template(wrench(agent, 0.0, np.zeros(3), 0), 1)

    def encode(self, thrust: float, torque: np.ndarray, ns: int) -> bytes:
        out = self._template.stamped(ns)
        self._VALUES.pack_into(out, self._template.doubles_at, 0.0, 0.0, float(thrust), *torque)
        return bytes(out)


class VehicleStatesEncoder:
    """CDR bytes of :func:`vehicle_states` for a fixed list of agents."""

    def __init__(self, agents: list[str]) -> None:
        n = len(agents)
        probe = np.zeros((n, 13))
        probe[:, 9] = 1.0
        self._template = _Template(vehicle_states(agents, probe, np.zeros(n, dtype=np.uint8), 0), 0)
        view = VehicleStatesView(bytes(self._template.data))
        if not np.array_equal(view.states, probe):
            raise ValueError('VehicleStates template does not decode back')
        self._n = n
        self._slots = self._array_offsets(bytes(self._template.data), n)

    @staticmethod
    def _array_offsets(data: bytes, n: int) -> list[tuple[int, slice, int]]:
        body = memoryview(data)[4:]
        offset = 8
        offset = (offset + 4 + _U32.unpack_from(body, offset)[0] + 3) & ~3
        count = _U32.unpack_from(body, offset)[0]
        offset += 4
        for _ in range(count):
            offset = (offset + 4 + _U32.unpack_from(body, offset)[0] + 3) & ~3
        slots = []
        for columns, width in ((slice(0, 3), 3), (slice(3, 6), 3), (slice(6, 10), 4),
                               (slice(10, 13), 3)):
            offset = (offset + 3) & ~3
            offset = (offset + 4 + 7) & ~7
            slots.append((4 + offset, columns, width))
            offset += 8 * n * width
        offset = (offset + 3) & ~3
        slots.append((4 + offset + 4, slice(None), 0))   # status bytes
        return slots

    def encode(self, states: np.ndarray, status: np.ndarray, ns: int) -> bytes:
        out = self._template.stamped(ns)
        buffer = np.frombuffer(out, dtype=np.uint8)
        for at, columns, width in self._slots[:4]:
            buffer[at:at + 8 * self._n * width] = np.ascontiguousarray(
                states[:, columns], dtype='<f8').view(np.uint8).ravel()
        at = self._slots[4][0]
        buffer[at:at + self._n] = np.asarray(status, dtype=np.uint8)
        return bytes(out)


def parse_wrench(data: bytes) -> tuple[int, float, np.ndarray]:
    """Stamp [ns], thrust (force.z) [N] and torque (3,) [N·m] of a WrenchStamped's CDR bytes."""
    if data[1] != 1:
        raise ValueError('WrenchStamped: only little-endian CDR is decoded here')
    sec, nsec = _STAMP.unpack_from(data, 4)
    values = struct.unpack_from('<6d', data, _doubles_offset(data, 1))
    return sec * 1_000_000_000 + nsec, values[2], np.array(values[3:6])
