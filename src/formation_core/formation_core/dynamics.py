"""Nonlinear 6-DOF rigid-body quadrotor dynamics, eqs. (4)-(19), vectorised over N vehicles.

State of one vehicle, a row of 13 floats (:data:`STATE_SIZE`)::

    [0:3]   p   position of the centre of mass, world ENU [m]
    [3:6]   v   velocity, world ENU [m/s]
    [6:10]  q   attitude quaternion body→world, order (x, y, z, w)
    [10:13] ω   angular velocity, body FLU [rad/s]

Input of one vehicle: collective thrust ``F`` [N] along body +z and body torques
``M = (ℓ, m, n)`` [N·m]. Newton-Euler::

    ṗ = v
    v̇ = (F/m) R(q) e_z - g e_z + f_ext/m              (15), ENU form of (17)-(19)
    q̇ = ½ q ⊗ (ω, 0)                                  (4)-(5), singularity-free
    ω̇ = J⁻¹ (M - ω × J ω)                             (6)

Attitude is integrated as a quaternion (not as the paper's Euler angles) so tumbling
motions have no gimbal lock; the quaternion is re-normalised after each step.
Integration is classic fixed-step RK4 with the input held constant over the step.

Ground (:func:`ground_contact`, optional): a plane ``z = ground`` [m] the vehicles cannot
pass. A step that would end below it ends on it with no downward velocity (a perfectly
inelastic normal contact, no bounce), so a vehicle on the ground stays there until its
thrust lifts it. The contact is frictionless: horizontal motion and attitude follow the
rigid body. A quadrotor standing on the ground at hover thrust carries no normal load,
so Coulomb friction would vanish there too; and the paper's initial conditions, which
put moving vehicles at z = 0 (uav3 starts at -0.5 m/s vertically), keep their
horizontal velocities as published.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_core.conventions import GRAVITY
from formation_core.errors import Requirements
from formation_core.rotation import quat_body_z, quat_derivative

STATE_SIZE = 13
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
QUATERNION = slice(6, 10)
ANGULAR_VELOCITY = slice(10, 13)
HORIZONTAL_POSITION = slice(0, 2)
"""x, y of POSITION"""


RIGID_BODY = 'rigid_body'
"""The paper's idealised vehicle: collective thrust and body torques act at once, bounded
only by ``max_thrust`` and ``max_torque`` (this module)."""
ROTORS = 'rotors'
"""Four rotors whose speeds lag their commands and saturate, with rotor and body drag
(:mod:`formation_core.rotors`)."""
MODELS = (RIGID_BODY, ROTORS)
ROTOR_FIELDS = ('inertia_products', 'arm_length', 'rotor_directions', 'k_eta', 'k_m', 'tau_m',
                'rotor_speed_min', 'rotor_speed_max', 'k_d', 'k_z', 'c_d')
"""The fields only the rotor model uses."""


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one quadrotor, and the model that flies them (``model``).

    Defaults are the paper's idealised vehicle (``preset: paper``) with the mass and
    principal inertia of a Crazyflie 2.0 nano quadrotor (a "mini rotorcraft" as in the
    paper, which gives none): 0.030 kg and (1.43e-5, 1.43e-5, 2.89e-5) kg·m², from
    B. Landry, "Planning and control for quadrotor flight through cluttered environments",
    MIT thesis 2015 (RotorPy's ``crazyflie_params.py`` has the same); maximum thrust
    4 · k_η · ω_max² = 4 · 2.3e-8 · 2500² ≈ 0.575 N from the same rotor model
    (thrust-to-weight ≈ 1.95). The rotor fields' defaults are RotorPy 3.0.0's Crazyflie
    (:data:`formation_core.rotors.CRAZYFLIE`); the rigid-body model does not read them.
    """

    mass: float = 0.030
    """[kg]"""
    inertia: tuple[float, float, float] = (1.43e-5, 1.43e-5, 2.89e-5)
    """Principal moments (J_x, J_y, J_z) [kg·m²]; the products vanish by symmetry (8)."""
    gravity: float = GRAVITY
    """[m/s²]"""
    max_thrust: float = 0.575
    """Upper bound of the collective thrust [N] a command may ask for; the lower bound is 0."""
    max_torque: tuple[float, float, float] = (1.0e-2, 1.0e-2, 3.0e-3)
    """Bound of |ℓ|, |m|, |n| [N·m] a command may ask for."""
    model: str = RIGID_BODY
    """:data:`RIGID_BODY` or :data:`ROTORS`"""
    inertia_products: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """(J_xy, J_xz, J_yz) [kg·m²] of the full inertia matrix (rotor model)"""
    arm_length: float = 0.043
    """[m] from the centre of mass to each rotor hub, X configuration in RotorPy's order:
    rotors 1-4 at 45°, -45°, -135°, 135° from body +x (front left, front right, rear right,
    rear left)"""
    rotor_directions: tuple[float, float, float, float] = (1.0, -1.0, 1.0, -1.0)
    """+1: the rotor's drag torque is +k_m ω² about body +z; -1: the opposite"""
    k_eta: float = 2.3e-8
    """thrust coefficient [N/(rad/s)²]: a rotor's thrust is k_η ω²"""
    k_m: float = 7.8e-10
    """drag-torque coefficient [N·m/(rad/s)²]"""
    tau_m: float = 0.072
    """motor time constant [s]: ω̇ = (ω_cmd - ω) / τ_m"""
    rotor_speed_min: float = 0.0
    """[rad/s]"""
    rotor_speed_max: float = 2500.0
    """[rad/s]"""
    k_d: float = 1.02506e-6
    """rotor drag in the rotor plane [N/(rad/s · m/s)]: H = -ω k_d v_local"""
    k_z: float = 7.553e-7
    """induced-inflow drag along the rotor axis [N/(rad/s · m/s)]"""
    c_d: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """parasitic drag of the body per body axis [N/(m/s)²]: D = -|v_air| c_d v_air"""

    @property
    def has_rotors(self) -> bool:
        """Whether the model flies rotors: their parameters apply, the vehicle reports rotor
        speeds (``/<a>/motors``) and can saturate, the controller compensates their drag.
        The one place that says which models do."""
        return self.model == ROTORS

    def __post_init__(self) -> None:
        check = Requirements()
        check(self.mass > 0.0, 'mass', f'must be > 0 (got {self.mass:g})')
        for key in ('inertia', 'max_torque'):
            values = getattr(self, key)
            check(len(values) == 3, key, f'must be 3 values (got {list(values)})')
            for i, value in enumerate(values):
                check(0.0 < value < math.inf, f'{key}[{i}]', f'must be > 0 and finite (got {value:g})')
        check(self.gravity > 0.0, 'gravity', f'must be > 0 (got {self.gravity:g})')
        check(math.isfinite(self.max_thrust), 'max_thrust', f'must be finite (got {self.max_thrust:g})')
        check(self.max_thrust > self.mass * self.gravity, 'max_thrust',
              f'must exceed the weight m g = {self.mass * self.gravity:.4g} N or the vehicle '
              f'cannot hover (got {self.max_thrust:g})')
        check(self.model in MODELS, 'model', f'must be one of {", ".join(MODELS)} (got {self.model!r})')
        if self.has_rotors:
            self._check_rotors(check)
        else:
            check(not any(self.inertia_products), 'inertia_products',
                  f'the {RIGID_BODY} model has principal axes only (got {list(self.inertia_products)}); '
                  f'products of inertia need model: {ROTORS}')
        check.done()

    def _check_rotors(self, check: Requirements) -> None:
        for key in ('arm_length', 'k_eta', 'k_m', 'tau_m', 'rotor_speed_max'):
            value = getattr(self, key)
            check(0.0 < value < math.inf, key, f'must be > 0 and finite (got {value:g})')
        for key in ('k_d', 'k_z'):
            value = getattr(self, key)
            check(0.0 <= value < math.inf, key, f'must be >= 0 and finite (got {value:g})')
        check(0.0 <= self.rotor_speed_min < self.rotor_speed_max, 'rotor_speed_min',
              f'must be >= 0 and below rotor_speed_max (got {self.rotor_speed_min:g})')
        check(len(self.rotor_directions) == 4 and all(d in (-1.0, 1.0) for d in self.rotor_directions)
              and sum(self.rotor_directions) == 0.0, 'rotor_directions',
              f'must be four of +1 / -1, two of each (got {list(self.rotor_directions)})')
        check(len(self.c_d) == 3 and all(0.0 <= c < math.inf for c in self.c_d), 'c_d',
              f'must be 3 values >= 0 (got {list(self.c_d)})')
        matrix = self.full_inertia
        check(bool(np.all(np.isfinite(matrix))) and bool(np.all(np.linalg.eigvalsh(matrix) > 0.0)),
              'inertia_products', f'with inertia {list(self.inertia)} must give a positive definite '
              f'inertia matrix (got {list(self.inertia_products)})')
        lift = 4.0 * self.k_eta * self.rotor_speed_max ** 2
        check(lift > self.mass * self.gravity, 'rotor_speed_max',
              f'4 k_eta rotor_speed_max² = {lift:.4g} N must exceed the weight '
              f'{self.mass * self.gravity:.4g} N or the vehicle cannot hover')

    @property
    def inertia_matrix(self) -> np.ndarray:
        """``J`` as a 3x3 array [kg·m²]: the principal moments (the paper's vehicle)."""
        return np.diag(self.inertia)

    @property
    def full_inertia(self) -> np.ndarray:
        """The full 3x3 inertia matrix [kg·m²], products of inertia included (rotor model)."""
        (jx, jy, jz), (jxy, jxz, jyz) = self.inertia, self.inertia_products
        return np.array([[jx, jxy, jxz], [jxy, jy, jyz], [jxz, jyz, jz]], dtype=float)

    @property
    def hover_thrust(self) -> float:
        """``m g`` [N]."""
        return self.mass * self.gravity


