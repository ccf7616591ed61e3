"""The leader node's law: the centroid of the agents' w, then the leader agent's input.

The leader node is the paper's centroid observer: it hears every agent's
:class:`~formation_core.controller.Sample` of tick k, averages their w into ``w_CM``
and computes what the leader agent applies at tick k + LEADER_LAG = k + 2
(:mod:`formation_core.timing`, :mod:`formation_core.tracking`): ``u_CM = N k sat(w^d -
w_CM)`` in the paper modes, ``w^d, ẇ^d`` of the tick it is applied at in the consensus
mode. An agent whose vehicle no longer flies the formation (its sample says so, or it
went silent) is left out of the centroid by the rule the agents apply to their
neighbours, in the same code (formation_core.edge_book: one in-edge per agent), and ramps
back in (C⁴ weight) when it returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from formation_core.controller import Sample
from formation_core.edge_book import Edge, EdgeBook, Held
from formation_core.events import LEADER
from formation_core.law import CENTROID_SHARES, RATE, W
from formation_core.reference import Reference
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
        # one in-edge per member, the samples of the tick itself (lag 0), of which the
        # centroid takes what every law shares first
        self.book = EdgeBook((LEADER,), [Edge(a, 0, (1.0,)) for a in agents], (0.0,), control_dt,
                             silence_timeout, 0, len(CENTROID_SHARES), lag=0)
        self._rows = np.arange(len(agents))
        self._nowhere = np.zeros((len(agents), 2))
        """the members' positions as the book holds them: no range limit to the leader node"""

    def retune(self, k: float, saturation: float) -> None:
        """Use k [1/s] and the saturation bound [m/s³] of (77) from the next output on."""
        self.k, self.saturation = k, saturation

    def deliver(self, agent: str, sample: Sample | Held) -> None:
        """Take an agent's sample (older or repeated ticks are ignored); ValueError for an agent not in the
        formation."""
        held = sample.held() if isinstance(sample, Sample) else sample
        self.book.deliver(agent, Held(held.tick, held.values[:len(CENTROID_SHARES)], held.position,
                                      held.flying))

    def deliver_all(self, tick: int, values: np.ndarray, sending: np.ndarray, flying: np.ndarray) -> None:
        """The engine: every sending member's sample of ``tick``: ``values (M, S)`` (the law's
        shared values), ``sending``, ``flying (M,)``, members in order."""
        self.book.deliver_all(tick, values[:, :len(CENTROID_SHARES)], self._nowhere, sending, flying,
                              self._rows)

    def awaited(self, tick: int) -> list[str]:
        """Lockstep: the agents whose sample of ``tick`` is not in yet and is expected (not
        silent, and its last sample did not say it leaves the formation)."""
        return self.book.awaited(tick)

    def expected(self) -> int:
        """How many agents a tick's output normally waits for (not silent, flying)."""
        return self.book.expected()

    def heard(self, agent: str) -> bool:
        """Whether any sample of ``agent`` has arrived yet."""
        return self.book.heard(agent)

    def silence(self, agent: str) -> None:
        """Count ``agent`` silent from now: it leaves w_CM until its samples come again."""
        self.book.silence(agent)

    def output(self, tick: int) -> tuple[CentroidOutput | None, tuple[tuple[str, bool, str], ...]]:
        """The message of ``tick`` (None when no agent flies the formation) and the
        membership changes: (agent, member, why)."""
        book = self.book
        book.take(tick)
        changes = tuple((agent, available, why)
                        for agent, _, available, why in book.availability(tick, np.zeros((1, 2))))
        in_use = book.in_use(tick)
        if len(in_use.edges) == 0:
            return None, changes
        held = book.values[in_use.edges]
        weights = in_use.weights
        age = in_use.age * self.dt
        w = held[:, W] + age[:, None] * held[:, RATE]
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
                              len(in_use.edges)), changes


def observer_for(scenario: Scenario) -> CentroidObserver | None:
    """The leader node's law of a scenario (None without a leader and a reference)."""
    if scenario.leader is None or scenario.reference is None:
        return None
    g = scenario.gains
    return CentroidObserver(members(scenario.agents, scenario.leader, scenario.tracking.mode),
                            scenario.tracking.mode, g.lam, g.centroid_k,
                            g.centroid_saturation, scenario.reference, scenario.timing.control_dt,
                            scenario.safety.member_timeout)
