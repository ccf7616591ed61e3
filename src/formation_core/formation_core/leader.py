"""The leader node's law: the centroid of the agents' w, then the leader agent's input.

The leader node is the paper's centroid observer: it hears every agent's
:class:`~formation_core.controller.Sample` of tick k, averages their w into ``w_CM``
and computes what the leader agent applies at tick k + LEADER_LAG = k + 2
(:mod:`formation_core.timing`, :mod:`formation_core.tracking`): ``u_CM = N k sat(w^d -
w_CM)`` in the paper modes, ``w^d, ẇ^d`` of the tick it is applied at in the consensus
mode. An agent whose vehicle no longer flies the formation (its sample says so, or it
went silent) is left out of the centroid by the same rule the agents apply to
their neighbours, and ramps back in (C⁴ weight) when it returns.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from formation_core.controller import NO_TICK, Sample
from formation_core.reference import Reference
from formation_core.smooth import RESTORE_RAMP, ramp_up
from formation_core.timing import LEADER_LAG
from formation_core.tracking import TrackingMode, centroid_input, centroid_reference, members

if TYPE_CHECKING:
    from formation_core.scenario import Scenario


@dataclass(frozen=True)
class CentroidOutput:
    """The leader node's message of one tick."""

    tick: int
    u_cm: np.ndarray
    """(2,) [m/s⁴] the paper modes' centroid term (zero in the consensus mode)"""
    w_centroid: np.ndarray
    """(2,) [m/s³] w_CM of the agents flying the formation"""
    w_reference: np.ndarray
    """(2,) [m/s³] w^d: of this tick (paper modes), of the next (consensus mode)"""
    w_reference_rate: np.ndarray
    """(2,) [m/s⁴]"""
    saturated: bool
    reference: np.ndarray
    """(5, 3) x^d(t_k) and its derivatives"""
    members: int
    """agents in the centroid"""


