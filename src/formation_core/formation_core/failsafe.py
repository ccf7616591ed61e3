"""The simulator's failsafe for a vehicle whose agent is lost: hold, then land.

When the simulator declares an agent lost (no command within the timeout), it flies
that vehicle itself with this controller, from the state it had then:

1. **hold** for ``hold_time`` [s] at the position where it was lost;
2. **land**: descend at ``descent_rate`` [m/s] straight down to ``ground`` [m], then
   stay there, the same controller holding the landing point (where that is the ground
   plane, the plant's contact stops the descent's undershoot on the ground).

Position loop: a world-frame PD on position gives the desired horizontal acceleration,
turned into roll/pitch targets with the signs of :mod:`formation_core.conventions` and
limited to ``max_tilt``; the attitude loop is a PD on the Euler angles made exact by the
same feedback linearisation (11) the agents use; thrust holds the altitude target with
tilt compensation. Vectorised over the lost vehicles (M, 13).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.control import attitude_state, linearizing_torque
from formation_core.conventions import GROUND_ALTITUDE, PITCH_TO_X_SIGN, ROLL_TO_Y_SIGN
from formation_core.dynamics import VehicleParams


@dataclass(frozen=True)
class FailsafeConfig:
    hold_time: float = 2.0
    """[s] hovering in place before the descent"""
    descent_rate: float = 0.3
    """[m/s]"""
    ground: float = GROUND_ALTITUDE
    """[m] altitude of the landing point (by default the ground plane)"""
    max_tilt: float = 0.3
    """[rad] bound of the roll and pitch targets"""


POSITION_GAINS = (4.0, 4.0)
"""(kp [1/s²], kd [1/s]) of the horizontal position loop (a double pole at -2)"""
ALTITUDE_GAINS = (4.0, 4.0)
"""(kp [1/s²], kd [1/s]) of the altitude loop (a double pole at -2)"""
ATTITUDE_GAINS = (100.0, 20.0)
"""(kp [1/s²], kd [1/s]) of the Euler-angle loop (a double pole at -10)"""
YAW_RATE_GAIN = 4.0
"""[1/s] the yaw rate is damped to zero"""


def target(hold: np.ndarray, elapsed: np.ndarray, config: FailsafeConfig) -> tuple[np.ndarray, np.ndarray]:
    """Target position (M, 3) [m] and vertical target speed (M,) [m/s] ``elapsed`` [s]
    after the loss, for vehicles lost at ``hold (M, 3)``."""
    descent = np.clip(elapsed - config.hold_time, 0.0, None) * config.descent_rate
    z = np.maximum(hold[:, 2] - descent, config.ground)
    speed = np.where((elapsed > config.hold_time) & (z > config.ground), -config.descent_rate, 0.0)
    out = hold.copy()
    out[:, 2] = z
    return out, speed


def failsafe_commands(states: np.ndarray, hold: np.ndarray, elapsed: np.ndarray,
                      params: VehicleParams, config: FailsafeConfig) -> tuple[np.ndarray, np.ndarray]:
    """Thrust (M,) [N] and body torque (M, 3) [N·m] of lost vehicles ``states (M, 13)``."""
    goal, climb = target(hold, elapsed, config)
    att = attitude_state(states, 'light')  # runs in the simulator: never loads numba mid-run
    euler, rate = att.euler, att.euler_rate
    g = params.gravity
    kp, kd = POSITION_GAINS
    accel = kp * (goal[:, :2] - states[:, 0:2]) - kd * states[:, 3:5]
    c, s = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    forward = c * accel[:, 0] + s * accel[:, 1]
    left = -s * accel[:, 0] + c * accel[:, 1]
    pitch = np.clip(PITCH_TO_X_SIGN * forward / g, -config.max_tilt, config.max_tilt)
    roll = np.clip(ROLL_TO_Y_SIGN * left / g, -config.max_tilt, config.max_tilt)
    ka, kb = ATTITUDE_GAINS
    euler_accel = np.empty_like(euler)
    euler_accel[:, 0] = ka * (roll - euler[:, 0]) - kb * rate[:, 0]
    euler_accel[:, 1] = ka * (pitch - euler[:, 1]) - kb * rate[:, 1]
    euler_accel[:, 2] = -YAW_RATE_GAIN * rate[:, 2]
    torque = np.clip(linearizing_torque(states, euler, rate, euler_accel, params),
                     -np.asarray(params.max_torque), np.asarray(params.max_torque))
    kz, kv = ALTITUDE_GAINS
    lift = params.mass * (g + kz * (goal[:, 2] - states[:, 2]) + kv * (climb - states[:, 5]))
    thrust = np.clip(lift / (np.cos(euler[:, 0]) * np.cos(euler[:, 1])), 0.0, params.max_thrust)
    return thrust, torque
