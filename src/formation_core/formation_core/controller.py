"""The formation controller: what every agent computes each tick, one implementation for
the agent node (one receiver) and the in-process engine (every agent at once).

Each agent i computes from its own state its consensus variables
``c_i = (w_i, ψ_i, ψ̇_i)`` (:func:`formation_core.control.consensus_variables`) and its
command, and sends its neighbours a :class:`Sample`: ``c_i``, the ``ū_i`` it commanded
(the rate of its w over the coming period) and its horizontal position. It hears only
its graph in-neighbours' samples, one per edge of the scenario (:class:`Edge`).

Timing (docs/timing.md): the command of tick k uses the neighbours' samples of tick
k-1, a one-period communication delay, and predicts them to ``t_k`` by their age:
``ŵ_j = w_j + a T ū_j`` (a = k - m ticks for a sample of tick m). In the
four-integrator model the neighbour holds ``ū_j`` over the period, so for a = 1 this
is exactly ``w_j(t_k)``; with impaired links (held samples, a > 1) it keeps the law
fed with the neighbour's motion instead of a frozen value. The consensus mode takes
the neighbour's ``ẇ_j`` as its ``ū_j`` of the sample.

An edge is used at tick k when the topology has it (non-zero weight in the phase at
``t_k``) and it is available (formation_core.edge_book, which holds the samples).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from formation_core.control import (
    ConsensusVariables,
    ControlGains,
    attitude_state,
    commands,
    consensus_variables,
    disagreement,
    drag_compensated,
    drag_input,
    observe_disturbance,
)
from formation_core.dynamics import ANGULAR_VELOCITY, POSITION, VELOCITY, VehicleParams
from formation_core.edge_book import Edge, EdgeBook, Held, InUse
from formation_core.formation import OffsetSchedule, ShapeChange
from formation_core.links import LinkConfig
from formation_core.rotors import hover_drag_moment
from formation_core.tracking import Tracking, TrackingMode, consensus_tracking_input

if TYPE_CHECKING:
    from formation_core.scenario import Scenario

RATE_CHANGE_TIME = 1.0
"""[s] time constant of the low-pass on the rate change an agent sends (see command)"""
PREDICTION_HORIZON = 0.25
"""[s] the longest age a late sample or leader input is predicted over"""
W, RATE, RATE_CHANGE, YAW, YAW_RATE = slice(0, 2), slice(2, 4), slice(4, 6), 6, 7
"""columns of a sample's values as an edge holds them (formation_core.edge_book)"""
SHARED_WIDTH = 8


@dataclass(frozen=True)
class Sample:
    """What an agent sends the agents that listen to it, for one tick
    (formation_interfaces/ConsensusState)."""

    tick: int
    w: tuple[float, float]
    """w = (d/dt + λ)³ (p - d) per horizontal axis [m/s³]"""
    rate: tuple[float, float]
    """ẇ expected over the coming period [m/s⁴]: the command ū plus what the
    four-integrator model missed over the last period (see :meth:`FormationController.command`)"""
    yaw: float
    """ψ [rad]"""
    yaw_rate: float
    """ψ̇ [rad/s]"""
    position: tuple[float, float]
    """horizontal position, world ENU [m]"""
    rate_change: tuple[float, float] = (0.0, 0.0)
    """how fast ``rate`` changes, from the sender's last two ticks [m/s⁵]: a sample older
    than one period is extrapolated with it"""
    flying: bool = True
    """False: from this tick the sender does not fly the formation (its vehicle crashed or
    flies the failsafe): drop the edge"""

    def held(self) -> Held:
        """The sample as an edge holds it (columns W, RATE, RATE_CHANGE, YAW, YAW_RATE)."""
        return Held(self.tick, np.array([*self.w, *self.rate, *self.rate_change, self.yaw, self.yaw_rate]),
                    self.position, self.flying)


@dataclass(frozen=True)
class LeaderInput:
    """What the leader node sends the leader agent for one tick (formation_core.tracking)."""

    u_cm: np.ndarray
    """(2,) the paper modes' centroid term u_CM [m/s⁴]"""
    w_reference: np.ndarray
    """(2,) consensus mode: w^d at the tick it is applied at [m/s³]"""
    w_reference_rate: np.ndarray
    """(2,) consensus mode: ẇ^d [m/s⁴]"""
    tick: int
    """the tick the input is for: the leader node's message of tick m is for m + LEADER_LAG
    (formation_core.timing). Used later (free-running, a late delivery), the consensus
    mode's w^d is predicted over the lateness with ẇ^d, as a neighbour's sample is."""


