"""``ros2 run formation_sim sim``: the simulator node, a thin shell around
:class:`formation_core.fleet.Fleet` (the plant, shared with the in-process engine).

Publishes, per vehicle, ``/<agent>/odom`` (nav_msgs/Odometry: the state its estimator
reports, sensor noise included; none once the vehicle crashed) and ``/<agent>/status``
(on change: flying, failsafe, crashed); for the whole run ``/formation/states`` (every
true state, for the log and the views), ``/clock``, ``/formation/markers``,
``/formation/health`` and ``/formation/events``. Subscribes ``/<agent>/cmd``
(geometry_msgs/WrenchStamped: force.z = collective thrust [N], torque = body torques
[N·m]); serves ``~/start``.

Lockstep (``lockstep: true``): tick k's odometry is published, then the simulator
advances to k+1 once every flying vehicle's command stamped t_k is in
(:class:`formation_core.lockstep.LockstepGate`), paced to ``rate`` times real time if
``rate > 0``. Free-running: a wall-clock timer advances one control period every
``1 / (control_rate · rate)`` seconds with the newest valid command of each vehicle.

An agent silent for ``command_timeout`` (lockstep: wall time on one tick; free-running:
simulation time) is declared lost: its vehicle flies the failsafe, lockstep stops
waiting for it. A lost agent heard again (``rejoin``) flies its vehicle from the next tick.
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
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from formation_core.dynamics import POSITION, QUATERNION, VELOCITY
from formation_core.events import Event, sim_event
from formation_core.fleet import Fleet, InitialState, Status, initial_states
from formation_core.lockstep import CommandLedger, LockstepGate, Pacer
from formation_core.rotation import quat_to_euler, world_to_body
from formation_core.safety import FIRST_CONTACT
from formation_interfaces.msg import Event as EventMsg
from formation_interfaces.msg import VehicleStates
from formation_ros import conversions as C
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.exit_codes import OK, RUN_ABORTED
from formation_ros.spin import run


class SimNode(Node):
    """The simulator; see the module docstring."""

    def __init__(self) -> None:
        super().__init__('sim')
        p = P.declare(self, P.SIM)
        self.agents = list(P.names(p, 'agents'))
        n = len(self.agents)
        if n == 0:
            raise ValueError('parameter agents: no vehicles to simulate')
        initial = [InitialState(*rows) for rows in zip(
            *(P.triples(p, key, n) for key in ('initial_position', 'initial_velocity',
                                               'initial_euler', 'initial_angular_velocity')))]
        self.fleet = Fleet(P.plant_from(p), initial_states(initial))
        self.timing = self.fleet.config.timing
        self.lockstep: bool = p['lockstep']
        self.rejoin: bool = p['rejoin']
        self.marker_period, self.clock_period = p['marker_period_ticks'], p['clock_period_ticks']
        self.edges = _display_edges(self.agents, P.names(p, 'display_edges'))
        self.gate = LockstepGate(n)
        self.ledger = CommandLedger(n)
        rate = p['rate'] if p['rate'] > 0.0 or self.lockstep else 1.0
        self.pacer = Pacer(paced=rate > 0.0)
        self.started, self.done = False, Future()
        self.wall_start = 0.0
        self.tick_walls: deque[float] = deque(maxlen=100_001)
        """wall times [s] of the last advances"""
        self.rejected = np.zeros(n, dtype=np.int64)
        self.rejoining = np.zeros(n, dtype=bool)
        self.reported_lost: set[int] = set()
        self.strangers: set[str] = set()
        self.sent_status = np.full(n, 255, dtype=np.uint8)
        """the status each vehicle's /<a>/status last said (255: none yet: all go out at the
        start, so an agent that joins later always finds its vehicle's status latched)"""

        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK)
        self.health_pub = self.create_publisher(DiagnosticArray, topics.HEALTH, qos.EVENTS)
        self.event_pub = self.create_publisher(EventMsg, topics.EVENTS, qos.EVENTS)
        self.marker_pub = self.create_publisher(MarkerArray, topics.MARKERS, qos.DISPLAY)
        self.states_pub = self.create_publisher(VehicleStates, topics.STATES, qos.STREAM)
        self.odom_pubs = [self.create_publisher(Odometry, topics.vehicle_topic(a, topics.ODOM),
                                                qos.STREAM) for a in self.agents]
        self.status_pubs = [self.create_publisher(DiagnosticArray, topics.vehicle_topic(a, topics.STATUS),
                                                  qos.STATUS) for a in self.agents]
        self.cmd_subs = [self.create_subscription(WrenchStamped, topics.vehicle_topic(a, topics.CMD),
                                                  partial(self.on_command, i), qos.STREAM_IN, raw=True)
                         for i, a in enumerate(self.agents)]
        self.odom_encoders = [C.OdometryEncoder(a) for a in self.agents]
        self.states_encoder = C.VehicleStatesEncoder(self.agents)
        self.create_service(Trigger, '~/start', self.on_start)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['health_period'], self.publish_health, clock=wall)
        self.start_timer = self.create_timer(0.05, self.check_autostart, clock=wall) \
            if p['autostart'] else None
        timeout = self.fleet.config.safety.command_timeout
        if self.lockstep and timeout > 0.0:
            self.create_timer(min(0.1, timeout / 4), self.check_lost, clock=wall)
        self.pace_timer = None
        if rate > 0.0:
            self.pace_timer = self.create_timer(self.timing.control_dt / rate, self.on_pace, clock=wall)
            self.pace_timer.cancel()

    # -- start -----------------------------------------------------------------------------
    def check_autostart(self) -> None:
        if all(sub.get_publisher_count() > 0 for sub in self.cmd_subs):
            self.start()

    def on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self.start()
        response.message = 'started' if response.success else 'already running'
        return response

    def start(self) -> bool:
        if self.started:
            return False
        self.started = True
        if self.start_timer is not None:
            self.start_timer.cancel()
        self.wall_start = time.monotonic()
        self.gate.started(self.wall_start)
        self.emit(sim_event(0, 'INFO', 'run_started', '', f'{len(self.agents)} vehicles, '
                            f'{"lockstep" if self.lockstep else "free-running"}'))
        self.publish_tick()
        if self.pace_timer is not None:
            self.pace_timer.reset()
        return True

    # -- commands --------------------------------------------------------------------------
    def on_command(self, index: int, data: bytes) -> None:
        ns, thrust, torque = C.parse_wrench(data)
        tick = self.timing.tick_of(ns)
        status = self.fleet.status[index]
        if status != Status.FLYING:
            if status == Status.FAILSAFE and self.rejoin:
                self.rejoining[index] = True  # flies again from the next tick on
            elif index not in self.reported_lost:
                self.reported_lost.add(index)
                self.emit(sim_event(self.fleet.tick, 'WARN', 'command_ignored', self.agents[index],
                                    f'command of tick {tick} ignored: the vehicle is '
                                    f'{Status(status).name.lower()}'))
            return
        why = self.fleet.refusal(thrust, torque)
        if why:
            self.rejected[index] += 1
            self.emit(sim_event(self.fleet.tick, 'WARN', 'command_rejected', self.agents[index],
                                why + '; keeping the last valid command'))
            thrust, torque = float(self.fleet.thrust[index]), self.fleet.torque[index].copy()
        self.ledger.heard(index, tick)
        if not self.lockstep:
            self.fleet.command(index, thrust, torque)
        elif self.gate.offer(tick, self.fleet.tick, index, (thrust, torque)):
            self.try_advance()

    def on_pace(self) -> None:
        if self.lockstep:
            self.pacer.period_elapsed()
            self.try_advance()
            return
        fleet = self.fleet
        self.ledger.advance(fleet.tick, fleet.flying)
        for i in self.ledger.silent(fleet.tick, fleet.flying, self.timing.control_dt,
                                    fleet.config.safety.command_timeout):
            self.declare_lost(i, f'no command for {fleet.config.safety.command_timeout:g} s')
        self.step()

    def check_lost(self) -> None:
        """Lockstep watchdog: every agent the current tick waited for too long is lost."""
        if not self.started or self.done.done():
            return
        fleet = self.fleet
        for i in self.gate.overdue(fleet.tick, fleet.flying, time.monotonic(),
                                   fleet.config.safety.command_timeout, self.ledger.last >= 0,
                                   FIRST_CONTACT):
            self.declare_lost(i, f'no command for tick {fleet.tick} within '
                                 f'{fleet.config.safety.command_timeout:g} s')
        self.try_advance()

    def declare_lost(self, index: int, why: str) -> None:
        self.fleet.declare_lost(index)
        self.emit(sim_event(self.fleet.tick, 'ERROR', 'agent_lost', self.agents[index],
                            f'{why}; tick {self.fleet.tick}: failsafe (hold '
                            f'{self.fleet.config.failsafe.hold_time:g} s at '
                            f'{np.round(self.fleet.hold[index], 3).tolist()}, then land)'))

    def try_advance(self) -> None:
        """Advance while the current tick has every flying vehicle's command (and pacing
        allows); with no vehicle flying it runs on by itself."""
        fleet = self.fleet
        while self.started and not self.done.done() and self.pacer.allows() \
                and self.gate.complete(fleet.tick, fleet.flying):
            for i, (thrust, torque) in self.gate.take(fleet.tick).items():
                fleet.command(i, thrust, torque)
            if not self.step():
                return
            now = time.monotonic()
            self.tick_walls.append(now)
            self.gate.started(now)
            self.pacer.spend()

    def step(self) -> bool:
        """Integrate the current tick and publish the next; False once the run is over."""
        fleet = self.fleet
        if fleet.tick >= self.timing.ticks:
            self.finish(OK)
            return False
        crashes = fleet.step()
        for i in np.nonzero(self.rejoining)[0]:
            self.rejoining[i] = False
            fleet.readmit(int(i))
            self.ledger.readmitted(int(i), fleet.tick)
            self.emit(sim_event(fleet.tick, 'INFO', 'agent_rejoined', self.agents[i],
                                f'heard again; flies its vehicle from tick {fleet.tick} on'))
        for crash in crashes:
            self.emit(sim_event(fleet.tick, 'ERROR', 'vehicle_crashed', self.agents[crash.index],
                                f'{crash.reason} at tick {fleet.tick}: stopped where it was'))
        self.publish_tick()
        if crashes and fleet.config.safety.on_crash == 'abort':
            self.emit(sim_event(fleet.tick, 'ERROR', 'run_aborted', '', 'safety.on_crash is abort: '
                                + ', '.join(self.agents[c.index] for c in crashes) + ' crashed'))
            self.finish(RUN_ABORTED)
            return False
        return True

    # -- output ----------------------------------------------------------------------------
    def publish_tick(self) -> None:
        fleet = self.fleet
        ns = self.timing.stamp(fleet.tick)
        for i in np.nonzero(fleet.status != self.sent_status)[0]:
            self.sent_status[i] = fleet.status[i]
            self.status_pubs[i].publish(C.vehicle_status(self.agents[i], Status(fleet.status[i]), ns))
        # the agents wait for their odometry: it goes first
        seen = fleet.sensed
        body_velocity = world_to_body(seen[:, QUATERNION], seen[:, VELOCITY])
        for i in np.nonzero(fleet.status != Status.CRASHED)[0]:
            self.odom_pubs[i].publish(self.odom_encoders[i].encode(seen[i], ns, body_velocity[i]))
        self.states_pub.publish(self.states_encoder.encode(fleet.states, fleet.status, ns))
        if fleet.tick % self.clock_period == 0:
            self.clock_pub.publish(ClockMsg(clock=C.stamp(ns)))
        if self.marker_period and fleet.tick % self.marker_period == 0:
            self.marker_pub.publish(C.vehicle_markers(self.agents, fleet.states[:, POSITION],
                                                      self.edges, ns))

    def finish(self, code: int) -> None:
        if self.pace_timer is not None:
            self.pace_timer.cancel()
        self.publish_health()
        fleet = self.fleet
        self.emit(sim_event(fleet.tick, 'INFO', 'run_complete', '',
                            f'{fleet.tick} ticks in {time.monotonic() - self.wall_start:.3f} s wall; '
                            f'deadline misses {int(self.ledger.misses.sum())}, '
                            f'rejected commands {int(self.rejected.sum())}, '
                            f'lost agents {int((fleet.loss_tick >= 0).sum())}, '
                            f'crashed vehicles {int((fleet.status == Status.CRASHED).sum())}'))
        self.done.set_result(code)

    def emit(self, e: Event) -> None:
        self.event_pub.publish(C.event(e, self.timing.control_period_ns))
        text = f'{e.kind}{" " + e.agent if e.agent else ""}: {e.detail}'
        # rclpy refuses two severities from one call site: one call per severity
        if e.level == 0:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def report_strangers(self) -> None:
        """Report, once each, command topics of vehicles not in the scenario (never
        subscribed, so ignored)."""
        for name, _ in self.get_topic_names_and_types():
            parts = name.strip('/').split('/')
            if len(parts) == 2 and parts[1] == topics.CMD and parts[0] not in self.agents \
                    and name not in self.strangers and self.count_publishers(name) > 0:
                self.strangers.add(name)
                self.emit(sim_event(self.fleet.tick, 'WARN', 'unknown_agent', parts[0],
                                    f'{name} is published but {parts[0]} is not in the scenario: '
                                    'ignored'))

    def publish_health(self) -> None:
        self.report_strangers()
        fleet = self.fleet
        msg = DiagnosticArray()
        msg.header.stamp = C.stamp(self.timing.stamp(fleet.tick))
        wall = time.monotonic() - self.wall_start
        rtf = fleet.tick * self.timing.control_dt / wall if self.started and wall > 0 else 0.0
        values = {'sim_time': f'{self.timing.time(fleet.tick):.3f}', 'tick': str(fleet.tick),
                  'final_tick': str(self.timing.ticks), 'real_time_factor': f'{rtf:.3f}',
                  'deadline_misses': str(int(self.ledger.misses.sum()))}
        if len(self.tick_walls) > 1:
            walls = np.diff(np.array(self.tick_walls)) * 1e3
            values.update(tick_wall_p50_ms=f'{np.percentile(walls, 50):.4f}',
                          tick_wall_p99_ms=f'{np.percentile(walls, 99):.4f}')
        msg.status.append(_status('sim', DiagnosticStatus.OK,
                                  'running' if self.started else 'waiting to start', values))
        tilt = np.degrees(np.abs(quat_to_euler(fleet.states[:, QUATERNION])[:, :2]).max(axis=1))
        for i, agent in enumerate(self.agents):
            x, y, z = fleet.states[i, POSITION]
            status = Status(fleet.status[i])
            msg.status.append(_status(agent, DiagnosticStatus.OK if status == Status.FLYING
                                      else DiagnosticStatus.ERROR, status.name.lower(), {
                'position': f'{x:.6f} {y:.6f} {z:.6f}', 'tilt_deg': f'{tilt[i]:.3f}',
                'last_command_tick': str(self.ledger.last[i]),
                'rejected_commands': str(self.rejected[i]),
                'deadline_misses': str(self.ledger.misses[i])}))
        self.health_pub.publish(msg)


def _status(name: str, level: int, message: str, values: dict[str, str]) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, hardware_id=name, message=message,
                            values=[KeyValue(key=k, value=v) for k, v in values.items()])


def _display_edges(agents: list[str], texts: tuple[str, ...]) -> list[tuple[int, int]]:
    """Undirected pairs of agent indices from ``sender>receiver`` texts."""
    out: list[tuple[int, int]] = []
    for text in texts:
        sender, _, receiver = text.partition('>')
        if sender not in agents or receiver not in agents:
            raise ValueError(f'parameter display_edges: {text!r} is not sender>receiver of two agents')
        pair = tuple(sorted((agents.index(sender), agents.index(receiver))))
        if pair not in out:
            out.append(pair)  # type: ignore[arg-type]
    return out


def main(args: list[str] | None = None) -> None:
    run(SimNode, args)


if __name__ == '__main__':
    main()
