"""In-process reference engine: the whole closed loop with the distributed timing model.

Timing model (implemented identically over ROS 2 by the nodes; ``docs/timing.md``)
---------------------------------------------------------------------------------
Control ticks ``k = 0, 1, ...`` at ``t_k = k T`` (T = 1 / control_rate).

1. The simulator holds the states ``s_k`` and publishes each vehicle's odometry
   stamped ``t_k``.
   It also broadcasts every vehicle's state of tick k in one message, the way a
   motion-capture system does.
2. Agent i, on the broadcast of tick k, takes its own state ``s_i,k`` and its
   in-neighbours' ``s_j,k`` (nothing else), computes the consensus variables
   ``c = (w, ψ, ψ̇)`` of itself and of each neighbour (it knows their formation
   offsets), and its command for tick k; the leader agent adds ``u_CM,k-1`` (one control
   period late: the leader node computes it from the same broadcast in parallel). In
   the consensus tracking mode the agent also differences each neighbour's w against
   the previous tick's (its rate estimate), and the leader agent is pinned to
   ``w^d(t_k)``, which the leader node sent on the broadcast of tick k-1.
3. The leader node, on the broadcast of tick k, computes ``w_CM,k`` and
   ``u_CM,k = N k sat(w^d(t_k) - w_CM,k)``, published stamped ``t_k``.
4. The simulator, once it holds every command of tick k, integrates
   ``s_k -> s_{k+1}`` with the commands held (zero-order hold) over T in
   ``physics_rate / control_rate`` RK4 steps.

Because every message carries the tick it belongs to, the lockstep ROS run computes
exactly these numbers in any arrival order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from formation_core.agent import AgentController, LeaderInput, agent_config
from formation_core.control import (ConsensusVariables, attitude_state, commands, consensus_variables,
                                    disagreement, observe_disturbance)
from formation_core.disturbance import DisturbanceModel
from formation_core.dynamics import Multirotor, Wrench
from formation_core.safety import envelope_violations, frozen
from formation_core.failsafe import FailsafeConfig, failsafe_commands
from formation_core.formation import OffsetSchedule
from formation_core.scenario import Scenario, initial_states
from formation_core.tracking import (centroid_input, centroid_reference, consensus_tracking_input,
                                     neighbour_rate)


@dataclass(frozen=True)
class TickRecord:
    """Everything of tick k, for N agents."""

    tick: int
    time: float
    """t_k [s]"""
    states: np.ndarray
    """(N, 13) s_k, the true states (the nodes see them through the sensor noise, if any)"""
    thrust: np.ndarray
    """(N,) [N] commands of tick k"""
    torque: np.ndarray
    """(N, 3) [N·m]"""
    shared: ConsensusVariables
    """c_i,k"""
    centroid_input: np.ndarray
    """(2,) u_CM,k computed by the leader at tick k [m/s⁴] (zero without leader or in
    consensus mode)"""
    reference: np.ndarray | None
    """(5, 3) x^d(t_k) and derivatives, None without reference"""
    u_bar: np.ndarray
    """(N, 2) commanded ẇ_i [m/s⁴]"""


class Engine:
    """Runs a scenario's closed loop in one process (vectorised over agents).

    ``shape``: the formation offsets over time (default: the scenario's, fixed).
    ``losses``: agent -> the tick at which the simulator declared it lost (docs/faults.md):
    from that tick its vehicle flies the failsafe, and from the next broadcast on its
    status is FAILSAFE, so its neighbours and the leader node leave it out.
    """

    def __init__(self, scenario: Scenario, shape: OffsetSchedule | None = None,
                 losses: dict[str, int] | None = None,
                 failsafe: FailsafeConfig = FailsafeConfig()) -> None:
        self.scenario = scenario
        self.shape = shape if shape is not None else OffsetSchedule(scenario.offsets)
        self.loss_ticks = np.full(scenario.n_agents, np.iinfo(np.int64).max, dtype=np.int64)
        for agent, tick in (losses or {}).items():
            self.loss_ticks[scenario.index(agent)] = tick
        self.failsafe = failsafe
        self.multirotor = Multirotor(scenario.vehicle, scenario.timing.physics_dt)
        self.phases = scenario.phases
        self.edges = [g.edge_arrays() for g in self.phases.graphs]
        self.leader_index = scenario.index(scenario.leader) if scenario.leader else None
        # With impaired links every agent's command comes from its own controller, fed as
        # its node feeds it: the vectorised law has no place for per-edge histories.
        self.controllers: dict[str, AgentController] = {}
        if scenario.links:
            for agent in scenario.agents:
                controller = AgentController(agent_config(scenario, agent))
                rows = [scenario.index(a) for a in (agent,) + controller.config.neighbours]
                for change in self.shape.select(rows).changes:
                    controller.change_shape(change)
                self.controllers[agent] = controller

    def _agent_commands(self, k: int, states: np.ndarray, ok: np.ndarray,
                        reference: np.ndarray | None, u_cm_previous: np.ndarray,
                        thrust: np.ndarray, torque: np.ndarray) -> None:
        """Overwrite ``thrust``/``torque`` with each agent controller's command of tick k."""
        sc = self.scenario
        leader_input = None
        if k > 0 and reference is not None:
            w_ref, w_ref_rate = centroid_reference(reference, sc.gains.lam, sc.tracking.mode)
            leader_input = LeaderInput(u_cm_previous, w_ref, w_ref_rate)
        for agent, controller in self.controllers.items():
            i = sc.index(agent)
            neighbours = {n: states[sc.index(n)] for n in controller.config.neighbours
                          if ok[sc.index(n)]}
            thrust[i], torque[i] = controller.command(
                k, states[i], neighbours, leader_input if controller.config.is_leader else None)

    def run(self, ticks: int | None = None) -> Iterator[TickRecord]:
        """Yield the record of every tick ``k = 0 .. ticks`` (the last has no successor step)."""
        sc = self.scenario
        n = sc.n_agents
        dt = sc.timing.control_dt
        lam, mode = sc.gains.lam, sc.tracking.mode
        ticks = sc.timing.ticks if ticks is None else ticks
        truth = initial_states(sc)
        disturbances = DisturbanceModel(sc.disturbances, n, dt, sc.seed)
        u_cm_previous = np.zeros(2)
        w_previous: np.ndarray | None = None
        u_previous: np.ndarray | None = None
        estimate = np.zeros((n, 2))
        altitude_ref = np.full(n, sc.altitude)
        hold = np.zeros((n, 3))
        crash_ticks = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
        wreck = np.zeros((n, 13))
        for k in range(ticks + 1):
            t = k * dt
            # the nodes see the broadcast (measured); the failsafe and physics the truth
            states = disturbances.measure(truth)
            senders, receivers, weights = self.edges[self.phases.phase(t)]
            # status OK in broadcast k: lost before k is FAILSAFE, crashed by k CRASHED
            ok = (self.loss_ticks >= k) & (crash_ticks > k)
            if not ok.all():
                kept = ok[senders]
                senders, receivers, weights = senders[kept], receivers[kept], weights[kept]
            att = attitude_state(states)
            offset_chain, offset_rate = self.shape.chain(t, lam)
            shared = consensus_variables(states, offset_chain, lam, sc.vehicle.gravity, att)
            w_term, yaw_term = disagreement(shared, shared, senders, receivers, weights, n)
            reference = sc.reference.sample(t) if sc.reference is not None else None
            if mode == 'consensus':
                pinned = np.zeros(n)
                w_ref = w_ref_rate = np.zeros(2)
                if self.leader_index is not None and reference is not None and k > 0:
                    # the leader node sent w^d(t_k) on the broadcast of tick k-1
                    pinned[self.leader_index] = 1.0
                    w_ref, w_ref_rate = centroid_reference(reference, lam, mode)
                rates = neighbour_rate(shared.w, w_previous, dt)
                u_bar = consensus_tracking_input(shared.w, rates, senders, receivers, weights,
                                                 pinned, w_ref, w_ref_rate, sc.tracking.gamma)
            else:
                u_bar = -w_term
                if self.leader_index is not None:
                    u_bar[self.leader_index] += u_cm_previous
            if sc.gains.observer_time > 0.0:
                estimate = observe_disturbance(shared.w, w_previous, u_previous, estimate, dt,
                                               sc.gains.observer_time)
                u_bar = u_bar - estimate
            u_previous = u_bar
            thrust, torque = commands(states, u_bar, offset_rate, yaw_term, altitude_ref,
                                      sc.gains, sc.vehicle, att)
            if self.controllers:
                self._agent_commands(k, states, ok, reference, u_cm_previous, thrust, torque)
            lost = self.loss_ticks <= k
            if lost.any():
                hold[self.loss_ticks == k] = truth[self.loss_ticks == k, 0:3]
                thrust[lost], torque[lost] = failsafe_commands(
                    truth[lost], hold[lost], (k - self.loss_ticks[lost]) * dt, sc.vehicle,
                    self.failsafe)
            u_cm = np.zeros(2)
            if self.leader_index is not None and reference is not None and mode != 'consensus':
                w_ref, w_ref_rate = centroid_reference(reference, lam, mode)
                u_cm = centroid_input(mode, shared.w[ok].mean(axis=0), w_ref, w_ref_rate,
                                      int(ok.sum()), sc.gains.centroid_k,
                                      sc.gains.centroid_saturation)
            yield TickRecord(k, t, truth, thrust, torque, shared, u_cm, reference, u_bar)
            if (crash_ticks <= k).any() and sc.safety.on_crash == 'abort':
                return
            if k < ticks:
                truth = self.multirotor.step(truth, Wrench(thrust, torque), dt,
                                             disturbances.wind_force())
                crashed = crash_ticks <= k
                truth[crashed] = wreck[crashed]
                for i, why in enumerate(envelope_violations(truth, sc.safety)):
                    if why and not crashed[i]:
                        crash_ticks[i] = k + 1
                        wreck[i] = frozen(truth[i])
                        truth[i] = wreck[i]
            u_cm_previous = u_cm
            w_previous = shared.w


def simulate_positions(scenario: Scenario, ticks: int | None = None,
                       shape: OffsetSchedule | None = None,
                       losses: dict[str, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(T,)`` [s] and states ``(T, N, 13)`` of a whole run (for tests and sweeps)."""
    records = list(Engine(scenario, shape, losses).run(ticks))
    return (np.array([r.time for r in records]), np.stack([r.states for r in records]))
