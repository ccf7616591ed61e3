"""``ros2 run formation_leader leader``: the centroid reference and the centroid term (77).

Publishes ``/formation/reference`` (geometry_msgs/PoseStamped, the centroid reference
x^d(t_k) in ``world``) and ``/<leader_agent>/centroid_input``
(formation_interfaces/CentroidInput, u_CM = N k sat(w^d - w_CM)).

How it obtains w_CM: it subscribes to every agent's ``consensus`` topic and averages
the w_i of one tick. The paper assumes w_CM can be observed from agent 1's input and
output but gives no observer; an open-loop estimate (w_CM integrates u_CM / N on a
balanced graph) drifts as soon as the nonlinear vehicle departs from the four-integrator
model. Listening to the agents' broadcasts, as a ground station hears every radio,
measures w_CM exactly; it is the only non-local information in the system and it goes
to one agent only, as in (76).

Lockstep: u_CM of tick k is computed once every agent's consensus stamped t_k is in.
Free-running: on each consensus of the leader agent, with every agent's newest data.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from formation_core.control import centroid_input
from formation_core.reference import consensus_reference
from formation_interfaces.msg import CentroidInput, ConsensusState
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import centroid_message, reference_pose, stamp_ns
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
        self.reference = P.reference_from(p)
        self.gains = P.gains_from(p)
        self.period_ns = int(round(1e9 / p['control_rate']))
        self.lockstep: bool = p['lockstep']
        self.by_tick: dict[int, dict[str, np.ndarray]] = {}
        self.latest: dict[str, np.ndarray] = {}
        self.next_tick = 0

        self.reference_pub = self.create_publisher(PoseStamped, topics.REFERENCE, qos.LATCHED)
        self.centroid_pub = self.create_publisher(
            CentroidInput, topics.vehicle_topic(self.leader_agent, topics.CENTROID_INPUT), qos.STATE)
        for agent in self.agents:
            self.create_subscription(ConsensusState, topics.vehicle_topic(agent, topics.CONSENSUS),
                                     partial(self.on_consensus, agent), qos.STATE)

    def on_consensus(self, agent: str, msg: ConsensusState) -> None:
        tick = int(round(stamp_ns(msg.header.stamp) / self.period_ns))
        w = np.array((msg.w_x, msg.w_y))
        self.latest[agent] = w
        if not self.lockstep:
            if agent == self.leader_agent and len(self.latest) == len(self.agents):
                self.publish(tick, np.array([self.latest[a] for a in self.agents]))
            return
        if tick < self.next_tick:
            return
        self.by_tick.setdefault(tick, {})[agent] = w
        while len(self.by_tick.get(self.next_tick, {})) == len(self.agents):
            data = self.by_tick.pop(self.next_tick)
            self.publish(self.next_tick, np.array([data[a] for a in self.agents]))
            self.next_tick += 1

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
