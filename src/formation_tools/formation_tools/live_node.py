"""The live view: serves a running flight to the Foxglove app over its WebSocket protocol
(``foxglove-sdk``), at a display rate that costs the flight little.

Subscribes like the recorder (``/formation/states``, ``/formation/reference``, every
``/<agent>/cmd``) and publishes, per displayed tick (``display_rate`` [Hz] of simulation
time): ``/live/scene`` (foxglove.SceneUpdate: vehicles, names, the graph's edges, the
reference), ``/live/tf`` (foxglove.FrameTransforms: world -> <agent>/base_link) and
``/live/metrics`` (JSON: time, formation and centroid errors, positions, thrust), each
logged at the tick's simulation time; with ``rotors``, every ``/<agent>/motors`` at the
display rate under its own name (JSON with JointState's fields), so that the run's layout
plots the rotor speeds live as it does from the log. Parameters: ``port``, ``host``,
``display_rate``, ``agents``, ``offsets``, ``display_edges``, ``rotors`` (formation params
writes them).
"""

from __future__ import annotations

from functools import partial

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from formation_core.conventions import WORLD_FRAME, body_frame
from formation_core.display import Decimator, Frame, frame
from formation_core.timing import NS_PER_S
from formation_interfaces.msg import VehicleStates
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.spin import run
from formation_tools.foxglove import LIVE_METRICS, LIVE_SCENE

METRICS_SCHEMA = {
    'type': 'object',
    'properties': {'time': {'type': 'number'}, 'stamp_ns': {'type': 'integer'},
                   'formation_error': {'type': ['number', 'null']},
                   'centroid_error': {'type': ['number', 'null']},
                   'positions': {'type': 'object'}, 'thrust': {'type': 'object'}}}


MOTORS_SCHEMA = {
    'type': 'object',
    'properties': {'header': {'type': 'object'}, 'name': {'type': 'array', 'items': {'type': 'string'}},
                   'velocity': {'type': 'array', 'items': {'type': 'number'}}}}
"""a forwarded /<agent>/motors: JointState's header, names and velocities [rad/s]"""


