"""``ros2 run formation_leader leader``: the centroid observer and the leader agent's
input, a thin shell around :class:`formation_core.leader.CentroidObserver`.

Subscribes every agent's ``/<a>/consensus`` (the paper's centroid observer is global by
design; in the consensus mode, whose law needs no centroid, only the leader agent's);
publishes ``/<leader_agent>/centroid_input`` (formation_interfaces/CentroidInput:
the centroid term ``u_CM`` of (77) in the paper modes, the next tick's ``w^d, ẇ^d`` in the
consensus mode), ``/formation/reference`` (geometry_msgs/PoseStamped, x^d(t_k)) and
accepted shape changes on ``/formation/shape``.

Lockstep (formation_core.lockstep.LeaderGate): the message of tick k is computed once
every awaited agent's sample of tick k is in (an agent that keeps it waiting for
``silence_timeout`` after DDS lost its liveliness is left out until it is heard again);
the leader agent applies it at tick k + 2 (formation_core.timing.LEADER_LAG).
Free-running: each new tick heard is answered at once with the newest samples, predicted
to that tick.

Mid-flight changes (services, refused with a reason when invalid; the flight goes on):
``~/set_reference`` blends to a new reference, ``~/set_formation`` announces a new shape
on ``/formation/shape`` that every agent blends to from a common start time, and
``~/set_gains`` announces new gains on ``/formation/gains`` that every agent and this node
apply from a common start tick (formation_core.tuning; deterministic, so also in
lockstep). Free-running, ``ros2 param set`` of ``gains.centroid_k`` / ``_saturation``
applies from the next tick.
"""

from __future__ import annotations

import time
from functools import partial

from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher

from formation_core.events import LEADER, agent_event, agent_node, base_name
from formation_core.law import load_law
from formation_core.lockstep import LeaderGate
from formation_core.requests import (
    ANNOUNCE_LEAD,
    RequestRefused,
    answering_repeats,
    formation_request,
    gains_request,
    reference_request,
)
from formation_core.timing import control_grid
from formation_core.tuning import GainSchedule
from formation_interfaces.msg import CentroidInput, FormationChange, GainsChange
from formation_interfaces.srv import SetFormation, SetGains, SetReference
from formation_ros import conversions as C
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.liveliness import Liveliness, WaitWatchdog
from formation_ros.readiness import WhenMatched
from formation_ros.reporting import Reporter
from formation_ros.spin import run


