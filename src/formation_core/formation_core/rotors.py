"""A mini rotorcraft: four rotors that lag and saturate, with rotor and body drag.

The vehicle (``vehicle.model: rotors``) is the rigid body of :mod:`formation_core.dynamics`
driven by four rotors instead of an ideal wrench. Per vehicle, with the rotor speeds
``ω_i`` [rad/s] as four more states and the airspeed ``v_a = Rᵀ (v - w)`` [m/s] in the
body frame (``w``: the wind, world frame)::

    ω̇_i = (ω_cmd,i - ω_i) / τ_m                       first-order motor lag
    v_i  = v_a + Ω × r_i                               the air at rotor i's hub
    F_i  = k_η ω_i² e_z - ω_i diag(k_d, k_d, k_z) v_i  thrust and rotor drag
    F    = Σ F_i - |v_a| diag(c_d) v_a                 body frame, parasitic drag at the CoM
    M    = Σ r_i × F_i + Σ s_i k_m ω_i² e_z            s_i: the rotor's spin direction
    v̇ = R F / m - g e_z,   Ω̇ = J⁻¹ (M - Ω × J Ω)    (full inertia matrix J)

which is RotorPy 3.0.0's ``Multirotor`` (``aero=True``, no translational lift or flapping)
in this project's frames: world ENU, body FLU, quaternions (x, y, z, w), as RotorPy's.

**The mixer** (:func:`mix`): the agent still commands collective thrust and body torques;
the vehicle's own allocation turns them into rotor speed commands, held over the control
period. The allocation ``A`` maps rotor thrusts ``f = k_η ω²`` to ``(T, ℓ, m, n)``; where
``A⁻¹`` asks for a rotor thrust outside ``[k_η ω_min², k_η ω_max²]``, the command is cut
in the order flight stacks use (PX4's and Betaflight's mixers without air mode): roll and
pitch are kept first (scaled down together only when their spread alone exceeds the
rotors' range, so the tilt direction is kept), then the collective thrust (moved as little
as fits), then yaw (scaled as far as it fits). Attitude comes first because tilt is what
moves a quadrotor and what keeps it upright; a thrust short for a few ticks costs altitude
the altitude loop wins back, a missing roll torque can cost the vehicle. Every tick on
which anything was cut is *saturated*.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from formation_core.dynamics import (
    ANGULAR_VELOCITY,
    POSITION,
    QUATERNION,
    VELOCITY,
    VehicleParams,
    Wrench,
    compiled_loop,
    ground_contact,
    whole_steps,
)
from formation_core.rotation import quat_derivative, quat_to_matrix

ROTORS = 4
PARALLEL_ROWS = 256
"""From this many vehicles the compiled loop shares them out over the cores (the engine's
large swarms, the same bits); below, one core: the simulator node shares the machine with
the agents' processes."""
_DIAGONAL = math.sqrt(0.5)
_X_LAYOUT = np.array([[_DIAGONAL, _DIAGONAL], [_DIAGONAL, -_DIAGONAL],
                      [-_DIAGONAL, -_DIAGONAL], [-_DIAGONAL, _DIAGONAL]])


def rotor_positions(params: VehicleParams) -> np.ndarray:
    """The hubs ``(4, 3)`` [m], body frame, X configuration (VehicleParams.arm_length)."""
    out = np.zeros((ROTORS, 3))
    out[:, 0:2] = params.arm_length * _X_LAYOUT
    return out


def allocation(params: VehicleParams) -> np.ndarray:
    """``A`` (4, 4): rotor thrusts [N] -> collective thrust [N] and body torques [N·m]."""
    r = rotor_positions(params)
    return np.vstack([np.ones(ROTORS), r[:, 1], -r[:, 0],
                      (params.k_m / params.k_eta) * np.asarray(params.rotor_directions)])


@lru_cache(maxsize=8)
def _inverse_allocation(params: VehicleParams) -> np.ndarray:
    """``A⁻¹`` of :func:`allocation`, computed once per vehicle (the mixer runs every tick)."""
    inverse = np.linalg.inv(allocation(params))
    inverse.setflags(write=False)
    return inverse


def hover_speed(params: VehicleParams) -> float:
    """The rotor speed [rad/s] at which four rotors carry the weight."""
    return math.sqrt(params.hover_thrust / (4.0 * params.k_eta))


def hover_drag_rate(params: VehicleParams) -> float:
    """``c`` [1/s] of the horizontal drag near hover, ``p̈_h ≈ g β - c ṗ_h``: four rotors at the
    hover speed each drag ``k_d ω_h`` per m/s of in-plane air speed (the body's parasitic
    drag is quadratic and vanishes at hover)."""
    return 4.0 * params.k_d * hover_speed(params) / params.mass


