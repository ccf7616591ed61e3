"""The RK4 loop of :mod:`formation_core.rotors`, compiled with numba.

The same equations as :func:`rotors.state_derivative` (the numpy reference, which the
tests check against RotorPy), written out per vehicle; a test holds the two within 1e-12.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=False, error_model='numpy')
def _derivative(s, w, cmd, wind, mass, gravity, inertia, inverse, hubs, spins,
                k_eta, k_m, tau_m, k_d, k_z, c_d, out, out_w):
    qx, qy, qz, qw = s[6], s[7], s[8], s[9]
    p, q, r = s[10], s[11], s[12]
    # body→world rotation matrix of (x, y, z, w)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qz * qw)
    r02 = 2.0 * (qx * qz + qy * qw)
    r10 = 2.0 * (qx * qy + qz * qw)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qx * qw)
    r20 = 2.0 * (qx * qz - qy * qw)
    r21 = 2.0 * (qy * qz + qx * qw)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    ax, ay, az = s[3] - wind[0], s[4] - wind[1], s[5] - wind[2]
    bx = r00 * ax + r10 * ay + r20 * az
    by = r01 * ax + r11 * ay + r21 * az
    bz = r02 * ax + r12 * ay + r22 * az
    fx = fy = fz = 0.0
    mx = my = mz = 0.0
    for i in range(4):
        hx, hy, hz = hubs[i, 0], hubs[i, 1], hubs[i, 2]
        lx = bx + (q * hz - r * hy)
        ly = by + (r * hx - p * hz)
        lz = bz + (p * hy - q * hx)
        wi = w[i]
        gx = -wi * k_d * lx
        gy = -wi * k_d * ly
        gz = -wi * k_z * lz + k_eta * wi * wi
        fx += gx
        fy += gy
        fz += gz
        mx += hy * gz - hz * gy
        my += hz * gx - hx * gz
        mz += hx * gy - hy * gx + spins[i] * k_m * wi * wi
        out_w[i] = (cmd[i] - wi) / tau_m
    speed = np.sqrt(bx * bx + by * by + bz * bz)
    fx -= speed * c_d[0] * bx
    fy -= speed * c_d[1] * by
    fz -= speed * c_d[2] * bz
    out[0] = s[3]
    out[1] = s[4]
    out[2] = s[5]
    out[3] = (r00 * fx + r01 * fy + r02 * fz) / mass
    out[4] = (r10 * fx + r11 * fy + r12 * fz) / mass
    out[5] = (r20 * fx + r21 * fy + r22 * fz) / mass - gravity
    out[6] = 0.5 * (qw * p + qy * r - qz * q)
    out[7] = 0.5 * (qw * q + qz * p - qx * r)
    out[8] = 0.5 * (qw * r + qx * q - qy * p)
    out[9] = 0.5 * (-qx * p - qy * q - qz * r)
    jx = inertia[0, 0] * p + inertia[0, 1] * q + inertia[0, 2] * r
    jy = inertia[1, 0] * p + inertia[1, 1] * q + inertia[1, 2] * r
    jz = inertia[2, 0] * p + inertia[2, 1] * q + inertia[2, 2] * r
    ex = mx - (q * jz - r * jy)
    ey = my - (r * jx - p * jz)
    ez = mz - (p * jy - q * jx)
    out[10] = inverse[0, 0] * ex + inverse[0, 1] * ey + inverse[0, 2] * ez
    out[11] = inverse[1, 0] * ex + inverse[1, 1] * ey + inverse[1, 2] * ez
    out[12] = inverse[2, 0] * ex + inverse[2, 1] * ey + inverse[2, 2] * ez


SCRATCH = 5 * 13 + 5 * 4
"""floats of one vehicle's RK4 stages: four derivatives and a trial state, of the body and rotors"""


