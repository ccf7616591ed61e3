"""When the simulator may advance and when an agent may compute: the lockstep gates,
pacing, and the free-running ledger.

* :class:`LockstepGate` collects the commands of each tick (in any arrival order, early
  ones for later ticks too) and says when the current tick holds one from every vehicle
  it waits for; its watchdog names the vehicles that kept it waiting too long.
* :class:`AgentInputs` is one agent's side of it: the odometry and leader inputs of each
  tick (in any arrival order) and, with its controller's awaited neighbour samples, which
  ticks may be computed now; its watchdog silences the peers that kept a tick waiting.
* :class:`LeaderGate` is the leader node's: which ticks' messages are due, with its
  observer's awaited members, and the same watchdog.

Every watchdog applies :func:`formation_core.safety.silent`: a peer DDS still holds alive
(the caller says which) is waited for, so a slow one never costs a tick.
* :class:`Pacer` turns a wall-clock timer into credits, so a paced run advances one tick
  per period and catches up a few periods at most after falling behind.
* :class:`CommandLedger` is free-running's bookkeeping: the newest command tick of every
  vehicle, deadline misses, and the vehicles silent for longer than the timeout.

All of it is plain bookkeeping (no clock of its own: times are passed in), so that it
is tested without processes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Generic, Protocol, TypeVar

import numpy as np

from formation_core.safety import silent
from formation_core.timing import LEADER_LAG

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
                heard: np.ndarray | None = None, alive: np.ndarray | None = None) -> list[int]:
        """The awaited vehicles whose command tick ``current`` has waited for too long: by
        :func:`formation_core.safety.silent`, with ``heard`` (N bools, None: all) saying which
        ever sent a command and ``alive`` (N bools, None: none) which DDS holds alive."""
        waited = now - self._since
        have = self._pending.get(current, {})
        known = np.ones(self.n, dtype=bool) if heard is None else heard
        live = np.zeros(self.n, dtype=bool) if alive is None else alive
        return [int(i) for i in np.nonzero(awaited)[0]
                if i not in have and silent(waited, timeout, bool(known[i]), bool(live[i]))]


class NeighbourWait(Protocol):
    """What :class:`AgentInputs` asks of the agent's controller
    (:class:`formation_core.controller.FormationController`), and :class:`LeaderGate` of
    the centroid observer (:class:`formation_core.leader.CentroidObserver`), about the
    samples of the peers they hear."""

    def awaited(self, tick: int) -> list[str]:
        """The peers whose sample ``tick``'s output still waits for."""

    def heard(self, sender: str) -> bool:
        """Whether ``sender`` was ever heard."""

    def silence(self, sender: str) -> None:
        """Take ``sender`` out until it is heard again."""


class MemberWait(NeighbourWait, Protocol):
    """The centroid observer, as :class:`LeaderGate` asks it."""

    def expected(self) -> int:
        """How many samples a tick normally waits for."""


def nobody_alive(_peer: str) -> bool:
    """``alive`` for a caller with no liveliness to go by: the timeout alone decides."""
    return False


def silence_awaited(wait: NeighbourWait, tick: int, waited: float, timeout: float,
                    alive: Callable[[str], bool]) -> None:
    """The peers ``wait`` still awaits for ``tick``, having kept it waiting ``waited`` [s],
    silenced by :func:`formation_core.safety.silent` (the agents' and the leader node's
    watchdog alike); ``alive(peer)``: DDS holds it alive."""
    for peer in wait.awaited(tick):
        if silent(waited, timeout, wait.heard(peer), alive(peer)):
            wait.silence(peer)


L = TypeVar('L')
"""the leader node's input as the agent holds it"""


