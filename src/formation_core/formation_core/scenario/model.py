"""What a validated scenario is: :class:`Scenario` and the error of one that is not."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation_core.control import ControlGains
from formation_core.disturbance import Disturbances
from formation_core.dynamics import VehicleParams
from formation_core.errors import Requirements
from formation_core.failsafe import FailsafeConfig
from formation_core.fleet import InitialState, PlantConfig
from formation_core.graph import Graph, Topology
from formation_core.law import DEFAULT_LAW
from formation_core.links import LinkConfig
from formation_core.reference import FileReference
from formation_core.safety import SafetyConfig
from formation_core.timing import Timing
from formation_core.tracking import Tracking, members

COMPRESSIONS = ('zstd', 'lz4', 'none')
HOLD_ALTITUDE = 1.0
"""[m] z^d of a scenario without a reference"""


class ScenarioError(ValueError):
    """A scenario that cannot be flown; ``problems`` holds one line per culprit."""

    def __init__(self, source: str, problems: list[str]) -> None:
        self.source = source
        self.problems = problems
        super().__init__(f'{source}: invalid scenario\n' + '\n'.join(f'  {p}' for p in problems))


@dataclass(frozen=True)
class LoggingConfig:
    """How the recorder writes the run's MCAP file."""

    compression: str = 'zstd'
    """one of COMPRESSIONS"""
    chunk_size: int = 262144
    """[bytes] target uncompressed chunk size; small chunks lose little after a crash"""

    def __post_init__(self) -> None:
        check = Requirements()
        check(self.compression in COMPRESSIONS, 'compression',
              f'must be one of {", ".join(COMPRESSIONS)} (got {self.compression!r})')
        check(self.chunk_size >= 1024, 'chunk_size', f'must be >= 1024 (got {self.chunk_size})')
        check.done()


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario. Agent order is the order of ``agents`` everywhere."""

    name: str
    description: str
    seed: int
    agents: tuple[str, ...]
    leader: str | None
    """Agent that receives the centroid term (77); None flies without reference."""
    graph: Graph
    """the graph at t = 0 (``topology`` holds the switches)"""
    offsets: np.ndarray = field(repr=False)
    """(N, 2) [m], mean zero"""
    gains: ControlGains
    vehicle: VehicleParams
    initial: tuple[InitialState, ...]
    reference: FileReference | None
    timing: Timing
    logging: LoggingConfig
    tracking: Tracking = Tracking()
    topology: Topology | None = None
    """the graph over time; None: ``graph`` throughout"""
    links: dict[tuple[str, str], LinkConfig] = field(default_factory=dict)
    """(sender, receiver) -> impairment of every edge (empty: ideal links)"""
    disturbances: Disturbances = Disturbances()
    """sensor noise and wind (formation_core.disturbance)"""
    safety: SafetyConfig = SafetyConfig()
    """the flight envelope (formation_core.safety)"""
    law: str = DEFAULT_LAW
    """the law every agent flies, ``package.module:Class`` (formation_core.law)"""
    law_params: tuple[tuple[str, float], ...] = ()
    """the law's parameters, every one, name and value (``controller.params`` and defaults)"""
    source_text: str = field(repr=False, default='')
    """The YAML text the scenario was read from (recorded in the log)."""

    @property
    def phases(self) -> Topology:
        """The topology over time (one phase when the graph does not switch)."""
        return self.topology if self.topology is not None else Topology.fixed(self.graph)

    @property
    def has_leader_node(self) -> bool:
        """Whether the run has a leader node: a leader agent and a reference to track."""
        return self.leader is not None and self.reference is not None

    @property
    def leader_listens_to(self) -> tuple[str, ...]:
        """The agents whose consensus samples the leader node subscribes to (none without a
        leader node): the one rule fly, graph and params read."""
        if self.leader is None or self.reference is None:
            return ()
        return members(self.agents, self.leader, self.tracking.mode)

    @property
    def n_agents(self) -> int:
        """N, the number of agents."""
        return len(self.agents)

    def index(self, agent: str) -> int:
        """The row of ``agent`` in every (N, ...) array of the run."""
        return self.graph.index(agent)

    @property
    def altitude(self) -> float:
        """Desired altitude z^d [m] when holding (reference altitude, or HOLD_ALTITUDE)."""
        if self.reference is None:
            return HOLD_ALTITUDE
        return float(self.reference.sample(0.0)[0, 2])


def plant_config(scenario: Scenario, failsafe: FailsafeConfig = FailsafeConfig()) -> PlantConfig:
    """The plant (formation_core.fleet) of a scenario."""
    return PlantConfig(vehicle=scenario.vehicle, timing=scenario.timing, safety=scenario.safety,
                       failsafe=failsafe, disturbances=scenario.disturbances, seed=scenario.seed)
