"""The safe flight envelope: when a vehicle leaves it, the simulator marks it crashed.

A vehicle is crashed when its state is not finite, its tilt (the larger of |roll| and
|pitch|) exceeds ``max_tilt``, or its altitude leaves ``[min_altitude, max_altitude]``.
A crashed vehicle stops (its state is frozen where it crashed, at rest), its status in
the broadcast is CRASHED so its neighbours and the leader leave it out, and its agent's
commands are ignored. ``on_crash`` says whether the run goes on or is aborted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.rotation import quat_to_euler

ON_CRASH = ('continue', 'abort')


@dataclass(frozen=True)
class SafetyConfig:
    max_tilt: float = 1.2
    """[rad] (about 69°)"""
    min_altitude: float = -0.5
    """[m] below the ground the vehicles start on and land at"""
    max_altitude: float = 100.0
    """[m]"""
    on_crash: str = 'continue'
    """'continue' or 'abort'"""
    command_timeout: float = 2.0
    """[s] an agent silent this long is declared lost (lockstep: wall time waiting on a
    tick; free-running: simulation time); 0: never"""


def envelope_violations(states: np.ndarray, config: SafetyConfig) -> list[str]:
    """Per vehicle of ``states (N, 13)``: why it is outside the envelope, '' if inside."""
    out = []
    finite = np.isfinite(states).all(axis=1)
    tilt = np.zeros(len(states))
    if finite.any():
        euler = quat_to_euler(states[finite, 6:10])
        tilt[finite] = np.abs(euler[:, :2]).max(axis=1)
    for i, state in enumerate(states):
        if not finite[i]:
            out.append('state is not finite')
        elif tilt[i] > config.max_tilt:
            out.append(f'tilt {np.degrees(tilt[i]):.1f}° beyond {np.degrees(config.max_tilt):.1f}°')
        elif not config.min_altitude <= state[2] <= config.max_altitude:
            out.append(f'altitude {state[2]:.3f} m outside [{config.min_altitude:g}, '
                       f'{config.max_altitude:g}] m')
        else:
            out.append('')
    return out


def frozen(state: np.ndarray) -> np.ndarray:
    """A crashed vehicle's state from now on: where it was (finite), at rest."""
    out = np.where(np.isfinite(state), state, 0.0)
    if not np.isfinite(state[6:10]).all() or np.linalg.norm(out[6:10]) == 0.0:
        out[6:10] = (0.0, 0.0, 0.0, 1.0)
    out[3:6] = 0.0
    out[10:13] = 0.0
    return out
