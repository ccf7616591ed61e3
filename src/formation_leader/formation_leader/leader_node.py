"""``ros2 run formation_leader leader``: the centroid reference and the centroid term (77).

Publishes ``/formation/reference`` (geometry_msgs/PoseStamped, the centroid reference
x^d(t_k) in ``world``) and ``/<leader_agent>/centroid_input``
(formation_interfaces/CentroidInput, u_CM = N k sat(w^d - w_CM)).

How it obtains w_CM: from the simulator's state broadcast ``/formation/states`` (as a
ground station sees every vehicle on the motion-capture system) it computes every
``w_i = (d/dt + λ)³ (p_i - d_i)`` with the same core function the agents use, and
averages them. The paper assumes w_CM can be observed from agent 1's input and output
but gives no observer; an open-loop estimate (w_CM integrates u_CM / N on a balanced
graph) drifts as soon as the nonlinear vehicle departs from the four-integrator model.
The measurement is exact; it is the only non-local information in the system and it
goes to one agent only, as in (76).

Lockstep and free-running alike: u_CM of tick k is computed on the broadcast of tick k;
the leader agent applies it at tick k+1.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from formation_core.control import centroid_input, consensus_variables
from formation_core.reference import consensus_reference
from formation_interfaces.msg import CentroidInput, VehicleStates
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import VehicleStatesView, centroid_message, reference_pose
from formation_ros.spin import run


class LeaderNode(Node):
    """The leader node; see the module docstring."""

    def __init__(self) -> None:
        super().__init__('leader')
        p = P.declare(self, P.LEADER)
        self.agents = [a for a in p['agents'] if a]
        if not self.agents:
            raise ValueError('parameter agents: empty')
        self.leader_agent = p['leader_agent'] or self.agents[0]
        if self.leader_agent not in self.agents:
            raise ValueError(f'parameter leader_agent: {self.leader_agent!r} is not one of the agents')
        if len(p['offsets']) != 2 * len(self.agents):
            raise ValueError(f'parameter offsets: needs 2 values per agent ({2 * len(self.agents)}), '
                             f'got {len(p["offsets"])}')
        self.offsets = np.reshape(p['offsets'], (len(self.agents), 2))
        self.reference = P.reference_from(p)
        self.gains = P.gains_from(p)
        self.gravity = p['vehicle.gravity']
        self.period_ns = int(round(1e9 / p['control_rate']))
        self.last_tick = -1

        self.reference_pub = self.create_publisher(PoseStamped, topics.REFERENCE, qos.LATCHED)
        self.centroid_pub = self.create_publisher(
            CentroidInput, topics.vehicle_topic(self.leader_agent, topics.CENTROID_INPUT), qos.STATE)
        self.create_subscription(VehicleStates, topics.STATES, self.on_states, qos.STATE, raw=True)

    def on_states(self, data: bytes) -> None:
        view = VehicleStatesView(data)
        tick = int(round(view.stamp_ns / self.period_ns))
        if tick <= self.last_tick:
            return  # a late duplicate
        try:
            states = view.states[view.rows(tuple(self.agents))]
        except KeyError as exc:
            self.get_logger().warning(f'tick {tick}: {exc.args[0]}', throttle_duration_sec=5.0)
            return
        self.last_tick = tick
        w = consensus_variables(states, self.offsets, self.gains.lam, self.gravity).w
        self.publish(tick, w)

    def publish(self, tick: int, w: np.ndarray) -> None:
        ns = tick * self.period_ns
        sample = self.reference.sample(ns * 1e-9)
        w_ref = consensus_reference(sample, self.gains.lam)
        w_cm = w.mean(axis=0)
        u_cm = centroid_input(w_cm, w_ref, len(self.agents), self.gains.centroid_k,
                              self.gains.centroid_saturation)
        self.centroid_pub.publish(centroid_message(u_cm, w_cm, w_ref,
                                                   self.gains.centroid_saturation, ns))
        self.reference_pub.publish(reference_pose(sample[0], ns))


def main(args: list[str] | None = None) -> int:
    return run(LeaderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
