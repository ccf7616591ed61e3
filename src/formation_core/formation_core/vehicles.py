"""The vehicle-model seam of the plant: which model flies a scenario's vehicles, and the
presets of ``vehicle: {preset: ...}``.

A model integrates N vehicles over a control period under held commands (collective thrust
and body torques) and the tick's wind; :class:`formation_core.fleet.Fleet` drives it, so the
engine and the simulator node fly the same model. A new model is one module with a class of
the :class:`VehicleModel` shape and one entry in :data:`MODELS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Protocol

import numpy as np

from formation_core.dynamics import RIGID_BODY, ROTORS, Multirotor, VehicleParams, Wrench
from formation_core.rotors import RotorCraft, torque_limits


class VehicleModel(Protocol):
    """What the plant asks of a vehicle model."""

    @property
    def speeds(self) -> np.ndarray | None:
        """(N, 4) rotor speeds [rad/s], or None for a model without rotors."""

    @property
    def saturated(self) -> np.ndarray:
        """(N,) bool: whose last command could not be met exactly."""

    @property
    def impact(self) -> np.ndarray:
        """(N,) [m/s] the largest downward speed the ground took from each vehicle in the
        last step (0 without contact): what the safety envelope judges a landing by."""

    def step(self, states: np.ndarray, wrench: Wrench, duration: float,
             wind: np.ndarray | None) -> np.ndarray:
        """States (N, 13) after ``duration`` [s] under ``wrench`` and ``wind`` (N, 3) [m/s]."""

    def stop(self, rows: np.ndarray) -> None:
        """The vehicles ``rows`` (indices or a mask) crashed: what moves in them stops."""


class RigidBody:
    """The paper's vehicle: the wrench acts at once (:class:`formation_core.dynamics.Multirotor`);
    the wind pushes with ``wind_drag · w`` [N] (formation_core.disturbance)."""

    speeds = None

    def __init__(self, params: VehicleParams, physics_dt: float, n: int,
                 ground: float | None, wind_drag: float, compiled: bool | None = None) -> None:
        self._body = Multirotor(params, physics_dt, compiled=compiled, ground=ground)
        self._drag = wind_drag
        self.saturated = np.zeros(n, dtype=bool)

    @property
    def impact(self) -> np.ndarray:
        """See :class:`VehicleModel`."""
        return self._body.impact

    def step(self, states: np.ndarray, wrench: Wrench, duration: float,
             wind: np.ndarray | None) -> np.ndarray:
        """See :class:`VehicleModel`."""
        force = None if wind is None else self._drag * wind
        return self._body.step(states, wrench, duration, force)

    def stop(self, rows: np.ndarray) -> None:
        """Nothing moves in a rigid body but the body (the plant freezes it)."""


def _rotors(params: VehicleParams, physics_dt: float, n: int, ground: float | None,
            wind_drag: float, compiled: bool | None = None) -> VehicleModel:
    # the wind acts through the airspeed: its rigid-body drag has no meaning here
    return RotorCraft(params, physics_dt, n, compiled=compiled, ground=ground)


MODELS: dict[str, Callable[..., VehicleModel]] = {RIGID_BODY: RigidBody, ROTORS: _rotors}
"""model name -> its constructor (params, physics_dt, n, ground, wind_drag, compiled)"""


def vehicle_model(params: VehicleParams, physics_dt: float, n: int, ground: float | None,
                  wind_drag: float, compiled: bool | None = None) -> VehicleModel:
    """The model ``params.model`` for ``n`` vehicles, RK4 steps of ``physics_dt`` [s]."""
    return MODELS[params.model](params, physics_dt, n, ground, wind_drag, compiled)


def _crazyflie() -> VehicleParams:
    rotors = VehicleParams(model=ROTORS)
    return replace(rotors, max_thrust=4.0 * rotors.k_eta * rotors.rotor_speed_max ** 2,
                   max_torque=torque_limits(rotors))


PAPER = VehicleParams()
"""The paper's idealised vehicle (rigid body), with a Crazyflie's mass and inertia."""
CRAZYFLIE = _crazyflie()
"""A Crazyflie 2.x on four rotors: RotorPy 3.0.0's ``rotorpy/vehicles/crazyflie_params.py``
(mass, inertia, arm 0.043 m, k_η 2.3e-8, k_m 7.8e-10, τ_m 0.072 s, 0-2500 rad/s, k_d
1.02506e-6, k_z 7.553e-7, no parasitic drag), which cites Förster 2015 and Eschmann et al.
2024; a command may ask for what four rotors can make (0.575 N, each torque alone)."""
PRESETS = {'paper': PAPER, 'crazyflie': CRAZYFLIE}
DEFAULT_PRESET = 'paper'
"""the preset of a scenario that names none: the paper's vehicle"""