@njit(cache=True, fastmath=False, error_model='numpy')
def _advance(s, w, cmd, air, dt, substeps, ground, mass, gravity, inertia, inverse, hubs, spins,
             k_eta, k_m, tau_m, k_d, k_z, c_d, scratch):
    """``substeps`` RK4 steps of one vehicle, in place on its state ``s`` (13,) and rotor
    speeds ``w`` (4,); ``scratch`` (SCRATCH,) holds the stages. Returns the largest downward
    speed [m/s] the ground took from it (0 without contact)."""
    hit = 0.0
    k1, k2, k3, k4, tmp = scratch[0:13], scratch[13:26], scratch[26:39], scratch[39:52], scratch[52:65]
    m1, m2, m3, m4, tmp_w = scratch[65:69], scratch[69:73], scratch[73:77], scratch[77:81], scratch[81:85]
    for _ in range(substeps):
        _derivative(s, w, cmd, air, mass, gravity, inertia, inverse, hubs, spins,
                    k_eta, k_m, tau_m, k_d, k_z, c_d, k1, m1)
        for j in range(13):
            tmp[j] = s[j] + 0.5 * dt * k1[j]
        for j in range(4):
            tmp_w[j] = w[j] + 0.5 * dt * m1[j]
        _derivative(tmp, tmp_w, cmd, air, mass, gravity, inertia, inverse, hubs, spins,
                    k_eta, k_m, tau_m, k_d, k_z, c_d, k2, m2)
        for j in range(13):
            tmp[j] = s[j] + 0.5 * dt * k2[j]
        for j in range(4):
            tmp_w[j] = w[j] + 0.5 * dt * m2[j]
        _derivative(tmp, tmp_w, cmd, air, mass, gravity, inertia, inverse, hubs, spins,
                    k_eta, k_m, tau_m, k_d, k_z, c_d, k3, m3)
        for j in range(13):
            tmp[j] = s[j] + dt * k3[j]
        for j in range(4):
            tmp_w[j] = w[j] + dt * m3[j]
        _derivative(tmp, tmp_w, cmd, air, mass, gravity, inertia, inverse, hubs, spins,
                    k_eta, k_m, tau_m, k_d, k_z, c_d, k4, m4)
        for j in range(13):
            s[j] = s[j] + (dt / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        for j in range(4):
            w[j] = w[j] + (dt / 6.0) * (m1[j] + 2.0 * m2[j] + 2.0 * m3[j] + m4[j])
        norm = np.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
        for j in range(6, 10):
            s[j] = s[j] / norm
        if s[2] < ground:
            s[2] = ground
            hit = max(hit, -s[5])
            s[5] = max(s[5], 0.0)
    return hit


@njit(cache=True, fastmath=False, error_model='numpy')
def rk4_steps(states, speeds, commands, dt, substeps, wind, ground, impact, mass, gravity, inertia,
              inverse, hubs, spins, k_eta, k_m, tau_m, k_d, k_z, c_d):
    """Advance states (N, 13) and rotor speeds (N, 4) by ``substeps`` RK4 steps of ``dt``
    [s] under rotor speed commands (N, 4); returns new arrays. ``ground`` [m] as in
    :func:`dynamics.ground_contact` (-inf: none); ``impact`` (N,) [m/s] is set to the largest
    downward speed the ground took from each vehicle."""
    out = states.copy()
    out_w = speeds.copy()
    scratch = np.empty(SCRATCH)
    for i in range(states.shape[0]):
        impact[i] = _advance(out[i], out_w[i], commands[i], wind[i], dt, substeps, ground, mass, gravity,
                             inertia, inverse, hubs, spins, k_eta, k_m, tau_m, k_d, k_z, c_d, scratch)
    return out, out_w


@njit(cache=True, fastmath=False, error_model='numpy', parallel=True)
def rk4_steps_parallel(states, speeds, commands, dt, substeps, wind, ground, impact, mass, gravity,
                       inertia, inverse, hubs, spins, k_eta, k_m, tau_m, k_d, k_z, c_d):
    """:func:`rk4_steps` with the vehicles shared out over the cores: each vehicle's steps
    are the same operations in the same order, so the results are the same bits."""
    out = states.copy()
    out_w = speeds.copy()
    scratch = np.empty((states.shape[0], SCRATCH))
    for i in prange(states.shape[0]):
        impact[i] = _advance(out[i], out_w[i], commands[i], wind[i], dt, substeps, ground, mass, gravity,
                             inertia, inverse, hubs, spins, k_eta, k_m, tau_m, k_d, k_z, c_d, scratch[i])
    return out, out_w
