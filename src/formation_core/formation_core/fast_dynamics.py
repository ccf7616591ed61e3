"""The RK4 loop of :mod:`formation_core.dynamics`, compiled with numba.

Same equations, same operation order per vehicle as :func:`dynamics.rk4_step` (the
numpy reference, which the physics tests check); a test holds the two within 1e-12.
Compiled once per machine (``cache=True`` keeps the machine code beside this file).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def _derivative(s, thrust, torque, mass, jx, jy, jz, gravity, fx, fy, fz, out):
    qx, qy, qz, qw = s[6], s[7], s[8], s[9]
    p, q, r = s[10], s[11], s[12]
    out[0] = s[3]
    out[1] = s[4]
    out[2] = s[5]
    a = thrust / mass
    out[3] = a * (2.0 * (qx * qz + qw * qy)) + fx / mass
    out[4] = a * (2.0 * (qy * qz - qw * qx)) + fy / mass
    out[5] = a * (1.0 - 2.0 * (qx * qx + qy * qy)) - gravity + fz / mass
    out[6] = 0.5 * (qw * p + qy * r - qz * q)
    out[7] = 0.5 * (qw * q + qz * p - qx * r)
    out[8] = 0.5 * (qw * r + qx * q - qy * p)
    out[9] = 0.5 * (-qx * p - qy * q - qz * r)
    hx, hy, hz = p * jx, q * jy, r * jz
    out[10] = (torque[0] - (q * hz - r * hy)) / jx
    out[11] = (torque[1] - (r * hx - p * hz)) / jy
    out[12] = (torque[2] - (p * hy - q * hx)) / jz


@njit(cache=True, fastmath=False)
def rk4_steps(states, thrust, torque, dt, substeps, mass, inertia, gravity, force, ground, impact):
    """Advance states (N, 13) by ``substeps`` RK4 steps of ``dt`` [s]; returns a new array.
    ``ground`` [m]: the ground plane of :func:`dynamics.ground_contact` (-inf: none);
    ``impact`` (N,) [m/s] is set to the largest downward speed the ground took from each
    vehicle over the steps (0 without contact)."""
    n = states.shape[0]
    out = states.copy()
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    tmp = np.empty(13)
    jx, jy, jz = inertia[0], inertia[1], inertia[2]
    for i in range(n):
        s = out[i]
        impact[i] = 0.0
        fx, fy, fz = force[i, 0], force[i, 1], force[i, 2]
        for _ in range(substeps):
            _derivative(s, thrust[i], torque[i], mass, jx, jy, jz, gravity, fx, fy, fz, k1)
            for j in range(13):
                tmp[j] = s[j] + 0.5 * dt * k1[j]
            _derivative(tmp, thrust[i], torque[i], mass, jx, jy, jz, gravity, fx, fy, fz, k2)
            for j in range(13):
                tmp[j] = s[j] + 0.5 * dt * k2[j]
            _derivative(tmp, thrust[i], torque[i], mass, jx, jy, jz, gravity, fx, fy, fz, k3)
            for j in range(13):
                tmp[j] = s[j] + dt * k3[j]
            _derivative(tmp, thrust[i], torque[i], mass, jx, jy, jz, gravity, fx, fy, fz, k4)
            for j in range(13):
                s[j] = s[j] + (dt / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            norm = np.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
            for j in range(6, 10):
                s[j] = s[j] / norm
            if s[2] < ground:
                s[2] = ground
                impact[i] = max(impact[i], -s[5])
                s[5] = max(s[5], 0.0)
    return out
