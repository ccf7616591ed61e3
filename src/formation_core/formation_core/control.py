"""Control laws of the paper, vectorised over agents (shapes lead with N).

Per agent i (errata 1-3 applied):

* altitude (20):     ``F = (m g - a1 ż - a2 (z - z^d)) / (cos φ cos θ)``, clipped to [0, F_max]
* horizontal chain:  near hover ``p̈_h = g β`` with the world tilt ``β = R2(ψ) α``,
  ``α = (s_θ θ, s_φ φ)`` and the signs ``s_θ, s_φ`` of :mod:`formation_core.conventions`.
  The four-integrator consensus (29)-(47) with formation offsets (59)-(65) uses the
  scalar (errata 2) consensus variable per horizontal axis

      ``w_i = p⁽³⁾ + 3λ p̈ + 3λ² ṗ + λ³ (p - d_i) = (d/dt + λ)³ (p - d_i)``

  with ``p̈ = g β`` and ``p⁽³⁾ = g β̇`` from the small-angle chain, and

      ``ū_i = -Σ_j a_ij (w_i - w_j) + b_i u_CM``              (40), (64), (76)
      ``p⁽⁴⁾_des = ū_i - 3λ p⁽³⁾ - 3λ² p̈ - λ³ ṗ``              (47), (65)

  so that ``ẇ_i = ū_i`` and the closed loop is first-order consensus on w.
  ``β̈_des = p⁽⁴⁾_des / g`` is turned into roll and pitch accelerations exactly,
  including the yaw-rotation terms.
* yaw consensus (57): ``ψ̈ = -Σ_j a_ij [(ψ_i - ψ_j) + (ψ̇_i - ψ̇_j)] - λ_ψ ψ̇_i``
* feedback linearisation (11), corrected order (errata 1):
  ``M = ω × J ω + J H⁻¹ (τ̃ - Ḣ ω)`` gives ``Φ̈ = τ̃`` exactly.
* the centroid term (77) and the other tracking laws: :mod:`formation_core.tracking`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from formation_core import control_kernels
from formation_core.conventions import PITCH_TO_X_SIGN, ROLL_TO_Y_SIGN
from formation_core.dynamics import ANGULAR_VELOCITY, POSITION, QUATERNION, VELOCITY, VehicleParams
from formation_core.errors import Requirements
from formation_core.rotation import (
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    euler_rate_matrix_inverse,
    quat_to_euler,
    wrap_angle,
)


@dataclass(frozen=True)
class ControlGains:
    """Gains of the control laws (units in brackets)."""

    lam: float
    """λ of (30)-(47): triple pole of each agent's chain [1/s]."""
    altitude_a1: float
    """a1 of (20) [N·s/m]."""
    altitude_a2: float
    """a2 of (20) [N/m]."""
    yaw_damping: float
    """λ of (57) [1/s]."""
    centroid_k: float
    """k of (77) [1/s]."""
    centroid_saturation: float
    """Bound of sat(·) in (77), per axis [m/s³] (units of w)."""
    observer_time: float = 0.0
    """Time constant of each agent's disturbance observer [s]; 0: off (the paper's law).
    See :func:`observe_disturbance`."""
    drag: float = 0.0
    """``c`` [1/s] of the horizontal chain with linear drag, ``p̈_h = g β - c ṗ_h``; 0: the
    paper's chain. See :func:`drag_compensated`."""

    def __post_init__(self) -> None:
        check = Requirements()
        check(self.lam > 0.0, 'lambda', f'must be > 0 (got {self.lam:g})')
        # A node holds only its own gains; the others are 0 there.
        for key in ('altitude_a1', 'altitude_a2', 'yaw_damping', 'centroid_k',
                    'centroid_saturation', 'observer_time', 'drag'):
            value = getattr(self, key)
            check(value >= 0.0, key, f'must be >= 0 (got {value:g})')
        check.done()


GAIN_DEFAULTS = ControlGains(lam=1.0, altitude_a1=0.12, altitude_a2=0.12, yaw_damping=1.0,
                             centroid_k=1.0, centroid_saturation=1.0)
