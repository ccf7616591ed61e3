"""``ros2 run formation_agent agent --ros-args -r __ns:=/<agent>``: one quadrotor's controller.

Subscribes ``/formation/states`` (formation_interfaces/VehicleStates, the simulator's
motion-capture-like broadcast, decoded from its raw bytes) and, on the leader agent,
``centroid_input``; publishes ``cmd`` (geometry_msgs/WrenchStamped) and its
neighbour-data age on ``/formation/health``. From each broadcast it takes its own row
and its graph in-neighbours' rows, nothing else, and hands them to
:class:`formation_core.agent.AgentController`. Shape changes announced on
``/formation/shape`` are followed from their start time (own and neighbours' offsets).

Lockstep: the command of tick k is computed once the broadcast stamped t_k and (leader)
the centroid input stamped t_(k-1) are in, in whatever order they arrive: the engine's
timing model exactly. Free-running: each broadcast is answered at once with the newest
centroid input at hand.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from formation_core.agent import AgentConfig, AgentController, LeaderInput
from formation_core.formation import FormationError, ShapeChange
from formation_core.links import LinkConfig
from formation_core.tracking import MODES, Tracking
from formation_interfaces.msg import CentroidInput, Event, FormationChange, VehicleStates
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import VehicleStatesView, WrenchEncoder, event, stamp, stamp_ns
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
        k = len(neighbours)
        weights = tuple(p['neighbour_weights'][:k]) if k else ()
        offsets = list(p['neighbour_offsets'][:2 * k]) if k else []
        if len(weights) != k:
            raise ValueError(f'parameter neighbour_weights: {len(p["neighbour_weights"])} values '
                             f'for {k} neighbours')
        if len(offsets) != 2 * k:
            raise ValueError(f'parameter neighbour_offsets: needs 2 values per neighbour ({2 * k}), '
                             f'got {len(p["neighbour_offsets"])}')
        if name in neighbours:
            raise ValueError(f'parameter neighbours: {name} lists itself')
        if len(p['offset']) != 2:
            raise ValueError(f'parameter offset: needs 2 values (got {len(p["offset"])})')
        if p['tracking.mode'] not in MODES:
            raise ValueError(f'parameter tracking.mode: must be one of {", ".join(MODES)} '
                             f'(got {p["tracking.mode"]!r})')
        self.config = AgentConfig(
            name=name, neighbours=neighbours, weights=weights,
            offset=(p['offset'][0], p['offset'][1]),
            neighbour_offsets=tuple((offsets[2 * i], offsets[2 * i + 1]) for i in range(k)),
            is_leader=p['is_leader'], altitude=p['altitude'],
            gains=P.gains_from(p), vehicle=P.vehicle_from(p),
            tracking=Tracking(p['tracking.mode'], p['tracking.gamma']),
            control_dt=1.0 / p['control_rate'], switches=_switches(p, k), links=_links(p, k),
            seed=p['seed'])
        self.controller = AgentController(self.config)
        self.period_ns = int(round(1e9 / p['control_rate']))
        self.lockstep: bool = p['lockstep']
        self.wanted = (name,) + neighbours

        self.broadcasts: dict[int, tuple[np.ndarray, float]] = {}
        self.centroid: dict[int, LeaderInput] = {}
        self.latest_centroid: LeaderInput | None = None
        self.shape_sequence = 0
        self.joined = False
        self.dropped: set[str] = set()
        """neighbours whose edge is dropped (their vehicle is in failsafe)"""
        self.next_tick = 0
        self.ages_wall: deque[float] = deque(maxlen=100_000)
        self.ages_ticks: deque[int] = deque(maxlen=100_000)
        self.computed = 0
        self.last_ns = 0

        self.cmd_pub = self.create_publisher(WrenchStamped, topics.CMD, qos.STATE)
        self.wrench_encoder = WrenchEncoder(name)
        self.health_pub = self.create_publisher(DiagnosticArray, topics.HEALTH, qos.EVENTS)
        self.events_pub = self.create_publisher(Event, topics.EVENTS, qos.EVENTS)
        self.create_subscription(FormationChange, topics.SHAPE, self.on_shape, qos.EVENTS)
        self.create_subscription(VehicleStates, topics.STATES, self.on_states, qos.STATE, raw=True)
        if self.config.is_leader:
            self.create_subscription(CentroidInput, topics.CENTROID_INPUT, self.on_centroid, qos.STATE)
        self.create_timer(p['health_period'], self.publish_health,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def on_states(self, data: bytes) -> None:
        view = VehicleStatesView(data)
        tick = int(round(view.stamp_ns / self.period_ns))
        try:
            index = view.rows(self.wanted)
        except KeyError as exc:
            self.get_logger().warning(f'tick {tick}: {exc.args[0]}', throttle_duration_sec=5.0)
            return
        rows = view.states[index]
        ok = view.status[index] == VehicleStates.STATUS_OK
        if not self.lockstep:
            self.compute(tick, rows, ok, self.latest_centroid, time.monotonic())
            return
        if not self.joined:
            # the first broadcast heard: tick 0 at a normal start, the oldest replayed
            # one (transient local) for an agent (re)started mid-flight
            self.joined, self.next_tick = True, tick
        if tick >= self.next_tick:
            self.broadcasts[tick] = (rows, ok, time.monotonic())
            self.try_compute()

    def on_shape(self, msg: FormationChange) -> None:
        """Follow a shape change: own and neighbours' new offsets from ``msg.start``."""
        if msg.sequence <= self.shape_sequence:
            return  # already followed (a transient-local replay)
        index = {a: i for i, a in enumerate(msg.agents)}
        offsets = np.reshape(msg.offsets, (-1, 2))
        missing = [a for a in self.wanted if a not in index]
        late = self.next_tick * self.period_ns * 1e-9 > msg.start
        try:
            if missing or len(offsets) != len(msg.agents):
                raise FormationError(f'the change lacks offsets of {", ".join(missing) or "some agents"}')
            self.controller.change_shape(ShapeChange(msg.start, msg.duration,
                                                     offsets[[index[a] for a in self.wanted]]))
        except FormationError as exc:
            self.report(Event.ERROR, 'formation_change_ignored', f'change {msg.sequence}: {exc}')
            return
        self.shape_sequence = msg.sequence
        if late:
            self.report(Event.WARN, 'formation_change_late',
                        f'change {msg.sequence} arrived after its start t = {msg.start:g} s')

    def report(self, level: int, kind: str, detail: str) -> None:
        # rclpy refuses two severities from one call site: one call per severity
        if level == Event.INFO:
            self.get_logger().info(f'{kind}: {detail}')
        else:
            self.get_logger().warning(f'{kind}: {detail}')
        self.events_pub.publish(event(level, self.get_fully_qualified_name(), kind,
                                      self.config.name, detail, self.last_ns))

    def on_centroid(self, msg: CentroidInput) -> None:
        tick = int(round(stamp_ns(msg.header.stamp) / self.period_ns))
        u = LeaderInput(np.array((msg.u_x, msg.u_y)), np.array((msg.w_reference_x, msg.w_reference_y)),
                        np.array((msg.w_reference_rate_x, msg.w_reference_rate_y)))
        self.latest_centroid = u
        if self.lockstep and tick + 1 >= self.next_tick:
            self.centroid[tick] = u
            self.try_compute()

    def try_compute(self) -> None:
        """Compute every tick whose inputs are complete, in order."""
        if self.broadcasts and self.next_tick not in self.broadcasts:
            # Reliable delivery is in order, so a later tick heard first means this one
            # is gone: evicted from the simulator's history before a (re)started agent
            # caught up with the replay. Lockstep never skips a tick it waits on us for.
            self.next_tick = min(self.broadcasts)
        while self.next_tick in self.broadcasts:
            k = self.next_tick
            centroid = None
            if self.config.is_leader and k > 0:
                centroid = self.centroid.get(k - 1)
                if centroid is None:
                    return
            rows, ok, received = self.broadcasts.pop(k)
            self.compute(k, rows, ok, centroid, received)
            self.centroid.pop(k - 1, None)
            self.next_tick = k + 1

    def compute(self, tick: int, rows: np.ndarray, ok: np.ndarray, centroid: LeaderInput | None,
                received: float) -> None:
        """Command of ``tick`` from own state ``rows[0]`` and the neighbours' ``rows[1:]``;
        a neighbour whose status is not OK (its agent lost) contributes no edge."""
        ns = tick * self.period_ns
        self.computed += 1
        self.last_ns = ns
        neighbours = {n: rows[i + 1] for i, n in enumerate(self.config.neighbours) if ok[i + 1]}
        dropped = {n for i, n in enumerate(self.config.neighbours) if not ok[i + 1]}
        if dropped != self.dropped:
            for name in sorted(dropped - self.dropped):
                self.report(Event.WARN, 'edge_dropped', f'{name} -> {self.config.name}: '
                                                        f'{name} is not flying its formation (tick {tick})')
            for name in sorted(self.dropped - dropped):
                self.report(Event.INFO, 'edge_restored', f'{name} -> {self.config.name} (tick {tick})')
            self.dropped = dropped
        thrust, torque = self.controller.command(tick, rows[0], neighbours, centroid)
        self.cmd_pub.publish(self.wrench_encoder.encode(thrust, torque, ns))
        if self.config.neighbours:
            self.ages_wall.append(time.monotonic() - received)
            self.ages_ticks.append(0)

    def publish_health(self) -> None:
        """Neighbour-data age since the last report (p50/p99 wall [ms], max ticks)."""
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=f'{self.config.name}/agent',
                                  hardware_id=self.config.name, message='ok')
        wall = np.array(self.ages_wall) * 1e3
        ticks = np.array(self.ages_ticks, dtype=int)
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


