"""Seeded sensor noise and wind, applied by the simulator (and identically by the engine).

* **Sensor noise**: the states the agents and the leader receive (the ``/formation/states``
  broadcast, a motion-capture measurement) carry white Gaussian noise, drawn per tick and
  vehicle: position σ_p [m], velocity σ_v [m/s], attitude σ_a [rad] (a random small
  rotation applied to the true attitude) and body rates σ_ω [rad/s]. Odometry stays the
  simulator's ground truth (what the analysis measures errors against).
* **Wind**: a uniform wind field ``mean + gust(t)`` [m/s], world frame; the gust is a
  first-order Gauss-Markov process per axis with standard deviation ``gust_std`` and
  correlation time ``gust_time``, sampled per control tick and held over the tick. On the
  rigid-body vehicle it pushes each vehicle with ``drag · wind`` [N] (linear drag; the
  vehicle's own airspeed is neglected); on the rotor model it enters the airspeed of the
  rotor and body drag (formation_core.rotors), and ``drag`` is not used.

Every draw comes from ``numpy.random.Generator`` seeded by the scenario seed and a
stream name, one fixed-size draw per tick in tick order, so a seeded run repeats and the
in-process engine reproduces the lockstep run.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from formation_core.errors import Requirements
from formation_core.rotation import quat_multiply


@dataclass(frozen=True)
class NoiseConfig:
    position: float = 0.0
    """σ [m]"""
    velocity: float = 0.0
    """σ [m/s]"""
    attitude: float = 0.0
    """σ of each axis of the rotation error [rad]"""
    angular_velocity: float = 0.0
    """σ [rad/s]"""

    def __post_init__(self) -> None:
        check = Requirements()
        for key in ('position', 'velocity', 'attitude', 'angular_velocity'):
            value = getattr(self, key)
            check(value >= 0.0, key, f'must be >= 0 (got {value:g})')
        check.done()

    @property
    def active(self) -> bool:
        """Whether any of the noise standard deviations is non-zero."""
        return any(v > 0.0 for v in (self.position, self.velocity, self.attitude,
                                     self.angular_velocity))


@dataclass(frozen=True)
class WindConfig:
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """[m/s] world ENU"""
    gust_std: float = 0.0
    """[m/s] per axis"""
    gust_time: float = 2.0
    """[s] correlation time of the gusts"""
    drag: float = 0.01
    """[N·s/m] force per unit wind speed on the rigid-body vehicle: an assumed linear drag
    for a 30 g quadrotor (order of magnitude of published Crazyflie identifications)"""

    def __post_init__(self) -> None:
        check = Requirements()
        check(len(self.mean) == 3, 'mean', f'must be 3 values (got {list(self.mean)})')
        check(self.gust_std >= 0.0, 'gust_std', f'must be >= 0 (got {self.gust_std:g})')
        check(self.gust_time > 0.0, 'gust_time', f'must be > 0 (got {self.gust_time:g})')
        check(self.drag >= 0.0, 'drag', f'must be >= 0 (got {self.drag:g})')
        check.done()

    @property
    def active(self) -> bool:
        """Whether there is a mean wind or gusts."""
        return self.gust_std > 0.0 or any(v != 0.0 for v in self.mean)


@dataclass(frozen=True)
class Disturbances:
    noise: NoiseConfig = NoiseConfig()
    wind: WindConfig = WindConfig()

    @property
    def active(self) -> bool:
        """Whether any sensor noise or wind is configured."""
        return self.noise.active or self.wind.active


def _stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


class DisturbanceModel:
    """The draws of one run: call :meth:`measure` and :meth:`wind` once per tick, in order."""

    def __init__(self, config: Disturbances, n_vehicles: int, control_dt: float, seed: int) -> None:
        self.config = config
        self.n = n_vehicles
        self.noise_rng = _stream(seed, 'sensor-noise')
        self.wind_rng = _stream(seed, 'wind-gusts')
        self.gust = np.zeros(3)
        self.decay = float(np.exp(-control_dt / config.wind.gust_time)) if config.wind.gust_time > 0 else 0.0

    def measure(self, states: np.ndarray) -> np.ndarray:
        """The measured states (N, 13) of true ``states``: one tick's noise draw."""
        cfg = self.config.noise
        if not cfg.active:
            return states
        draw = self.noise_rng.standard_normal((self.n, 12))
        out = states.copy()
        out[:, 0:3] += cfg.position * draw[:, 0:3]
        out[:, 3:6] += cfg.velocity * draw[:, 3:6]
        half = 0.5 * cfg.attitude * draw[:, 6:9]
        error = np.empty((self.n, 4))
        error[:, 0:3] = half
        error[:, 3] = np.sqrt(np.clip(1.0 - (half ** 2).sum(axis=1), 0.0, None))
        out[:, 6:10] = quat_multiply(states[:, 6:10], error)
        out[:, 10:13] += cfg.angular_velocity * draw[:, 9:12]
        return out

    def wind(self) -> np.ndarray | None:
        """The wind at every vehicle over the coming tick (N, 3) [m/s], world frame; None if calm."""
        cfg = self.config.wind
        if not cfg.active:
            return None
        step = self.wind_rng.standard_normal(3)
        self.gust = self.decay * self.gust + np.sqrt(1.0 - self.decay ** 2) * cfg.gust_std * step
        return np.tile(np.asarray(cfg.mean) + self.gust, (self.n, 1))
