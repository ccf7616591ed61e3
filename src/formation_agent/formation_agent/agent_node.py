"""``ros2 run formation_agent agent --ros-args -r __ns:=/<agent>``: one quadrotor's
controller (several share a process with formation_agent.agent_group), a thin shell around
:class:`formation_core.controller.FormationController` (the scenario's law and its edge book).

Hears its vehicle's ``odom`` and ``status``, the ``/<j>/consensus`` of each graph
in-neighbour j (nothing else with another vehicle's data), ``centroid_input`` (the leader
agent only), ``/formation/shape`` and ``/formation/gains``; publishes ``cmd``
(geometry_msgs/WrenchStamped), its ``consensus`` (formation_interfaces/ConsensusState, or
SharedState for a law of the user's: formation_core.law),
events and ``/formation/health``.

Lockstep: tick k is computed once its odometry, every awaited neighbour's sample of k-1 and
(leader agent) the leader's message of k-2 are in, in any order (formation_core.timing); a
peer that keeps it waiting ``silence_timeout`` and whose liveliness DDS lost is silent: its
edge is dropped until it is heard again.
Free-running: each odometry is answered at once with the newest samples at hand.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher

from formation_core.controller import FormationController, LeaderInput, leaving
from formation_core.edge_book import Held
from formation_core.events import agent_node, edge_event
from formation_core.fleet import Status, StatusSeen
from formation_core.formation import FormationError, ShapeChange
from formation_core.law import load_law
from formation_core.lockstep import AgentInputs
from formation_core.timing import control_grid
from formation_core.tuning import AGENT_GAINS, GainSchedule
from formation_interfaces.msg import CentroidInput, FormationChange, GainsChange
from formation_ros import conversions as C
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.liveliness import Liveliness, WaitWatchdog
from formation_ros.readiness import WhenMatched
from formation_ros.reporting import AgeWindow, Reporter, diagnostic_status
from formation_ros.spin import run


class AgentNode(Node):
    """One agent; see the module docstring."""

    def __init__(self, namespace: str | None = None) -> None:
        """``namespace``: ``/<agent>`` when several agents share a process (agent_group);
        None takes the process's (``-r __ns:=/<agent>``)."""
        super().__init__('agent', namespace=namespace)
        p = P.declare(self, P.AGENT)
        p |= P.declare(self, P.law_specs(load_law(p['law'], 'parameter law')))
        self.name = p['agent'] or self.get_namespace().strip('/')
        if not self.name:
            raise ValueError('parameter agent: empty, and the node has no namespace to take it from')
        self.controller = FormationController(P.agent_from(p, self.name))
        self.codec = C.SampleCodec(self.controller.shares)
        """the consensus topic's message: ConsensusState for the paper's law, else SharedState"""
        self.timing = control_grid(p['control_rate'])
        self.period = self.timing.control_period_ns
        self.lockstep: bool = p['lockstep']
        self.is_leader = self.controller.config.leader is not None
        self.inputs = AgentInputs[LeaderInput](self.controller, self.is_leader, p['silence_timeout'])
        self.alive = Liveliness()
        """the in-neighbours (by name) and the leader node (by its topic) DDS holds alive"""
        self.latest_centroid: LeaderInput | None = None
        self.vehicle = StatusSeen()
        self.last_sent = -1
        self.shape_sequence = self.gains_sequence = 0
        self.tuning = GainSchedule(self.timing.control_dt)
        self.ages = AgeWindow(self.timing.control_dt)

        self.consensus_pub = qos.publisher(self, self.codec.msg_type, topics.CONSENSUS, qos.STREAM)
        self.cmd_pub: Publisher | None = None  # once the inputs are matched (readiness)
        self.wrench_encoder = C.WrenchEncoder(self.name)
        self.reporter = Reporter(self, self.period, tick=lambda: self.inputs.next_tick)
        inputs = [qos.subscription(self, Odometry, topics.ODOM, self.on_odometry, qos.STREAM_IN, raw=True),
                  qos.subscription(self, DiagnosticArray, topics.STATUS, self.on_status, qos.STATUS)]
        for sender in dict.fromkeys(self.controller.senders):
            topic = topics.vehicle_topic(sender, topics.CONSENSUS)
            inputs.append(qos.subscription(self, self.codec.msg_type, topic, partial(self.on_sample, sender),
                                           qos.STREAM_IN, raw=True, event_callbacks=self.alive.watch(sender)))
        if self.is_leader:
            inputs.append(qos.subscription(self, CentroidInput, topics.CENTROID_INPUT, self.on_centroid,
                                           qos.STREAM_IN, raw=True,
                                           event_callbacks=self.alive.watch(topics.CENTROID_INPUT)))
        qos.subscription(self, FormationChange, topics.SHAPE, self.on_shape, qos.EVENTS)
        qos.subscription(self, GainsChange, topics.GAINS, self.on_gains, qos.EVENTS)
        self.readiness = WhenMatched(self, inputs, self.open_commands,
                                     outputs=[(self.consensus_pub, P.names(p, 'listeners'))])
        self.add_on_set_parameters_callback(self.on_set_parameters)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(p['health_period'], self.publish_health, clock=wall)
        self.watchdog = WaitWatchdog(self, self.inputs.timeout if self.lockstep else 0.0, self.check_silent)
        """lockstep's silence rule: runs only while a tick waits (compute_due)"""

    # -- inputs ------------------------------------------------------------------------------
    def on_odometry(self, data: bytes) -> None:
        """Odometry of tick k: answered at once (free-running) or once k's inputs are in."""
        ns, state = C.parse_odometry(data)
        tick = self.timing.tick_of(ns)
        if not self.lockstep:
            if tick == 0 or self.vehicle.known:
                for k in self.inputs.at_once(tick):
                    self.compute(k, state, self.latest_centroid if self.is_leader else None)
            return
        if self.inputs.odometry(tick, state, time.monotonic()):
            self.compute_due()

    def on_sample(self, sender: str, data: bytes) -> None:
        """An in-neighbour's sample: to the controller; it may complete a lockstep tick."""
        self.controller.deliver(sender, self.codec.parse(data, self.period))
        if self.lockstep and self.inputs.waiting():  # else nothing waits for it
            self.compute_due()

    def on_centroid(self, data: bytes) -> None:
        """The leader node's input (leader agent only); it may complete a lockstep tick."""
        tick, self.latest_centroid = C.parse_centroid(data, self.period)
        if self.lockstep:
            if self.inputs.leader_input(tick, self.latest_centroid):
                self.reporter.emit_now('INFO', 'leader_heard', self.name, f'the leader node is heard '
                                                                          f'again (tick {tick})')
            self.compute_due()

    def on_status(self, msg: DiagnosticArray) -> None:
        """Its own vehicle's status (the simulator: the vehicle's autopilot)."""
        ns, status = C.parse_vehicle_status(msg)
        self.vehicle.heard(status, self.timing.tick_of(ns))
        if self.lockstep:
            self.compute_due()
        if status != Status.FLYING:
            # tell the neighbours at once: from this tick the vehicle is not in the formation
            tick = max(self.vehicle.since, self.last_sent + 1)
            self.send(leaving(tick, len(self.controller.shares)))

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Live tuning (``ros2 param set``) of its own loops (P.LIVE_GAINS), free-running only:
        checked as the scenario checker checks them, applied from the next tick; a lockstep
        flight takes changes with a start time (the leader's ~/set_gains)."""
        result, change = P.live_tuning(self, params, P.LIVE_GAINS, self.lockstep,
                                       self.timing.time(self.inputs.next_tick))
        if change is not None:
            self.tuning.add(change)
        return result

    def on_gains(self, msg: GainsChange) -> None:
        """A gain change announced by the leader node, applied from its start tick."""
        if msg.sequence > self.gains_sequence:  # else a transient-local replay
            self.gains_sequence = msg.sequence
            self.tuning.add(C.gain_change(msg))

    def on_shape(self, msg: FormationChange) -> None:
        """Follow a shape change: its own new offset from ``msg.start``."""
        if msg.sequence <= self.shape_sequence:
            return  # already followed (a transient-local replay)
        try:
            if self.name not in msg.agents or len(msg.offsets) != 2 * len(msg.agents):
                raise FormationError(f'the change lacks the offset of {self.name}')
            row = msg.agents.index(self.name)
            self.controller.change_shape(ShapeChange(msg.start, msg.duration,
                                                     np.array([msg.offsets[2 * row:2 * row + 2]])))
        except FormationError as exc:
            self.reporter.emit_now('ERROR', 'formation_change_ignored', self.name,
                                   f'change {msg.sequence}: {exc}')
            return
        self.shape_sequence = msg.sequence
        if self.timing.time(self.inputs.next_tick) > msg.start:
            self.reporter.emit_now('WARN', 'formation_change_late', self.name,
                                   f'change {msg.sequence} arrived after its start t = {msg.start:g} s')

    # -- lockstep ----------------------------------------------------------------------------
    def compute_due(self) -> None:
        """Compute every tick whose inputs are complete, in order (formation_core.lockstep)."""
        for tick, state, leader in self.inputs.due(self.vehicle.known, time.monotonic):
            self.compute(tick, state, leader)
        self.watchdog.follow(self.inputs.waiting())

    def check_silent(self) -> None:
        """Watchdog: the peers that kept the next tick waiting ``silence_timeout`` (and whose
        liveliness DDS lost) are silent."""
        leader_silent = self.inputs.check_silent(time.monotonic(), self.latest_centroid is not None,
                                                 self.alive, self.alive(topics.CENTROID_INPUT))
        if leader_silent is None:
            return
        if leader_silent:
            k = self.inputs.next_tick
            self.reporter.emit_now('WARN', 'leader_silent', self.name,
                                   f'no leader input for tick {k}: flying without it (tick {k})')
        self.compute_due()

    # -- output ------------------------------------------------------------------------------
    def open_commands(self) -> None:
        """Offer the command topic (once inputs and listeners are matched, formation_ros.readiness)."""
        self.cmd_pub = qos.publisher(self, WrenchStamped, topics.CMD, qos.STREAM)

    def compute(self, tick: int, state: np.ndarray, leader: LeaderInput | None) -> None:
        """Publish the command of ``tick`` from the state (13,), then this agent's sample."""
        self.readiness.begun()  # odometry came: the run is under way (a restarted agent)
        assert self.cmd_pub is not None
        for change in self.tuning.due(tick):
            self.controller.retune(change.applied(self.controller.config.gains, AGENT_GAINS))
            self.reporter.emit_now('INFO', 'gains_changed', self.name,
                                   f'{change.describe()} from tick {tick}')
        out = self.controller.command(tick, state.reshape(1, -1), leader)
        # the command first: the simulator waits for it (a vehicle in failsafe is not in
        # the formation, but its commands go on: hearing them is how a lost agent rejoins)
        self.cmd_pub.publish(self.wrench_encoder.encode(float(out.thrust[0]), out.torque[0],
                                                        self.timing.stamp(tick)))
        flying = self.vehicle.flying(tick)
        self.send(out.held(0, tick, flying))
        self.inputs.sent(tick, flying)
        for sender, receiver, available, why in out.changes:
            self.reporter.emit(edge_event(tick, sender, receiver, available, why))
        self.ages.add(int(out.age[0]))

    def send(self, sample: Held) -> None:
        """Publish this agent's consensus sample, stamped with its tick."""
        self.consensus_pub.publish(self.codec.encode(sample, self.timing.stamp(sample.tick)))
        self.last_sent = max(self.last_sent, sample.tick)

    def publish_health(self) -> None:
        """The diagnostics of this agent: the age of the neighbour data its commands used."""
        status = diagnostic_status(agent_node(self.name).strip('/'), self.name, self.ages.report())
        self.reporter.health([status], self.timing.stamp(max(self.inputs.next_tick - 1, 0)))


def main(args: list[str] | None = None) -> None:
    """Console script ``agent``: spin one AgentNode until the run ends."""
    run(AgentNode, args)


if __name__ == '__main__':
    main()