@dataclass(frozen=True)
class Wrench:
    """Inputs of N vehicles: thrust ``(N,)`` [N], torque ``(N, 3)`` [N·m] (body FLU)."""

    thrust: np.ndarray
    torque: np.ndarray = field(repr=False)


def hover_state(positions: np.ndarray, yaw: np.ndarray | None = None) -> np.ndarray:
    """States ``(N, 13)`` at rest at ``positions (N, 3)`` [m] with yaw [rad] (default 0)."""
    positions = np.atleast_2d(np.asarray(positions, dtype=float))
    n = positions.shape[0]
    state = np.zeros((n, STATE_SIZE))
    state[:, POSITION] = positions
    yaw = np.zeros(n) if yaw is None else np.asarray(yaw, dtype=float)
    state[:, 8] = np.sin(0.5 * yaw)
    state[:, 9] = np.cos(0.5 * yaw)
    return state


def state_derivative(state: np.ndarray, thrust: np.ndarray, torque: np.ndarray,
                     params: VehicleParams, external_force: np.ndarray | None = None) -> np.ndarray:
    """``ẋ`` of states ``(N, 13)`` under thrust ``(N,)`` [N], torque ``(N, 3)`` [N·m].

    ``external_force`` ``(N, 3)`` [N], world frame, is an optional disturbance (wind).
    """
    q = state[:, QUATERNION]
    omega = state[:, ANGULAR_VELOCITY]
    inertia = np.asarray(params.inertia)
    deriv = np.empty_like(state)
    deriv[:, POSITION] = state[:, VELOCITY]
    accel = (thrust / params.mass)[:, None] * quat_body_z(q)
    accel[:, 2] -= params.gravity
    if external_force is not None:
        accel += external_force / params.mass
    deriv[:, VELOCITY] = accel
    deriv[:, QUATERNION] = quat_derivative(q, omega)
    momentum = omega * inertia
    deriv[:, ANGULAR_VELOCITY] = (torque - np.cross(omega, momentum)) / inertia
    return deriv