class AgentInputs(Generic[L]):
    """One agent's lockstep inputs: tick k is due once its odometry, every awaited
    neighbour's sample (the controller's :meth:`NeighbourWait.awaited`) and, for the leader
    agent, the leader node's message of tick k - LEADER_LAG are in, in any order."""

    def __init__(self, neighbours: NeighbourWait, takes_leader_input: bool, timeout: float) -> None:
        self.neighbours = neighbours
        self.takes_leader_input = takes_leader_input
        self.timeout = timeout
        """[s] of wall time a due tick waits for a peer before that peer is silent (0: never)"""
        self.next_tick = 0
        """the tick being computed, else the next one: the tick the agent's events are
        stamped with"""
        self.joined = False
        self.leader_silent = False
        """the leader node kept a tick waiting: ticks are computed without its input"""
        self._odometry: dict[int, tuple[np.ndarray, float]] = {}
        self._leader: dict[int, L] = {}
        self._newest_leader = -1
        """the newest tick of a leader node's message heard"""
        self._flew: set[int] = set()
        """recent ticks whose sample this agent sent saying it flies the formation"""
        self._computed_at = 0.0

    def odometry(self, tick: int, state: np.ndarray, now: float) -> bool:
        """The vehicle's state (13,) of ``tick``, heard at wall time ``now`` [s]; False for a
        tick already computed. The first heard sets the start: tick 0 at a normal start, the
        oldest one replayed (transient local) to an agent (re)started mid-flight."""
        if not self.joined:
            self.joined, self.next_tick = True, tick
        if tick < self.next_tick:
            return False
        self._odometry[tick] = (state, now)
        return True

    def leader_input(self, tick: int, value: L) -> bool:
        """The leader node's message of ``tick`` (applied at tick + LEADER_LAG). True when
        the leader node was silent and is heard again."""
        if tick + LEADER_LAG >= self.next_tick:
            self._leader[tick] = value
        self._newest_leader = max(self._newest_leader, tick)
        again, self.leader_silent = self.leader_silent, False
        return again

    def sent(self, tick: int, flying: bool) -> None:
        """This agent's sample of ``tick`` went out, saying whether it flies the formation."""
        if self.takes_leader_input and flying:
            self._flew.add(tick)

    def waiting(self) -> bool:
        """Whether the next tick's odometry is in (so a neighbour sample may complete it)."""
        return self.next_tick in self._odometry

    def due(self, vehicle_known: bool,
            now: Callable[[], float]) -> Iterator[tuple[int, np.ndarray, L | None]]:
        """The ticks to compute now, in order, each as (tick, state (13,), leader input or
        None); a tick counts as computed once the caller asks for the next. Before the first
        tick after 0 the vehicle's status must be ``vehicle_known`` (a (re)started agent
        first learns whether its vehicle flies). ``now()`` [s] is the wall clock."""
        if self._odometry and self.next_tick not in self._odometry:
            # Reliable delivery is in order, so a later tick heard first means this one is
            # gone (evicted from the simulator's history before a (re)started agent caught
            # up with the replay): lockstep never waits on us for a tick we cannot have.
            self.next_tick = min(self._odometry)
            self._flew = {t for t in self._flew if t >= self.next_tick - LEADER_LAG}
        while self.next_tick in self._odometry and not self.neighbours.awaited(self.next_tick):
            if self.next_tick > 0 and not vehicle_known:
                return
            k = self.next_tick
            leader = None
            if self.takes_leader_input and k >= LEADER_LAG and not self.leader_silent:
                leader = self._leader.get(k - LEADER_LAG)
                # Waited for only if this agent's own sample of that tick said it flies
                # the formation (else the leader node may have no member then and answer
                # nothing: a lost agent catching up, or one that skipped ticks it never
                # got), and no later message shows it is gone (delivery is in order; an
                # agent frozen while the others flew on keeps only the newest few). Else
                # the tick goes without it, as the ticks of a silent leader node do.
                if leader is None and k - LEADER_LAG in self._flew \
                        and self._newest_leader <= k - LEADER_LAG:
                    return
            state, _ = self._odometry.pop(k)
            yield k, state, leader
            self._leader.pop(k - LEADER_LAG, None)
            self._flew.discard(k - LEADER_LAG)
            self.next_tick = k + 1
            self._computed_at = now()

    def at_once(self, tick: int) -> Iterator[int]:
        """Free-running, where nothing is awaited: ``tick`` is computed now, and counts as
        computed once the caller asks for the next (as in :meth:`due`)."""
        self.joined, self.next_tick = True, tick
        yield tick
        self.next_tick = tick + 1

    def check_silent(self, now: float, leader_ever_heard: bool,
                     alive: Callable[[str], bool] = nobody_alive,
                     leader_alive: bool = False) -> bool | None:
        """Silence the peers that kept the next tick waiting ``timeout`` [s] (counted from its
        odometry or the last tick computed) by :func:`formation_core.safety.silent`:
        ``alive(sender)`` and ``leader_alive`` say which DDS holds alive. None when the tick
        has not waited that long (nothing changed), else whether the leader node is newly
        silent."""
        ready = self._odometry.get(self.next_tick)
        waited = 0.0 if ready is None else now - max(ready[1], self._computed_at)
        if not silent(waited, self.timeout, True):
            return None
        k = self.next_tick
        silence_awaited(self.neighbours, k, waited, self.timeout, alive)
        if self.takes_leader_input and k >= LEADER_LAG and k - LEADER_LAG not in self._leader \
                and not self.leader_silent \
                and silent(waited, self.timeout, leader_ever_heard, leader_alive):
            self.leader_silent = True
            return True
        return False


