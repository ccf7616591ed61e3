"""``ros2 run formation_sim sim``: the simulator node, a shell around
:class:`formation_core.simulator.Simulator` (its decisions) and
:class:`formation_core.fleet.Fleet` (the plant, shared with the in-process engine).

Publishes, per vehicle, ``/<agent>/odom`` (nav_msgs/Odometry: the state its estimator
reports, sensor noise included; none once the vehicle crashed) and ``/<agent>/status``
(on change: flying, failsafe, crashed), on the rotor model ``/<agent>/motors``
(sensor_msgs/JointState: the four rotor speeds [rad/s]); for the whole run ``/formation/states`` (every
true state, for the log and the views), ``/clock``, ``/formation/markers``,
``/formation/health`` and ``/formation/events``. Subscribes ``/<agent>/cmd``
(geometry_msgs/WrenchStamped: force.z = collective thrust [N], torque = body torques
[N·m]); serves ``~/start`` (refused, saying why, until every agent is matched to its
odometry and status publishers: formation_ros.readiness).

Lockstep (``lockstep: true``): tick k's odometry is published, then the simulator
advances to k+1 once every flying vehicle's command stamped t_k is in, paced to ``rate``
times real time if ``rate > 0``. Free-running: a wall-clock timer advances one control
period every ``1 / (control_rate · rate)`` seconds with the newest valid commands. An
agent silent for ``command_timeout`` (lockstep: and no longer alive to DDS,
formation_ros.liveliness) is declared lost and its vehicle flies the failsafe.
"""

from __future__ import annotations

import time
from collections import deque
from functools import partial

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from formation_core.dynamics import POSITION
from formation_core.events import SIM, Event, agent_node, base_name, sim_event
from formation_core.fleet import CRASHED, InitialState, Status, initial_states
from formation_core.simulator import ABORTED, Simulator, Step
from formation_interfaces.msg import VehicleStates
from formation_ros import conversions as C
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.exit_codes import OK, RUN_ABORTED
from formation_ros.liveliness import Liveliness
from formation_ros.readiness import ALREADY_RUNNING, NOT_READY, unheard, unsubscribed
from formation_ros.reporting import Reporter, sim_health
from formation_ros.spin import run
from tf2_msgs.msg import TFMessage


