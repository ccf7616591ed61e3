"""The paper's law and its tracking modes, as a :class:`formation_core.law.FormationLaw`.

Each agent i computes from its own state its consensus variables
``c_i = (w_i, ψ_i, ψ̇_i)`` (:func:`formation_core.control.consensus_variables`) and its
command, and shares ``c_i``, the ``ū_i`` it commanded (the rate of its w over the coming
period) and how fast that rate changes (:data:`PAPER_SHARES`).

Timing (docs/timing.md): the command of tick k uses the neighbours' samples of tick
k-1, a one-period communication delay, and predicts them to ``t_k`` by their age:
``ŵ_j = w_j + a T ū_j`` (a = k - m ticks for a sample of tick m). In the
four-integrator model the neighbour holds ``ū_j`` over the period, so for a = 1 this
is exactly ``w_j(t_k)``; with impaired links (held samples, a > 1) it keeps the law
fed with the neighbour's motion instead of a frozen value. The consensus mode takes
the neighbour's ``ẇ_j`` as its ``ū_j`` of the sample.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from formation_core import control_kernels, paper_rows
from formation_core.control import (
    ConsensusVariables,
    attitude_state,
    commands,
    consensus_variables,
    disagreement,
    drag_compensated,
    drag_input,
    kernel_backend,
    kernel_constants,
    observe_disturbance,
)
from formation_core.dynamics import ANGULAR_VELOCITY, VELOCITY
from formation_core.law import (
    CENTROID_SHARES,
    RATE,
    ControllerConfig,
    FormationLaw,
    LawCommand,
    LeaderInput,
    Neighbours,
    W,
)
from formation_core.rotors import hover_drag_moment
from formation_core.tracking import TrackingMode, consensus_tracking_input

RATE_CHANGE_TIME = 1.0
"""[s] time constant of the low-pass on the rate change an agent sends (see command)"""
PREDICTION_HORIZON = 0.25
"""[s] the longest age a late sample or leader input is predicted over"""
PAPER_SHARES = CENTROID_SHARES + ('rate_change_x', 'rate_change_y', 'yaw', 'yaw_rate')
"""what the paper's law shares (formation_interfaces/ConsensusState): w [m/s³], its rate
[m/s⁴] and the rate's change [m/s⁵] per horizontal axis, ψ [rad], ψ̇ [rad/s]"""
RATE_CHANGE, YAW, YAW_RATE = slice(4, 6), 6, 7
"""the columns of PAPER_SHARES beyond the centroid's"""


@dataclass(frozen=True)
class _Edges:
    """The edges one command uses, senders predicted to its tick (PaperLaw)."""

    own: ConsensusVariables
    """(R rows) the receivers' own variables"""
    senders: ConsensusVariables
    """(E rows) each edge's sender, predicted to the tick"""
    rate: np.ndarray
    """(E, 2) each sender's rate, extrapolated over the sample's extra age"""
    receivers: np.ndarray
    """(E,) each edge's receiver row"""
    weights: np.ndarray
    """(E,) a_ij, ramped in after a restore"""


