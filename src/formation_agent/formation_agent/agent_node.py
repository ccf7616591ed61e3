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

import time
from collections import deque
from functools import partial

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from formation_core.agent import AgentConfig, AgentController, NeighbourDatum
from formation_interfaces.msg import CentroidInput, ConsensusState
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import (consensus_state, neighbour_datum, stamp, stamp_ns,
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
        self.received_at: dict[tuple[str, int], float] = {}
        self.ages_wall: deque[float] = deque(maxlen=100_000)
        self.ages_ticks: deque[int] = deque(maxlen=100_000)
        self.computed = 0
        self.last_ns = 0

        self.cmd_pub = self.create_publisher(WrenchStamped, topics.CMD, qos.STATE)
        self.consensus_pub = self.create_publisher(ConsensusState, topics.CONSENSUS, qos.STATE)
        self.create_subscription(Odometry, topics.ODOM, self.on_odom, qos.STATE)
        for neighbour in neighbours:
            self.create_subscription(ConsensusState, topics.vehicle_topic(neighbour, topics.CONSENSUS),
                                     partial(self.on_consensus, neighbour), qos.STATE)
        if self.config.is_leader:
            self.create_subscription(CentroidInput, topics.CENTROID_INPUT, self.on_centroid, qos.STATE)
        self.health_pub = self.create_publisher(DiagnosticArray, topics.HEALTH, qos.EVENTS)
        self.create_timer(p['health_period'], self.publish_health,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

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
        self.note_ages(tick, {n: t for n, (t, _) in self.latest_neighbours.items()})
        self.compute(tick, state, datum, self.latest_centroid)

    def on_consensus(self, sender: str, msg: ConsensusState) -> None:
        tick = self.tick_of(msg)
        datum = neighbour_datum(msg)
        self.received_at[(sender, tick)] = time.monotonic()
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
            self.note_ages(k, {n: k - 1 for n in neighbours})
            self.compute(k, state, neighbours, centroid)
            del self.odom[k]
            self.neighbour_data.pop(k - 1, None)
            self.centroid.pop(k - 1, None)
            self.next_tick = k + 1

    def note_ages(self, tick: int, used: dict[str, int]) -> None:
        """Record how old the neighbour data used at ``tick`` is, in ticks and wall time."""
        now = time.monotonic()
        for sender, data_tick in used.items():
            self.ages_ticks.append(tick - data_tick)
            received = self.received_at.pop((sender, data_tick), None)
            if received is not None:
                self.ages_wall.append(now - received)
        if len(self.received_at) > 64 * max(1, len(self.config.neighbours)):
            horizon = tick - 32
            self.received_at = {k: v for k, v in self.received_at.items() if k[1] >= horizon}

    def publish_health(self) -> None:
        """Neighbour-data age since the last report (p50/p99 wall [ms], max ticks)."""
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=f'{self.config.name}/agent',
                                  hardware_id=self.config.name, message='ok')
        wall = np.array(self.ages_wall) * 1e3 if self.ages_wall else np.zeros(0)
        ticks = np.array(self.ages_ticks) if self.ages_ticks else np.zeros(0, dtype=int)
        status.values = [
            KeyValue(key='ticks_computed', value=str(self.computed)),
            KeyValue(key='neighbour_age_samples', value=str(len(wall))),
            KeyValue(key='neighbour_age_p50_ms', value=f'{np.percentile(wall, 50):.4f}' if len(wall) else ''),
            KeyValue(key='neighbour_age_p99_ms', value=f'{np.percentile(wall, 99):.4f}' if len(wall) else ''),
            KeyValue(key='neighbour_age_max_ticks', value=str(int(ticks.max())) if len(ticks) else ''),
        ]
        self.ages_wall.clear()
        self.ages_ticks.clear()
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = stamp(self.last_ns)
        self.health_pub.publish(msg)

    def compute(self, tick: int, state: np.ndarray, neighbours: dict[str, NeighbourDatum],
                centroid: np.ndarray | None) -> None:
        ns = tick * self.period_ns
        self.computed += 1
        self.last_ns = ns
        shared = self.controller.shared(state)
        self.consensus_pub.publish(consensus_state(self.config.name, shared, state, ns))
        thrust, torque = self.controller.command(state, shared, neighbours, centroid)
        self.cmd_pub.publish(wrench(self.config.name, thrust, torque, ns))


def main(args: list[str] | None = None) -> int:
    return run(AgentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
