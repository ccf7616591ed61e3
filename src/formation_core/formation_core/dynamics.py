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

import math
from dataclasses import dataclass, field

import numpy as np

from formation_core.conventions import GRAVITY
from formation_core.errors import Requirements
from formation_core.rotation import quat_body_z, quat_derivative

STATE_SIZE = 13
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
QUATERNION = slice(6, 10)
ANGULAR_VELOCITY = slice(10, 13)


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one quadrotor.

    Defaults are the Crazyflie 2.0 nano quadrotor (a "mini rotorcraft" as in the
    paper, which gives none): mass 0.030 kg and principal inertia
    (1.43e-5, 1.43e-5, 2.89e-5) kg·m² from the physical model of B. Landry,
    "Planning and control for quadrotor flight through cluttered environments",
    MIT thesis 2015 (the values used by the UPenn/rotorpy Crazyflie models);
    maximum thrust 4 · k_F · ω_max² = 4 · 2.3e-8 · 2500² ≈ 0.575 N from the same
    source's rotor model (thrust-to-weight ≈ 1.95).
    """

    mass: float = 0.030
    """[kg]"""
    inertia: tuple[float, float, float] = (1.43e-5, 1.43e-5, 2.89e-5)
    """Principal moments (J_x, J_y, J_z) [kg·m²]; the products vanish by symmetry (8)."""
    gravity: float = GRAVITY
    """[m/s²]"""
    max_thrust: float = 0.575
    """Upper bound of the collective thrust [N]; the lower bound is 0."""
    max_torque: tuple[float, float, float] = (1.0e-2, 1.0e-2, 3.0e-3)
    """Bound of |ℓ|, |m|, |n| [N·m] accepted by the simulator."""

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
        check.done()

    @property
    def inertia_matrix(self) -> np.ndarray:
        """``J`` as a 3x3 array [kg·m²]."""
        return np.diag(self.inertia)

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


def ground_contact(states: np.ndarray, ground: float) -> None:
    """Apply the ground plane ``z = ground`` [m] after an integration step, in place on
    ``states (N, 13)``: a vehicle below it is put on it and loses its downward velocity
    [m/s] (see the module docstring)."""
    below = states[:, 2] < ground
    if below.any():
        states[below, 2] = ground
        states[below, 5] = np.maximum(states[below, 5], 0.0)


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
        self._compiled = None
        if compiled is None or compiled:
            try:
                from formation_core.fast_dynamics import rk4_steps
            except ImportError:
                if compiled:
                    raise
            else:
                self._compiled = rk4_steps
        self._inertia = np.asarray(params.inertia, dtype=float)

    def step(self, state: np.ndarray, wrench: Wrench, duration: float,
             external_force: np.ndarray | None = None) -> np.ndarray:
        """Advance states ``(N, 13)`` by ``duration`` [s] (a multiple of ``physics_dt``)."""
        substeps = int(round(duration / self.physics_dt))
        if substeps < 1 or abs(substeps * self.physics_dt - duration) > 1e-9 * duration:
            raise ValueError(f'duration {duration} s is not a whole number of physics steps '
                             f'of {self.physics_dt} s')
        if self._compiled is not None:
            force = (np.zeros((state.shape[0], 3)) if external_force is None
                     else np.ascontiguousarray(external_force, dtype=float))
            return self._compiled(np.ascontiguousarray(state, dtype=float),
                                  np.ascontiguousarray(wrench.thrust, dtype=float),
                                  np.ascontiguousarray(wrench.torque, dtype=float),
                                  self.physics_dt, substeps, self.params.mass, self._inertia,
                                  self.params.gravity, force,
                                  -math.inf if self.ground is None else self.ground)
        for _ in range(substeps):
            state = rk4_step(state, wrench.thrust, wrench.torque, self.physics_dt,
                             self.params, external_force)
            if self.ground is not None:
                ground_contact(state, self.ground)
        return state
