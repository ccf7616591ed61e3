"""``ros2 run formation_agent agent --ros-args -r __ns:=/<agent>``: one quadrotor's controller.

Subscribes ``odom`` (its own nav_msgs/Odometry), ``/<neighbour>/consensus`` for each graph
in-neighbour (and nothing of any other agent), and, on the leader agent, ``centroid_input``;
publishes ``consensus`` (formation_interfaces/ConsensusState) and ``cmd``
(geometry_msgs/WrenchStamped). The control itself is :class:`formation_core.agent.AgentController`.

Lockstep: the command of tick k is computed once the odometry stamped t_k, every
neighbour's consensus stamped t_(k-1) and (leader) the centroid input stamped t_(k-1)
are in, whatever order they arrive in; this is the engine's timing model exactly.
Free-running: each odometry is answered at once with the newest data at hand.
"""

from __future__ import annotations

from functools import partial

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from formation_core.agent import AgentConfig, AgentController, NeighbourDatum
from formation_interfaces.msg import CentroidInput, ConsensusState
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import (consensus_state, neighbour_datum, stamp_ns,
                                       state_from_odometry, wrench)
from formation_ros.spin import run


class AgentNode(Node):
    """One agent; see the module docstring."""

    def __init__(self) -> None:
        super().__init__('agent')
        p = P.declare(self, P.AGENT)
        name = p['agent'] or self.get_namespace().strip('/')
        if not name:
            raise ValueError('parameter agent: empty, and the node has no namespace to take it from')
        neighbours = tuple(n for n in p['neighbours'] if n)
        weights = tuple(p['neighbour_weights'][:len(neighbours)]) if neighbours else ()
        if len(weights) != len(neighbours):
            raise ValueError(f'parameter neighbour_weights: {len(p["neighbour_weights"])} values '
                             f'for {len(neighbours)} neighbours')
        if name in neighbours:
            raise ValueError(f'parameter neighbours: {name} lists itself')
        if len(p['offset']) != 2:
            raise ValueError(f'parameter offset: needs 2 values (got {len(p["offset"])})')
        self.config = AgentConfig(name=name, neighbours=neighbours, weights=weights,
                                  offset=(p['offset'][0], p['offset'][1]),
                                  is_leader=p['is_leader'], altitude=p['altitude'],
                                  gains=P.gains_from(p), vehicle=P.vehicle_from(p))
        self.controller = AgentController(self.config)
        self.period_ns = int(round(1e9 / p['control_rate']))
        self.lockstep: bool = p['lockstep']

        self.odom: dict[int, np.ndarray] = {}
        self.neighbour_data: dict[int, dict[str, NeighbourDatum]] = {}
        self.centroid: dict[int, np.ndarray] = {}
        self.latest_neighbours: dict[str, tuple[int, NeighbourDatum]] = {}
        self.latest_centroid: np.ndarray | None = None
        self.next_tick = 0

        self.cmd_pub = self.create_publisher(WrenchStamped, topics.CMD, qos.STATE)
        self.consensus_pub = self.create_publisher(ConsensusState, topics.CONSENSUS, qos.STATE)
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, qos.STATE)
        for neighbour in neighbours:
            self.create_subscription(ConsensusState, topics.vehicle_topic(neighbour, topics.CONSENSUS),
                                     partial(self.on_consensus, neighbour), qos.STATE)
        if self.config.is_leader:
            self.create_subscription(CentroidInput, topics.CENTROID_INPUT, self.on_centroid, qos.STATE)

    def tick_of(self, msg) -> int:
        return int(round(stamp_ns(msg.header.stamp) / self.period_ns))

    def on_odom(self, msg: Odometry) -> None:
        tick = self.tick_of(msg)
        state = state_from_odometry(msg)
        if self.lockstep:
            if tick >= self.next_tick:
                self.odom[tick] = state
                self.try_compute()
            return
        datum = {n: d for n, (_, d) in self.latest_neighbours.items()}
        self.compute(tick, state, datum, self.latest_centroid)

    def on_consensus(self, sender: str, msg: ConsensusState) -> None:
        tick = self.tick_of(msg)
        datum = neighbour_datum(msg)
        previous = self.latest_neighbours.get(sender)
        if previous is None or tick >= previous[0]:
            self.latest_neighbours[sender] = (tick, datum)
        if self.lockstep and tick + 1 >= self.next_tick:
            self.neighbour_data.setdefault(tick, {})[sender] = datum
            self.try_compute()

    def on_centroid(self, msg: CentroidInput) -> None:
        tick = self.tick_of(msg)
        u = np.array((msg.u_x, msg.u_y))
        self.latest_centroid = u
        if self.lockstep and tick + 1 >= self.next_tick:
            self.centroid[tick] = u
            self.try_compute()

    def try_compute(self) -> None:
        """Compute every tick whose inputs are complete, in order."""
        while True:
            k = self.next_tick
            state = self.odom.get(k)
            if state is None:
                return
            neighbours: dict[str, NeighbourDatum] = {}
            centroid = None
            if k > 0:
                neighbours = self.neighbour_data.get(k - 1, {})
                if len(neighbours) < len(self.config.neighbours):
                    return
                if self.config.is_leader:
                    centroid = self.centroid.get(k - 1)
                    if centroid is None:
                        return
            self.compute(k, state, neighbours, centroid)
            del self.odom[k]
            self.neighbour_data.pop(k - 1, None)
            self.centroid.pop(k - 1, None)
            self.next_tick = k + 1

    def compute(self, tick: int, state: np.ndarray, neighbours: dict[str, NeighbourDatum],
                centroid: np.ndarray | None) -> None:
        ns = tick * self.period_ns
        shared = self.controller.shared(state)
        self.consensus_pub.publish(consensus_state(self.config.name, shared, state, ns))
        thrust, torque = self.controller.command(state, shared, neighbours, centroid)
        self.cmd_pub.publish(wrench(self.config.name, thrust, torque, ns))


def main(args: list[str] | None = None) -> int:
    return run(AgentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