class CentroidObserver:
    """``deliver`` every agent's samples; ``output(tick)`` once per tick, ticks in order."""

    def __init__(self, agents: tuple[str, ...], mode: str, lam: float, k: float, saturation: float,
                 reference: Reference, control_dt: float, silence_timeout: float = 1.0) -> None:
        self.agents = agents
        self.mode, self.lam, self.k, self.saturation = mode, lam, k, saturation
        self.reference = reference
        self.dt = control_dt
        self.silence_timeout = silence_timeout
        n = len(agents)
        self._index = {a: i for i, a in enumerate(agents)}
        self.heard_tick = np.full(n, NO_TICK, dtype=np.int64)
        self._w = np.zeros((n, 2))
        self._rate = np.zeros((n, 2))
        self._flying = np.zeros(n, dtype=bool)
        self._silent = np.zeros(n, dtype=bool)
        self._member = np.zeros(n, dtype=bool)
        self._heard_flying = np.ones(n, dtype=bool)
        self._ever = np.zeros(n, dtype=bool)
        self._back = np.full(n, NO_TICK, dtype=np.int64)
        self._held_tick = np.full(n, NO_TICK, dtype=np.int64)
        self._queued: list[deque[Sample]] = [deque() for _ in agents]
        """samples not used yet: the message of tick k takes the newest of tick <= k"""

    def retune(self, k: float, saturation: float) -> None:
        """Use k [1/s] and the saturation bound [m/s³] of (77) from the next output on."""
        self.k, self.saturation = k, saturation

    def deliver(self, agent: str, sample: Sample) -> None:
        """Take an agent's sample (older or repeated ticks are ignored); ValueError for an agent not in the
        formation."""
        i = self._index.get(agent)
        if i is None:
            raise ValueError(f'leader: data from {agent}, which is not in the formation')
        if sample.tick <= self.heard_tick[i]:
            return
        self.heard_tick[i] = sample.tick
        self._heard_flying[i] = sample.flying
        self._silent[i] = False
        self._queued[i].append(sample)

    def deliver_all(self, tick: int, w: np.ndarray, rate: np.ndarray, sending: np.ndarray,
                    flying: np.ndarray) -> None:
        """The engine: every sending agent's sample of ``tick`` (arrays over all agents)."""
        self.heard_tick[sending] = self._held_tick[sending] = tick
        self._w[sending], self._rate[sending] = w[sending], rate[sending]
        self._flying[sending] = self._heard_flying[sending] = flying[sending]
        self._silent[sending] = False

    def awaited(self, tick: int) -> list[str]:
        """Lockstep: the agents whose sample of ``tick`` is not in yet and is expected (not
        silent, and its last sample did not say it leaves the formation)."""
        missing = ~self._silent & (self.heard_tick < tick) & self._heard_flying
        return [self.agents[i] for i in np.nonzero(missing)[0]]

    def expected(self) -> int:
        """How many agents a tick's output normally waits for (not silent, flying)."""
        return int(np.count_nonzero(~self._silent & self._heard_flying))

    def heard(self, agent: str) -> bool:
        """Whether any sample of ``agent`` has arrived yet."""
        return bool(self.heard_tick[self._index[agent]] != NO_TICK)

    def silence(self, agent: str) -> None:
        """Count ``agent`` silent from now: it leaves w_CM until its samples come again."""
        self._silent[self._index[agent]] = True

    def output(self, tick: int) -> tuple[CentroidOutput | None, tuple[tuple[str, bool, str], ...]]:
        """The message of ``tick`` (None when no agent flies the formation) and the
        membership changes: (agent, member, why)."""
        for row, queue in enumerate(self._queued):
            while queue and queue[0].tick <= tick:
                sample = queue.popleft()
                self._held_tick[row] = sample.tick
                self._w[row], self._rate[row], self._flying[row] = sample.w, sample.rate, sample.flying
        stale = (self.silence_timeout > 0.0) & ((tick - self.heard_tick) * self.dt > self.silence_timeout)
        now = (self._held_tick != NO_TICK) & self._flying & ~self._silent & ~stale
        changes = []
        for i in np.nonzero(now != self._member)[0]:
            if now[i] and not self._ever[i]:
                self._ever[i] = True
                continue
            if now[i]:
                self._back[i] = tick
            why = '' if now[i] else 'leaves the formation' if not self._flying[i] else 'silent'
            changes.append((self.agents[i], bool(now[i]), why))
        self._member = now
        members = np.nonzero(now)[0]
        if len(members) == 0:
            return None, tuple(changes)
        weights = np.ones(len(members))
        for j, i in enumerate(members):
            if self._back[i] != NO_TICK:
                elapsed = (tick - self._back[i]) * self.dt
                if elapsed >= RESTORE_RAMP:
                    self._back[i] = NO_TICK
                else:
                    weights[j] = ramp_up(elapsed)
        age = (tick - self._held_tick[members]) * self.dt
        w = self._w[members] + age[:, None] * self._rate[members]
        count = float(weights.sum())  # N of (77), fractional while an agent ramps back in
        # every member just readmitted (weights all 0): their plain mean, and u_CM = 0 (N = 0);
        # 0 / 0 here once sent NaN to the leader agent, and through it to its neighbours
        w_cm = (weights[:, None] * w).sum(axis=0) / count if count > 0.0 else w.mean(axis=0)
        x_d = self.reference.sample(tick * self.dt)
        if self.mode == TrackingMode.CONSENSUS:
            # the pinning reference of the tick the leader agent applies this at
            w_ref, w_ref_rate = centroid_reference(
                self.reference.sample((tick + LEADER_LAG) * self.dt), self.lam, self.mode)
            u_cm = np.zeros(2)
            saturated = False
        else:
            w_ref, w_ref_rate = centroid_reference(x_d, self.lam, self.mode)
            u_cm = centroid_input(self.mode, w_cm, w_ref, w_ref_rate, count, self.k, self.saturation)
            saturated = bool(np.any(np.abs(w_ref - w_cm) > self.saturation))
        return CentroidOutput(tick, u_cm, w_cm, w_ref, w_ref_rate, saturated, x_d,
                              len(members)), tuple(changes)


def observer_for(scenario: Scenario) -> CentroidObserver | None:
    """The leader node's law of a scenario (None without a leader and a reference)."""
    if scenario.leader is None or scenario.reference is None:
        return None
    g = scenario.gains
    return CentroidObserver(members(scenario.agents, scenario.leader, scenario.tracking.mode),
                            scenario.tracking.mode, g.lam, g.centroid_k,
                            g.centroid_saturation, scenario.reference, scenario.timing.control_dt,
                            scenario.safety.member_timeout)