"""The one set of gain defaults: what a scenario may leave out (the yaw damping: λ; the
centroid term's k and saturation: 1 and 1; the observer off; the drag: the model's) and
what a node started without a parameters file flies (λ, a1 and a2, which a scenario must
give, are the paper scenario's)."""


@dataclass(frozen=True)
class ConsensusVariables:
    """What an agent shares with its neighbours, for N agents.

    ``w (N, 2)`` [m/s³] per horizontal axis, ``yaw (N,)`` [rad], ``yaw_rate (N,)`` [rad/s].
    """

    w: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray


@dataclass(frozen=True)
class AttitudeState:
    """Euler angles, their rates and the horizontal tilt chain of N vehicles."""

    euler: np.ndarray
    """(N, 3) ZYX (φ, θ, ψ) [rad]"""
    euler_rate: np.ndarray
    """(N, 3) [rad/s]"""
    tilt: np.ndarray
    """(N, 2) world tilt β [rad]: near hover p̈_h = g β"""
    tilt_rate: np.ndarray
    """(N, 2) β̇ [rad/s]"""
    body_tilt: np.ndarray
    """(N, 2) α = (s_θ θ, s_φ φ) [rad]"""
    body_tilt_rate: np.ndarray
    """(N, 2) α̇ [rad/s]"""


_SIGNS = np.array([PITCH_TO_X_SIGN, ROLL_TO_Y_SIGN])
_S = np.array([[0.0, -1.0], [1.0, 0.0]])


