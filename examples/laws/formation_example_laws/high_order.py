"""High-order consensus on the four-integrator chains (Ren, Moore and Chen, "High-order and
model reference consensus algorithms in cooperative control of multivehicle systems",
J. Dyn. Sys. Meas. Control 129(5), 2007), with each agent damping its own derivatives.

Per horizontal axis each agent's formation error ``e_i = p_i - d_i`` is, under the paper's
linearisation, a four-integrator chain ``e_i⁗ = v_i``. The law

    v_i = - Σ_{k=1..3} κ_k e_i⁽ᵏ⁾ - Σ_j a_ij Σ_{k=0..3} γ_k (e_i⁽ᵏ⁾ - ê_j⁽ᵏ⁾)  (+ u_CM at the leader)

couples every derivative of the chain to the neighbours' (ê_j: the neighbour's sample
predicted to this tick, below) where the paper's law couples one combination of them,
``w = (d/dt + λ)³ e``. Its theory (tests/test_example_law.py checks both in flight):

* for each eigenvalue μ of the graph Laplacian L, the disagreement moves with the roots of
  ``s⁴ + (κ₃ + μγ₃) s³ + (κ₂ + μγ₂) s² + (κ₁ + μγ₁) s + μγ₀``;
* with no leader, ``Q_i = e_i⃛ + κ₃ e_i̇̇ + κ₂ ė_i + κ₁ e_i`` summed with the left null
  vector ν of L (ν L = 0, Σν = 1) is conserved, so the agents meet at
  ``e* = ν · Q(0) / κ₁``: from level flight, ``ν · (e(0) + κ₂/κ₁ ė(0))``.

Neighbour samples are a tick old (docs/timing.md); each sender shares its chain and the
snap it commanded, and the receiver predicts the chain over the sample's age as the
four-integrator chain moves under a held snap (exact for a one-tick age in that model).
"""

from __future__ import annotations

from math import factorial

import numpy as np

from formation_core.control import attitude_state
from formation_core.law import (
    CENTROID_SHARES,
    FormationLaw,
    LawCommand,
    LawParameter,
    LeaderInput,
    Neighbours,
    error_chain,
    snap_commands,
)

CHAIN = ('error', 'error_rate', 'error_accel', 'error_jerk', 'snap')
"""the chain an agent shares per axis: e [m], ė [m/s], ë [m/s²], e⃛ [m/s³], the e⁗ it commanded [m/s⁴]"""


class HighOrderConsensus(FormationLaw):
    """See the module docstring. Parameters: the coupling gains γ₀..γ₃ and own dampings κ₁..κ₃."""

    shares = CENTROID_SHARES + tuple(f'{name}_{axis}' for name in CHAIN for axis in 'xy')
    parameters = {
        'gamma0': LawParameter(1.0, 0.0, 100.0, "[1/s⁴] coupling of the neighbours' errors"),
        'gamma1': LawParameter(4.0, 0.0, 100.0, '[1/s³] coupling of their rates'),
        'gamma2': LawParameter(6.0, 0.0, 100.0, '[1/s²] coupling of their accelerations'),
        'gamma3': LawParameter(4.0, 0.0, 100.0, '[1/s] coupling of their jerks'),
        'kappa1': LawParameter(0.5, 1e-3, 100.0, '[1/s³] own velocity damping (> 0: a finite meeting point)'),
        'kappa2': LawParameter(2.0, 0.0, 100.0, '[1/s²] own acceleration damping'),
        'kappa3': LawParameter(2.0, 0.0, 100.0, '[1/s] own jerk damping'),
    }

    def update(self, tick: int, states: np.ndarray, neighbours: Neighbours,
               leader: LeaderInput | None) -> LawCommand:
        """The receivers' commands of ``tick`` and their chains to share."""
        cfg, p = self.config, self.params
        gamma = np.array([p['gamma0'], p['gamma1'], p['gamma2'], p['gamma3']])
        kappa = np.array([0.0, p['kappa1'], p['kappa2'], p['kappa3']])
        att = attitude_state(states, cfg.kernels)                   # once for both helpers
        own = error_chain(cfg, tick, states, att)                   # (4, R, 2)
        theirs = _predicted(neighbours, cfg.control_dt)             # (4, E, 2)
        r = len(states)
        rx = neighbours.receivers
        difference = own[:, rx] - theirs                            # (4, E, 2)
        coupled = np.einsum('k,e,kea->ea', gamma, neighbours.weights, difference)
        coupling = np.zeros((r, 2))
        np.add.at(coupling, rx, coupled)
        snap = -np.einsum('k,kra->ra', kappa, own) - coupling
        if cfg.leader is not None and leader is not None:
            snap[cfg.leader] += leader.u_cm
        thrust, torque, rate = snap_commands(cfg, tick, states, snap, att)
        lam = cfg.gains.lam
        w = own[3] + 3.0 * lam * own[2] + 3.0 * lam ** 2 * own[1] + lam ** 3 * own[0]
        shared = np.hstack([w, rate, *own, snap])
        return LawCommand(thrust, torque, shared)


def _predicted(neighbours: Neighbours, dt: float) -> np.ndarray:
    """``(4, E, 2)``: each neighbour's chain moved over its sample's age under its held snap."""
    chain = neighbours.values[:, len(CENTROID_SHARES):].reshape(-1, len(CHAIN), 2).transpose(1, 0, 2)
    age = (neighbours.age * dt)[:, None]
    out = np.empty((4,) + chain.shape[1:])
    for k in range(4):  # e⁽ᵏ⁾(t + a) = Σ_{m ≥ k} e⁽ᵐ⁾ aᵐ⁻ᵏ / (m - k)!
        out[k] = sum(chain[m] * age ** (m - k) / factorial(m - k) for m in range(k, len(CHAIN)))
    return out
