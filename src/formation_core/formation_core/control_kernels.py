"""The per-vehicle control kernels of :mod:`formation_core.control`, as explicit loops.

Same equations as the numpy reference (:func:`control.attitude_state` and
:func:`control.commands` with ``kernels='numpy'``), written out per vehicle. For the two or
three rows an agent evaluates, numpy's per-call overhead was ~110 µs of its ~150 µs
tick; these loops take ~30 µs as plain Python, and :mod:`formation_core.fast_control`
compiles the same functions with numba for large N. Tests hold the loops within 1e-12 of
numpy (consensus_w, disagreement and predict: to the bit) and the compiled equal to the loops.

``constants`` packs the scalars, in this order: λ [1/s], g [m/s²], mass [kg], a1, a2 of
(20), yaw damping [1/s], max thrust [N], inertia (3) [kg·m²], max torque (3) [N·m], the
signs s_θ, s_φ of :mod:`formation_core.conventions`, and λ² and λ³ (see
``control._constants``: Python's powers, which numba's differ from by an ulp).
"""

from __future__ import annotations

import math

import numpy as np


def attitude(states):
    """ZYX Euler angles (N, 3) [rad] and their rates Φ̇ = H(Φ) ω (N, 3) [rad/s] of
    states (N, 13)."""
    # float(): plain Python arithmetic on numpy scalars costs several times more
    n = states.shape[0]
    euler = np.empty((n, 3))
    euler_rate = np.empty((n, 3))
    for i in range(n):
        x, y, z, w = float(states[i, 6]), float(states[i, 7]), float(states[i, 8]), float(states[i, 9])
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x))))
        euler[i, 0] = roll
        euler[i, 1] = pitch
        euler[i, 2] = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        sr, cr = math.sin(roll), math.cos(roll)
        tp, cp = math.tan(pitch), math.cos(pitch)
        p, q, r = float(states[i, 10]), float(states[i, 11]), float(states[i, 12])
        euler_rate[i, 0] = p + sr * tp * q + cr * tp * r
        euler_rate[i, 1] = cr * q - sr * r
        euler_rate[i, 2] = sr / cp * q + cr / cp * r
    return euler, euler_rate


def tilt_chain(euler, euler_rate, sign_theta, sign_phi):
    """World tilt β, β̇ and body tilt α, α̇ (each (N, 2)) from Euler angles and rates."""
    n = euler.shape[0]
    tilt = np.empty((n, 2))
    tilt_rate = np.empty((n, 2))
    body = np.empty((n, 2))
    body_rate = np.empty((n, 2))
    for i in range(n):
        a0, a1 = sign_theta * float(euler[i, 1]), sign_phi * float(euler[i, 0])
        r0, r1 = sign_theta * float(euler_rate[i, 1]), sign_phi * float(euler_rate[i, 0])
        yaw, yaw_rate = float(euler[i, 2]), float(euler_rate[i, 2])
        body[i, 0], body[i, 1], body_rate[i, 0], body_rate[i, 1] = a0, a1, r0, r1
        c, s = math.cos(yaw), math.sin(yaw)
        tilt[i, 0] = c * a0 - s * a1
        tilt[i, 1] = s * a0 + c * a1
        # β̇ = ψ̇ R S α + R α̇, S = [[0, -1], [1, 0]]
        tilt_rate[i, 0] = yaw_rate * (c * -a1 - s * a0) + (c * r0 - s * r1)
        tilt_rate[i, 1] = yaw_rate * (s * -a1 + c * a0) + (s * r0 + c * r1)
    return tilt, tilt_rate, body, body_rate