class LeaderNode(Node):
    """The leader node; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(base_name(LEADER))
        p = P.declare(self, P.LEADER)
        self.agents, self.leader_agent, self.observer, self.shape = P.leader_from(p)
        self.codec = C.SampleCodec(load_law(p['law'], 'parameter law').shares)
        """the agents' consensus message (their law's); the centroid takes w and its rate of it"""
        self.centroid_encoder = C.CentroidEncoder(self.observer.mode)
        self.reference_encoder = C.ReferenceEncoder()
        self.timing = control_grid(p['control_rate'])
        self.lockstep: bool = p['lockstep']
        self.gate = LeaderGate(self.observer, p['silence_timeout'])
        self.alive = Liveliness()
        self.changes = 0

        self.centroid_pub: Publisher | None = None  # once the inputs are matched (readiness)
        self.reference_pub: Publisher | None = None  # once the leader agent hears centroid_pub
        self.offered: WhenMatched | None = None
        self.shape_pub = qos.publisher(self, FormationChange, topics.SHAPE, qos.EVENTS)
        self.gains_pub = qos.publisher(self, GainsChange, topics.GAINS, qos.EVENTS)
        self.tuning, self.gain_changes = GainSchedule(self.timing.control_dt), 0
        self.reporter = Reporter(self, self.timing.control_period_ns, tick=lambda: self.gate.next_tick)
        inputs = [qos.subscription(self, self.codec.msg_type, topics.vehicle_topic(agent, topics.CONSENSUS),
                                   partial(self.on_sample, agent), qos.STREAM_IN, raw=True,
                                   event_callbacks=self.alive.watch(agent))
                  for agent in self.observer.agents]
        self.readiness = WhenMatched(self, inputs, self.open_centroid_input)
        # a request sent again because its answer was lost is the same request (the ros2 CLI re-sends)
        self.create_service(SetReference, '~/set_reference', answering_repeats(self.on_set_reference))
        self.create_service(SetFormation, '~/set_formation', answering_repeats(self.on_set_formation))
        self.create_service(SetGains, '~/set_gains', answering_repeats(self.on_set_gains))
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.watchdog = WaitWatchdog(self, self.gate.timeout if self.lockstep else 0.0, self.check_silent)
        """lockstep's silence rule: runs only while a tick waits (publish_due)"""

    @property
    def stamp_now(self) -> int:
        """Stamp [ns] of :attr:`now`."""
        return self.timing.stamp(max(self.gate.next_tick - 1, 0))

    @property
    def now(self) -> float:
        """Simulation time of the newest tick answered [s]."""
        return self.timing.time(max(self.gate.next_tick - 1, 0))

    def open_centroid_input(self) -> None:
        """Offer the leader agent's centroid_input topic (once the inputs are matched); the
        reference topic follows once the leader agent is matched to it: the orchestrator
        starts the run only when it sees that one."""
        self.centroid_pub = qos.publisher(
            self, CentroidInput, topics.vehicle_topic(self.leader_agent, topics.CENTROID_INPUT), qos.STREAM)
        self.offered = WhenMatched(self, [], self.open_reference,
                                   outputs=[(self.centroid_pub, [agent_node(self.leader_agent)])])

    def open_reference(self) -> None:
        """Offer /formation/reference: this node is ready."""
        self.reference_pub = qos.publisher(self, PoseStamped, topics.REFERENCE, qos.STREAM)

    def on_sample(self, agent: str, data: bytes) -> None:
        """An agent's consensus sample: to the centroid observer; it may complete a tick."""
        sample = self.codec.parse(data, self.timing.control_period_ns)
        self.observer.deliver(agent, sample)
        complete = self.gate.sample(sample.tick, time.monotonic())
        if not self.lockstep:
            if sample.tick >= self.gate.next_tick:
                self.publish(sample.tick)
                self.gate.answered(sample.tick)
        elif complete:
            self.publish_due()
        else:
            self.watchdog.follow(self.gate.waiting())

    def publish_due(self) -> None:
        """Publish every tick whose samples are all in (or whose missing senders count silent)."""
        for tick in self.gate.due(time.monotonic):
            self.publish(tick)
        self.watchdog.follow(self.gate.waiting())

    def check_silent(self) -> None:
        """Watchdog: the agents that kept the next tick waiting ``silence_timeout`` (and whose
        liveliness DDS lost) are silent."""
        if self.gate.check_silent(time.monotonic(), self.alive):
            self.publish_due()

    def publish(self, tick: int) -> None:
        """Publish the centroid input of ``tick`` and the membership events it brings."""
        for change in self.tuning.due(tick):
            self.observer.retune(*change.centroid(self.observer.k, self.observer.saturation))
        out, changes = self.observer.output(tick)
        for agent, member, why in changes:
            self.reporter.emit(agent_event(tick, LEADER, agent, member, why))
        if out is None:
            return
        ns = self.timing.stamp(tick)
        self.readiness.begun()  # samples came: the run is under way
        assert self.offered is not None
        self.offered.begun()
        assert self.centroid_pub is not None and self.reference_pub is not None
        self.centroid_pub.publish(self.centroid_encoder.encode(out, ns))
        self.reference_pub.publish(self.reference_encoder.encode(out.reference[0], ns))

    # -- mid-flight changes (checked by formation_core.requests) ------------------------------
    def on_set_reference(self, request: SetReference.Request,
                         response: SetReference.Response) -> SetReference.Response:
        """Service set_reference: blend into a new reference from its start (at the earliest the next
        tick), or refuse it."""
        start = max(request.start, self.timing.time(self.gate.next_tick))  # the first tick not answered
        try:
            blend = reference_request(self.observer.reference, request.reference, request.blend_duration,
                                      start, self.now)
        except RequestRefused as exc:
            return self.refuse(response, 'reference_refused', str(exc))
        self.observer.reference = blend
        response.accepted, response.start = True, start
        self.reporter.emit_now('INFO', 'reference_changed', '', f'new reference from t = {start:g} s '
                               f'over {blend.duration:g} s: {request.reference.strip()}')
        return response

    def on_set_formation(self, request: SetFormation.Request,
                         response: SetFormation.Response) -> SetFormation.Response:
        """Service set_formation: schedule a shape change (never before the next ticks), or refuse it
        saying why."""
        start = max(request.start, self.now + ANNOUNCE_LEAD)
        try:
            self.shape, change = formation_request(self.shape, request.formation, request.duration, start,
                                                   tuple(self.agents))
        except RequestRefused as exc:
            return self.refuse(response, 'formation_refused', str(exc))
        self.changes += 1
        self.shape_pub.publish(C.formation_message(self.changes, self.agents, change, self.stamp_now))
        response.accepted, response.start = True, start
        self.reporter.emit_now('INFO', 'formation_changed', '', f'shape change {self.changes} from '
                               f't = {start:g} s over {change.duration:g} s')
        return response

    def on_set_gains(self, request: SetGains.Request, response: SetGains.Response) -> SetGains.Response:
        """Service set_gains: announce new gains for every agent and this node from a common
        start (never before the agents can hear of it), or refuse them saying why."""
        try:
            change = gains_request(request.gains, max(request.start, self.now + ANNOUNCE_LEAD))
        except RequestRefused as exc:
            return self.refuse(response, 'gains_refused', str(exc))
        self.tuning.add(change)
        self.gain_changes += 1
        self.gains_pub.publish(C.gains_message(self.gain_changes, change, self.stamp_now))
        response.accepted, response.start = True, change.start
        self.reporter.emit_now('INFO', 'gains_changed', '', f'gain change {self.gain_changes}: '
                               f'{change.describe()} from t = {change.start:g} s')
        return response

    def on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Live tuning (``ros2 param set``) of the centroid term's k and saturation, free-running
        only (applied from the next tick); lockstep takes a change with a start: ~/set_gains."""
        result, change = P.live_tuning(self, params, P.LEADER_LIVE_GAINS, self.lockstep,
                                       self.timing.time(self.gate.next_tick))
        if change is not None:
            self.tuning.add(change)
            self.reporter.emit_now('INFO', 'gains_changed', '',
                                   f'{change.describe()} from tick {self.gate.next_tick}')
        return result

    def refuse(self, response, kind: str, reason: str):
        """Refuse a service request with ``reason``, logged as event ``kind``."""
        response.accepted, response.reason = False, reason
        self.reporter.emit_now('WARN', kind, '', reason)
        return response


def main(args: list[str] | None = None) -> None:
    """Console script ``leader``: spin one LeaderNode until the run ends."""
    run(LeaderNode, args)


if __name__ == '__main__':
    main()