def hover_drag_moment(params: VehicleParams) -> np.ndarray:
    """``G`` (3, 3) [N·m·s]: the rotors' drag moment near hover is ``M = −G Ω`` for body rates
    ``Ω`` [rad/s]. Each hub moves with ``Ω × r_i`` and drags ``−ω_h diag(k_d, k_d, k_z)`` of
    that; the translational airspeed drags every hub alike, so its moments cancel (Σ r_i = 0).
    In the X configuration ``G = ω_h diag(2 k_z d², 2 k_z d², 4 k_d d²)``."""
    drag = np.diag([params.k_d, params.k_d, params.k_z])
    out = np.zeros((3, 3))
    for hub in rotor_positions(params):
        for axis in range(3):
            out[:, axis] += np.cross(hub, drag @ np.cross(np.eye(3)[axis], hub))
    return hover_speed(params) * out


def torque_limits(params: VehicleParams) -> tuple[float, float, float]:
    """The largest |ℓ|, |m|, |n| [N·m] the rotors can make, each alone."""
    f_max = params.k_eta * params.rotor_speed_max ** 2
    f_min = params.k_eta * params.rotor_speed_min ** 2
    span = f_max - f_min
    a = allocation(params)
    return tuple(float(0.5 * span * np.abs(a[row]).sum()) for row in (1, 2, 3))  # type: ignore[return-value]


