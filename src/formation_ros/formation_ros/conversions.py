"""Messages <-> core arrays. The only place that knows both layouts.

States are rows of :mod:`formation_core.dynamics` (quaternion x, y, z, w, the order of
the ROS messages); times are integer nanoseconds of simulation time.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from visualization_msgs.msg import Marker, MarkerArray

from formation_core.agent import NeighbourDatum
from formation_core.conventions import WORLD_FRAME, body_frame
from formation_interfaces.msg import CentroidInput, ConsensusState, Event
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


def command_from_wrench(msg: WrenchStamped) -> tuple[float, np.ndarray]:
    """Thrust [N] and torque (3,) [N·m] of a command."""
    t = msg.wrench.torque
    return float(msg.wrench.force.z), np.array((t.x, t.y, t.z))


def consensus_state(agent: str, shared, position: np.ndarray, ns: int) -> ConsensusState:
    """The consensus variables of one agent (N = 1 :class:`ConsensusVariables`)."""
    msg = ConsensusState()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.agent = agent
    msg.w_x, msg.w_y = float(shared.w[0, 0]), float(shared.w[0, 1])
    msg.yaw, msg.yaw_rate = float(shared.yaw[0]), float(shared.yaw_rate[0])
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in position[0:3])
    return msg


def neighbour_datum(msg: ConsensusState) -> NeighbourDatum:
    return NeighbourDatum(w=(msg.w_x, msg.w_y), yaw=msg.yaw, yaw_rate=msg.yaw_rate)


def centroid_message(u_cm: np.ndarray, w_centroid: np.ndarray, w_reference: np.ndarray,
                     saturation: float, ns: int) -> CentroidInput:
    msg = CentroidInput()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = WORLD_FRAME
    msg.u_x, msg.u_y = float(u_cm[0]), float(u_cm[1])
    msg.w_centroid_x, msg.w_centroid_y = float(w_centroid[0]), float(w_centroid[1])
    msg.w_reference_x, msg.w_reference_y = float(w_reference[0]), float(w_reference[1])
    msg.saturated = bool(np.any(np.abs(w_reference - w_centroid) > saturation))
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