def _time(ns: int) -> Timestamp:
    return Timestamp(ns // NS_PER_S, ns % NS_PER_S)


class LiveNode(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__('live')
        p = P.declare(self, P.LIVE)
        self.agents = tuple(a for a in p['agents'] if a)
        if not self.agents:
            raise ValueError('parameter agents: empty')
        offsets = np.asarray(p['offsets'], dtype=float)
        if offsets.size != 2 * len(self.agents):
            raise ValueError(f'parameter offsets: {offsets.size} values for {len(self.agents)} agents')
        self.offsets = offsets.reshape(-1, 2)
        index = {a: i for i, a in enumerate(self.agents)}
        self.edges = [(index[a], index[b]) for a, b in (e.split('>') for e in p['display_edges'] if e)
                      if a in index and b in index]
        self.decimator = Decimator(p['display_rate'])
        self.reference: np.ndarray | None = None
        self.thrust: dict[str, float] = {}
        self.server = foxglove.start_server(name='formation', host=p['host'], port=p['port'])
        self.scene = SceneUpdateChannel(LIVE_SCENE)
        self.tf = FrameTransformsChannel('/live/tf')
        self.metrics = foxglove.Channel(LIVE_METRICS, schema=METRICS_SCHEMA, message_encoding='json')
        qos.subscription(self, VehicleStates, topics.STATES, self.on_states, qos.VIEW_IN)
        qos.subscription(self, PoseStamped, topics.REFERENCE, self.on_reference, qos.STREAM_IN)
        for agent in self.agents:
            qos.subscription(self, WrenchStamped, topics.vehicle_topic(agent, topics.CMD),
                             partial(self.on_command, agent), qos.STREAM_IN)
        self.motors = {}
        if p['rotors']:
            for agent in self.agents:
                name = topics.vehicle_topic(agent, topics.MOTORS)
                self.motors[agent] = (foxglove.Channel(name, schema=MOTORS_SCHEMA, message_encoding='json'),
                                      Decimator(p['display_rate']))
                qos.subscription(self, JointState, name, partial(self.on_motors, agent), qos.STREAM_IN)
        self.get_logger().info(f'live view on ws://{p["host"]}:{self.server.port} '
                               f'({p["display_rate"]:g} Hz of simulation time)')

    def on_reference(self, msg: PoseStamped) -> None:
        """The centroid reference x^d [m] (horizontal)."""
        self.reference = np.array([msg.pose.position.x, msg.pose.position.y])

    def on_command(self, agent: str, msg: WrenchStamped) -> None:
        """An agent's command: its thrust [N], shown beside its vehicle."""
        self.thrust[agent] = float(msg.wrench.force.z)

    def on_motors(self, agent: str, msg: JointState) -> None:
        """A vehicle's rotor speeds: at the display rate, to Foxglove under the same name."""
        channel, decimator = self.motors[agent]
        ns = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        if decimator.due(ns):
            channel.log({'header': {'stamp': {'sec': msg.header.stamp.sec, 'nsec': msg.header.stamp.nanosec},
                                    'frame_id': msg.header.frame_id},
                         'name': list(msg.name), 'velocity': list(msg.velocity)}, log_time=ns)

    def on_states(self, msg: VehicleStates) -> None:
        """The ground truth: at the display rate, the scene and the live metrics to Foxglove."""
        ns = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        if not self.decimator.due(ns) or tuple(msg.agents) != self.agents:
            return
        positions = np.asarray(msg.position, dtype=float).reshape(-1, 3)
        quaternions = np.asarray(msg.orientation, dtype=float).reshape(-1, 4)
        flying = np.asarray(msg.status) == VehicleStates.STATUS_FLYING
        shown = frame(ns, positions, flying, self.offsets, self.reference, self.thrust)
        self.metrics.log(shown.plain(self.agents), log_time=ns)
        self.tf.log(FrameTransforms(transforms=[
            FrameTransform(timestamp=_time(ns), parent_frame_id=WORLD_FRAME, child_frame_id=body_frame(a),
                           translation=Vector3(x=float(x), y=float(y), z=float(z)),
                           rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
            for a, (x, y, z), q in zip(self.agents, positions, quaternions, strict=True)]), log_time=ns)
        self.scene.log(self.scene_update(shown, flying), log_time=ns)

    def scene_update(self, shown: Frame, flying: np.ndarray) -> SceneUpdate:
        """Vehicles (blue flying, grey not), names, edges and the reference."""
        def point(v) -> Point3:
            return Point3(x=float(v[0]), y=float(v[1]), z=float(v[2]))
        spheres = [SpherePrimitive(pose=Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                             orientation=Quaternion(w=1.0)),
                                   size=Vector3(x=0.12, y=0.12, z=0.12),
                                   color=Color(r=0.1, g=0.4, b=0.9, a=1.0) if f else
                                   Color(r=0.5, g=0.5, b=0.5, a=1.0))
                   for p, f in zip(shown.positions, flying, strict=True)]
        texts = [TextPrimitive(pose=Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]) + 0.15),
                                         orientation=Quaternion(w=1.0)),
                               billboard=True, font_size=14.0, scale_invariant=True,
                               color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text=a)
                 for a, p in zip(self.agents, shown.positions, strict=True)]
        lines = [LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.015,
                               points=[point(shown.positions[k]) for edge in self.edges for k in edge],
                               color=Color(r=0.6, g=0.6, b=0.6, a=0.8))] if self.edges else []
        if self.reference is not None:
            z = float(shown.positions[:, 2].mean())
            spheres.append(SpherePrimitive(pose=Pose(position=Vector3(x=float(self.reference[0]),
                                                                      y=float(self.reference[1]), z=z),
                                                     orientation=Quaternion(w=1.0)),
                                           size=Vector3(x=0.08, y=0.08, z=0.08),
                                           color=Color(r=1.0, g=0.5, b=0.0, a=1.0)))
        return SceneUpdate(entities=[SceneEntity(timestamp=_time(shown.stamp), frame_id=WORLD_FRAME,
                                                 id='formation', spheres=spheres, texts=texts, lines=lines)])

    def close(self) -> None:
        """Stop the Foxglove WebSocket server."""
        self.server.stop()


def main(args: list[str] | None = None) -> None:
    """Console script ``live``: the live view of a flight until it ends."""
    run(LiveNode, args)


if __name__ == '__main__':
    main()
