"""The formation controller: what every agent computes each tick, one implementation for
the agent node (one receiver) and the in-process engine (every agent at once).

A controller is the scenario's law (formation_core.law: the paper's by default,
formation_core.paper_law) and the edge book that holds each in-edge's newest sample
(formation_core.edge_book). Each agent i hears only its graph in-neighbours' samples, one
per edge of the scenario (:class:`Edge`); each tick the book says which edges are in use
and the law turns them and the agent's own state into its command and the values it
shares. An edge is used at tick k when the topology has it (non-zero weight in the phase
at ``t_k``) and it is available (formation_core.edge_book).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from formation_core.control import FEW_ROWS, ControlGains
from formation_core.dynamics import HORIZONTAL_POSITION
from formation_core.edge_book import Edge, EdgeBook, Held
from formation_core.formation import OffsetSchedule, ShapeChange
from formation_core.law import ControllerConfig, LeaderInput, Neighbours, W, load_law
from formation_core.links import LinkConfig
from formation_core.paper_law import PAPER_SHARES, RATE_CHANGE, YAW, YAW_RATE

if TYPE_CHECKING:
    from formation_core.scenario import Scenario


@dataclass(frozen=True)
class Sample:
    """What an agent flying the paper's law sends the agents that listen to it, for one tick
    (formation_interfaces/ConsensusState; formation_core.paper_law.PAPER_SHARES)."""

    tick: int
    w: tuple[float, float]
    """w = (d/dt + λ)³ (p - d) per horizontal axis [m/s³]"""
    rate: tuple[float, float]
    """ẇ expected over the coming period [m/s⁴]: the command ū plus what the
    four-integrator model missed over the last period (see :meth:`FormationController.command`)"""
    yaw: float
    """ψ [rad]"""
    yaw_rate: float
    """ψ̇ [rad/s]"""
    position: tuple[float, float]
    """horizontal position, world ENU [m]"""
    rate_change: tuple[float, float] = (0.0, 0.0)
    """how fast ``rate`` changes, from the sender's last two ticks [m/s⁵]: a sample older
    than one period is extrapolated with it"""
    flying: bool = True
    """False: from this tick the sender does not fly the formation (its vehicle crashed or
    flies the failsafe): drop the edge"""

    @staticmethod
    def of(held: Held) -> Sample:
        """The paper law's sample an edge holds (values in PAPER_SHARES order)."""
        v = held.values
        if len(v) != len(PAPER_SHARES):
            raise ValueError(f'a sample of {len(v)} shared values is not the paper law\'s')
        return Sample(held.tick, (float(v[0]), float(v[1])), (float(v[2]), float(v[3])), float(v[YAW]),
                      float(v[YAW_RATE]), held.position,
                      (float(v[RATE_CHANGE][0]), float(v[RATE_CHANGE][1])), held.flying)

    def held(self) -> Held:
        """The sample as an edge holds it (in PAPER_SHARES order)."""
        return Held(self.tick, np.array([*self.w, *self.rate, *self.rate_change, self.yaw, self.yaw_rate]),
                    self.position, self.flying)


@dataclass(frozen=True)
class Output:
    """The commands of one tick and the samples to send, for the R receivers."""

    thrust: np.ndarray
    """(R,) [N]"""
    torque: np.ndarray
    """(R, 3) [N·m]"""
    shared: np.ndarray
    """(R, S) every receiver's shared values, in its law's ``shares`` order"""
    position: np.ndarray
    """(R, 2) [m]"""
    age: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """(R,) age in ticks of the oldest neighbour sample each command used (0: none used)"""
    changes: tuple[tuple[str, str, bool, str], ...] = field(default=())
    """edges that became unavailable or available again this tick:
    (sender, receiver, available, why)"""

    @property
    def w(self) -> np.ndarray:
        """(R, 2) [m/s³] each receiver's w (every law shares it: formation_core.law)"""
        return self.shared[:, W]

    def held(self, row: int, tick: int, flying: bool = True) -> Held:
        """Receiver ``row``'s sample of ``tick``, of any law."""
        p = self.position[row]
        return Held(tick, self.shared[row].copy(), (float(p[0]), float(p[1])), flying)

    def sample(self, row: int, tick: int, flying: bool = True) -> Sample:
        """Receiver ``row``'s sample of ``tick``, of the paper's law (its shares)."""
        return Sample.of(self.held(row, tick, flying))


def leaving(tick: int, width: int) -> Held:
    """The sample an agent sends when its vehicle stops flying the formation (its values do
    not matter: the receivers drop the edge)."""
    return Held(tick, np.zeros(width), (0.0, 0.0), False)