class LeaderGate:
    """The leader node's lockstep side: its message of tick k is due once the sample of k
    of every member the observer awaits (:meth:`NeighbourWait.awaited`) is in, in any
    arrival order; its watchdog silences the members that kept a tick waiting, by the
    agents' rule (:func:`formation_core.safety.silent`)."""

    def __init__(self, members: MemberWait, timeout: float) -> None:
        self.members = members
        self.timeout = timeout
        """[s] of wall time a tick waits for a member before that member is silent (0: never)"""
        self.next_tick = 0
        """the first tick not answered yet"""
        self.newest_heard = -1
        self._first_heard: dict[int, float] = {}
        """tick -> wall time its first sample arrived (the wait for the others starts then)"""
        self._count: dict[int, int] = {}
        """tick -> samples heard of it (the members are looked at once they may be complete)"""
        self._answered_at = 0.0

    def sample(self, tick: int, now: float) -> bool:
        """A member's sample of ``tick`` arrived at wall time ``now`` [s] (the observer has
        it already); True when the next tick may be complete now (ask :meth:`due`)."""
        if tick < self.next_tick:
            return False  # a replay of a tick answered already
        self.newest_heard = max(self.newest_heard, tick)
        self._first_heard.setdefault(tick, now)
        self._count[tick] = self._count.get(tick, 0) + 1
        if self._count.get(self.next_tick, 0) >= self.members.expected():
            return True
        # A member heard at a later tick first sent its samples of the next one, and they
        # are gone: reliable delivery is in order, and a subscription keeps the newest few,
        # so a node that fell behind (frozen while the others flew on without it) never
        # hears the oldest. The observer awaits that member no more; counting samples of
        # the next tick alone, this node waited for them for good.
        return tick > self.next_tick and not self.members.awaited(self.next_tick)

    def waiting(self) -> bool:
        """Whether a tick not answered yet has heard a sample and the next waits for the
        others (only then can :meth:`check_silent` silence anyone: it times the wait from
        that first sample)."""
        return bool(self._first_heard)

    def due(self, now: Callable[[], float]) -> Iterator[int]:
        """The ticks to answer now, in order; a tick counts as answered once the caller asks
        for the next. ``now()`` [s] is the wall clock."""
        while self.next_tick <= self.newest_heard and not self.members.awaited(self.next_tick):
            yield self.next_tick
            self.answered(self.next_tick)
            self._answered_at = now()

    def answered(self, tick: int) -> None:
        """``tick`` was answered (free-running answers each new tick at once)."""
        self.next_tick = tick + 1
        for table in (self._first_heard, self._count):
            for old in [t for t in table if t < self.next_tick]:
                del table[old]

    def check_silent(self, now: float, alive: Callable[[str], bool] = nobody_alive) -> bool:
        """Silence the members that kept the next tick waiting ``timeout`` [s] (counted from
        the first sample of a tick not answered yet, or from the last tick answered);
        ``alive(member)``: DDS holds it alive.
        Whether the tick has waited that long (then ask :meth:`due`)."""
        first = min(self._first_heard.values(), default=None)
        waited = 0.0 if first is None else now - max(first, self._answered_at)
        if not silent(waited, self.timeout, True):
            return False
        silence_awaited(self.members, self.next_tick, waited, self.timeout, alive)
        return True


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