def predict_numpy(held: np.ndarray, age: np.ndarray, dt: float,
                  horizon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples ``held (E, 8)`` (PAPER_SHARES order) predicted over their ``age (E,)`` [ticks]
    of ``dt`` [s] each, at most ``horizon`` [s]: w (E, 2), ψ (E,) and the rate (E, 2); the
    numpy reference of :func:`formation_core.control_kernels.predict`."""
    t = np.minimum(age * dt, horizon)
    # beyond the model's one period (impaired links, free-running) the rate itself
    # has moved on: extrapolate it with the sender's rate change over the extra age
    extra = np.maximum(t - dt, 0.0)[:, None]
    rate = held[:, RATE] + extra * held[:, RATE_CHANGE]
    w = held[:, W] + t[:, None] * held[:, RATE] + 0.5 * extra ** 2 * held[:, RATE_CHANGE]
    return w, held[:, YAW] + t * held[:, YAW_RATE], rate


class PaperLaw(FormationLaw):
    """ū_i = -Σ_j a_ij (w_i - w_j) (+ u_CM at the leader agent), or the consensus-tracking
    law (formation_core.tracking), turned into thrust and torques by the paper's
    linearisation (formation_core.control.commands)."""

    shares = PAPER_SHARES

    def __init__(self, config: ControllerConfig, params: Mapping[str, float]) -> None:
        super().__init__(config, params)
        self._drag_moment = hover_drag_moment(config.vehicle) if config.vehicle.has_rotors \
            else np.zeros((3, 3))
        r = len(config.receivers)
        self._own_previous: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        """(tick, own w, own ū, the rate sent) of the last command"""
        self._estimate = np.zeros((r, 2))
        self._own_rate_change = np.zeros((r, 2))
        """(R, 2) each receiver's low-passed rate change (what its samples carry)"""
        self._rows = paper_rows.RowsMemory(r) if kernel_backend(r, config.kernels) is control_kernels \
            else None
        """the law's memory when the tick runs row by row on floats (formation_core.paper_rows);
        else the array path's three above"""
        self._constants: tuple[ControllerConfig | None, tuple[float, ...]] = (None, ())
        """(config, its control_kernels constants as floats): made again when config changes"""

    def update(self, tick: int, states: np.ndarray, neighbours: Neighbours,
               leader: LeaderInput | None) -> LawCommand:
        """Commands of ``tick`` for the receivers' states ``(R, 13)`` [measured]."""
        if self._rows is not None:
            return self._update_rows(tick, states, neighbours, leader, self._rows)
        cfg = self.config
        lam = cfg.gains.lam
        r = len(cfg.receivers)
        offset_chain, offset_rate = cfg.offsets.chain(tick * cfg.control_dt, lam)
        att = attitude_state(states, cfg.kernels)
        drag = cfg.gains.drag
        if drag > 0.0:
            att = drag_compensated(att, states[:, VELOCITY][:, :2], drag, cfg.vehicle.gravity)
        own = consensus_variables(states, offset_chain, lam, cfg.vehicle.gravity, att, cfg.kernels)
        edges = self._neighbour_edges(own, neighbours)
        w_term, yaw_term = disagreement(own, edges.senders, np.arange(len(edges.receivers)),
                                        edges.receivers, edges.weights, r, cfg.kernels)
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
        shared = np.hstack([own.w, expected, self._own_rate_change, own.yaw[:, None],
                            own.yaw_rate[:, None]])
        return LawCommand(thrust, torque, shared)

    def _update_rows(self, tick: int, states: np.ndarray, neighbours: Neighbours,
                     leader: LeaderInput | None, memory: paper_rows.RowsMemory) -> LawCommand:
        """:meth:`update` row by row (formation_core.paper_rows)."""
        cfg = self.config
        if self._constants[0] is not cfg:
            self._constants = (cfg, tuple(kernel_constants(cfg.gains, cfg.vehicle).tolist()))
        return paper_rows.update_rows(cfg, tick, states, neighbours, leader, memory, self._constants[1],
                                      self._drag_moment, PREDICTION_HORIZON, RATE_CHANGE_TIME)

    def _neighbour_edges(self, own: ConsensusVariables, neighbours: Neighbours) -> _Edges:
        """The receivers' own variables and each edge in use's sender, predicted to the
        tick over its age (ages beyond PREDICTION_HORIZON over the horizon only)."""
        cfg = self.config
        held = neighbours.values
        backend = kernel_backend(len(held), cfg.kernels)
        if backend is None:
            w, yaw, rate = predict_numpy(held, neighbours.age, cfg.control_dt, PREDICTION_HORIZON)
        else:
            w, yaw, rate = backend.predict(np.ascontiguousarray(held, dtype=float), neighbours.age,
                                           cfg.control_dt, PREDICTION_HORIZON)
        senders = ConsensusVariables(w=w, yaw=yaw, yaw_rate=held[:, YAW_RATE])
        return _Edges(own, senders, rate, neighbours.receivers, neighbours.weights)

    def _law_input(self, tick: int, w_term: np.ndarray, edges: _Edges,
                   leader: LeaderInput | None) -> np.ndarray:
        """ū of each receiver (R, 2): the consensus-tracking law, or the paper's consensus
        term with the leader's centroid term; minus the disturbance estimate when observed."""
        cfg = self.config
        dt, r = cfg.control_dt, len(cfg.receivers)
        if cfg.tracking.mode == TrackingMode.CONSENSUS:
            e = len(edges.receivers)
            pinned = np.zeros(r + e)
            w_ref = w_ref_rate = np.zeros(2)
            if cfg.leader is not None and leader is not None:
                pinned[cfg.leader] = 1.0
                w_ref, w_ref_rate = leader.w_reference, leader.w_reference_rate
                late = min((tick - leader.tick) * dt, PREDICTION_HORIZON)
                if late:  # never in lockstep, where the input is always for this tick
                    w_ref = w_ref + late * w_ref_rate
            # rows [0, R) the receivers, then one row per edge: its sender
            rates = np.vstack([np.zeros((r, 2)), edges.rate])
            u_bar = consensus_tracking_input(np.vstack([edges.own.w, edges.senders.w]), rates,
                                             np.arange(r, r + e), edges.receivers, edges.weights,
                                             pinned, w_ref, w_ref_rate, cfg.tracking.gamma)[:r]
        else:
            u_bar = -w_term[:r]
            if cfg.leader is not None and leader is not None:
                u_bar[cfg.leader] += leader.u_cm
        if cfg.gains.observer_time > 0.0:
            before = self._previous(tick)
            self._estimate = observe_disturbance(edges.own.w, None if before is None else before[1],
                                                 None if before is None else before[2],
                                                 self._estimate, dt, cfg.gains.observer_time)
            u_bar = u_bar - self._estimate
        return u_bar

    def _previous(self, tick: int) -> tuple | None:
        """(tick, w, ū, expected rate) of this law's command of ``tick - 1``, if it made one."""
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

