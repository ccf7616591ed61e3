"""The paper law's tick for a few rows, on plain floats: what an agent node computes.

:meth:`formation_core.paper_law.PaperLaw.update` runs this for up to ``control.FEW_ROWS``
receivers under the ``light``, ``auto`` and ``loops`` kernels (a node's one agent, the
engine's small scenarios), and its array form above that. Same equations, the same row
functions of :mod:`formation_core.control_kernels` in the same order, so the same bits: for
one agent, numpy's fixed cost per call on (1, 2) arrays was most of the tick (issue 29;
docs/performance.md). ``test_paper_rows_equal_the_array_path`` holds the two equal, bit for
bit, in every tracking mode, with drag, the observer and a changing shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation_core import control_kernels as k
from formation_core.dynamics import ANGULAR_VELOCITY
from formation_core.law import ControllerConfig, LawCommand, LeaderInput, Neighbours
from formation_core.tracking import TrackingMode

Rows = list[list[float]]
"""(R, 2) values as Python floats, one list per receiver"""
Own = tuple[float, ...]
"""one receiver's attitude (φ, θ, ψ and their rates), tilt chain (β, β̇, α, α̇) and w: 16 floats"""


@dataclass
class RowsMemory:
    """What the law carries from one tick to the next, per receiver (formation_core.paper_law):
    the last command's tick, own w [m/s³], ū and expected rate [m/s⁴] (R, 2) each, the
    disturbance estimate [m/s⁴] and the low-passed rate change [m/s⁵] (R, 2) each."""

    rows: int
    tick: int | None = None
    w: Rows = field(default_factory=list)
    u_bar: Rows = field(default_factory=list)
    expected: Rows = field(default_factory=list)
    estimate: Rows = field(default_factory=list)
    rate_change: Rows = field(default_factory=list)

    def __post_init__(self) -> None:
        self.estimate = [[0.0, 0.0] for _ in range(self.rows)]
        self.rate_change = [[0.0, 0.0] for _ in range(self.rows)]


def update_rows(cfg: ControllerConfig, tick: int, states: np.ndarray, neighbours: Neighbours,
                leader: LeaderInput | None, memory: RowsMemory, constants: tuple[float, ...],
                drag_moment: np.ndarray, horizon: float, rate_change_time: float) -> LawCommand:
    """One tick of the paper law for the receivers' states ``(R, 13)`` [measured], row by row
    (the equations: formation_core.paper_law), ``memory`` brought to this tick;
    ``constants``: control_kernels' scalars of the config's gains and vehicle
    (``control.kernel_constants``, as floats)."""
    gains, dt = cfg.gains, cfg.control_dt
    rows = states.tolist()
    offset_chain, offset_rate = cfg.offsets.chain(tick * dt, gains.lam)
    own = _own(cfg, rows, offset_chain.tolist(), constants)
    r = len(rows)
    # the edges in use: each sender predicted over its sample's age, and the neighbour sums
    senders = [k.edge_predict(values, age, dt, horizon)
               for values, age in zip(neighbours.values.tolist(), neighbours.age.tolist(), strict=True)]
    receivers, weights = neighbours.receivers.tolist(), neighbours.weights.tolist()
    w_term = [[0.0, 0.0] for _ in range(r)]
    yaw_term = [0.0] * r
    for e, (i, a) in enumerate(zip(receivers, weights, strict=True)):
        mine, theirs = own[i], senders[e]
        w_term[i][0] += a * (mine[14] - theirs[0])
        w_term[i][1] += a * (mine[15] - theirs[1])
        yaw_term[i] += k.edge_yaw_term(mine[2], mine[5], theirs[2], theirs[5], a)
    u_bar = _law_input(cfg, tick, own, senders, receivers, weights, w_term, leader, horizon)
    w_now = [[o[14], o[15]] for o in own]
    before = memory.tick == tick - 1
    if gains.observer_time > 0.0:  # control.observe_disturbance
        if before:
            gain = min(1.0, dt / gains.observer_time)
            est, wp, up = memory.estimate, memory.w, memory.u_bar
            memory.estimate = [[est[i][a] + gain * (((w_now[i][a] - wp[i][a]) / dt - up[i][a]) - est[i][a])
                                for a in (0, 1)] for i in range(r)]
        u_bar = [[u[0] - e[0], u[1] - e[1]] for u, e in zip(u_bar, memory.estimate, strict=True)]
    expected = _predicted_rate(cfg, w_now, u_bar, memory if before else None, rate_change_time)
    thrust, torque = _commands(cfg, states, rows, own, u_bar, offset_rate, yaw_term, constants, drag_moment)
    change = memory.rate_change
    shared = np.array([[*w_now[i], *expected[i], *change[i], own[i][2], own[i][5]] for i in range(r)])
    memory.tick, memory.w, memory.u_bar, memory.expected = tick, w_now, u_bar, expected
    return LawCommand(thrust, torque, shared)


