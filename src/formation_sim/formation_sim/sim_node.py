"""``ros2 run formation_sim sim``: the simulator node.

Owns the N vehicles and integrates them with :class:`formation_core.dynamics.Multirotor`
(vectorised, RK4, zero-order hold over each control period).

Publishes ``/clock``, ``/formation/states`` (formation_interfaces/VehicleStates: every
vehicle's state, the broadcast the agents fly on), ``/<agent>/odom`` (nav_msgs/Odometry,
stamp = simulation time), ``/formation/markers`` (for 3D views),
``/formation/health`` (diagnostic_msgs/DiagnosticArray, wall-clock period) and
``/formation/events``; subscribes ``/<agent>/cmd`` (geometry_msgs/WrenchStamped:
force.z = collective thrust [N], torque = body torques [N·m]); serves ``~/start``.

Lockstep (``lockstep: true``): tick k's odometry is published, then the simulator
advances to k+1 only when every agent's command stamped t_k has arrived, paced to
``rate`` times real time if ``rate > 0``. Free-running (``lockstep: false``): a
wall-clock timer advances one control period every ``1 / (control_rate · rate)``
seconds with the newest valid command of each vehicle, counting a deadline miss for
each vehicle whose command for the previous tick had not arrived.

Agent loss (docs/faults.md): a vehicle whose agent sends no command for
``command_timeout`` seconds (lockstep: wall time waiting on the current tick;
free-running: simulation time) is declared lost at the current tick: an ``agent_lost``
event, status FAILSAFE in the broadcast from the next tick on (its neighbours drop the
edge), and the simulator flies it itself with :mod:`formation_core.failsafe` (hold, then
land). Lockstep then stops waiting for it, so the run goes on, deterministically from
that tick. A lost agent that is heard again (``rejoin: true``, e.g. respawned) flies its
vehicle again from the next tick's broadcast on; otherwise its later commands are
ignored (reported once).
"""

from __future__ import annotations

import math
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
from visualization_msgs.msg import MarkerArray
from std_srvs.srv import Trigger

from formation_core.disturbance import Disturbances, DisturbanceModel, NoiseConfig, WindConfig
from formation_core.dynamics import Multirotor, Wrench
from formation_core.failsafe import FailsafeConfig, failsafe_commands
from formation_core.rotation import euler_to_quat, quat_to_euler, quat_to_matrix
from formation_core.safety import ON_CRASH, SafetyConfig, envelope_violations, frozen
from formation_interfaces.msg import Event, VehicleStates
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import (OdometryEncoder, VehicleStatesEncoder, event, parse_wrench,
                                       stamp, vehicle_markers)
from formation_ros.spin import run

MAX_CATCH_UP = 5
"""Most ticks a paced lockstep run may run back to back after falling behind."""


