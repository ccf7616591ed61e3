"""``ros2 run formation_leader leader``: the centroid reference and the leader agent's input.

Publishes ``/formation/reference`` (geometry_msgs/PoseStamped, the centroid reference
x^d(t_k) in ``world``) and ``/<leader_agent>/centroid_input``
(formation_interfaces/CentroidInput): in the paper modes the centroid term
``u_CM`` of (77) (with the feed-forward ẇ^d in ``paper_feedforward``); in the
``consensus`` mode the next tick's ``w^d`` and ``ẇ^d`` the leader agent is pinned to
(formation_core.tracking).

How it obtains w_CM: from the simulator's state broadcast ``/formation/states`` (as a
ground station sees every vehicle on the motion-capture system) it computes every
``w_i = (d/dt + λ)³ (p_i - d_i)`` with the same core function the agents use, and
averages them. The paper assumes w_CM can be observed from agent 1's input and output
but gives no observer; an open-loop estimate (w_CM integrates u_CM / N on a balanced
graph) drifts as soon as the nonlinear vehicle departs from the four-integrator model.
The measurement is exact; it is the only non-local information in the system and it
goes to one agent only, as in (76). The consensus mode needs no w_CM at all (it is
still published, for monitoring).

Mid-flight changes (services, refused with a reason when invalid; the flight goes on):
``~/set_reference`` blends to a new reference, ``~/set_formation`` announces a new shape
on ``/formation/shape`` that every agent blends to from a common start time.

Lockstep and free-running alike: the message of tick k is computed on the broadcast of
tick k; the leader agent applies it at tick k+1.
"""

from __future__ import annotations

import numpy as np
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node

from formation_core.control import attitude_state, consensus_variables
from formation_core.formation import FormationError, OffsetSchedule, ShapeChange
from formation_core.reference import BlendedReference
from formation_core.scenario import ScenarioError, parse_formation, parse_reference
from formation_core.smooth import RestoreRamp
from formation_core.tracking import MODES, centroid_input, centroid_reference
from formation_interfaces.msg import CentroidInput, Event, FormationChange, VehicleStates
from formation_interfaces.srv import SetFormation, SetReference
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.conversions import VehicleStatesView, centroid_message, event, reference_pose
from formation_ros.spin import run

