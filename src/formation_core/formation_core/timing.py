"""The time grid of a run: control ticks in exact integer nanoseconds.

Tick ``k`` is at ``t_k = k T`` with ``T = 1 / control_rate`` rounded to whole
nanoseconds; every message carries its tick as ``header.stamp = t_k``, so a node
recovers the tick of a stamp exactly (:func:`tick_of`). Everything that turns rates
into periods or stamps into ticks comes from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from formation_core.errors import Requirements

NS_PER_S = 1_000_000_000
MAX_CONTROL_RATE = 10_000.0
"""[Hz]"""
MAX_PHYSICS_RATE = 1e6
"""[Hz]"""
MAX_DURATION = 1e6
"""[s] (11.6 days): the ticks of a run and its nanosecond stamps stay ordinary integers (a
duration of 1.8e306 s made the tick count infinite; found by tests/test_scenario_fuzz.py)"""

NEIGHBOUR_LAG = 1
"""Ticks between an agent's sample and the command that uses it: the command of tick k
uses its neighbours' samples of tick k - 1 (docs/timing.md)."""
LEADER_LAG = 2
"""Ticks between the leader node's message and the leader agent's command that uses it:
the leader gathers every agent's sample of a tick before it can answer, so its message
of tick k is applied at tick k + 2, which keeps it off the lockstep's critical path."""


def period_ns(control_rate: float) -> int:
    """The control period T [ns] of ``control_rate`` [Hz]."""
    return int(round(NS_PER_S / control_rate))


def tick_of(stamp_ns: int, period: int) -> int:
    """The tick whose stamp is ``stamp_ns`` [ns] (rounded: stamps are exact multiples)."""
    return int(round(stamp_ns / period))


@dataclass(frozen=True)
class Timing:
    """Time grid of a run: control ticks and RK4 steps."""

    duration: float
    """[s]"""
    control_rate: float = 100.0
    """[Hz]"""
    physics_rate: float = 1000.0
    """[Hz], an integer multiple of control_rate"""

    def __post_init__(self) -> None:
        check = Requirements()
        check(self.duration > 0.0, 'duration', f'must be > 0 (got {self.duration:g})')
        check(not self.duration > MAX_DURATION, 'duration',
              f'must be at most {MAX_DURATION:g} s (got {self.duration:g})')
        rates = check(0.0 < self.control_rate <= MAX_CONTROL_RATE, 'control_rate',
                      f'must be in (0, {MAX_CONTROL_RATE:g}] Hz (got {self.control_rate:g})')
        rates &= check(0.0 < self.physics_rate <= MAX_PHYSICS_RATE, 'physics_rate',
                       f'must be in (0, {MAX_PHYSICS_RATE:g}] Hz (got {self.physics_rate:g})')
        if rates:
            ratio = self.physics_rate / self.control_rate
            check(ratio > 1.0 - 1e-9 and abs(ratio - round(ratio)) <= 1e-9, 'physics_rate',
                  f'must be a whole multiple of control_rate {self.control_rate:g} Hz '
                  f'(got {self.physics_rate:g})')
            check(abs(NS_PER_S / self.control_rate - round(NS_PER_S / self.control_rate)) <= 1e-6,
                  'control_rate', f'must give a whole number of nanoseconds per tick '
                                  f'(got {self.control_rate:g})')
        check.done()

    @cached_property  # read for every stamp a node makes or parses
    def control_period_ns(self) -> int:
        """The control period T [ns], the step of every stamp."""
        return period_ns(self.control_rate)

    @property
    def control_dt(self) -> float:
        """T [s], exactly the tick spacing of the stamps."""
        return self.control_period_ns * 1e-9

    @property
    def substeps(self) -> int:
        """RK4 steps per control period."""
        return int(round(self.physics_rate / self.control_rate))

    @property
    def physics_dt(self) -> float:
        """[s] one RK4 step."""
        return self.control_dt / self.substeps

    @property
    def ticks(self) -> int:
        """Number of control ticks; the run ends at ``ticks * control_dt``."""
        return int(round(self.duration * self.control_rate))

    def stamp(self, tick: int) -> int:
        """``t_k`` [ns] of ``tick``."""
        return tick * self.control_period_ns

    def time(self, tick: int) -> float:
        """``t_k`` [s] of ``tick``."""
        return tick * self.control_dt

    def tick_of(self, stamp_ns: int) -> int:
        """The tick of a stamp [ns]."""
        return tick_of(stamp_ns, self.control_period_ns)


def control_grid(control_rate: float) -> Timing:
    """The control ticks alone, for the nodes that never integrate the physics (agents,
    leader): validated as a scenario's control rate is, whatever its physics rate (which
    only the simulator knows and checks)."""
    return Timing(1.0, control_rate, control_rate)