def commands(states, u_bar, offset_rate, yaw_term, altitude_ref, euler, euler_rate, tilt,
             tilt_rate, body, body_rate, constants):
    """Thrust (N,) [N] and body torque (N, 3) [N·m]; the arguments of
    :func:`control.commands`, ``offset_rate`` zeros for a fixed shape."""
    lam, g, mass = float(constants[0]), float(constants[1]), float(constants[2])
    a1, a2, yaw_damping = float(constants[3]), float(constants[4]), float(constants[5])
    max_thrust = float(constants[6])
    jx, jy, jz = float(constants[7]), float(constants[8]), float(constants[9])
    mx, my, mz = float(constants[10]), float(constants[11]), float(constants[12])
    sign_theta, sign_phi = float(constants[13]), float(constants[14])
    lam2, lam3 = float(constants[15]), float(constants[16])
    n = states.shape[0]
    thrust = np.empty(n)
    torque = np.empty((n, 3))
    for i in range(n):
        roll, pitch, yaw = float(euler[i, 0]), float(euler[i, 1]), float(euler[i, 2])
        droll, dpitch = float(euler_rate[i, 0]), float(euler_rate[i, 1])
        yaw_rate = float(euler_rate[i, 2])
        f = ((mass * g - a1 * float(states[i, 5]) - a2 * (float(states[i, 2]) - float(altitude_ref[i])))
             / (math.cos(roll) * math.cos(pitch)))
        thrust[i] = min(max(f, 0.0), max_thrust)

        ta0 = (float(u_bar[i, 0]) + float(offset_rate[i, 0]) - 3.0 * lam * g * float(tilt_rate[i, 0])
               - 3.0 * lam2 * g * float(tilt[i, 0]) - lam3 * float(states[i, 3])) / g
        ta1 = (float(u_bar[i, 1]) + float(offset_rate[i, 1]) - 3.0 * lam * g * float(tilt_rate[i, 1])
               - 3.0 * lam2 * g * float(tilt[i, 1]) - lam3 * float(states[i, 4])) / g
        yaw_accel = -float(yaw_term[i]) - yaw_damping * yaw_rate
        c, s = math.cos(yaw), math.sin(yaw)
        al0, al1 = float(body[i, 0]), float(body[i, 1])
        ar0, ar1 = float(body_rate[i, 0]), float(body_rate[i, 1])
        # α̈ = Rᵀ β̈ − ψ̈ S α + ψ̇² α − 2 ψ̇ S α̇, S α = (−α₁, α₀)
        b0 = (c * ta0 + s * ta1) - yaw_accel * -al1 + yaw_rate ** 2 * al0 - 2.0 * yaw_rate * -ar1
        b1 = (-s * ta0 + c * ta1) - yaw_accel * al0 + yaw_rate ** 2 * al1 - 2.0 * yaw_rate * ar0
        e0, e1, e2 = b1 / sign_phi, b0 / sign_theta, yaw_accel

        # (11), corrected: M = ω × J ω + J H⁻¹ (τ̃ − Ḣ ω)
        p, q, r = float(states[i, 10]), float(states[i, 11]), float(states[i, 12])
        sr, cr = math.sin(roll), math.cos(roll)
        sp, cp, tp = math.sin(pitch), math.cos(pitch), math.tan(pitch)
        sec2 = 1.0 / (cp * cp)
        hd01 = cr * tp * droll + sr * sec2 * dpitch
        hd02 = -sr * tp * droll + cr * sec2 * dpitch
        hd11 = -sr * droll
        hd12 = -cr * droll
        hd21 = (cr * droll + sr * tp * dpitch) / cp
        hd22 = (-sr * droll + cr * tp * dpitch) / cp
        i0 = e0 - (hd01 * q + hd02 * r)
        i1 = e1 - (hd11 * q + hd12 * r)
        i2 = e2 - (hd21 * q + hd22 * r)
        hx, hy, hz = p * jx, q * jy, r * jz
        m0 = (q * hz - r * hy) + jx * (i0 - sp * i2)
        m1 = (r * hx - p * hz) + jy * (cr * i1 + sr * cp * i2)
        m2 = (p * hy - q * hx) + jz * (-sr * i1 + cr * cp * i2)
        torque[i, 0] = min(max(m0, -mx), mx)
        torque[i, 1] = min(max(m1, -my), my)
        torque[i, 2] = min(max(m2, -mz), mz)
    return thrust, torque


def consensus_w(states, tilt, tilt_rate, offset_chain, g, c1, c2, c3):
    """w (N, 2) [m/s³] of :func:`control.consensus_variables`: ``g β̇ + c1 β + c2 ṗ + c3 p
    - (d/dt + λ)³ d`` with ``c1 = 3λg``, ``c2 = 3λ²``, ``c3 = λ³`` computed by the caller
    (numba's powers round differently from Python's), in the numpy reference's order."""
    n = states.shape[0]
    w = np.empty((n, 2))
    for i in range(n):
        for axis in range(2):
            w[i, axis] = (g * float(tilt_rate[i, axis]) + c1 * float(tilt[i, axis])
                          + c2 * float(states[i, 3 + axis]) + c3 * float(states[i, axis])
                          - float(offset_chain[i, axis]))
    return w


def disagreement(own_w, own_yaw, own_yaw_rate, w, yaw, yaw_rate, senders, receivers, weights, n):
    """``Σ_j a_ij (w_i - w_j)`` (n, 2) and ``Σ_j a_ij [wrap(ψ_i - ψ_j) + ψ̇_i - ψ̇_j]`` (n,) of
    :func:`control.disagreement`, summed edge by edge in the edges' order."""
    w_term = np.zeros((n, 2))
    yaw_term = np.zeros(n)
    for e in range(receivers.shape[0]):
        i, j, a = int(receivers[e]), int(senders[e]), float(weights[e])
        w_term[i, 0] += a * (float(own_w[i, 0]) - float(w[j, 0]))
        w_term[i, 1] += a * (float(own_w[i, 1]) - float(w[j, 1]))
        wrapped = (float(own_yaw[i]) - float(yaw[j]) + math.pi) % (2.0 * math.pi) - math.pi
        yaw_term[i] += a * (wrapped + float(own_yaw_rate[i]) - float(yaw_rate[j]))
    return w_term, yaw_term


def predict(held, age, dt, horizon):
    """The paper law's neighbour samples ``held (E, 8)`` (PAPER_SHARES order) predicted over
    their ``age (E,)`` [ticks]: w (E, 2), ψ (E,), and the rate (E, 2) extrapolated over
    the age beyond one period, as :func:`formation_core.paper_law.predict_numpy`."""
    e = held.shape[0]
    w = np.empty((e, 2))
    rate = np.empty((e, 2))
    yaw = np.empty(e)
    for k in range(e):
        t = min(float(age[k]) * dt, horizon)
        extra = max(t - dt, 0.0)
        for axis in range(2):
            r, change = float(held[k, 2 + axis]), float(held[k, 4 + axis])
            rate[k, axis] = r + extra * change
            w[k, axis] = float(held[k, axis]) + t * r + 0.5 * (extra * extra) * change
        yaw[k] = float(held[k, 6]) + t * float(held[k, 7])
    return w, yaw, rate