def _yaw_rotation(yaw: np.ndarray) -> np.ndarray:
    """``R2(ψ)`` (N, 2, 2)."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty(yaw.shape + (2, 2))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    return out


KERNELS = ('auto', 'light', 'numpy', 'loops', 'compiled')
"""How :func:`attitude_state`, :func:`consensus_variables`, :func:`disagreement` and
:func:`commands` evaluate the law (same equations):
``numpy`` vectorised (the reference); ``loops`` plain Python per vehicle
(:mod:`formation_core.control_kernels`); ``compiled`` those loops under numba
(:mod:`formation_core.fast_control`); ``light`` loops up to ``FEW_ROWS`` vehicles, numpy
above, never importing numba (the nodes: an agent evaluates its own row and its
neighbours'); ``auto`` loops up to ``FEW_ROWS``, compiled above (numpy without numba)."""

FEW_ROWS = 8
"""Up to this many vehicles the plain loops beat numpy's fixed per-call cost."""


@lru_cache(maxsize=1)
def _compiled():
    """:mod:`formation_core.fast_control`, imported on first use (numba costs a process
    ~0.3 s and ~90 MB), or None without numba."""
    try:
        from formation_core import fast_control
    except ImportError:
        return None
    return fast_control


def kernel_backend(n: int, kernels: str):
    """The kernel module for ``n`` vehicles under ``kernels``, or None for numpy."""
    if kernels == 'numpy':
        return None
    if kernels == 'loops' or (kernels in ('auto', 'light') and n <= FEW_ROWS):
        return control_kernels
    if kernels in ('auto', 'compiled'):
        return _compiled()
    if kernels == 'light':
        return None
    raise ValueError(f'kernels: must be one of {", ".join(KERNELS)} (got {kernels!r})')


def attitude_state(states: np.ndarray, kernels: str = 'auto') -> AttitudeState:
    """Attitude quantities of states ``(N, 13)``; ``kernels``: see :data:`KERNELS`."""
    backend = kernel_backend(len(states), kernels)
    if backend is not None:
        euler, euler_rate = backend.attitude(np.ascontiguousarray(states, dtype=float))
        return AttitudeState(euler, euler_rate, *backend.tilt_chain(
            euler, euler_rate, float(_SIGNS[0]), float(_SIGNS[1])))
    euler = quat_to_euler(states[:, QUATERNION])
    euler_rate = np.einsum('nij,nj->ni', euler_rate_matrix(euler), states[:, ANGULAR_VELOCITY])
    body_tilt = _SIGNS * euler[:, [1, 0]]
    body_tilt_rate = _SIGNS * euler_rate[:, [1, 0]]
    rot = _yaw_rotation(euler[:, 2])
    tilt = np.einsum('nij,nj->ni', rot, body_tilt)
    spin = euler_rate[:, 2:3] * np.einsum('nij,jk,nk->ni', rot, _S, body_tilt)
    tilt_rate = spin + np.einsum('nij,nj->ni', rot, body_tilt_rate)
    return AttitudeState(euler, euler_rate, tilt, tilt_rate, body_tilt, body_tilt_rate)


def drag_compensated(att: AttitudeState, velocity: np.ndarray, drag: float,
                     gravity: float) -> AttitudeState:
    """The chain's tilt where the vehicle's drag decelerates it: ``att`` with β, β̇ replaced
    by ``β_c = β - (c/g) ṗ`` and ``β̇_c = β̇ - c β + (c²/g) ṗ`` (``velocity (N, 2)`` [m/s] ṗ_h,
    ``drag`` c [1/s]).

    With ``p̈ = g β - c ṗ`` (a rotorcraft's rotor drag near hover: every rotor's hub drag is
    ``-k_d ω v``, :func:`formation_core.rotors.hover_drag_rate`), ``p̈ = g β_c`` and
    ``p⁽³⁾ = g β̇_c`` exactly, so :func:`consensus_variables` and :func:`commands` evaluated on
    ``β_c`` are the paper's chain again, given one more term: ``p⁽⁴⁾ = g β̈ - c p⁽³⁾`` asks for
    ``β̈ = p⁽⁴⁾_des / g + c β̇_c``, i.e. a commanded ``ū`` larger by ``g c β̇_c``
    (:func:`drag_input`). The body tilt α, α̇ that the torques act on is left as it is.
    """
    tilt = att.tilt - (drag / gravity) * velocity
    tilt_rate = att.tilt_rate - drag * att.tilt + (drag ** 2 / gravity) * velocity
    return AttitudeState(att.euler, att.euler_rate, tilt, tilt_rate, att.body_tilt, att.body_tilt_rate)


def drag_input(att: AttitudeState, drag: float, gravity: float) -> np.ndarray:
    """``g c β̇_c`` (N, 2) [m/s⁴]: what :func:`commands` adds to ``ū`` on a :func:`drag_compensated`
    chain so that its closed loop is ``ẇ = ū`` again."""
    return (gravity * drag) * att.tilt_rate


def fixed_offset_chain(offsets: np.ndarray, lam: float) -> np.ndarray:
    """``(d/dt + λ)³ d_i = λ³ d_i`` of a fixed shape ``offsets (N, 2)`` [m]; (N, 2) [m/s³]."""
    return lam ** 3 * np.asarray(offsets, dtype=float)


def consensus_variables(states: np.ndarray, offset_chain: np.ndarray, lam: float,
                        gravity: float, attitude: AttitudeState | None = None,
                        kernels: str = 'auto') -> ConsensusVariables:
    """``w_i = (d/dt + λ)³ (p_i - d_i)`` per horizontal axis, yaw and yaw rate.

    ``states (N, 13)``; ``offset_chain (N, 2)`` is ``(d/dt + λ)³ d_i`` [m/s³]
    (:func:`fixed_offset_chain` for a fixed shape, ``OffsetSchedule.chain`` while it changes).
    ``kernels``: see :data:`KERNELS`.
    """
    att = attitude_state(states, kernels) if attitude is None else attitude
    backend = kernel_backend(len(states), kernels)
    if backend is not None:
        w = backend.consensus_w(np.ascontiguousarray(states, dtype=float), att.tilt, att.tilt_rate,
                                np.ascontiguousarray(offset_chain, dtype=float), float(gravity),
                                3.0 * lam * gravity, 3.0 * lam ** 2, lam ** 3)
    else:
        pos = states[:, POSITION][:, :2]
        vel = states[:, VELOCITY][:, :2]
        w = (gravity * att.tilt_rate + 3.0 * lam * gravity * att.tilt
             + 3.0 * lam ** 2 * vel + lam ** 3 * pos - offset_chain)
    return ConsensusVariables(w=w, yaw=att.euler[:, 2].copy(), yaw_rate=att.euler_rate[:, 2].copy())


def disagreement(own: ConsensusVariables, neighbours: ConsensusVariables,
                 senders: np.ndarray, receivers: np.ndarray, weights: np.ndarray,
                 n_agents: int, kernels: str = 'auto') -> tuple[np.ndarray, np.ndarray]:
    """Neighbour sums of the receivers, one entry per edge.

    ``own`` holds each receiver's current variables (rows ``receivers`` index), ``neighbours``
    the variables each sender last sent (rows ``senders`` index). Returns
    ``Σ_j a_ij (w_i - w_j)`` (N, 2) and ``Σ_j a_ij [wrap(ψ_i - ψ_j) + (ψ̇_i - ψ̇_j)]`` (N,),
    each receiver's sum in the edges' order. ``kernels``: see :data:`KERNELS`, here by the
    number of edges (the loops' cost grows with them).
    """
    backend = kernel_backend(len(receivers), kernels)
    if backend is not None:
        return backend.disagreement(own.w, own.yaw, own.yaw_rate, neighbours.w, neighbours.yaw,
                                    neighbours.yaw_rate, np.asarray(senders, dtype=np.intp),
                                    np.asarray(receivers, dtype=np.intp),
                                    np.asarray(weights, dtype=float), n_agents)
    dw = weights[:, None] * (own.w[receivers] - neighbours.w[senders])
    dyaw = weights * (wrap_angle(own.yaw[receivers] - neighbours.yaw[senders])
                      + own.yaw_rate[receivers] - neighbours.yaw_rate[senders])
    w_term = np.empty((n_agents, 2))
    w_term[:, 0] = np.bincount(receivers, dw[:, 0], n_agents)
    w_term[:, 1] = np.bincount(receivers, dw[:, 1], n_agents)
    return w_term, np.bincount(receivers, dyaw, n_agents)


def commands(states: np.ndarray, u_bar: np.ndarray, offset_rate: np.ndarray | None,
             yaw_term: np.ndarray, altitude_ref: np.ndarray, gains: ControlGains,
             params: VehicleParams,
             attitude: AttitudeState | None = None,
             kernels: str = 'auto') -> tuple[np.ndarray, np.ndarray]:
    """Thrust ``(N,)`` [N] and body torques ``(N, 3)`` [N·m] of N agents.

    ``u_bar (N, 2)`` is the commanded ``ẇ_i`` [m/s⁴] (the paper's ``-Σ a_ij (w_i - w_j)
    + b_i u_CM``, or a law of :mod:`formation_core.tracking`); ``offset_rate (N, 2)`` the
    time derivative of the offset chain while the shape changes (None: fixed shape);
    ``yaw_term (N,)`` the yaw neighbour sum of :func:`disagreement`; ``altitude_ref (N,)``
    z^d [m]. Torques are clipped to ``params.max_torque``, thrust to ``[0, params.max_thrust]``.
    ``kernels``: see :data:`KERNELS`.
    """
    att = attitude_state(states, kernels) if attitude is None else attitude
    backend = kernel_backend(len(states), kernels)
    if backend is not None:
        rate = np.zeros_like(u_bar) if offset_rate is None else offset_rate
        return backend.commands(np.ascontiguousarray(states, dtype=float),
                              np.ascontiguousarray(u_bar, dtype=float),
                              np.ascontiguousarray(rate, dtype=float),
                              np.ascontiguousarray(yaw_term, dtype=float),
                              np.ascontiguousarray(altitude_ref, dtype=float), att.euler,
                              att.euler_rate, att.tilt, att.tilt_rate, att.body_tilt,
                              att.body_tilt_rate, kernel_constants(gains, params))
    lam, g = gains.lam, params.gravity
    euler, euler_rate = att.euler, att.euler_rate
    roll, pitch, yaw_rate = euler[:, 0], euler[:, 1], euler_rate[:, 2]

    z, vz = states[:, 2], states[:, 5]
    thrust = ((params.mass * g - gains.altitude_a1 * vz - gains.altitude_a2 * (z - altitude_ref))
              / (np.cos(roll) * np.cos(pitch)))
    thrust = np.clip(thrust, 0.0, params.max_thrust)

    vel = states[:, VELOCITY][:, :2]
    if offset_rate is not None:
        u_bar = u_bar + offset_rate
    snap = u_bar - 3.0 * lam * g * att.tilt_rate - 3.0 * lam ** 2 * g * att.tilt - lam ** 3 * vel
    tilt_accel = snap / g

    yaw_accel = -yaw_term - gains.yaw_damping * yaw_rate
    rot = _yaw_rotation(euler[:, 2])
    alpha, alpha_rate = att.body_tilt, att.body_tilt_rate
    # β = R α  =>  β̈ = R [α̈ + (ψ̈ S - ψ̇² I) α + 2 ψ̇ S α̇]; solve for α̈.
    body_accel = (np.einsum('nji,nj->ni', rot, tilt_accel)
                  - yaw_accel[:, None] * (alpha @ _S.T)
                  + (yaw_rate ** 2)[:, None] * alpha
                  - 2.0 * yaw_rate[:, None] * (alpha_rate @ _S.T))
    euler_accel = np.empty((len(states), 3))
    euler_accel[:, 0] = body_accel[:, 1] / _SIGNS[1]
    euler_accel[:, 1] = body_accel[:, 0] / _SIGNS[0]
    euler_accel[:, 2] = yaw_accel
    torque = linearizing_torque(states, euler, euler_rate, euler_accel, params)
    torque = np.clip(torque, -np.asarray(params.max_torque), np.asarray(params.max_torque))
    return thrust, torque


@lru_cache(maxsize=16)
def kernel_constants(gains: ControlGains, params: VehicleParams) -> np.ndarray:
    """The scalars of :func:`control_kernels.commands` (and ``command_row``), in its order."""
    return np.array((gains.lam, params.gravity, params.mass, gains.altitude_a1, gains.altitude_a2,
                     gains.yaw_damping, params.max_thrust, *params.inertia, *params.max_torque,
                     _SIGNS[0], _SIGNS[1], gains.lam ** 2, gains.lam ** 3), dtype=float)


def observe_disturbance(w: np.ndarray, w_previous: np.ndarray | None,
                        u_previous: np.ndarray | None, estimate: np.ndarray,
                        dt: float, time_constant: float) -> np.ndarray:
    """Updated estimate ``(N, 2)`` [m/s⁴] of what pushes each agent's w off its command.

    Every agent knows the ``ū`` it commanded last period and sees how its own w moved:
    ``(w_k − w_{k−1}) / T − ū_{k−1}`` is what the four-integrator model missed over that
    period (wind: ``3 λ² a`` per axis for a steady push ``a``; tilt nonlinearities;
    torque saturation). Low-passed with ``time_constant`` (sensor noise) and subtracted
    from the next command, it restores ``ẇ_i = ū_i`` and with it the consensus laws'
    guarantees. Local: only the agent's own state. Beyond the paper.
    """
    if w_previous is None or u_previous is None:
        return estimate
    raw = (w - w_previous) / dt - u_previous
    return estimate + min(1.0, dt / time_constant) * (raw - estimate)


def linearizing_torque(states: np.ndarray, euler: np.ndarray, euler_rate: np.ndarray,
                       euler_accel: np.ndarray, params: VehicleParams) -> np.ndarray:
    """Corrected (11): ``M = ω × J ω + J H⁻¹ (τ̃ - Ḣ ω)`` so that ``Φ̈ = τ̃``; (N, 3) [N·m]."""
    omega = states[:, ANGULAR_VELOCITY]
    inertia = np.asarray(params.inertia)
    h_dot = euler_rate_matrix_derivative(euler, euler_rate)
    inner = euler_accel - np.einsum('nij,nj->ni', h_dot, omega)
    return _cross(omega, omega * inertia) + inertia * np.einsum(
        'nij,nj->ni', euler_rate_matrix_inverse(euler), inner)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross costs 10x more for small N)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out