@dataclass(frozen=True)
class ControllerConfig:
    """The agents a controller computes (``receivers``) and everything they know."""

    receivers: tuple[str, ...]
    edges: tuple[Edge, ...]
    """every receiver's in-edges, receiver by receiver, each in first-appearance order"""
    offsets: OffsetSchedule
    """the receivers' own offsets d_i(t) (R rows)"""
    leader: int | None
    """the row that receives the leader node's input, if any"""
    altitude: float
    """z^d [m]"""
    gains: ControlGains
    vehicle: VehicleParams
    tracking: Tracking = Tracking()
    control_dt: float = 0.01
    """T [s]"""
    phase_starts: tuple[float, ...] = (0.0,)
    """start [s] of each topology phase"""
    silence_timeout: float = 1.0
    """[s] a neighbour without a new sample for longer is silent (0: never)"""
    seed: int = 0
    """the scenario seed (impaired links' draws)"""
    kernels: str = 'light'
    """control.KERNELS: 'light' in the nodes, 'auto' in the engine"""


@dataclass(frozen=True)
class Output:
    """The commands of one tick and the samples to send, for the R receivers."""

    thrust: np.ndarray
    """(R,) [N]"""
    torque: np.ndarray
    """(R, 3) [N·m]"""
    w: np.ndarray
    """(R, 2) [m/s³]"""
    rate: np.ndarray
    """(R, 2) [m/s⁴], ẇ expected over the coming period (the samples' ``rate``)"""
    yaw: np.ndarray
    yaw_rate: np.ndarray
    position: np.ndarray
    """(R, 2) [m]"""
    rate_change: np.ndarray
    """(R, 2) [m/s⁵] the samples' ``rate_change``"""
    age: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """(R,) age in ticks of the oldest neighbour sample each command used (0: none used)"""
    changes: tuple[tuple[str, str, bool, str], ...] = field(default=())
    """edges that became unavailable or available again this tick:
    (sender, receiver, available, why)"""

    def shared(self) -> np.ndarray:
        """(R, SHARED_WIDTH) every receiver's sample values, in the edges' columns."""
        return np.hstack([self.w, self.rate, self.rate_change, self.yaw[:, None], self.yaw_rate[:, None]])

    def sample(self, row: int, tick: int, flying: bool = True) -> Sample:
        """Receiver ``row``'s sample of ``tick``."""
        return Sample(tick, (float(self.w[row, 0]), float(self.w[row, 1])),
                      (float(self.rate[row, 0]), float(self.rate[row, 1])), float(self.yaw[row]),
                      float(self.yaw_rate[row]),
                      (float(self.position[row, 0]), float(self.position[row, 1])),
                      (float(self.rate_change[row, 0]), float(self.rate_change[row, 1])), flying)


@dataclass(frozen=True)
class _Edges:
    """The edges one command uses, senders predicted to its tick (FormationController)."""

    used: np.ndarray
    """(E,) indices of the controller's edges in use"""
    shared: ConsensusVariables
    """rows [0, R): the receivers' own; then one row per edge: its sender, predicted"""
    rate: np.ndarray
    """(E, 2) each sender's rate, extrapolated over the sample's extra age"""
    senders: np.ndarray
    """(E,) each edge's row in ``shared``"""
    receivers: np.ndarray
    """(E,) each edge's receiver row"""
    weights: np.ndarray
    """(E,) a_ij, ramped in after a restore"""
    size: int
    """rows of ``shared``"""
    age: np.ndarray
    """(E,) [ticks] each edge's sample's age"""