class SimNode(Node):
    """The simulator; see the module docstring for its topics and timing."""

    def __init__(self) -> None:
        super().__init__('sim')
        p = P.declare(self, P.SIM)
        self.agents: list[str] = [a for a in p['agents'] if a]
        n = len(self.agents)
        if n == 0:
            raise ValueError('parameter agents: no vehicles to simulate')
        for key in ('initial_position', 'initial_velocity', 'initial_euler',
                    'initial_angular_velocity'):
            if len(p[key]) != 3 * n:
                raise ValueError(f'parameter {key}: needs 3 values per agent ({3 * n}), '
                                 f'got {len(p[key])}')
        self.vehicle = P.vehicle_from(p)
        self.period_ns = int(round(1e9 / p['control_rate']))
        substeps = int(round(p['physics_rate'] / p['control_rate']))
        self.control_dt = self.period_ns * 1e-9
        self.multirotor = Multirotor(self.vehicle, self.control_dt / max(1, substeps))
        self.final_tick = int(round(p['duration'] * p['control_rate']))
        self.lockstep: bool = p['lockstep']
        self.rate: float = p['rate'] if p['rate'] > 0.0 or self.lockstep else 1.0
        self.autostart: bool = p['autostart']
        self.marker_period = p['marker_period_ticks']
        self.clock_period = p['clock_period_ticks']
        self.display_edges = []
        for text in (e for e in p['display_edges'] if e):
            sender, _, receiver = text.partition('>')
            if sender not in self.agents or receiver not in self.agents:
                raise ValueError(f'parameter display_edges: {text!r} is not sender>receiver of two agents')
            pair = tuple(sorted((self.agents.index(sender), self.agents.index(receiver))))
            if pair not in self.display_edges:
                self.display_edges.append(pair)

        state = np.zeros((n, 13))
        state[:, 0:3] = np.reshape(p['initial_position'], (n, 3))
        state[:, 3:6] = np.reshape(p['initial_velocity'], (n, 3))
        state[:, 6:10] = euler_to_quat(np.reshape(p['initial_euler'], (n, 3)))
        state[:, 10:13] = np.reshape(p['initial_angular_velocity'], (n, 3))
        self.state = state
        self.thrust = np.full(n, self.vehicle.hover_thrust)
        self.torque = np.zeros((n, 3))
        self.tick = 0
        self.started = False
        self.done = Future()
        self.pending: dict[int, dict[int, tuple[float, np.ndarray]]] = {}
        self.last_command_tick = np.full(n, -1, dtype=np.int64)
        self.rejected = np.zeros(n, dtype=np.int64)
        self.deadline_misses = np.zeros(n, dtype=np.int64)
        self.wall_start = 0.0
        self.tick_walls: deque[float] = deque(maxlen=100_000)
        self.last_advance = 0.0
        self.credit = 1
        """ticks the pacing timer allows now; unpaced runs never run out"""
        self.command_timeout: float = p['command_timeout']
        self.failsafe = FailsafeConfig(p['failsafe.hold_time'], p['failsafe.descent_rate'],
                                       p['failsafe.ground'])
        self.loss_tick = np.full(n, -1, dtype=np.int64)
        """tick at which each vehicle was declared lost, -1 while its agent flies it"""
        self.hold = np.zeros((n, 3))
        self.ignored_reported = np.zeros(n, dtype=bool)
        self.rejoin: bool = p['rejoin']
        self.rejoining = np.zeros(n, dtype=bool)
        if p['safety.on_crash'] not in ON_CRASH:
            raise ValueError(f'parameter safety.on_crash: must be continue or abort '
                             f'(got {p["safety.on_crash"]!r})')
        self.safety = SafetyConfig(p['safety.max_tilt'], p['safety.min_altitude'],
                                   p['safety.max_altitude'], p['safety.on_crash'])
        self.crashed = np.zeros(n, dtype=bool)
        self.strangers: set[str] = set()
        self.wreck = np.zeros((n, 13))
        if len(p['wind.mean']) != 3:
            raise ValueError(f'parameter wind.mean: needs 3 values (got {len(p["wind.mean"])})')
        self.disturbances = DisturbanceModel(Disturbances(
            NoiseConfig(p['noise.position'], p['noise.velocity'], p['noise.attitude'],
                        p['noise.angular_velocity']),
            WindConfig(tuple(p['wind.mean']), p['wind.gust_std'], p['wind.gust_time'], p['wind.drag'])),
            n, self.control_dt, p['seed'])

        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, qos.CLOCK)
        self.health_pub = self.create_publisher(DiagnosticArray, topics.HEALTH, qos.EVENTS)
        self.event_pub = self.create_publisher(Event, topics.EVENTS, qos.EVENTS)
        self.marker_pub = self.create_publisher(MarkerArray, topics.MARKERS, qos.STATE)
        self.states_pub = self.create_publisher(VehicleStates, topics.STATES, qos.STATE)
        self.status = np.zeros(n, dtype=np.uint8)
        self.odom_pubs = [self.create_publisher(Odometry, topics.vehicle_topic(a, topics.ODOM),
                                                qos.STATE) for a in self.agents]
        self.cmd_subs = [self.create_subscription(
            WrenchStamped, topics.vehicle_topic(a, topics.CMD),
            partial(self.on_command, i), qos.STATE, raw=True) for i, a in enumerate(self.agents)]
        self.odom_encoders = [OdometryEncoder(a) for a in self.agents]
        self.states_encoder = VehicleStatesEncoder(self.agents)
        self.create_service(Trigger, '~/start', self.on_start)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.health_timer = self.create_timer(p['health_period'], self.publish_health, clock=wall)
        self.start_timer = self.create_timer(0.05, self.check_autostart, clock=wall) \
            if self.autostart else None
        if self.lockstep and self.command_timeout > 0.0:
            self.create_timer(min(0.1, self.command_timeout / 4), self.check_lost, clock=wall)
        self.pace_timer = None
        if self.rate > 0.0:
            self.pace_timer = self.create_timer(self.control_dt / self.rate, self.on_pace,
                                                clock=wall)
            self.pace_timer.cancel()
            self.credit = 0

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
        self.wall_start = self.last_advance = time.monotonic()
        self.emit(Event.INFO, 'run_started', '', f'{len(self.agents)} vehicles, '
                  f'{"lockstep" if self.lockstep else "free-running"}, rate {self.rate:g}')
        self.publish_tick()
        if self.pace_timer is not None:
            self.pace_timer.reset()
        return True

    # -- lockstep and free-running ---------------------------------------------------------
    def on_command(self, index: int, data: bytes) -> None:
        ns, thrust, torque = parse_wrench(data)
        tick = int(round(ns / self.period_ns))
        if self.loss_tick[index] >= 0:
            if self.rejoin and not self.crashed[index]:
                self.rejoining[index] = True  # flies again from the next broadcast on
            elif not self.ignored_reported[index]:
                self.ignored_reported[index] = True
                self.emit(Event.WARN, 'command_from_lost_agent', self.agents[index],
                          f'command of tick {tick} ignored: declared lost at tick '
                          f'{self.loss_tick[index]}, its vehicle stays in failsafe')
            return
        if not self.valid_command(index, thrust, torque):
            thrust, torque = float(self.thrust[index]), self.torque[index].copy()
        self.last_command_tick[index] = max(self.last_command_tick[index], tick)
        if not self.lockstep:
            self.thrust[index], self.torque[index] = thrust, torque
            return
        if tick < self.tick:
            return  # a late duplicate of a tick already integrated
        self.pending.setdefault(tick, {})[index] = (thrust, torque)
        self.try_advance()

    def valid_command(self, index: int, thrust: float, torque: np.ndarray) -> bool:
        limit = np.asarray(self.vehicle.max_torque) * (1.0 + 1e-9)
        problem = ''
        if not (math.isfinite(thrust) and np.all(np.isfinite(torque))):
            problem = f'non-finite command (thrust {thrust}, torque {torque.tolist()})'
        elif not 0.0 <= thrust <= self.vehicle.max_thrust * (1.0 + 1e-9):
            problem = f'thrust {thrust:g} N outside [0, {self.vehicle.max_thrust:g}]'
        elif np.any(np.abs(torque) > limit):
            problem = f'torque {torque.tolist()} N m beyond {list(self.vehicle.max_torque)}'
        if problem:
            self.rejected[index] += 1
            self.emit(Event.WARN, 'command_rejected', self.agents[index],
                      problem + '; keeping the last valid command')
            return False
        return True

    def on_pace(self) -> None:
        if not self.lockstep:
            self.advance_free_running()
            return
        # the timer keeps its own schedule; a late tick may catch up a few periods
        self.credit = min(self.credit + 1, MAX_CATCH_UP)
        self.try_advance()

    # -- agent loss ----------------------------------------------------------------------
    def check_lost(self) -> None:
        """Lockstep watchdog: declare lost every agent the current tick still waits for."""
        if not self.started or self.done.done() \
                or time.monotonic() - self.last_advance < self.command_timeout:
            return
        have = self.pending.get(self.tick, {})
        waiting = [i for i in range(len(self.agents)) if i not in have and self.loss_tick[i] < 0]
        for i in waiting:
            self.declare_lost(i, f'no command for tick {self.tick} within {self.command_timeout:g} s')
        self.try_advance()

    def declare_lost(self, index: int, why: str) -> None:
        self.loss_tick[index] = self.tick
        self.hold[index] = self.state[index, 0:3]
        self.status[index] = VehicleStates.STATUS_FAILSAFE
        self.emit(Event.ERROR, 'agent_lost', self.agents[index],
                  f'{why}; tick {self.tick}: failsafe (hold {self.failsafe.hold_time:g} s at '
                  f'{np.round(self.hold[index], 3).tolist()}, then land), neighbours drop the edge')

    def fly_lost(self) -> None:
        """Failsafe commands of the lost vehicles for the current tick."""
        lost = self.loss_tick >= 0
        if lost.any():
            elapsed = (self.tick - self.loss_tick[lost]) * self.control_dt
            self.thrust[lost], self.torque[lost] = failsafe_commands(
                self.state[lost], self.hold[lost], elapsed, self.vehicle, self.failsafe)

    def try_advance(self) -> None:
        """Advance while the current tick has every flying agent's command (and pacing
        allows); with every agent lost it runs on by itself."""
        while self.started and not self.done.done() and self.credit > 0:
            commands = self.pending.get(self.tick, {})
            if len(commands) < int((self.loss_tick < 0).sum()):
                return
            self.pending.pop(self.tick, None)
            for i, (thrust, torque) in commands.items():
                self.thrust[i], self.torque[i] = thrust, torque
            if not self.step():
                return
            now = time.monotonic()
            self.tick_walls.append(now - self.last_advance)
            self.last_advance = now
            if self.pace_timer is not None:
                self.credit -= 1

    def step(self) -> bool:
        """Integrate the current tick's commands (the lost vehicles' from the failsafe) and
        broadcast the next tick; False, after finishing, when the run is over."""
        self.fly_lost()
        if self.tick >= self.final_tick:
            self.finish()
            return False
        self.state = self.multirotor.step(self.state, Wrench(self.thrust, self.torque),
                                          self.control_dt, self.disturbances.wind_force())
        self.tick += 1
        self.readmit()
        self.state[self.crashed] = self.wreck[self.crashed]
        crashes = self.check_envelope()
        self.publish_tick()
        if crashes and self.safety.on_crash == 'abort':
            self.emit(Event.ERROR, 'run_aborted', '', f'safety.on_crash is abort: '
                      f'{", ".join(crashes)} crashed at tick {self.tick}')
            self.finish(code=3)
            return False
        return True

    def readmit(self) -> None:
        """Lost agents heard again fly their vehicles from this tick's broadcast on (OK
        status: neighbours restore the edge; lockstep waits for them again)."""
        for i in np.nonzero(self.rejoining)[0]:
            self.rejoining[i] = False
            self.emit(Event.INFO, 'agent_rejoined', self.agents[i],
                      f'heard again; flies its vehicle from tick {self.tick} on (lost at tick '
                      f'{self.loss_tick[i]})')
            self.loss_tick[i] = -1
            self.status[i] = VehicleStates.STATUS_OK
            self.last_command_tick[i] = self.tick

    def check_envelope(self) -> list[str]:
        """Mark every vehicle that left the safe envelope crashed; returns their names."""
        crashes = []
        for i, why in enumerate(envelope_violations(self.state, self.safety)):
            if why and not self.crashed[i]:
                self.crashed[i] = True
                self.wreck[i] = frozen(self.state[i])
                self.state[i] = self.wreck[i]
                self.status[i] = VehicleStates.STATUS_CRASHED
                crashes.append(self.agents[i])
                self.emit(Event.ERROR, 'vehicle_crashed', self.agents[i],
                          f'{why} at tick {self.tick}: stopped where it was, its commands ignored, '
                          f'neighbours drop the edge')
        return crashes

    def advance_free_running(self) -> None:
        flying = self.loss_tick < 0
        self.deadline_misses += (self.last_command_tick < self.tick) & flying
        if self.command_timeout > 0.0:
            silent = (self.tick - np.maximum(self.last_command_tick, 0)) * self.control_dt
            for i in np.nonzero(flying & (silent > self.command_timeout))[0]:
                self.declare_lost(int(i), f'no command for {self.command_timeout:g} s')
        self.step()

    def publish_tick(self) -> None:
        ns = self.tick * self.period_ns
        if self.tick % self.clock_period == 0:
            self.clock_pub.publish(ClockMsg(clock=stamp(ns)))
        # the broadcast is the measurement; odometry stays the ground truth
        measured = self.disturbances.measure(self.state)
        self.states_pub.publish(self.states_encoder.encode(measured, self.status, ns))
        body_velocity = np.einsum('nji,nj->ni', quat_to_matrix(self.state[:, 6:10]), self.state[:, 3:6])
        for i, encoder in enumerate(self.odom_encoders):
            self.odom_pubs[i].publish(encoder.encode(self.state[i], ns, body_velocity[i]))
        if self.marker_period and self.tick % self.marker_period == 0:
            self.marker_pub.publish(vehicle_markers(self.agents, self.state[:, 0:3],
                                                    self.display_edges, ns))

    def finish(self, code: int = 0) -> None:
        if self.pace_timer is not None:
            self.pace_timer.cancel()
        self.publish_health()
        self.emit(Event.INFO, 'run_complete', '',
                  f'{self.tick} ticks in {time.monotonic() - self.wall_start:.3f} s wall; '
                  f'deadline misses {int(self.deadline_misses.sum())}, '
                  f'rejected commands {int(self.rejected.sum())}, '
                  f'lost agents {int((self.loss_tick >= 0).sum())}, '
                  f'crashed vehicles {int(self.crashed.sum())}')
        self.done.set_result(code)

    # -- reporting -------------------------------------------------------------------------
    def emit(self, level: int, kind: str, agent: str, detail: str) -> None:
        self.event_pub.publish(event(level, self.get_fully_qualified_name(), kind, agent, detail,
                                     self.tick * self.period_ns))
        text = f'{kind}{" " + agent if agent else ""}: {detail}'
        # rclpy refuses two severities from one call site: one call per severity
        if level == Event.INFO:
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def real_time_factor(self) -> float:
        wall = time.monotonic() - self.wall_start
        return self.tick * self.control_dt / wall if self.started and wall > 0 else 0.0

    def report_strangers(self) -> None:
        """Report, once each, command topics of vehicles that are not in the scenario: the
        simulator never subscribes to them, so their messages are ignored."""
        for name, _ in self.get_topic_names_and_types():
            parts = name.strip('/').split('/')
            if len(parts) == 2 and parts[1] == topics.CMD and parts[0] not in self.agents \
                    and name not in self.strangers and self.count_publishers(name) > 0:
                self.strangers.add(name)
                self.emit(Event.WARN, 'unknown_agent', parts[0],
                          f'{name} is published but {parts[0]} is not in the scenario: ignored')

    def publish_health(self) -> None:
        self.report_strangers()
        ns = self.tick * self.period_ns
        msg = DiagnosticArray()
        msg.header.stamp = stamp(ns)
        summary = DiagnosticStatus(level=DiagnosticStatus.OK, name='sim', hardware_id='sim',
                                   message='running' if self.started else 'waiting to start')
        summary.values = [KeyValue(key='sim_time', value=f'{ns * 1e-9:.3f}'),
                          KeyValue(key='tick', value=str(self.tick)),
                          KeyValue(key='final_tick', value=str(self.final_tick)),
                          KeyValue(key='real_time_factor', value=f'{self.real_time_factor():.3f}'),
                          KeyValue(key='deadline_misses', value=str(int(self.deadline_misses.sum())))]
        if self.tick_walls:
            walls = np.array(self.tick_walls) * 1e3
            summary.values += [KeyValue(key='tick_wall_p50_ms', value=f'{np.percentile(walls, 50):.4f}'),
                               KeyValue(key='tick_wall_p99_ms', value=f'{np.percentile(walls, 99):.4f}')]
        msg.status.append(summary)
        tilt = np.degrees(np.abs(quat_to_euler(self.state[:, 6:10])[:, :2]).max(axis=1))
        for i, agent in enumerate(self.agents):
            lost = self.loss_tick[i] >= 0
            status = DiagnosticStatus(level=DiagnosticStatus.ERROR if lost else DiagnosticStatus.OK,
                                      name=agent, hardware_id=agent,
                                      message=f'lost at tick {self.loss_tick[i]}: failsafe' if lost
                                      else 'ok')
            x, y, z = self.state[i, 0:3]
            status.values = [KeyValue(key='position', value=f'{x:.6f} {y:.6f} {z:.6f}'),
                             KeyValue(key='tilt_deg', value=f'{tilt[i]:.3f}'),
                             KeyValue(key='last_command_tick', value=str(self.last_command_tick[i])),
                             KeyValue(key='rejected_commands', value=str(self.rejected[i])),
                             KeyValue(key='deadline_misses', value=str(self.deadline_misses[i]))]
            msg.status.append(status)
        self.health_pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    return run(SimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
