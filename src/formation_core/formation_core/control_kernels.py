"""The per-vehicle control kernels of :mod:`formation_core.control`, as explicit loops.

Same equations as the numpy reference (:func:`control.attitude_state` and
:func:`control.commands` with ``kernels='numpy'``), written out per vehicle: each equation
is one function of plain floats for one row (``*_row``, one edge: ``edge_*``), and the
array kernels loop over rows calling them. The paper law's few-row path
(:meth:`formation_core.paper_law.PaperLaw.update`) calls the row functions straight on
Python floats, skipping the arrays; :mod:`formation_core.fast_control` compiles the same
functions with numba for large N. Tests hold the loops within 1e-12 of numpy
(consensus_w, disagreement and predict: to the bit) and the compiled equal to the loops.

``constants`` packs the scalars, in this order: λ [1/s], g [m/s²], mass [kg], a1, a2 of
(20), yaw damping [1/s], max thrust [N], inertia (3) [kg·m²], max torque (3) [N·m], the
signs s_θ, s_φ of :mod:`formation_core.conventions`, and λ² and λ³ (see
``control.kernel_constants``: Python's powers, which numba's differ from by an ulp).
"""

from __future__ import annotations

import math

import numpy as np


# -- one row, plain floats ------------------------------------------------------------------
def attitude_row(x, y, z, w, p, q, r):
    """ZYX Euler angles (φ, θ, ψ) [rad] of the unit quaternion (x, y, z, w) and their rates
    Φ̇ = H(Φ) ω [rad/s] for body rates ω = (p, q, r): six floats."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(1.0, max(-1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    sr, cr = math.sin(roll), math.cos(roll)
    tp, cp = math.tan(pitch), math.cos(pitch)
    return (roll, pitch, yaw, p + sr * tp * q + cr * tp * r, cr * q - sr * r,
            sr / cp * q + cr / cp * r)


def tilt_row(roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate, sign_theta, sign_phi):
    """World tilt β, its rate β̇, body tilt α and its rate α̇ (two floats each, eight in
    that order) from the Euler angles and rates."""
    a0, a1 = sign_theta * pitch, sign_phi * roll
    r0, r1 = sign_theta * pitch_rate, sign_phi * roll_rate
    c, s = math.cos(yaw), math.sin(yaw)
    # β̇ = ψ̇ R S α + R α̇, S = [[0, -1], [1, 0]]
    return (c * a0 - s * a1, s * a0 + c * a1,
            yaw_rate * (c * -a1 - s * a0) + (c * r0 - s * r1),
            yaw_rate * (s * -a1 + c * a0) + (s * r0 + c * r1), a0, a1, r0, r1)


def consensus_w_row(tilt, tilt_rate, velocity, position, offset_chain, g, c1, c2, c3):
    """w [m/s³] of one horizontal axis: ``g β̇ + c1 β + c2 ṗ + c3 p - (d/dt + λ)³ d``."""
    return g * tilt_rate + c1 * tilt + c2 * velocity + c3 * position - offset_chain


def command_row(z, vz, vx, vy, p, q, r, roll, pitch, yaw, roll_rate, pitch_rate, yaw_rate,
                tilt0, tilt1, tilt_rate0, tilt_rate1, body0, body1, body_rate0, body_rate1,
                u0, u1, yaw_term, altitude_ref, constants):
    """Thrust [N] and body torques (3) [N·m] of one vehicle (four floats): state values,
    attitude (:func:`attitude_row`, :func:`tilt_row`), ``ū + ḋ-chain rate`` per axis
    (u0, u1) [m/s⁴], the yaw neighbour sum and z^d [m]."""
    lam, g, mass = float(constants[0]), float(constants[1]), float(constants[2])
    a1, a2, yaw_damping = float(constants[3]), float(constants[4]), float(constants[5])
    max_thrust = float(constants[6])
    jx, jy, jz = float(constants[7]), float(constants[8]), float(constants[9])
    mx, my, mz = float(constants[10]), float(constants[11]), float(constants[12])
    sign_theta, sign_phi = float(constants[13]), float(constants[14])
    lam2, lam3 = float(constants[15]), float(constants[16])
    f = (mass * g - a1 * vz - a2 * (z - altitude_ref)) / (math.cos(roll) * math.cos(pitch))
    thrust = min(max(f, 0.0), max_thrust)

    ta0 = (u0 - 3.0 * lam * g * tilt_rate0 - 3.0 * lam2 * g * tilt0 - lam3 * vx) / g
    ta1 = (u1 - 3.0 * lam * g * tilt_rate1 - 3.0 * lam2 * g * tilt1 - lam3 * vy) / g
    yaw_accel = -yaw_term - yaw_damping * yaw_rate
    c, s = math.cos(yaw), math.sin(yaw)
    # α̈ = Rᵀ β̈ − ψ̈ S α + ψ̇² α − 2 ψ̇ S α̇, S α = (−α₁, α₀)
    b0 = (c * ta0 + s * ta1) - yaw_accel * -body1 + yaw_rate ** 2 * body0 - 2.0 * yaw_rate * -body_rate1
    b1 = (-s * ta0 + c * ta1) - yaw_accel * body0 + yaw_rate ** 2 * body1 - 2.0 * yaw_rate * body_rate0
    e0, e1, e2 = b1 / sign_phi, b0 / sign_theta, yaw_accel

    # (11), corrected: M = ω × J ω + J H⁻¹ (τ̃ − Ḣ ω)
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp, tp = math.sin(pitch), math.cos(pitch), math.tan(pitch)
    sec2 = 1.0 / (cp * cp)
    hd01 = cr * tp * roll_rate + sr * sec2 * pitch_rate
    hd02 = -sr * tp * roll_rate + cr * sec2 * pitch_rate
    hd11 = -sr * roll_rate
    hd12 = -cr * roll_rate
    hd21 = (cr * roll_rate + sr * tp * pitch_rate) / cp
    hd22 = (-sr * roll_rate + cr * tp * pitch_rate) / cp
    i0 = e0 - (hd01 * q + hd02 * r)
    i1 = e1 - (hd11 * q + hd12 * r)
    i2 = e2 - (hd21 * q + hd22 * r)
    hx, hy, hz = p * jx, q * jy, r * jz
    m0 = (q * hz - r * hy) + jx * (i0 - sp * i2)
    m1 = (r * hx - p * hz) + jy * (cr * i1 + sr * cp * i2)
    m2 = (p * hy - q * hx) + jz * (-sr * i1 + cr * cp * i2)
    return thrust, min(max(m0, -mx), mx), min(max(m1, -my), my), min(max(m2, -mz), mz)


def edge_yaw_term(own_yaw, own_yaw_rate, yaw, yaw_rate, weight):
    """``a_ij [wrap(ψ_i - ψ_j) + ψ̇_i - ψ̇_j]`` of one edge."""
    wrapped = (own_yaw - yaw + math.pi) % (2.0 * math.pi) - math.pi
    return weight * (wrapped + own_yaw_rate - yaw_rate)


def edge_predict(held, age, dt, horizon):
    """One paper-law sample ``held`` (8 values, PAPER_SHARES order) predicted over its
    ``age`` [ticks]: w (2), ψ, the rate (2) and ψ̇ (as held), six floats in that order
    (see :func:`predict`)."""
    t = min(age * dt, horizon)
    extra = max(t - dt, 0.0)
    r0, change0 = float(held[2]), float(held[4])
    r1, change1 = float(held[3]), float(held[5])
    return (float(held[0]) + t * r0 + 0.5 * (extra * extra) * change0,
            float(held[1]) + t * r1 + 0.5 * (extra * extra) * change1,
            float(held[6]) + t * float(held[7]), r0 + extra * change0, r1 + extra * change1,
            float(held[7]))


# -- arrays of rows (and numba's) --------------------------------------------------------------
def attitude(states):
    """ZYX Euler angles (N, 3) [rad] and their rates Φ̇ = H(Φ) ω (N, 3) [rad/s] of
    states (N, 13)."""
    # float(): plain Python arithmetic on numpy scalars costs several times more
    n = states.shape[0]
    euler = np.empty((n, 3))
    euler_rate = np.empty((n, 3))
    for i in range(n):
        roll, pitch, yaw, droll, dpitch, dyaw = attitude_row(
            float(states[i, 6]), float(states[i, 7]), float(states[i, 8]), float(states[i, 9]),
            float(states[i, 10]), float(states[i, 11]), float(states[i, 12]))
        euler[i, 0], euler[i, 1], euler[i, 2] = roll, pitch, yaw
        euler_rate[i, 0], euler_rate[i, 1], euler_rate[i, 2] = droll, dpitch, dyaw
    return euler, euler_rate


def tilt_chain(euler, euler_rate, sign_theta, sign_phi):
    """World tilt β, β̇ and body tilt α, α̇ (each (N, 2)) from Euler angles and rates."""
    n = euler.shape[0]
    tilt = np.empty((n, 2))
    tilt_rate = np.empty((n, 2))
    body = np.empty((n, 2))
    body_rate = np.empty((n, 2))
    for i in range(n):
        t0, t1, tr0, tr1, b0, b1, br0, br1 = tilt_row(
            float(euler[i, 0]), float(euler[i, 1]), float(euler[i, 2]), float(euler_rate[i, 0]),
            float(euler_rate[i, 1]), float(euler_rate[i, 2]), sign_theta, sign_phi)
        tilt[i, 0], tilt[i, 1], tilt_rate[i, 0], tilt_rate[i, 1] = t0, t1, tr0, tr1
        body[i, 0], body[i, 1], body_rate[i, 0], body_rate[i, 1] = b0, b1, br0, br1
    return tilt, tilt_rate, body, body_rate


def commands(states, u_bar, offset_rate, yaw_term, altitude_ref, euler, euler_rate, tilt,
             tilt_rate, body, body_rate, constants):
    """Thrust (N,) [N] and body torque (N, 3) [N·m]; the arguments of
    :func:`control.commands`, ``offset_rate`` zeros for a fixed shape."""
    n = states.shape[0]
    thrust = np.empty(n)
    torque = np.empty((n, 3))
    for i in range(n):
        f, m0, m1, m2 = command_row(
            float(states[i, 2]), float(states[i, 5]), float(states[i, 3]), float(states[i, 4]),
            float(states[i, 10]), float(states[i, 11]), float(states[i, 12]),
            float(euler[i, 0]), float(euler[i, 1]), float(euler[i, 2]),
            float(euler_rate[i, 0]), float(euler_rate[i, 1]), float(euler_rate[i, 2]),
            float(tilt[i, 0]), float(tilt[i, 1]), float(tilt_rate[i, 0]), float(tilt_rate[i, 1]),
            float(body[i, 0]), float(body[i, 1]), float(body_rate[i, 0]), float(body_rate[i, 1]),
            float(u_bar[i, 0]) + float(offset_rate[i, 0]), float(u_bar[i, 1]) + float(offset_rate[i, 1]),
            float(yaw_term[i]), float(altitude_ref[i]), constants)
        thrust[i], torque[i, 0], torque[i, 1], torque[i, 2] = f, m0, m1, m2
    return thrust, torque


def consensus_w(states, tilt, tilt_rate, offset_chain, g, c1, c2, c3):
    """w (N, 2) [m/s³] of :func:`control.consensus_variables`: ``g β̇ + c1 β + c2 ṗ + c3 p
    - (d/dt + λ)³ d`` with ``c1 = 3λg``, ``c2 = 3λ²``, ``c3 = λ³`` computed by the caller
    (numba's powers round differently from Python's), in the numpy reference's order."""
    n = states.shape[0]
    w = np.empty((n, 2))
    for i in range(n):
        for axis in range(2):
            w[i, axis] = consensus_w_row(float(tilt[i, axis]), float(tilt_rate[i, axis]),
                                         float(states[i, 3 + axis]), float(states[i, axis]),
                                         float(offset_chain[i, axis]), g, c1, c2, c3)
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
        yaw_term[i] += edge_yaw_term(float(own_yaw[i]), float(own_yaw_rate[i]), float(yaw[j]),
                                     float(yaw_rate[j]), a)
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
        w[k, 0], w[k, 1], yaw[k], rate[k, 0], rate[k, 1], _ = edge_predict(held[k], float(age[k]), dt,
                                                                            horizon)
    return w, yaw, rate
