"""How the formation follows its centroid reference: three selectable laws.

All three act on the consensus variables ``w_i = (d/dt + λ)³ (p_i - d_i)`` of
:mod:`formation_core.control`, whose closed loop is ``ẇ_i = ū_i`` per horizontal axis.

``paper``
    Section IV-C, (76)-(77): ``ū_i = -Σ_j a_ij (w_i - w_j) + b_i u_CM`` with
    ``u_CM = N k sat(w^d - w_CM)`` and ``w^d = λ³ x^d``. Exact at a fixed set-point; on a
    moving reference the centroid lags (errata 6) and, because only the leader receives
    ``u_CM``, the formation is distorted (errata 7).
``paper_feedforward``
    the same with the exact ``w^d = (d/dt + λ)³ x^d(t)`` and its rate:
    ``u_CM = N [ẇ^d + k sat(w^d - w_CM)]``. The centroid tracks exactly
    (``ẇ_CM = ẇ^d + k sat(·)`` on a balanced graph); the distortion stays.
``consensus``
    distributed consensus tracking of a time-varying reference (Ren, "Multi-vehicle
    consensus with a time-varying reference state", Systems & Control Letters 56, 2007,
    the first-order law of his Section 3), only the leader pinned:

        ``ū_i = [Σ_j a_ij (ẇ_j - γ (w_i - w_j)) + b_i (ẇ^d - γ (w_i - w^d))] / (Σ_j a_ij + b_i)``

    With ``e_i = w_i - w^d`` and ``z = ė + γ e`` this reads ``(L + B) z = 0``: when the
    leader reaches every agent along directed edges ``L + B`` is non-singular, so
    ``z = 0`` and every ``e_i → 0`` at rate γ. Each agent then tracks
    ``p_i → x^d + d_i``: formation and centroid exact (``Σ d_i = 0``). Neighbour
    rates ``ẇ_j`` come from the neighbours' states only (:func:`neighbour_rate`): each
    neighbour holds its command over a period, so the difference of ``w_j`` over the
    last period is that period's ``ū_j``, one period old (``docs/tracking.md``
    quantifies what this costs).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from formation_core.errors import Requirements
from formation_core.smooth import chain


class TrackingMode(StrEnum):
    """How the formation tracks the reference (``tracking.mode``; the module docstring)."""

    PAPER = 'paper'
    PAPER_FEEDFORWARD = 'paper_feedforward'
    CONSENSUS = 'consensus'


MODES = tuple(m.value for m in TrackingMode)
"""the modes' names, as a scenario and a node parameter spell them (plain strings)"""


@dataclass(frozen=True)
class Tracking:
    """The tracking law of a scenario."""

    mode: str = TrackingMode.PAPER.value
    """one of MODES"""
    gamma: float = 1.0
    """consensus mode: γ, the rate at which every w_i converges to w^d [1/s]"""

    def __post_init__(self) -> None:
        check = Requirements()
        check(self.mode in MODES, 'mode', f'must be one of {", ".join(MODES)} (got {self.mode!r})')
        check(self.gamma > 0.0, 'gamma', f'must be > 0 (got {self.gamma:g})')
        check.done()


def centroid_reference(sample: np.ndarray, lam: float, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """``w^d`` (2,) [m/s³] and ``ẇ^d`` (2,) [m/s⁴] of a reference sample (5, 3).

    ``paper`` keeps the paper's ``λ³ x^d`` and no rate; the other modes the exact chain.
    """
    if mode == TrackingMode.PAPER:
        return lam ** 3 * sample[0, :2], np.zeros(2)
    return chain(sample[:, :2], lam)


def centroid_input(mode: str, w_centroid: np.ndarray, w_reference: np.ndarray,
                   w_reference_rate: np.ndarray, n_agents: float, k: float,
                   saturation: float) -> np.ndarray:
    """The leader's injected term (2,) [m/s⁴] of the two paper modes.

    ``paper``: ``N k sat(w^d - w_CM)`` (77); ``paper_feedforward``: ``N [ẇ^d + k sat(·)]``.
    """
    term = k * np.clip(np.asarray(w_reference) - np.asarray(w_centroid), -saturation, saturation)
    if mode == TrackingMode.PAPER_FEEDFORWARD:
        term = term + w_reference_rate
    return n_agents * term


def neighbour_rate(w: np.ndarray, w_previous: np.ndarray | None, dt: float) -> np.ndarray:
    """Estimate of a neighbour's ``ẇ_j``, ``(..., 2)`` [m/s⁴], from its w of this tick and
    of the previous one (zero without one).

    Each neighbour holds its command over a period, so ``(w_k - w_{k-1}) / T`` is its
    last period's ``ū_j``: one period old. Extrapolating the last two periods would cut
    the lag but makes the loop unstable on a directed cycle (the characteristic roots of
    ``z² - 2 p z + p`` leave the unit circle for the cycle's complex eigenvalues p of
    ``(D + B)⁻¹ A``), so the one-period value it is; docs/tracking.md gives its cost.
    """
    if w_previous is None:
        return np.zeros_like(w)
    return (w - w_previous) / dt


def consensus_tracking_input(w: np.ndarray, neighbour_rates: np.ndarray, senders: np.ndarray,
                             receivers: np.ndarray, weights: np.ndarray, pinned: np.ndarray,
                             w_reference: np.ndarray, w_reference_rate: np.ndarray,
                             gamma: float) -> np.ndarray:
    """``ū (N, 2)`` of the consensus mode, one entry per edge ``senders[e] -> receivers[e]``.

    ``w (N, 2)`` current consensus variables, ``neighbour_rates (N, 2)`` the estimated
    ``ẇ_j`` of each agent as its receivers see it, ``pinned (N,)`` b_i (1 for the agent
    that hears the reference this tick, else 0). An agent with neither neighbours nor
    pinning gets ``ū = 0``.
    """
    n = len(w)
    coupling = weights[:, None] * (neighbour_rates[senders] - gamma * (w[receivers] - w[senders]))
    numerator = np.empty((n, 2))
    numerator[:, 0] = np.bincount(receivers, coupling[:, 0], n)
    numerator[:, 1] = np.bincount(receivers, coupling[:, 1], n)
    numerator += pinned[:, None] * (w_reference_rate - gamma * (w - w_reference))
    degree = np.bincount(receivers, weights, n) + pinned
    return numerator / np.where(degree > 0.0, degree, 1.0)[:, None]


def members(agents: tuple[str, ...], leader: str, mode: str) -> tuple[str, ...]:
    """The agents the leader node listens to: every agent (the centroid of their w) in the
    paper modes; in the consensus mode only the leader agent, whose samples pace it (that
    law needs no centroid)."""
    return (leader,) if mode == TrackingMode.CONSENSUS else agents
