"""What a controller holds of its in-neighbours: one entry per edge of the scenario.

Every edge keeps the newest sample that has come through its link (the values the law
shares, the sender's position and whether it flies the formation), when a sample was
last heard on it, and whether the edge is *available*: a sample has arrived, its sender
flies the formation, the sender has not gone silent (:meth:`EdgeBook.silence`, or no
sample for longer than the silence timeout), and, for a range-limited link, the sender is
within range. An edge available again after a gap ramps its weight back in over
``RESTORE_RAMP`` (C⁴, no command jump). Nothing here knows what the values mean: the law
does (formation_core.controller).

Timing: the command of tick k takes the newest sample of tick ``<= k - lag`` that has
arrived on each edge (an ideal link), or what the edge's impaired link delivers by then
(formation_core.links), never a fresher sample that arrived early. An agent's controller
has ``lag`` 1 (it uses its neighbours' samples of the tick before, docs/timing.md), the
leader node's centroid observer 0 (the agents' samples of the tick itself).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formation_core.control import FEW_ROWS
from formation_core.graph import phase_index
from formation_core.links import Channel, LinkConfig, edge_seed
from formation_core.smooth import RESTORE_RAMP, ramp_up

NO_TICK = -(2 ** 62)
"""tick of "never": older than any real tick"""


@dataclass(frozen=True)
class Edge:
    """An in-edge: ``receiver`` (a row of the controller) uses ``sender``'s samples."""

    sender: str
    receiver: int
    weights: tuple[float, ...]
    """a_ij in each topology phase (0: no edge then)"""
    link: LinkConfig = LinkConfig()


@dataclass(frozen=True)
class Held:
    """One sample as an edge holds it."""

    tick: int
    values: np.ndarray
    """(S,) the values the law shares, in its order"""
    position: tuple[float, float]
    """the sender's horizontal position, world ENU [m] (range-limited links)"""
    flying: bool
    """False: from this tick the sender does not fly the formation: drop the edge"""


@dataclass(frozen=True)
class InUse:
    """The edges one command uses (:meth:`EdgeBook.in_use`)."""

    edges: np.ndarray
    """(E,) indices of the edges in use"""
    receivers: np.ndarray
    """(E,) each edge's receiver row"""
    weights: np.ndarray
    """(E,) a_ij in the tick's phase, ramped in after a restore"""
    age: np.ndarray
    """(E,) [ticks] how old each edge's sample is at the command's tick"""