def _own(cfg: ControllerConfig, rows: Rows, chain: Rows, constants: tuple[float, ...]) -> list[Own]:
    """Per receiver: its attitude (6), (drag-compensated) tilt chain (8) and own w (2), from its
    state row and offset chain (control.attitude_state, drag_compensated, consensus_variables)."""
    lam, g, drag = cfg.gains.lam, cfg.vehicle.gravity, cfg.gains.drag
    sign_theta, sign_phi = constants[13], constants[14]
    c1, c2, c3 = 3.0 * lam * g, 3.0 * lam ** 2, lam ** 3
    own: list[Own] = []
    for row, d in zip(rows, chain, strict=True):
        roll, pitch, yaw, droll, dpitch, dyaw = k.attitude_row(*row[6:13])
        t0, t1, tr0, tr1, b0, b1, br0, br1 = k.tilt_row(roll, pitch, yaw, droll, dpitch, dyaw,
                                                        sign_theta, sign_phi)
        if drag > 0.0:
            t0, t1, tr0, tr1 = (t0 - (drag / g) * row[3], t1 - (drag / g) * row[4],
                                tr0 - drag * t0 + (drag ** 2 / g) * row[3],
                                tr1 - drag * t1 + (drag ** 2 / g) * row[4])
        w0 = k.consensus_w_row(t0, tr0, row[3], row[0], d[0], g, c1, c2, c3)
        w1 = k.consensus_w_row(t1, tr1, row[4], row[1], d[1], g, c1, c2, c3)
        own.append((roll, pitch, yaw, droll, dpitch, dyaw, t0, t1, tr0, tr1, b0, b1, br0, br1, w0, w1))
    return own