def _links(p: dict, k: int) -> tuple[LinkConfig, ...]:
    """Each neighbour's link impairment from the ``links.*`` parameters (empty: ideal)."""
    columns = [list(p[f'links.{key}']) for key in ('delay', 'jitter', 'drop', 'range')]
    if all(len(c) <= 1 and not any(c) for c in columns):
        return ()
    for key, column in zip(('delay', 'jitter', 'drop', 'range'), columns):
        if len(column) != k:
            raise ValueError(f'parameter links.{key}: needs one value per neighbour ({k}), '
                             f'got {len(column)}')
    out = []
    for delay, jitter, drop, reach in zip(*columns):
        if delay < 0.0 or jitter < 0.0 or not 0.0 <= drop < 1.0 or reach < 0.0:
            raise ValueError(f'parameter links.*: delay {delay}, jitter {jitter}, drop {drop}, '
                             f'range {reach} (delays and range >= 0, drop in [0, 1))')
        out.append(LinkConfig(delay, jitter, drop, reach or None))
    return tuple(out)


def _switches(p: dict, k: int) -> tuple[tuple[float, tuple[float, ...]], ...]:
    """Topology switches from the parameters ``switch_times`` and ``switch_weights``."""
    times = [t for t in p['switch_times'] if t >= 0.0]
    weights = list(p['switch_weights']) if times else []
    if len(weights) != k * len(times):
        raise ValueError(f'parameter switch_weights: needs {k} values per switch '
                         f'({k * len(times)}), got {len(p["switch_weights"])}')
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(f'parameter switch_times: must increase (got {times})')
    return tuple((t, tuple(weights[i * k:(i + 1) * k])) for i, t in enumerate(times))


def main(args: list[str] | None = None) -> int:
    return run(AgentNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
