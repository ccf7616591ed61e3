"""When the simulator may advance: the lockstep gate, pacing, and the free-running ledger.

* :class:`LockstepGate` collects the commands of each tick (in any arrival order, early
  ones for later ticks too) and says when the current tick holds one from every vehicle
  it waits for; its watchdog names the vehicles that kept it waiting too long.
* :class:`Pacer` turns a wall-clock timer into credits, so a paced run advances one tick
  per period and catches up a few periods at most after falling behind.
* :class:`CommandLedger` is free-running's bookkeeping: the newest command tick of every
  vehicle, deadline misses, and the vehicles silent for longer than the timeout.

All of it is plain bookkeeping (no clock of its own: times are passed in), so that it
is tested without processes.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Generic, TypeVar

import numpy as np

C = TypeVar('C')
"""a command as the simulator holds it"""

MAX_CATCH_UP = 5
"""Most ticks a paced run may run back to back after falling behind."""


class LockstepGate(Generic[C]):
    """Commands per tick; the current tick is complete when every awaited vehicle's is in."""

    def __init__(self, n_vehicles: int) -> None:
        self.n = n_vehicles
        self._pending: dict[int, dict[int, C]] = {}
        self._since = 0.0
        """wall time [s] at which the current tick started waiting"""

    def offer(self, tick: int, current: int, index: int, command: C) -> bool:
        """Keep vehicle ``index``'s command for ``tick``; False for a tick already flown."""
        if tick < current:
            return False
        self._pending.setdefault(tick, {})[index] = command
        return True

    def complete(self, current: int, awaited: np.ndarray) -> bool:
        """True when tick ``current`` has a command from every vehicle ``awaited`` (N bools).
        Called on every command: the count is compared first, the members only then."""
        have = self._pending.get(current, {})
        if len(have) < int(np.count_nonzero(awaited)):
            return False
        return all(i in have for i in np.nonzero(awaited)[0])

    def take(self, current: int) -> dict[int, C]:
        """The commands of tick ``current`` (vehicle -> command), removed from the gate."""
        return self._pending.pop(current, {})

    def started(self, now: float) -> None:
        """The current tick starts waiting at wall time ``now`` [s]."""
        self._since = now

    def overdue(self, current: int, awaited: np.ndarray, now: float, timeout: float,
                heard: np.ndarray | None = None, first_contact: float = np.inf) -> list[int]:
        """The awaited vehicles tick ``current`` has waited for longer than ``timeout`` [s];
        a vehicle never ``heard`` (N bools) only after ``first_contact`` [s]: until its first
        command it is being discovered, not silent."""
        waited = now - self._since
        if timeout <= 0.0 or waited < timeout:
            return []
        have = self._pending.get(current, {})
        known = np.ones(self.n, dtype=bool) if heard is None else heard
        return [int(i) for i in np.nonzero(awaited)[0]
                if i not in have and (known[i] or waited >= first_contact)]


class Pacer:
    """Credits of a paced run: one per timer period, at most MAX_CATCH_UP banked; an
    unpaced run never runs out."""

    def __init__(self, paced: bool) -> None:
        self.paced = paced
        self.credit = 0 if paced else 1

    def period_elapsed(self) -> None:
        """The pacing timer fired."""
        if self.paced:
            self.credit = min(self.credit + 1, MAX_CATCH_UP)

    def allows(self) -> bool:
        """Whether a tick may be stepped now (a credit is banked)."""
        return self.credit > 0

    def spend(self) -> None:
        """One tick was stepped: use up a credit (paced runs only)."""
        if self.paced:
            self.credit -= 1


class CommandLedger:
    """Free-running: the newest command tick of every vehicle and the deadline misses."""

    def __init__(self, n_vehicles: int) -> None:
        self.last = np.full(n_vehicles, -1, dtype=np.int64)
        """newest tick each vehicle sent a command for (-1: none yet)"""
        self.misses = np.zeros(n_vehicles, dtype=np.int64)

    def heard(self, index: int, tick: int) -> None:
        """A command of vehicle ``index`` for ``tick`` arrived."""
        self.last[index] = max(self.last[index], tick)

    def advance(self, current: int, flying: np.ndarray) -> None:
        """The simulator steps tick ``current`` (published one period ago): a flying
        vehicle whose command for it is not in yet misses this deadline."""
        self.misses += (self.last < current) & flying

    def silent(self, current: int, flying: np.ndarray, dt: float, timeout: float) -> Iterable[int]:
        """Flying vehicles without a command for longer than ``timeout`` [s] of
        simulation time at tick ``current`` (``dt`` [s] per tick)."""
        if timeout <= 0.0:
            return []
        quiet = (current - np.maximum(self.last, 0)) * dt
        return [int(i) for i in np.nonzero(flying & (quiet > timeout))[0]]

    def readmitted(self, index: int, current: int) -> None:
        """Vehicle ``index`` flies again from tick ``current``: its deadlines start over there."""
        self.last[index] = current