def rk4_step(state: np.ndarray, thrust: np.ndarray, torque: np.ndarray, dt: float,
             params: VehicleParams, external_force: np.ndarray | None = None,
             normalize: bool = True) -> np.ndarray:
    """One classic RK4 step of length ``dt`` [s], input held over the step.

    Returns the new states ``(N, 13)``; the quaternion is re-normalised unless
    ``normalize`` is false (used by the convergence-order test).
    """
    k1 = state_derivative(state, thrust, torque, params, external_force)
    k2 = state_derivative(state + 0.5 * dt * k1, thrust, torque, params, external_force)
    k3 = state_derivative(state + 0.5 * dt * k2, thrust, torque, params, external_force)
    k4 = state_derivative(state + dt * k3, thrust, torque, params, external_force)
    new = state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if normalize:
        q = new[:, QUATERNION]
        new[:, QUATERNION] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return new


def ground_contact(states: np.ndarray, ground: float) -> np.ndarray:
    """Apply the ground plane ``z = ground`` [m] after an integration step, in place on
    ``states (N, 13)``: a vehicle below it is put on it and loses its downward velocity
    (see the module docstring). Returns (N,) the downward speed [m/s] each one lost (0
    without contact): the impact the safety envelope judges."""
    below = states[:, 2] < ground
    impact = np.zeros(len(states))
    if below.any():
        impact[below] = np.maximum(-states[below, 5], 0.0)
        states[below, 2] = ground
        states[below, 5] = np.maximum(states[below, 5], 0.0)
    return impact