class FormationController:
    """``command(tick, states, leader)`` once per tick (ticks in order); samples come in
    through :meth:`deliver` (the engine: ``book.deliver_all``) at any time before the tick that uses
    them."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        r = len(config.receivers)
        if len(config.offsets.initial) != r:
            raise ValueError(f'{r} receivers but {len(config.offsets.initial)} offsets')
        law = load_law(config.law)
        self.law = law(config, dict(config.law_params))
        self.shares = law.shares
        """the names of the values every sample carries (the law's)"""
        self.book = EdgeBook(config.receivers, config.edges, config.phase_starts, config.control_dt,
                             config.silence_timeout, config.seed, len(law.shares))
        self.senders = self.book.senders

    # -- incoming samples (formation_core.edge_book) ---------------------------------------
    def edges_from(self, sender: str) -> list[int]:
        """The edges on which ``sender``'s samples arrive."""
        return self.book.edges_from(sender)

    def deliver(self, sender: str, sample: Sample | Held) -> None:
        """A sample of ``sender`` arrived; a sender that is no in-neighbour is an error."""
        self.book.deliver(sender, sample.held() if isinstance(sample, Sample) else sample)

    def awaited(self, tick: int) -> list[str]:
        """See :meth:`EdgeBook.awaited`."""
        return self.book.awaited(tick)

    def heard(self, sender: str) -> bool:
        """See :meth:`EdgeBook.heard`."""
        return self.book.heard(sender)

    def silence(self, sender: str) -> None:
        """See :meth:`EdgeBook.silence`."""
        self.book.silence(sender)

    def retune(self, gains: ControlGains) -> None:
        """Use ``gains`` from the next command on (a live tuning of an agent's own loops)."""
        self._reconfigure(replace(self.config, gains=gains))

    def change_shape(self, change: ShapeChange) -> None:
        """Follow a formation change; ``change.offsets`` holds the receivers' rows."""
        self._reconfigure(replace(self.config, offsets=self.config.offsets.then(change)))

    def _reconfigure(self, config: ControllerConfig) -> None:
        self.config = self.law.config = config

    # -- each tick -------------------------------------------------------------------------
    def command(self, tick: int, states: np.ndarray, leader: LeaderInput | None = None) -> Output:
        """Commands of ``tick`` for the receivers' states ``(R, 13)`` [measured]."""
        book = self.book
        book.take(tick)
        position = states[:, HORIZONTAL_POSITION]
        changes = book.availability(tick, position)
        in_use = book.in_use(tick)
        neighbours = Neighbours(book.values[in_use.edges], in_use.age, in_use.receivers,
                                in_use.weights, in_use.edges)
        command = self.law.update(tick, states, neighbours, leader)
        if len(in_use.age) > FEW_ROWS:
            oldest = np.zeros(len(self.config.receivers), dtype=np.int64)
            np.maximum.at(oldest, in_use.receivers, in_use.age)
        else:  # a node's few edges: numpy's ufunc.at costs more than the loop
            ages = [0] * len(self.config.receivers)
            for row, age in zip(in_use.receivers.tolist(), in_use.age.tolist(), strict=True):
                ages[row] = max(ages[row], age)
            oldest = np.array(ages, dtype=np.int64)
        return Output(command.thrust, command.torque, command.shared, position.copy(), oldest, changes)


def controller_config(scenario: Scenario, receivers: tuple[str, ...],
                      kernels: str = 'light') -> ControllerConfig:
    """The controller of ``receivers`` (one agent in its node, every agent in the engine)
    in a scenario: each receiver's in-edges over every topology phase, in the order the
    topology lists them, so that each receiver sums its neighbours in the same order
    wherever it is computed."""
    topology = scenario.phases
    edges = []
    for row, agent in enumerate(receivers):
        table = topology.weights(agent)
        for column, sender in enumerate(topology.in_neighbours(agent)):
            edges.append(Edge(sender, row, tuple(phase[column] for phase in table),
                              scenario.links.get((sender, agent), LinkConfig())))
    rows = [scenario.index(a) for a in receivers]
    leader = receivers.index(scenario.leader) if scenario.leader in receivers \
        and scenario.reference is not None else None
    return ControllerConfig(
        receivers=tuple(receivers), edges=tuple(edges),
        offsets=OffsetSchedule(scenario.offsets[rows]), leader=leader,
        altitude=float(scenario.altitude), gains=scenario.gains, vehicle=scenario.vehicle,
        tracking=scenario.tracking, control_dt=scenario.timing.control_dt,
        phase_starts=topology.starts, silence_timeout=scenario.safety.neighbour_timeout,
        seed=scenario.seed, kernels=kernels, law=scenario.law, law_params=scenario.law_params)