class EdgeBook:
    """The in-edges of ``receivers``, ``width`` shared values per sample; a command of tick k
    uses samples of tick ``k - lag`` at the latest."""

    def __init__(self, receivers: Sequence[str], edges: Sequence[Edge], phase_starts: Sequence[float],
                 control_dt: float, silence_timeout: float, seed: int, width: int, lag: int = 1) -> None:
        self.receivers, self.phase_starts = tuple(receivers), tuple(phase_starts)
        self.dt, self.silence_timeout, self.lag = control_dt, silence_timeout, lag
        e = len(edges)
        for edge in edges:
            if len(edge.weights) != len(self.phase_starts):
                raise ValueError(f'{self.receivers[edge.receiver]}: edge from {edge.sender} has '
                                 f'{len(edge.weights)} weights for {len(self.phase_starts)} phases')
        self.senders = tuple(edge.sender for edge in edges)
        self.receiver = np.array([edge.receiver for edge in edges], dtype=np.intp)
        weights = np.array([edge.weights for edge in edges], dtype=float).reshape(
            e, len(self.phase_starts))
        self._phase_weights = [np.ascontiguousarray(weights[:, p]) for p in range(len(self.phase_starts))]
        """(E,) a_ij of each topology phase"""
        self._in_phase = [column > 0.0 for column in self._phase_weights]
        """(E,) whether each phase has the edge"""
        self._range = np.array([np.inf if edge.link.range is None else edge.link.range for edge in edges])
        self._limited = bool(np.isfinite(self._range).any())
        self._channels: dict[int, Channel] = {
            i: Channel(edge.link, control_dt, edge_seed(seed, edge.sender, self.receivers[edge.receiver]))
            for i, edge in enumerate(edges) if edge.link.delays_samples}
        self.ideal = np.array([i not in self._channels for i in range(e)], dtype=bool)
        """(E,) whether each edge's link delivers at once"""
        self._by_sender: dict[str, list[int]] = {}
        for i, name in enumerate(self.senders):
            self._by_sender.setdefault(name, []).append(i)
        # the newest sample each edge holds (after its link), as arrays
        self.held_tick = np.full(e, NO_TICK, dtype=np.int64)
        self.values = np.zeros((e, width))
        """(E, S) each edge's newest sample's shared values"""
        self.position = np.zeros((e, 2))
        self.flying = np.zeros(e, dtype=bool)
        self.heard_tick = np.full(e, NO_TICK, dtype=np.int64)
        """tick of the newest sample received on each edge (before its link)"""
        self._heard_flying = np.ones(e, dtype=bool)
        self._queued: list[deque[Held]] = [deque() for _ in range(e)]
        """samples received on ideal edges and not used yet: the command of tick k takes the
        newest of tick <= k - lag, never a fresher one that arrived early"""
        self._silent = np.zeros(e, dtype=bool)
        self._available = np.zeros(e, dtype=bool)
        self._ever = np.zeros(e, dtype=bool)
        self._back = np.full(e, NO_TICK, dtype=np.int64)
        """tick at which each edge became available again (its weight ramps from there)"""
        self._ramping = 0
        """how many edges ramp in (entries of ``_back`` not NO_TICK)"""
        self._recheck = NO_TICK
        """the first tick at which availability can change by the clock alone (a silence
        timeout, a range limit: every tick); before it, only ``_changed`` can change it"""
        self._changed = True
        """a sample, a silence or the engine's delivery changed what availability reads"""
        self._timeout_ticks = max(0, int(silence_timeout / control_dt) - 1) if silence_timeout > 0.0 else 0
        """ticks without a new sample surely within the silence timeout (a lower bound:
        the rule itself is checked in floats, at ``_recheck``)"""
        self._version = 0
        """counts the changes of ``_available`` (in_use's cache)"""
        self._used: tuple[int, int, np.ndarray, np.ndarray, np.ndarray] | None = None
        """(version, phase, used edges, their receivers, their weights) of the last in_use"""

    # -- incoming samples ------------------------------------------------------------------
    def edges_from(self, sender: str) -> list[int]:
        """The edges on which ``sender``'s samples arrive."""
        return self._by_sender.get(sender, [])

    def deliver(self, sender: str, sample: Held) -> None:
        """A sample of ``sender`` arrived; a sender that is no in-neighbour is an error."""
        edges = self._by_sender.get(sender)
        if edges is None:
            raise ValueError(f'{", ".join(self.receivers)}: data from {sender}, which is '
                             'not an in-neighbour')
        for i in edges:
            if sample.tick <= self.heard_tick[i]:
                continue  # a replay of what was heard already
            self._heard(i, sample.tick, sample.flying)
            channel = self._channels.get(i)
            if channel is None:
                self._queued[i].append(sample)
            else:
                channel.send(sample.tick, sample)

    def deliver_all(self, tick: int, values: np.ndarray, position: np.ndarray, sending: np.ndarray,
                    flying: np.ndarray, rows: np.ndarray) -> None:
        """The engine: every agent's sample of ``tick``: ``values (N, S)``, ``position (N, 2)``
        (rows = agent index), ``sending (N,)`` which agents send one, ``flying (N,)`` whether
        each sample says the sender flies the formation, ``rows (E,)`` the agent index of
        each edge's sender."""
        got = sending[rows]
        idx = np.nonzero(got & self.ideal)[0]
        src = rows[idx]
        self.held_tick[idx] = tick
        self.heard_tick[idx] = tick
        self._heard_flying[idx] = flying[src]
        self._silent[idx] = False
        self.values[idx] = values[src]
        self.position[idx], self.flying[idx] = position[src], flying[src]
        self._changed = True
        for i in np.nonzero(got & ~self.ideal)[0]:
            j = int(rows[i])
            self._heard(int(i), tick, bool(flying[j]))
            self._channels[int(i)].send(tick, Held(tick, values[j].copy(), tuple(position[j]),
                                                   bool(flying[j])))

    def _heard(self, i: int, tick: int, flying: bool) -> None:
        self.heard_tick[i] = tick
        self._heard_flying[i] = flying
        if self._silent[i] or not self._available[i]:
            self._silent[i] = False
            self._changed = True  # may come back (a timed-out edge's flags did not change)

    def _hold(self, i: int, sample: Held) -> None:
        if sample.tick <= self.held_tick[i]:
            return
        self.held_tick[i] = sample.tick
        self.values[i] = sample.values
        self.position[i] = sample.position
        if sample.flying != self.flying[i]:
            self.flying[i] = sample.flying
            self._changed = True

    def take(self, tick: int) -> None:
        """Hold the newest sample of each edge that the command of ``tick`` may use: queued
        ones of ``tick - lag`` at the latest, and what each impaired link delivers by then."""
        last = tick - self.lag
        for i, queue in enumerate(self._queued):
            while queue and queue[0].tick <= last:
                self._hold(i, queue.popleft())
        for i, channel in self._channels.items():
            got = channel.receive(tick)
            if got is not None:
                self._hold(i, got)

    # -- lockstep --------------------------------------------------------------------------
    def awaited(self, tick: int) -> list[str]:
        """Lockstep: the in-neighbours whose sample of ``tick - lag`` the command of ``tick``
        needs and that have not sent it yet (a silent neighbour, or one that said it leaves
        the formation, sends none: it is not waited for)."""
        if tick < self.lag:
            return []
        last = tick - self.lag
        if len(self.senders) <= FEW_ROWS:  # a node's few edges: numpy's per-call cost dominates
            return list(dict.fromkeys(
                sender for sender, silent, heard, flying in zip(
                    self.senders, self._silent.tolist(), self.heard_tick.tolist(),
                    self._heard_flying.tolist(), strict=True)
                if not silent and heard < last and flying))
        missing = ~self._silent & (self.heard_tick < last) & self._heard_flying
        return list(dict.fromkeys(self.senders[i] for i in np.nonzero(missing)[0]))

    def expected(self) -> int:
        """How many in-edges a tick normally waits for (not silent, flying)."""
        return int(np.count_nonzero(~self._silent & self._heard_flying))

    def heard(self, sender: str) -> bool:
        """Whether any sample of ``sender`` has arrived (before that, a late one is still
        being discovered, not silent)."""
        return any(self.heard_tick[i] != NO_TICK for i in self._by_sender.get(sender, []))

    def silence(self, sender: str) -> None:
        """``sender`` went silent: its edges are unavailable until a newer sample arrives."""
        for i in self._by_sender.get(sender, []):
            self._silent[i] = True
        self._changed = True

    # -- what a command uses ---------------------------------------------------------------
    def availability(self, tick: int, position: np.ndarray) -> tuple[tuple[str, str, bool, str], ...]:
        """Update which edges are available at ``tick``, the receivers at ``position (R, 2)``;
        returns the changes: (sender, receiver, available, why)."""
        if not self._changed and tick < self._recheck:
            return ()  # nothing it reads has changed, and no timeout can have run out yet
        self._changed = False
        # flying is set only with a held sample, so it implies one has arrived
        now = self.flying & ~self._silent
        if self.silence_timeout > 0.0:
            now &= (tick - self.heard_tick) * self.dt <= self.silence_timeout
        if self._limited:
            distance = np.hypot(*(self.position - position[self.receiver]).T)
            now &= distance <= self._range
            self._recheck = tick + 1
        elif self.silence_timeout > 0.0 and now.any():
            self._recheck = int(self.heard_tick[now].min()) + self._timeout_ticks
        else:
            self._recheck = np.iinfo(np.int64).max
        out = []
        flipped = np.flatnonzero(now != self._available)
        for i in flipped:
            if now[i] and self._ever[i]:
                self._ramping += int(self._back[i] == NO_TICK)
                self._back[i] = tick
            if now[i] and not self._ever[i]:
                self._ever[i] = True
                continue  # first heard: nothing to report or restore
            out.append((self.senders[i], self.receivers[self.receiver[i]], bool(now[i]),
                        '' if now[i] else self._why_unavailable(tick, int(i))))
        if len(flipped):
            self._version += 1
        self._available = now
        return tuple(out)

    def _why_unavailable(self, tick: int, i: int) -> str:
        if not self.flying[i]:
            return 'leaves the formation'
        stale = self.silence_timeout > 0.0 and (
            (tick - self.heard_tick[i]) * self.dt > self.silence_timeout)
        return 'silent' if self._silent[i] or stale else 'out of range'

    def in_use(self, tick: int) -> InUse:
        """The edges the command of ``tick`` uses: available and in the tick's topology."""
        phase = phase_index(self.phase_starts, tick * self.dt)
        cached = self._used
        if cached is None or cached[0] != self._version or cached[1] != phase:
            used = np.flatnonzero(self._available & self._in_phase[phase])
            parts = (used, self.receiver[used], self._phase_weights[phase][used])
            for part in parts:
                part.setflags(write=False)  # handed out again while nothing changes
            cached = self._used = (self._version, phase, *parts)
        used, weights = cached[2], cached[4]
        if self._ramping:
            weights = weights * self._ramp(tick, used)
        return InUse(used, cached[3], weights, tick - self.held_tick[used])

    def _ramp(self, tick: int, used: np.ndarray) -> np.ndarray:
        """Each used edge's weight factor: 1, or rising C⁴ while it ramps back in."""
        back = self._back[used]
        factor = np.ones(len(used))
        for j in np.nonzero(back != NO_TICK)[0]:
            elapsed = (tick - back[j]) * self.dt
            if elapsed >= RESTORE_RAMP:
                self._back[used[j]] = NO_TICK
                self._ramping -= 1
            else:
                factor[j] = ramp_up(elapsed)
        return factor