FORMATION_LEAD = 0.5
"""[s] of simulation time between accepting a shape change and its start, so that every
agent holds the announcement before the first tick that uses it"""
MAX_TRANSITION = 600.0
"""[s] longest transition a request may ask for"""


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
        self.mode = p['tracking.mode']
        if self.mode not in MODES:
            raise ValueError(f'parameter tracking.mode: must be one of {", ".join(MODES)} '
                             f'(got {self.mode!r})')
        self.shape = OffsetSchedule(np.reshape(p['offsets'], (len(self.agents), 2)))
        try:
            self.reference = parse_reference(yaml.safe_load(p['reference']), 'parameter reference')
        except (ScenarioError, yaml.YAMLError) as exc:
            raise ValueError(str(exc)) from None
        self.gains = P.gains_from(p)
        self.gravity = p['vehicle.gravity']
        self.period_ns = int(round(1e9 / p['control_rate']))
        self.last_tick = -1
        self.changes = 0
        self.restore = RestoreRamp(self.period_ns * 1e-9)
        """each vehicle's weight in the centroid: ramps back in after it was lost"""

        self.reference_pub = self.create_publisher(PoseStamped, topics.REFERENCE, qos.LATCHED)
        self.centroid_pub = self.create_publisher(
            CentroidInput, topics.vehicle_topic(self.leader_agent, topics.CENTROID_INPUT), qos.STATE)
        self.shape_pub = self.create_publisher(FormationChange, topics.SHAPE, qos.EVENTS)
        self.events_pub = self.create_publisher(Event, topics.EVENTS, qos.EVENTS)
        self.create_subscription(VehicleStates, topics.STATES, self.on_states, qos.STATE, raw=True)
        self.create_service(SetReference, '~/set_reference', self.on_set_reference)
        self.create_service(SetFormation, '~/set_formation', self.on_set_formation)

    @property
    def now(self) -> float:
        """Simulation time of the newest tick seen [s]."""
        return max(self.last_tick, 0) * self.period_ns * 1e-9

    def on_states(self, data: bytes) -> None:
        view = VehicleStatesView(data)
        tick = int(round(view.stamp_ns / self.period_ns))
        if tick <= self.last_tick:
            return  # a late duplicate
        try:
            index = view.rows(tuple(self.agents))
        except KeyError as exc:
            self.get_logger().warning(f'tick {tick}: {exc.args[0]}', throttle_duration_sec=5.0)
            return
        self.last_tick = tick
        # vehicles in failsafe are no longer part of the formation's centroid
        ok = view.status[index] == VehicleStates.STATUS_OK
        if not ok.any():
            return
        t = tick * self.period_ns * 1e-9
        chain, _ = self.shape.chain(t, self.gains.lam)
        states = view.states[index]
        # 'light': a node never loads numba mid-run (control.KERNELS)
        w = consensus_variables(states, chain, self.gains.lam, self.gravity,
                                attitude_state(states, 'light')).w
        self.publish(tick, w[ok], self.weights(tick, ok)[ok])

    def weights(self, tick: int, ok: np.ndarray) -> np.ndarray:
        """Each vehicle's weight in the centroid: 1, or rising over RESTORE_RAMP after it is
        back in the formation (a rejoined agent), so that u_CM does not jump."""
        out = np.ones(len(ok))
        for i in np.nonzero(ok)[0]:
            out[i] = self.restore.weight(int(i), tick)
        return out

    def publish(self, tick: int, w: np.ndarray, weights: np.ndarray) -> None:
        """The messages of ``tick`` from the w (M, 2) of the M vehicles flying the formation
        and their weights (M,) in the centroid."""
        ns = tick * self.period_ns
        sample = self.reference.sample(ns * 1e-9)
        count = float(weights.sum())  # N of (77), fractional while a vehicle ramps back in
        w_cm = (weights[:, None] * w).sum(axis=0) / count
        if self.mode == 'consensus':
            # the pinning reference of the tick the leader agent applies this at
            w_ref, w_ref_rate = centroid_reference(
                self.reference.sample((tick + 1) * self.period_ns * 1e-9), self.gains.lam, self.mode)
            u_cm = np.zeros(2)
        else:
            w_ref, w_ref_rate = centroid_reference(sample, self.gains.lam, self.mode)
            u_cm = centroid_input(self.mode, w_cm, w_ref, w_ref_rate, count,
                                  self.gains.centroid_k, self.gains.centroid_saturation)
        self.centroid_pub.publish(centroid_message(self.mode, u_cm, w_cm, w_ref, w_ref_rate,
                                                   self.gains.centroid_saturation, ns))
        self.reference_pub.publish(reference_pose(sample[0], ns))

    def on_set_reference(self, request: SetReference.Request,
                         response: SetReference.Response) -> SetReference.Response:
        try:
            new = parse_reference(yaml.safe_load(request.reference), 'request')
            duration = _duration(request.blend_duration, 'blend_duration')
            altitude = self.reference.sample(self.now)[0, 2]
            if abs(new.sample(self.now)[0, 2] - altitude) > 1e-9:
                raise ValueError(f'reference.altitude: must stay {altitude:g} m (the agents hold '
                                 'their altitude set-point for the whole run)')
        except (ScenarioError, ValueError, yaml.YAMLError) as exc:
            return self.refuse(response, 'reference_refused', str(exc))
        # no earlier than the first tick this node has not answered yet
        start = max(request.start, (max(self.last_tick, -1) + 1) * self.period_ns * 1e-9)
        self.reference = BlendedReference(self.reference, new, start, duration)
        response.accepted, response.start = True, start
        self.announce('reference_changed', f'new reference from t = {start:g} s over {duration:g} s: '
                                           f'{request.reference.strip()}')
        return response

    def on_set_formation(self, request: SetFormation.Request,
                         response: SetFormation.Response) -> SetFormation.Response:
        start = max(request.start, self.now + FORMATION_LEAD)
        try:
            offsets = parse_formation(yaml.safe_load(request.formation), tuple(self.agents), 'request')
            duration = _duration(request.duration, 'duration')
            self.shape = self.shape.then(ShapeChange(start, duration, offsets))
        except (ScenarioError, FormationError, ValueError, yaml.YAMLError) as exc:
            return self.refuse(response, 'formation_refused', str(exc))
        self.changes += 1
        msg = FormationChange(sequence=self.changes, agents=list(self.agents),
                              offsets=[float(v) for v in offsets.ravel()], start=start,
                              duration=duration)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(self.now * 1e9)), 1_000_000_000)
        msg.header.frame_id = 'world'
        self.shape_pub.publish(msg)
        response.accepted, response.start = True, start
        self.announce('formation_changed', f'shape change {self.changes} from t = {start:g} s '
                                           f'over {duration:g} s')
        return response

    def refuse(self, response, kind: str, reason: str):
        response.accepted, response.reason = False, reason
        self.announce(kind, reason, Event.WARN)
        return response

    def announce(self, kind: str, detail: str, level: int = Event.INFO) -> None:
        if level == Event.INFO:
            self.get_logger().info(f'{kind}: {detail}')
        else:
            self.get_logger().warning(f'{kind}: {detail}')
        self.events_pub.publish(event(level, self.get_fully_qualified_name(), kind, '', detail,
                                      int(round(self.now * 1e9))))


def _duration(value: float, name: str) -> float:
    if not (0.0 < value <= MAX_TRANSITION):
        raise ValueError(f'{name}: must be in (0, {MAX_TRANSITION:g}] s (got {value:g})')
    return float(value)


def main(args: list[str] | None = None) -> int:
    return run(LeaderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