def mix(params: VehicleParams, thrust: np.ndarray, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotor speed commands ``(N, 4)`` [rad/s] for thrust ``(N,)`` [N] and torque ``(N, 3)``
    [N·m], and ``(N,)`` bool: which commands had to be cut (see the module docstring)."""
    inverse = _inverse_allocation(params)
    f_min = params.k_eta * params.rotor_speed_min ** 2
    f_max = params.k_eta * params.rotor_speed_max ** 2
    span = f_max - f_min
    tilt = torque[:, 0:2] @ inverse[:, 1:3].T
    spread = tilt.max(axis=1) - tilt.min(axis=1)
    cut_tilt = spread > span
    if cut_tilt.any():
        tilt[cut_tilt] *= (span / spread[cut_tilt])[:, None]
    each = thrust * inverse[0, 0]  # A's thrust row is all ones: each rotor carries a quarter
    collective = np.clip(each, f_min - tilt.min(axis=1), f_max - tilt.max(axis=1))
    base = tilt + collective[:, None]
    yaw = torque[:, 2:3] * inverse[:, 3][None, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        room = np.where(yaw > 0.0, (f_max - base) / yaw, np.where(yaw < 0.0, (f_min - base) / yaw, np.inf))
    share = np.clip(room.min(axis=1), 0.0, 1.0)
    forces = base + share[:, None] * yaw
    speeds = np.sqrt(np.maximum(forces, 0.0) / params.k_eta)
    np.clip(speeds, params.rotor_speed_min, params.rotor_speed_max, out=speeds)
    saturated = cut_tilt | (collective != each) | (share < 1.0)
    return speeds, saturated


def state_derivative(state: np.ndarray, speeds: np.ndarray, commands: np.ndarray,
                     params: VehicleParams, wind: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(ṡ, ω̇)`` of rigid-body states ``(N, 13)`` and rotor speeds ``(N, 4)`` [rad/s] under
    rotor speed commands ``(N, 4)`` [rad/s]; ``wind`` ``(N, 3)`` [m/s] world frame (None: calm).
    The numpy reference of the compiled loop (:mod:`formation_core.fast_rotors`)."""
    rotation = quat_to_matrix(state[:, QUATERNION])
    omega = state[:, ANGULAR_VELOCITY]
    air = state[:, VELOCITY] if wind is None else state[:, VELOCITY] - wind
    body_air = np.einsum('nji,nj->ni', rotation, air)
    hubs = rotor_positions(params)
    local = body_air[:, None, :] + np.cross(omega[:, None, :], hubs[None, :, :])
    drag = np.array([params.k_d, params.k_d, params.k_z])
    forces = -speeds[:, :, None] * drag * local
    forces[:, :, 2] += params.k_eta * speeds ** 2
    airspeed = np.linalg.norm(body_air, axis=1, keepdims=True)
    force = forces.sum(axis=1) - airspeed * np.asarray(params.c_d) * body_air
    moment = np.cross(hubs[None, :, :], forces).sum(axis=1)
    moment[:, 2] += params.k_m * (speeds ** 2 @ np.asarray(params.rotor_directions))
    inertia = params.full_inertia
    deriv = np.empty_like(state)
    deriv[:, POSITION] = state[:, VELOCITY]
    deriv[:, VELOCITY] = np.einsum('nij,nj->ni', rotation, force) / params.mass
    deriv[:, 5] -= params.gravity
    deriv[:, QUATERNION] = quat_derivative(state[:, QUATERNION], omega)
    gyro = np.cross(omega, omega @ inertia.T)
    deriv[:, ANGULAR_VELOCITY] = np.linalg.solve(inertia, (moment - gyro).T).T
    return deriv, (commands - speeds) / params.tau_m


def rk4_step(state: np.ndarray, speeds: np.ndarray, commands: np.ndarray, dt: float,
             params: VehicleParams, wind: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One classic RK4 step of length ``dt`` [s] of states ``(N, 13)`` and rotor speeds
    ``(N, 4)``, commands held; the quaternion re-normalised after the step."""
    s1, w1 = state_derivative(state, speeds, commands, params, wind)
    s2, w2 = state_derivative(state + 0.5 * dt * s1, speeds + 0.5 * dt * w1, commands, params, wind)
    s3, w3 = state_derivative(state + 0.5 * dt * s2, speeds + 0.5 * dt * w2, commands, params, wind)
    s4, w4 = state_derivative(state + dt * s3, speeds + dt * w3, commands, params, wind)
    new = state + (dt / 6.0) * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
    new_speeds = speeds + (dt / 6.0) * (w1 + 2.0 * w2 + 2.0 * w3 + w4)
    q = new[:, QUATERNION]
    new[:, QUATERNION] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return new, new_speeds


class RotorCraft:
    """N rotorcraft integrated together; the vehicle model ``rotors`` of the plant.

    Same contract as :class:`formation_core.dynamics.Multirotor` (``step(states, wrench,
    duration, wind)``), with the rotor speeds as its own state: :attr:`speeds` ``(N, 4)``
    [rad/s], starting at the hover speed, and :attr:`saturated` ``(N,)`` bool, whether the
    last step's command was cut by the mixer. ``compiled`` (default: when numba is
    installed) runs the loop as machine code (:mod:`formation_core.fast_rotors`).
    """

    def __init__(self, params: VehicleParams, physics_dt: float, n: int,
                 compiled: bool | None = None, ground: float | None = None) -> None:
        if physics_dt <= 0.0:
            raise ValueError(f'physics_dt must be > 0 (got {physics_dt})')
        self.params = params
        self.physics_dt = physics_dt
        self.ground = ground
        self.speeds = np.full((n, ROTORS), hover_speed(params))
        self.commands = self.speeds.copy()
        """(N, 4) [rad/s] the rotor speed commands of the last step"""
        self.saturated = np.zeros(n, dtype=bool)
        self.impact = np.zeros(n)
        """(N,) [m/s] the largest downward speed the ground took from each vehicle in the
        last :meth:`step` (0 without contact)"""
        self._compiled = compiled_loop('formation_core.fast_rotors', compiled,
                                       'rk4_steps_parallel' if n >= PARALLEL_ROWS else 'rk4_steps')
        self._constants = _kernel_constants(params)

    def stop(self, rows: np.ndarray) -> None:
        """The rotors of the vehicles ``rows`` (indices or a mask), which crashed, stand still."""
        self.speeds[rows] = 0.0
        self.commands[rows] = 0.0

    def step(self, state: np.ndarray, wrench: Wrench, duration: float,
             wind: np.ndarray | None = None) -> np.ndarray:
        """Advance states ``(N, 13)`` and the rotor speeds by ``duration`` [s] (whole physics
        steps) under ``wrench`` through the mixer; ``wind`` ``(N, 3)`` [m/s] world frame."""
        substeps = whole_steps(duration, self.physics_dt)
        if len(self.impact) != state.shape[0]:  # the kernels write one entry per row, unchecked
            self.impact = np.zeros(state.shape[0])
        self.commands, self.saturated = mix(self.params, wrench.thrust, wrench.torque)
        if self._compiled is not None:
            air = np.zeros((state.shape[0], 3)) if wind is None else np.ascontiguousarray(wind, dtype=float)
            out, self.speeds = self._compiled(
                np.ascontiguousarray(state, dtype=float), np.ascontiguousarray(self.speeds),
                self.commands, self.physics_dt, substeps, air,
                -math.inf if self.ground is None else self.ground, self.impact, *self._constants)
            return out
        speeds = self.speeds
        self.impact[:] = 0.0
        for _ in range(substeps):
            state, speeds = rk4_step(state, speeds, self.commands, self.physics_dt, self.params, wind)
            if self.ground is not None:
                np.maximum(self.impact, ground_contact(state, self.ground), out=self.impact)
        self.speeds = speeds
        return state


def _kernel_constants(params: VehicleParams) -> tuple:
    """The compiled loop's parameters, in its argument order."""
    return (params.mass, params.gravity, params.full_inertia, np.linalg.inv(params.full_inertia),
            rotor_positions(params), np.asarray(params.rotor_directions, dtype=float),
            params.k_eta, params.k_m, params.tau_m, params.k_d, params.k_z,
            np.asarray(params.c_d, dtype=float))