def compiled_loop(module: str, compiled: bool | None, name: str = 'rk4_steps') -> Any:
    """The function ``name`` of the numba module ``module``: None where ``compiled`` is False,
    or where it is None (use it if it can be had) and numba is not installed."""
    if compiled is False:
        return None
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:
        if compiled:
            raise
        return None


def whole_steps(duration: float, physics_dt: float) -> int:
    """How many RK4 steps of ``physics_dt`` [s] make ``duration`` [s]; ValueError if not whole."""
    substeps = int(round(duration / physics_dt))
    if substeps < 1 or abs(substeps * physics_dt - duration) > 1e-9 * duration:
        raise ValueError(f'duration {duration} s is not a whole number of physics steps '
                         f'of {physics_dt} s')
    return substeps


class Multirotor:
    """N quadrotors integrated together: ``step(state, wrench, dt)`` like rotorpy's contract.

    ``physics_dt`` [s] is the RK4 step; :meth:`step` advances a longer interval
    (a control period) in whole RK4 steps with the wrench held (zero-order hold).
    With ``compiled`` (the default when numba is installed) the loop runs as machine
    code (:mod:`formation_core.fast_dynamics`), otherwise as numpy (:func:`rk4_step`).
    ``ground`` [m] is the altitude of the ground plane (:func:`ground_contact`), applied
    after every RK4 step; None: free space (the rigid body alone, as the physics tests
    check it).
    """

    def __init__(self, params: VehicleParams, physics_dt: float,
                 compiled: bool | None = None, ground: float | None = None) -> None:
        if physics_dt <= 0.0:
            raise ValueError(f'physics_dt must be > 0 (got {physics_dt})')
        self.params = params
        self.physics_dt = physics_dt
        self.ground = ground
        self._compiled = compiled_loop('formation_core.fast_dynamics', compiled)
        self._inertia = np.asarray(params.inertia, dtype=float)
        self.impact = np.zeros(0)
        """(N,) [m/s] the largest downward speed the ground took from each vehicle in the
        last :meth:`step` (0 without contact)"""

    def step(self, state: np.ndarray, wrench: Wrench, duration: float,
             external_force: np.ndarray | None = None) -> np.ndarray:
        """Advance states ``(N, 13)`` by ``duration`` [s] (a multiple of ``physics_dt``)."""
        substeps = whole_steps(duration, self.physics_dt)
        if len(self.impact) != state.shape[0]:
            self.impact = np.zeros(state.shape[0])
        if self._compiled is not None:
            force = (np.zeros((state.shape[0], 3)) if external_force is None
                     else np.ascontiguousarray(external_force, dtype=float))
            return self._compiled(np.ascontiguousarray(state, dtype=float),
                                  np.ascontiguousarray(wrench.thrust, dtype=float),
                                  np.ascontiguousarray(wrench.torque, dtype=float),
                                  self.physics_dt, substeps, self.params.mass, self._inertia,
                                  self.params.gravity, force,
                                  -math.inf if self.ground is None else self.ground, self.impact)
        self.impact[:] = 0.0
        for _ in range(substeps):
            state = rk4_step(state, wrench.thrust, wrench.torque, self.physics_dt,
                             self.params, external_force)
            if self.ground is not None:
                np.maximum(self.impact, ground_contact(state, self.ground), out=self.impact)
        return state