def _commands(cfg: ControllerConfig, states: np.ndarray, rows: Rows, own: list[Own], u_bar: Rows,
              offset_rate: np.ndarray | None, yaw_term: list[float], constants: tuple[float, ...],
              drag_moment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thrust (R,) [N] and torques (R, 3) [N·m] for ``ū`` (control.commands, drag_input and
    PaperLaw.update's rotor drag moment)."""
    g, drag, vehicle = cfg.vehicle.gravity, cfg.gains.drag, cfg.vehicle
    chain_rate = None if offset_rate is None else offset_rate.tolist()
    thrust, torque = [], []
    for i, (row, o) in enumerate(zip(rows, own, strict=True)):
        f0, f1 = u_bar[i]
        if drag > 0.0:  # control.drag_input
            f0, f1 = f0 + (g * drag) * o[8], f1 + (g * drag) * o[9]
        rate = (0.0, 0.0) if chain_rate is None else chain_rate[i]
        roll, pitch, yaw, droll, dpitch, dyaw, t0, t1, tr0, tr1, b0, b1, br0, br1, _, _ = o
        f, m0, m1, m2 = k.command_row(row[2], row[5], row[3], row[4], row[10], row[11], row[12],
                                      roll, pitch, yaw, droll, dpitch, dyaw, t0, t1, tr0, tr1,
                                      b0, b1, br0, br1, f0 + rate[0], f1 + rate[1], yaw_term[i],
                                      cfg.altitude, constants)
        thrust.append(f)
        torque.append((m0, m1, m2))
    torques = np.array(torque)
    if drag > 0.0 and vehicle.has_rotors:  # as PaperLaw.update: the same numpy expression
        limit = np.asarray(vehicle.max_torque)
        torques = np.clip(torques + states[:, ANGULAR_VELOCITY] @ drag_moment.T, -limit, limit)
    return np.array(thrust), torques


def _law_input(cfg: ControllerConfig, tick: int, own: list[Own], senders: list, receivers: list,
               weights: list, w_term: Rows, leader: LeaderInput | None, horizon: float) -> Rows:
    """ū of each receiver before the observer (PaperLaw._law_input)."""
    r = len(own)
    if cfg.tracking.mode != TrackingMode.CONSENSUS:
        u_bar = [[-w[0], -w[1]] for w in w_term]
        if cfg.leader is not None and leader is not None:
            u_cm = leader.u_cm.tolist()
            u_bar[cfg.leader] = [u_bar[cfg.leader][0] + u_cm[0], u_bar[cfg.leader][1] + u_cm[1]]
        return u_bar
    # tracking.consensus_tracking_input: rows [0, R) the receivers, each edge its sender
    gamma = cfg.tracking.gamma
    pinned = [0.0] * r
    w_ref, w_ref_rate = [0.0, 0.0], [0.0, 0.0]
    if cfg.leader is not None and leader is not None:
        pinned[cfg.leader] = 1.0
        w_ref, w_ref_rate = leader.w_reference.tolist(), leader.w_reference_rate.tolist()
        late = min((tick - leader.tick) * cfg.control_dt, horizon)
        if late:
            w_ref = [w_ref[0] + late * w_ref_rate[0], w_ref[1] + late * w_ref_rate[1]]
    numerator = [[0.0, 0.0] for _ in range(r)]
    degree = [0.0] * r
    for e, (i, a) in enumerate(zip(receivers, weights, strict=True)):
        sender, mine = senders[e], own[i]
        numerator[i][0] += a * (sender[3] - gamma * (mine[14] - sender[0]))
        numerator[i][1] += a * (sender[4] - gamma * (mine[15] - sender[1]))
        degree[i] += a
    u_bar = []
    for i in range(r):
        mine, b = own[i], pinned[i]
        n0 = numerator[i][0] + b * (w_ref_rate[0] - gamma * (mine[14] - w_ref[0]))
        n1 = numerator[i][1] + b * (w_ref_rate[1] - gamma * (mine[15] - w_ref[1]))
        d = degree[i] + b
        d = d if d > 0.0 else 1.0
        u_bar.append([n0 / d, n1 / d])
    return u_bar


def _predicted_rate(cfg: ControllerConfig, w_now: Rows, u_bar: Rows, before: RowsMemory | None,
                    rate_change_time: float) -> Rows:
    """The rate each receiver's sample announces; ``before`` (the memory, when its last
    command was of the tick before) gets the low-passed rate change (PaperLaw._predicted_rate)."""
    dt = cfg.control_dt
    if before is None or cfg.vehicle.has_rotors:
        expected = [[u[0] + 0.0, u[1] + 0.0] for u in u_bar]
    else:
        wp, up = before.w, before.u_bar
        expected = [[u[a] + ((w[a] - wp[i][a]) / dt - up[i][a]) for a in (0, 1)]
                    for i, (w, u) in enumerate(zip(w_now, u_bar, strict=True))]
    if before is not None:
        gain = min(1.0, dt / rate_change_time)
        rc, previous = before.rate_change, before.expected
        before.rate_change = [[rc[i][a] + gain * ((expected[i][a] - previous[i][a]) / dt - rc[i][a])
                               for a in (0, 1)] for i in range(len(u_bar))]
    return expected