class FormationController:
    """``command(tick, states, leader)`` once per tick (ticks in order); samples come in
    through :meth:`deliver` (the engine: ``book.deliver_all``) at any time before the tick that uses
    them."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self._drag_moment = hover_drag_moment(config.vehicle) if config.vehicle.has_rotors \
            else np.zeros((3, 3))
        r = len(config.receivers)
        if len(config.offsets.initial) != r:
            raise ValueError(f'{r} receivers but {len(config.offsets.initial)} offsets')
        self.book = EdgeBook(config.receivers, config.edges, config.phase_starts, config.control_dt,
                             config.silence_timeout, config.seed, SHARED_WIDTH)
        self.senders = self.book.senders
        self._own_previous: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        """(tick, own w, own ū, the rate sent) of the last command"""
        self._estimate = np.zeros((r, 2))
        self._own_rate_change = np.zeros((r, 2))
        """(R, 2) each receiver's low-passed rate change (what its samples carry)"""

    # -- incoming samples (formation_core.edge_book) ---------------------------------------
    def edges_from(self, sender: str) -> list[int]:
        """The edges on which ``sender``'s samples arrive."""
        return self.book.edges_from(sender)

    def deliver(self, sender: str, sample: Sample) -> None:
        """A sample of ``sender`` arrived; a sender that is no in-neighbour is an error."""
        self.book.deliver(sender, sample.held())

    def awaited(self, tick: int) -> list[str]:
        """See :meth:`EdgeBook.awaited`."""
        return self.book.awaited(tick)

    def heard(self, sender: str) -> bool:
        """See :meth:`EdgeBook.heard`."""
        return self.book.heard(sender)

    def silence(self, sender: str) -> None:
        """See :meth:`EdgeBook.silence`."""
        self.book.silence(sender)

    def retune(self, gains: ControlGains) -> None:
        """Use ``gains`` from the next command on (a live tuning of an agent's own loops)."""
        self.config = replace(self.config, gains=gains)

    # -- the law ---------------------------------------------------------------------------
    def command(self, tick: int, states: np.ndarray, leader: LeaderInput | None = None) -> Output:
        """Commands of ``tick`` for the receivers' states ``(R, 13)`` [measured]."""
        cfg = self.config
        dt, lam = cfg.control_dt, cfg.gains.lam
        t = tick * dt
        r = len(cfg.receivers)
        self.book.take(tick)
        offset_chain, offset_rate = cfg.offsets.chain(t, lam)
        att = attitude_state(states, cfg.kernels)
        drag = cfg.gains.drag
        if drag > 0.0:
            att = drag_compensated(att, states[:, VELOCITY][:, :2], drag, cfg.vehicle.gravity)
        own = consensus_variables(states, offset_chain, lam, cfg.vehicle.gravity, att)
        position = states[:, POSITION][:, :2]
        changes = self.book.availability(tick, position)
        edges = self._neighbour_edges(tick, own, self.book.in_use(tick))
        w_term, yaw_term = disagreement(edges.shared, edges.shared, edges.senders, edges.receivers,
                                        edges.weights, edges.size)
        u_bar = self._law_input(tick, w_term, edges, leader)
        expected = self._predicted_rate(tick, own, u_bar)
        flown = u_bar if drag == 0.0 else u_bar + drag_input(att, drag, cfg.vehicle.gravity)
        thrust, torque = commands(states, flown, offset_rate, yaw_term[:r],
                                  np.full(r, cfg.altitude), cfg.gains, cfg.vehicle, att, cfg.kernels)
        if drag > 0.0 and cfg.vehicle.has_rotors:
            # the moment the rotors' drag makes against the body rates, given back so that
            # the linearised attitude is the paper's again (rotors.hover_drag_moment)
            limit = np.asarray(cfg.vehicle.max_torque)
            torque = np.clip(torque + states[:, ANGULAR_VELOCITY] @ self._drag_moment.T, -limit, limit)
        oldest = np.zeros(r, dtype=np.int64)
        np.maximum.at(oldest, edges.receivers, edges.age)
        return Output(thrust, torque, own.w, expected, own.yaw, own.yaw_rate, position.copy(),
                      self._own_rate_change.copy(), oldest, changes)

    def _neighbour_edges(self, tick: int, own: ConsensusVariables, in_use: InUse) -> _Edges:
        """The receivers' own variables and each edge in use's sender, predicted to ``tick``
        over its age: rows ``[0, R)`` the receivers, then one row per edge."""
        dt, r = self.config.control_dt, len(self.config.receivers)
        used, held = in_use.edges, self.book.values[in_use.edges]
        age = np.minimum(in_use.age * dt, PREDICTION_HORIZON)
        # beyond the model's one period (impaired links, free-running) the rate itself
        # has moved on: extrapolate it with the sender's rate change over the extra age
        # (ages beyond PREDICTION_HORIZON are predicted over the horizon only)
        extra = np.maximum(age - dt, 0.0)[:, None]
        rate = held[:, RATE] + extra * held[:, RATE_CHANGE]
        w_all = np.vstack([own.w, held[:, W] + age[:, None] * held[:, RATE]
                           + 0.5 * extra ** 2 * held[:, RATE_CHANGE]])
        yaw_all = np.concatenate([own.yaw, held[:, YAW] + age * held[:, YAW_RATE]])
        yaw_rate_all = np.concatenate([own.yaw_rate, held[:, YAW_RATE]])
        return _Edges(used, ConsensusVariables(w=w_all, yaw=yaw_all, yaw_rate=yaw_rate_all), rate,
                      np.arange(r, r + len(used), dtype=np.intp), in_use.receivers, in_use.weights,
                      r + len(used), in_use.age)

    def _law_input(self, tick: int, w_term: np.ndarray, edges: _Edges,
                   leader: LeaderInput | None) -> np.ndarray:
        """ū of each receiver (R, 2): the consensus-tracking law, or the paper's consensus
        term with the leader's centroid term; minus the disturbance estimate when observed."""
        cfg = self.config
        dt, r = cfg.control_dt, len(cfg.receivers)
        if cfg.tracking.mode == TrackingMode.CONSENSUS:
            pinned = np.zeros(edges.size)
            w_ref = w_ref_rate = np.zeros(2)
            if cfg.leader is not None and leader is not None:
                pinned[cfg.leader] = 1.0
                w_ref, w_ref_rate = leader.w_reference, leader.w_reference_rate
                late = min((tick - leader.tick) * dt, PREDICTION_HORIZON)
                if late:  # never in lockstep, where the input is always for this tick
                    w_ref = w_ref + late * w_ref_rate
            rates = np.vstack([np.zeros((r, 2)), edges.rate])
            u_bar = consensus_tracking_input(edges.shared.w, rates, edges.senders, edges.receivers,
                                             edges.weights, pinned, w_ref, w_ref_rate,
                                             cfg.tracking.gamma)[:r]
        else:
            u_bar = -w_term[:r]
            if cfg.leader is not None and leader is not None:
                u_bar[cfg.leader] += leader.u_cm
        if cfg.gains.observer_time > 0.0:
            before = self._previous(tick)
            self._estimate = observe_disturbance(edges.shared.w[:r], None if before is None else before[1],
                                                 None if before is None else before[2],
                                                 self._estimate, dt, cfg.gains.observer_time)
            u_bar = u_bar - self._estimate
        return u_bar

    def _previous(self, tick: int) -> tuple | None:
        """(tick, w, ū, expected rate) of this controller's command of ``tick - 1``, if it made one."""
        before = self._own_previous
        return before if before is not None and before[0] == tick - 1 else None

    def _predicted_rate(self, tick: int, own: ConsensusVariables, u_bar: np.ndarray) -> np.ndarray:
        """The rate ẇ (R, 2) the receivers' samples announce for the coming period, and the
        low-passed change of it (kept for the samples)."""
        cfg = self.config
        dt, r = cfg.control_dt, len(cfg.receivers)
        before = self._previous(tick)
        # what the four-integrator model missed over the last period (the ZOH lets the
        # chain's lower derivatives drift within a period): the rate the receivers
        # predict with is the command plus it. Not on rotors that lag: there most of what
        # the model misses is the rotors still answering this agent's own last commands,
        # and a neighbour that feeds that back into its command (the consensus mode adds
        # its neighbours' rates) closes a loop through every lag on a cycle, which grows
        # (circle_tracking_crazyflie crashed in 0.8 s with it; docs/vehicle.md)
        missed = np.zeros((r, 2)) if before is None or cfg.vehicle.has_rotors \
            else (own.w - before[1]) / dt - before[2]
        expected = u_bar + missed
        # the rate's rate of change, low-passed: raw differences of commands spike when the
        # commands jump (the start, a neighbour coming back), and an extrapolation over a
        # few periods would carry the spike into the neighbours' laws
        if before is not None:
            raw = (expected - before[3]) / dt
            self._own_rate_change = self._own_rate_change + min(1.0, dt / RATE_CHANGE_TIME) * (
                raw - self._own_rate_change)
        self._own_previous = (tick, own.w, u_bar, expected)
        return expected

    def change_shape(self, change: ShapeChange) -> None:
        """Follow a formation change; ``change.offsets`` holds the receivers' rows."""
        self.config = replace(self.config, offsets=self.config.offsets.then(change))