class SimNode(Node):
    """The simulator; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(base_name(SIM))
        p = P.declare(self, P.SIM)
        self.agents = P.names(p, 'agents')
        self.state_listeners = P.names(p, 'state_listeners')
        self.recorded_topics = P.names(p, 'recorded_topics')
        n = len(self.agents)
        if n == 0:
            raise ValueError('parameter agents: no vehicles to simulate')
        initial = [InitialState(*rows) for rows in zip(
            *(P.triples(p, key, n) for key in ('initial_position', 'initial_velocity',
                                               'initial_euler', 'initial_angular_velocity')),
            strict=True)]
        self.lockstep: bool = p['lockstep']
        rate = p['rate'] if p['rate'] > 0.0 or self.lockstep else 1.0
        self.sim = Simulator(P.plant_from(p), initial_states(initial), self.agents, self.lockstep,
                             paced=rate > 0.0, rejoin=p['rejoin'])
        self.fleet, self.timing = self.sim.fleet, self.sim.fleet.config.timing
        self.marker_period, self.clock_period = p['marker_period_ticks'], p['clock_period_ticks']
        self.edges = P.display_edges(self.agents, P.names(p, 'display_edges'))
        self.done = Future()
        self.tick_walls: deque[float] = deque(maxlen=100_001)
        """wall times [s] of the last advances"""
        self.strangers: set[str] = set()

        self.reporter = Reporter(self, self.timing.control_period_ns, tick=lambda: self.fleet.tick)
        self.clock_pub = qos.publisher(self, ClockMsg, topics.CLOCK, qos.CLOCK)
        self.marker_pub = qos.publisher(self, MarkerArray, topics.MARKERS, qos.DISPLAY)
        self.tf_pub = qos.publisher(self, TFMessage, topics.TF, qos.DISPLAY)
        self.states_pub = qos.publisher(self, VehicleStates, topics.STATES, qos.STREAM)
        self.odom_pubs = [qos.publisher(self, Odometry, topics.vehicle_topic(a, topics.ODOM),
                                                qos.STREAM) for a in self.agents]
        self.status_pubs = [qos.publisher(self, DiagnosticArray, topics.vehicle_topic(a, topics.STATUS),
                                                  qos.STATUS) for a in self.agents]
        self.alive = Liveliness()
        self.cmd_subs = [qos.subscription(self, WrenchStamped, topics.vehicle_topic(a, topics.CMD),
                                          partial(self.on_command, i), qos.COMMAND_IN, raw=True,
                                          event_callbacks=self.alive.watch(a))
                         for i, a in enumerate(self.agents)]
        self.motor_pubs = [] if self.fleet.rotor_speeds is None else [
            qos.publisher(self, JointState, topics.vehicle_topic(a, topics.MOTORS), qos.STREAM)
            for a in self.agents]
        self.odom_encoders = [C.OdometryEncoder(a) for a in self.agents]
        self.states_encoder = C.VehicleStatesEncoder(list(self.agents))
        self.create_service(Trigger, '~/start', self.on_start)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['health_period'], self.publish_health, clock=wall)
        self.start_timer = self.create_timer(0.05, self.check_autostart, clock=wall) \
            if p['autostart'] else None
        if self.lockstep and self.sim.timeout > 0.0:
            self.create_timer(min(0.1, self.sim.timeout / 4), self.check_lost, clock=wall)
        self.pace_timer = None
        if rate > 0.0:
            self.pace_timer = self.create_timer(self.timing.control_dt / rate, self.on_pace, clock=wall)
            self.pace_timer.cancel()

    def unheard(self) -> list[str]:
        """The agents its odometry and status publishers are not matched to yet, the state
        listeners its states, and the recorder the topics it must record from tick 0, in words
        (formation_ros.readiness)."""
        return [gap for pubs in (self.odom_pubs, self.status_pubs)
                for pub, agent in zip(pubs, self.agents, strict=True)
                for gap in unheard(self, pub, [agent_node(agent)])] \
            + unheard(self, self.states_pub, self.state_listeners) \
            + unsubscribed(self, self.recorded_topics, topics.RECORDER)

    def check_autostart(self) -> None:
        """Start the run once every agent's command topic has a publisher and every agent
        hears this node."""
        if all(sub.get_publisher_count() > 0 for sub in self.cmd_subs) and not self.unheard():
            self.start()

    def on_start(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Service start: start the run now, unless it already runs or an agent does not
        hear this node yet (then the message says which; ask again)."""
        waiting = [] if self.sim.started else self.unheard()
        response.success = not waiting and self.start()
        response.message = (NOT_READY + ', '.join(waiting) if waiting
                            else 'started' if response.success else ALREADY_RUNNING)
        return response

    def start(self) -> bool:
        """Start the run (False if it already runs): publish tick 0 and start pacing."""
        if self.sim.started:
            return False
        if self.start_timer is not None:
            self.start_timer.cancel()
        self.emit(self.sim.start(time.monotonic()))
        self.publish_tick()
        if self.pace_timer is not None:
            self.pace_timer.reset()
        return True

    def on_command(self, index: int, data: bytes) -> None:
        """An agent's command: to the plant (held or refused); a lockstep tick may become ready."""
        ns, thrust, torque = C.parse_wrench(data)
        self.emit(self.sim.command(index, self.timing.tick_of(ns), thrust, torque))
        self.try_advance()

    def on_pace(self) -> None:
        """Pacing timer: a lockstep credit, or one free-running step."""
        if self.lockstep:
            self.sim.pacer.period_elapsed()
            self.try_advance()
        elif self.sim.finished is None:
            step = self.sim.pace(time.monotonic())
            if step is not None:
                self.after(step)

    def check_lost(self) -> None:
        """Watchdog timer: declare silent agents lost, then step what has become ready."""
        alive = np.array([self.alive(a) for a in self.agents], dtype=bool)
        self.emit(self.sim.watchdog(time.monotonic(), alive))
        self.try_advance()

    def try_advance(self) -> None:
        """Step every tick that is ready (lockstep: all commands in and a credit), publishing each."""
        while self.sim.ready():
            now = time.monotonic()
            if not self.after(self.sim.advance()):
                return
            self.tick_walls.append(now)

    def after(self, step: Step) -> bool:
        """Publish what a step did; False once the run is over."""
        self.emit(step.events)
        if step.finished is not None:
            self.finish(RUN_ABORTED if step.finished == ABORTED else OK)
            return False
        self.publish_tick()
        return True

    def publish_tick(self) -> None:
        """Publish s_k: status changes, each vehicle's odometry (first: the agents wait for it), the ground
        truth, the rotor speeds, the clock, markers and /tf."""
        fleet = self.fleet
        ns = self.timing.stamp(fleet.tick)
        for i in self.sim.status_changes():
            self.status_pubs[i].publish(C.vehicle_status(self.agents[i], Status(fleet.status[i]), ns))
        # the agents wait for their odometry: it goes first
        seen, body_velocity = fleet.sensed, fleet.sensed_body_velocity
        for i in np.nonzero(fleet.status != CRASHED)[0]:
            self.odom_pubs[i].publish(self.odom_encoders[i].encode(seen[i], ns, body_velocity[i]))
        self.states_pub.publish(self.states_encoder.encode(fleet.states, fleet.status, ns))
        speeds = fleet.rotor_speeds
        if speeds is not None:
            for agent, pub, row in zip(self.agents, self.motor_pubs, speeds, strict=True):
                pub.publish(C.motor_state(agent, row, ns))
        if fleet.tick % self.clock_period == 0:
            self.clock_pub.publish(ClockMsg(clock=C.stamp(ns)))
        if self.marker_period and fleet.tick % self.marker_period == 0:
            self.marker_pub.publish(C.vehicle_markers(list(self.agents), fleet.states[:, POSITION],
                                                      self.edges, ns))
            self.tf_pub.publish(C.tf_message(list(self.agents), fleet.states, ns))
        self.sim.published(time.monotonic())

    def finish(self, code: int) -> None:
        """End the run with exit code ``code``: final health and the run_complete event."""
        if self.pace_timer is not None:
            self.pace_timer.cancel()
        self.publish_health()
        self.emit([self.sim.summary(time.monotonic() - self.sim.started_at)])
        self.done.set_result(code)

    def emit(self, events: list[Event]) -> None:
        """Log and publish the events."""
        for e in events:
            self.reporter.emit(e)

    def report_strangers(self) -> None:
        """Report, once each, command topics of vehicles not in the scenario (never
        subscribed, so ignored)."""
        for name, _ in self.get_topic_names_and_types():
            parts = name.strip('/').split('/')
            if len(parts) == 2 and parts[1] == topics.CMD and parts[0] not in self.agents \
                    and name not in self.strangers and self.count_publishers(name) > 0:
                self.strangers.add(name)
                self.emit([sim_event(self.fleet.tick, 'WARN', 'unknown_agent', parts[0],
                                     f'{name} is published but {parts[0]} is not in the scenario: '
                                     'ignored')])

    def publish_health(self) -> None:
        """The diagnostics of the simulator and of every vehicle."""
        self.report_strangers()
        wall = time.monotonic() - self.sim.started_at if self.sim.started else 0.0
        walls = np.diff(np.array(self.tick_walls)) * 1e3 if len(self.tick_walls) > 1 else None
        self.reporter.health(sim_health(self.sim, list(self.agents), wall, walls),
                             self.timing.stamp(self.fleet.tick))


def main(args: list[str] | None = None) -> None:
    """Console script ``sim``: spin one SimNode until the run ends."""
    run(SimNode, args)


if __name__ == '__main__':
    main()
