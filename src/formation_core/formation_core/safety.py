"""The safe flight envelope: when a vehicle leaves it, the simulator marks it crashed.

A vehicle is crashed when its state is not finite, its tilt (the larger of |roll| and
|pitch|) exceeds ``max_tilt``, its altitude leaves ``[min_altitude, max_altitude]``, or it
meets the ground (the plane it cannot pass, formation_core.dynamics.ground_contact) faster
than ``max_impact_speed``. ``min_altitude`` is at or above the ground: a floor of the
envelope (at the ground by default, where only the impact speed and the tilt judge a
contact).
A crashed vehicle stops (its state is frozen where it crashed, at rest), its status in
the broadcast is CRASHED so its neighbours and the leader leave it out, and its agent's
commands are ignored. ``on_crash`` says whether the run goes on or is aborted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_core.conventions import GROUND_ALTITUDE
from formation_core.errors import Requirements
from formation_core.rotation import quat_to_roll_pitch

ON_CRASH = ('continue', 'abort')
"""what ``safety.on_crash`` may say, the default first: fly on, or end the run"""
ABORT_ON_CRASH = ON_CRASH[1]
FIRST_CONTACT = 30.0
"""[s] of wall time a peer never heard yet is waited for before it counts as silent: until
its first message it is being discovered (DDS discovery is per pair of processes and
took up to 16 s for 32 processes here), not silent"""


HUNG = 30.0
"""[s] of wall time a peer that DDS still holds alive may keep a tick waiting before it
counts as silent all the same: its process runs (its DDS threads assert its liveliness)
but it sends nothing, as a deadlocked one would"""


def silent(waited: float, timeout: float, ever_heard: bool, alive: bool = False) -> bool:
    """The one rule for a peer that keeps a lockstep tick waiting: after ``waited`` [s] of
    wall time it is silent once it is past ``timeout`` [s] (0: never) and DDS no longer
    holds it ``alive`` (its writer's liveliness lease lapsed: the process died or its link
    was cut), or past HUNG even so; if it was never heard, only past FIRST_CONTACT. So a
    live peer that is merely slow (a stalled host, a service request being answered) is
    waited for and costs nobody a tick: lockstep stays deterministic. The simulator's
    lockstep watchdog, the agents and the leader node all apply it."""
    if not 0.0 < timeout <= waited:
        return False
    if not ever_heard:
        return waited >= FIRST_CONTACT
    return not alive or waited >= HUNG


@dataclass(frozen=True)
class SafetyConfig:
    max_tilt: float = 1.2
    """[rad] (about 69°)"""
    min_altitude: float = GROUND_ALTITUDE
    """[m] the envelope's floor, at or above the ground (a vehicle lower than it crashed)"""
    max_altitude: float = 100.0
    """[m]"""
    on_crash: str = ON_CRASH[0]
    """one of ON_CRASH"""
    max_impact_speed: float = 2.0
    """[m/s] the fastest a vehicle may meet the ground (a landing; faster: a crash). A
    Crazyflie-class frame survives a drop from about 0.2 m (2 m/s); a 2 m fall hits at 6.3 m/s"""
    command_timeout: float = 2.0
    """[s] an agent silent this long is declared lost by the simulator (lockstep: wall time
    waiting on a tick; free-running: simulation time); 0: never"""

    def __post_init__(self) -> None:
        check = Requirements()
        check(0.0 < self.max_tilt <= math.pi, 'max_tilt', f'must be in (0, π] (got {self.max_tilt:g})')
        check(self.min_altitude >= GROUND_ALTITUDE, 'min_altitude',
              f'must be at or above the ground, z = {GROUND_ALTITUDE:g} m (got {self.min_altitude:g}; '
              'vehicles cannot pass the ground: max_impact_speed judges a contact)')
        check(self.max_impact_speed > 0.0, 'max_impact_speed', f'must be > 0 (got {self.max_impact_speed:g})')
        check(self.max_altitude > self.min_altitude, 'max_altitude',
              f'must be > min_altitude {self.min_altitude:g} (got {self.max_altitude:g})')
        check(self.on_crash in ON_CRASH, 'on_crash',
              f'must be one of {", ".join(ON_CRASH)} (got {self.on_crash!r})')
        check(self.command_timeout >= 0.0, 'command_timeout',
              f'must be >= 0 (got {self.command_timeout:g})')
        check.done()

    @property
    def neighbour_timeout(self) -> float:
        """[s] an agent waiting this long for a neighbour's sample (or for the leader node's
        input) counts it silent: a quarter of the command timeout."""
        return 0.25 * self.command_timeout

    @property
    def member_timeout(self) -> float:
        """[s] the leader node waiting this long for an agent's sample counts it silent:
        three quarters of the command timeout. In lockstep the waits nest: an agent whose
        neighbour died sends its next sample a neighbour timeout late, so the leader must
        wait longer than that, and it must decide before the simulator, which waits the
        whole command timeout for the dead agent's command (docs/faults.md)."""
        return 0.75 * self.command_timeout


def envelope_violations(states: np.ndarray, config: SafetyConfig,
                        impact: np.ndarray | None = None) -> list[str]:
    """Per vehicle of ``states (N, 13)``: why it is outside the envelope, '' if inside;
    ``impact`` (N,) [m/s]: the downward speed at which each met the ground in the step."""
    finite = np.isfinite(states).all(axis=1)
    rows = slice(None) if finite.all() else finite  # all, every tick of a flight: no copy
    tilt = np.zeros(len(states))
    roll, pitch = quat_to_roll_pitch(states[rows, 6:10])
    tilt[rows] = np.maximum(np.abs(roll), np.abs(pitch))
    altitude = states[:, 2]
    hard = np.zeros(len(states), dtype=bool) if impact is None else impact > config.max_impact_speed
    outside = ~finite | (tilt > config.max_tilt) | hard | ~((altitude >= config.min_altitude)
                                                            & (altitude <= config.max_altitude))
    out = [''] * len(states)
    for i in np.nonzero(outside)[0]:  # words only for the few outside
        if not finite[i]:
            out[i] = 'state is not finite'
        elif tilt[i] > config.max_tilt:
            out[i] = f'tilt {np.degrees(tilt[i]):.1f}° beyond {np.degrees(config.max_tilt):.1f}°'
        elif hard[i]:
            assert impact is not None
            out[i] = (f'hit the ground at {impact[i]:.2f} m/s (faster than max_impact_speed '
                      f'{config.max_impact_speed:g} m/s)')
        else:
            out[i] = (f'altitude {altitude[i]:.3f} m outside [{config.min_altitude:g}, '
                      f'{config.max_altitude:g}] m')
    return out


def frozen(state: np.ndarray) -> np.ndarray:
    """A crashed vehicle's state from now on: where it was (finite), at rest."""
    out = np.where(np.isfinite(state), state, 0.0)
    if not np.isfinite(state[6:10]).all() or np.linalg.norm(out[6:10]) == 0.0:
        out[6:10] = (0.0, 0.0, 0.0, 1.0)
    out[3:6] = 0.0
    out[10:13] = 0.0
    return out