def controller_config(scenario: Scenario, receivers: tuple[str, ...],
                      kernels: str = 'light') -> ControllerConfig:
    """The controller of ``receivers`` (one agent in its node, every agent in the engine)
    in a scenario: each receiver's in-edges over every topology phase, in the order the
    topology lists them, so that each receiver sums its neighbours in the same order
    wherever it is computed."""
    topology = scenario.phases
    edges = []
    for row, agent in enumerate(receivers):
        table = topology.weights(agent)
        for column, sender in enumerate(topology.in_neighbours(agent)):
            edges.append(Edge(sender, row, tuple(phase[column] for phase in table),
                              scenario.links.get((sender, agent), LinkConfig())))
    rows = [scenario.index(a) for a in receivers]
    leader = receivers.index(scenario.leader) if scenario.leader in receivers \
        and scenario.reference is not None else None
    return ControllerConfig(
        receivers=tuple(receivers), edges=tuple(edges),
        offsets=OffsetSchedule(scenario.offsets[rows]), leader=leader,
        altitude=float(scenario.altitude), gains=scenario.gains, vehicle=scenario.vehicle,
        tracking=scenario.tracking, control_dt=scenario.timing.control_dt,
        phase_starts=topology.starts, silence_timeout=scenario.safety.neighbour_timeout,
        seed=scenario.seed, kernels=kernels)
