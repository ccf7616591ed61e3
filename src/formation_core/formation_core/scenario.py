"""Scenario files: one YAML per scenario, the single source of truth of a run.

:func:`load_scenario` / :func:`parse_scenario` validate everything at once and raise
:class:`ScenarioError` listing every problem as ``key.path: what is wrong (got ...)``.
The format is documented in ``docs/scenario-format.md``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from formation_core.control import ControlGains
from formation_core.disturbance import Disturbances, NoiseConfig, WindConfig
from formation_core.dynamics import VehicleParams
from formation_core.failsafe import FailsafeConfig
from formation_core.fleet import InitialState, PlantConfig
from formation_core.formation import FormationError, RelativeOffset, centred, offsets_from_relative
from formation_core.graph import Edge, Graph, Topology
from formation_core.links import LinkConfig
from formation_core.reference import (CircleReference, HoverReference, LissajousReference, Reference,
                                      WaypointReference)
from formation_core.tracking import MODES, Tracking
from formation_core.safety import ON_CRASH, SafetyConfig
from formation_core.timing import Timing

AGENT_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
COMPRESSIONS = ('zstd', 'lz4', 'none')


class ScenarioError(ValueError):
    """A scenario that cannot be flown; ``problems`` holds one line per culprit."""

    def __init__(self, source: str, problems: list[str]) -> None:
        self.source = source
        self.problems = problems
        super().__init__(f'{source}: invalid scenario\n' + '\n'.join(f'  {p}' for p in problems))


@dataclass(frozen=True)
class LoggingConfig:
    compression: str = 'zstd'
    chunk_size: int = 262144
    """[bytes] target uncompressed chunk size; small chunks lose little after a crash"""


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
    reference: Reference | None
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
    source_text: str = field(repr=False, default='')
    """The YAML text the scenario was read from (recorded in the log)."""

    @property
    def phases(self) -> Topology:
        """The topology over time (one phase when the graph does not switch)."""
        return self.topology if self.topology is not None else Topology.fixed(self.graph)

    @property
    def n_agents(self) -> int:
        return len(self.agents)

    def index(self, agent: str) -> int:
        return self.graph.index(agent)

    @property
    def altitude(self) -> float:
        """Desired altitude z^d [m] when holding (reference altitude, or 1 m without one)."""
        return self.reference.sample(0.0)[0, 2] if self.reference is not None else 1.0


class _Checker:
    """Collects problems with their key paths."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def fail(self, path: str, message: str) -> None:
        self.problems.append(f'{path}: {message}')

    def mapping(self, node: Any, path: str, required: tuple[str, ...],
                optional: tuple[str, ...] = ()) -> dict | None:
        if not isinstance(node, dict):
            self.fail(path, f'must be a mapping (got {_show(node)})')
            return None
        for key in node:
            if key not in required and key not in optional:
                allowed = ', '.join(required + optional)
                self.fail(f'{path}.{key}', f'unknown key (allowed here: {allowed})')
        for key in required:
            if key not in node:
                self.fail(f'{path}.{key}', 'missing required key')
        return node

    def number(self, node: Any, path: str, *, gt: float | None = None, ge: float | None = None,
               lt: float | None = None, le: float | None = None) -> float | None:
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            self.fail(path, f'must be a number (got {_show(node)})')
            return None
        value = float(node)
        if not math.isfinite(value):
            self.fail(path, f'must be finite (got {node})')
            return None
        for bound, ok, word in ((gt, lambda v, b: v > b, '>'), (ge, lambda v, b: v >= b, '>='),
                                (lt, lambda v, b: v < b, '<'), (le, lambda v, b: v <= b, '<=')):
            if bound is not None and not ok(value, bound):
                self.fail(path, f'must be {word} {bound:g} (got {_show(node)})')
                return None
        return value

    def integer(self, node: Any, path: str, *, ge: int | None = None) -> int | None:
        if isinstance(node, bool) or not isinstance(node, int):
            self.fail(path, f'must be an integer (got {_show(node)})')
            return None
        if ge is not None and node < ge:
            self.fail(path, f'must be >= {ge} (got {node})')
            return None
        return node

    def vector(self, node: Any, path: str, length: int, **bounds: float) -> tuple[float, ...] | None:
        if not isinstance(node, (list, tuple)) or len(node) != length:
            self.fail(path, f'must be a list of {length} numbers (got {_show(node)})')
            return None
        values = [self.number(v, f'{path}[{i}]', **bounds) for i, v in enumerate(node)]
        return None if any(v is None for v in values) else tuple(values)  # type: ignore[misc]

    def string(self, node: Any, path: str) -> str | None:
        if not isinstance(node, str) or not node:
            self.fail(path, f'must be a non-empty string (got {_show(node)})')
            return None
        return node

    def choice(self, node: Any, path: str, options: tuple[str, ...], fallback: str) -> str:
        """``node`` if it is one of ``options``, else the fallback (and a problem)."""
        if node not in options:
            self.fail(path, f'must be one of {", ".join(options)} (got {_show(node)})')
            return fallback
        return node

    def agent(self, node: Any, path: str, agents: tuple[str, ...]) -> str | None:
        name = self.string(node, path)
        if name is not None and name not in agents:
            self.fail(path, f'unknown agent {name!r} (agents: {", ".join(agents)})')
            return None
        return name


def _show(node: Any) -> str:
    if node is None:
        return 'nothing'
    text = repr(node) if isinstance(node, str) else str(node)
    return text if len(text) <= 60 else text[:57] + '...'


TOP_REQUIRED = ('agents', 'graph', 'formation', 'gains', 'initial', 'timing')
TOP_OPTIONAL = ('name', 'description', 'seed', 'leader', 'reference', 'vehicle', 'logging',
                'tracking', 'links', 'disturbances', 'safety')


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; :class:`ScenarioError` on any problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), [f'(file): cannot be read: {exc}']) from None
    return parse_scenario(text, source=str(path), default_name=path.stem)


def parse_scenario(text: str, source: str = '<scenario>', default_name: str = 'scenario') -> Scenario:
    """Validate scenario YAML text; :class:`ScenarioError` lists every problem."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ScenarioError(source, [f'(file): not valid YAML{where}: '
                                     f'{getattr(exc, "problem", None) or exc}']) from None
    if data is None:
        raise ScenarioError(source, ['(file): empty scenario file'])
    check = _Checker()
    top = check.mapping(data, '(top level)', TOP_REQUIRED, TOP_OPTIONAL)
    if top is None:
        raise ScenarioError(source, check.problems)
    check.problems = [p.replace('(top level).', '') for p in check.problems]

    name = check.string(top.get('name', default_name), 'name') or default_name
    description = top.get('description', '')
    if not isinstance(description, str):
        check.fail('description', f'must be a string (got {_show(description)})')
        description = ''
    seed = check.integer(top.get('seed', 0), 'seed', ge=0) or 0

    agents = _agents(check, top.get('agents'))
    leader = _leader(check, top, agents)
    tracking = _tracking(check, top.get('tracking', {}))
    topology = _graph(check, top.get('graph'), agents, leader, tracking.mode)
    graph = topology.graphs[0]
    offsets = _formation(check, top.get('formation'), agents)
    gains = _gains(check, top.get('gains'))
    vehicle = _vehicle(check, top.get('vehicle', {}))
    initial = _initial(check, top.get('initial'), agents)
    reference = _reference(check, top.get('reference')) if 'reference' in top else None
    if leader is not None and 'reference' not in top:
        check.fail('reference', 'a leader is set but there is no reference for it to track')
    timing = _timing(check, top.get('timing'))
    logging_cfg = _logging(check, top.get('logging', {}))
    links = _links(check, top['links'], topology) if 'links' in top else {}
    disturbances = _disturbances(check, top['disturbances']) if 'disturbances' in top \
        else Disturbances()
    safety = _safety(check, top['safety']) if 'safety' in top else SafetyConfig()

    if check.problems:
        raise ScenarioError(source, check.problems)
    return Scenario(name=name, description=description, seed=seed, agents=agents, leader=leader,
                    graph=graph, offsets=offsets, gains=gains, vehicle=vehicle, initial=initial,
                    reference=reference, timing=timing, logging=logging_cfg, tracking=tracking,
                    topology=topology if topology.switching else None, links=links,
                    disturbances=disturbances, safety=safety,
                    source_text=text)


def _agents(check: _Checker, node: Any) -> tuple[str, ...]:
    if not isinstance(node, list) or not node:
        check.fail('agents', f'must be a non-empty list of agent names (got {_show(node)})')
        return ()
    names: list[str] = []
    for i, item in enumerate(node):
        if not isinstance(item, str) or not AGENT_NAME.match(item):
            check.fail(f'agents[{i}]', 'must be a name of letters, digits and _ starting with a '
                                       f'letter, usable as a ROS namespace (got {_show(item)})')
        elif item in names:
            check.fail(f'agents[{i}]', f'duplicate agent {item!r}')
        else:
            names.append(item)
    return tuple(names)


def _leader(check: _Checker, top: dict, agents: tuple[str, ...]) -> str | None:
    if 'leader' in top:
        if top['leader'] is None:
            return None
        return check.agent(top['leader'], 'leader', agents)
    # The paper's leader is agent 1 whenever there is a reference to track.
    return agents[0] if agents and 'reference' in top else None


def _graph(check: _Checker, node: Any, agents: tuple[str, ...], leader: str | None,
           mode: str) -> Topology:
    empty = Topology.fixed(Graph(agents, ()))
    graph_node = check.mapping(node, 'graph', ('edges',), ('directed', 'switches'))
    if graph_node is None:
        return empty
    directed = graph_node.get('directed', True)
    if not isinstance(directed, bool):
        check.fail('graph.directed', f'must be true or false (got {_show(directed)})')
        directed = True
    first = _edges(check, graph_node.get('edges'), 'graph.edges', agents, directed, leader, mode,
                   'edges' in graph_node)
    if first is None:
        return empty
    starts, graphs = [0.0], [first]
    switches = graph_node.get('switches', [])
    if not isinstance(switches, list):
        check.fail('graph.switches', f'must be a list of {{at, edges}} (got {_show(switches)})')
        switches = []
    for i, item in enumerate(switches):
        path = f'graph.switches[{i}]'
        sw = check.mapping(item, path, ('at', 'edges'))
        if sw is None or 'at' not in sw or 'edges' not in sw:
            continue
        at = check.number(sw['at'], f'{path}.at', gt=starts[-1])
        phase = _edges(check, sw['edges'], f'{path}.edges', agents, directed, leader, mode, True)
        if at is not None and phase is not None:
            starts.append(at)
            graphs.append(phase)
    return Topology(tuple(starts), tuple(graphs))


def _edges(check: _Checker, edges_node: Any, path: str, agents: tuple[str, ...], directed: bool,
           leader: str | None, mode: str, given: bool) -> Graph | None:
    """One phase's edges, checked for what the tracking law needs of the graph."""
    if not isinstance(edges_node, list) or not edges_node:
        if given:
            check.fail(path, f'must be a non-empty list of edges (got {_show(edges_node)})')
        return None
    before = len(check.problems)
    edges: list[Edge] = []
    seen: set[tuple[str, str]] = set()
    for i, item in enumerate(edges_node):
        parsed = _edge(check, item, f'{path}[{i}]', agents)
        if parsed is None:
            continue
        sender, receiver, weight = parsed
        pairs = [(sender, receiver)] + ([] if directed else [(receiver, sender)])
        for pair in pairs:
            if pair in seen:
                check.fail(f'{path}[{i}]', f'duplicate edge {pair[0]} -> {pair[1]}')
            seen.add(pair)
            edges.append(Edge(pair[0], pair[1], weight))
    graph = Graph(agents, tuple(edges))
    if not agents or len(check.problems) > before or any(p.startswith('agents') for p in check.problems):
        return graph
    props = graph.properties()
    if not props.has_spanning_tree:
        check.fail(path, 'the graph has no spanning tree: no agent\'s data reaches every '
                         'other agent, so the agents cannot agree on a formation')
    elif leader is not None and mode == 'consensus':
        missed = graph.reaches_all_from(leader)
        if missed:
            check.fail(path, f'consensus tracking needs the leader {leader}\'s data to reach every '
                             f'agent along directed edges (so that L + B is non-singular); it does '
                             f'not reach {", ".join(missed)}')
    elif leader is not None and not props.balanced:
        culprits = ', '.join(f'{a} in-out={d:+g}' for a, d in props.imbalance.items() if abs(d) > 1e-12)
        check.fail(path, 'the centroid term (77) needs a balanced graph (weighted in-degree '
                         '= out-degree at every agent, so that 1ᵀL = 0 and the centroid of w '
                         f'moves only with u_CM); unbalanced at: {culprits}. '
                         'Make the graph balanced, set tracking.mode: consensus, or set leader: null')
    return graph


LINK_KEYS = ('delay', 'jitter', 'drop', 'range')


def _link(check: _Checker, node: dict, path: str, base: LinkConfig) -> LinkConfig:
    before = len(check.problems)
    delay = check.number(node.get('delay', base.delay), f'{path}.delay', ge=0.0)
    jitter = check.number(node.get('jitter', base.jitter), f'{path}.jitter', ge=0.0)
    drop = check.number(node.get('drop', base.drop), f'{path}.drop', ge=0.0, lt=1.0)
    reach = node.get('range', base.range)
    reach = None if reach is None else check.number(reach, f'{path}.range', gt=0.0)
    if len(check.problems) > before:
        return base
    return LinkConfig(delay, jitter, drop, reach)  # type: ignore[arg-type]


def _links(check: _Checker, node: Any, topology: Topology) -> dict[tuple[str, str], LinkConfig]:
    table = check.mapping(node, 'links', (), LINK_KEYS + ('edges',))
    if table is None:
        return {}
    base = _link(check, table, 'links', LinkConfig())
    pairs = {(e.sender, e.receiver) for g in topology.graphs for e in g.edges}
    out = {pair: base for pair in pairs}
    overrides = table.get('edges', [])
    if not isinstance(overrides, list):
        check.fail('links.edges', f'must be a list of {{from, to, ...}} (got {_show(overrides)})')
        return out
    for i, item in enumerate(overrides):
        path = f'links.edges[{i}]'
        entry = check.mapping(item, path, ('from', 'to'), LINK_KEYS)
        if entry is None or 'from' not in entry or 'to' not in entry:
            continue
        pair = (entry['from'], entry['to'])
        if pair not in pairs:
            check.fail(path, f'{pair[0]} -> {pair[1]} is not an edge of the graph')
            continue
        out[pair] = _link(check, entry, path, base)
    return out if any(link.impaired for link in out.values()) else {}


def _safety(check: _Checker, node: Any) -> SafetyConfig:
    sec = check.mapping(node, 'safety', (), ('max_tilt', 'min_altitude', 'max_altitude', 'on_crash',
                                             'command_timeout'))
    if sec is None:
        return SafetyConfig()
    default = SafetyConfig()
    tilt = check.number(sec.get('max_tilt', default.max_tilt), 'safety.max_tilt', gt=0.0,
                        le=math.pi)
    low = check.number(sec.get('min_altitude', default.min_altitude), 'safety.min_altitude')
    high = check.number(sec.get('max_altitude', default.max_altitude), 'safety.max_altitude')
    policy = check.choice(sec.get('on_crash', default.on_crash), 'safety.on_crash', ON_CRASH,
                          default.on_crash)
    timeout = check.number(sec.get('command_timeout', default.command_timeout),
                           'safety.command_timeout', ge=0.0)
    if None in (tilt, low, high, timeout):
        return default
    if high <= low:  # type: ignore[operator]
        check.fail('safety.max_altitude', f'must be > safety.min_altitude {low:g} (got {high:g})')
        return default
    return SafetyConfig(tilt, low, high, policy, timeout)  # type: ignore[arg-type]


def _disturbances(check: _Checker, node: Any) -> Disturbances:
    top = check.mapping(node, 'disturbances', (), ('noise', 'wind'))
    if top is None:
        return Disturbances()
    noise, wind = NoiseConfig(), WindConfig()
    if 'noise' in top:
        sec = check.mapping(top['noise'], 'disturbances.noise', (),
                            ('position', 'velocity', 'attitude', 'angular_velocity'))
        if sec is not None:
            values = {k: check.number(sec[k], f'disturbances.noise.{k}', ge=0.0) for k in sec
                      if k in ('position', 'velocity', 'attitude', 'angular_velocity')}
            if None not in values.values():
                noise = NoiseConfig(**values)  # type: ignore[arg-type]
    if 'wind' in top:
        sec = check.mapping(top['wind'], 'disturbances.wind', (),
                            ('mean', 'gust_std', 'gust_time', 'drag'))
        if sec is not None:
            mean = check.vector(sec.get('mean', [0.0, 0.0, 0.0]), 'disturbances.wind.mean', 3)
            std = check.number(sec.get('gust_std', 0.0), 'disturbances.wind.gust_std', ge=0.0)
            tau = check.number(sec.get('gust_time', 2.0), 'disturbances.wind.gust_time', gt=0.0)
            drag = check.number(sec.get('drag', 0.01), 'disturbances.wind.drag', ge=0.0)
            if None not in (mean, std, tau, drag):
                wind = WindConfig(mean, std, tau, drag)  # type: ignore[arg-type]
    return Disturbances(noise, wind)


def _tracking(check: _Checker, node: Any) -> Tracking:
    trk = check.mapping(node, 'tracking', (), ('mode', 'gamma'))
    if trk is None:
        return Tracking()
    mode = check.choice(trk.get('mode', 'paper'), 'tracking.mode', MODES, 'paper')
    gamma = check.number(trk.get('gamma', 1.0), 'tracking.gamma', gt=0.0)
    return Tracking(mode, 1.0 if gamma is None else gamma)


def _edge(check: _Checker, item: Any, path: str,
          agents: tuple[str, ...]) -> tuple[str, str, float] | None:
    if isinstance(item, dict):
        node = check.mapping(item, path, ('from', 'to'), ('weight',))
        if node is None or 'from' not in node or 'to' not in node:
            return None
        raw = [node['from'], node['to'], node.get('weight', 1.0)]
        names = (f'{path}.from', f'{path}.to', f'{path}.weight')
    elif isinstance(item, list) and len(item) in (2, 3):
        raw = list(item) + ([1.0] if len(item) == 2 else [])
        names = (f'{path}[0]', f'{path}[1]', f'{path}[2]')
    else:
        check.fail(path, 'must be [sender, receiver], [sender, receiver, weight] or '
                         f'{{from: sender, to: receiver, weight: w}} (got {_show(item)})')
        return None
    sender = check.agent(raw[0], names[0], agents)
    receiver = check.agent(raw[1], names[1], agents)
    weight = check.number(raw[2], names[2], gt=0.0)
    if sender is None or receiver is None or weight is None:
        return None
    if sender == receiver:
        check.fail(path, f'self-loop on {sender}: an agent is not its own neighbour')
        return None
    return sender, receiver, weight


def _formation(check: _Checker, node: Any, agents: tuple[str, ...]) -> np.ndarray:
    zeros = np.zeros((len(agents), 2))
    if not isinstance(node, dict):
        check.fail('formation', f'must be a mapping with offsets or relative (got {_show(node)})')
        return zeros
    check.mapping(node, 'formation', (), ('offsets', 'relative'))
    if ('offsets' in node) == ('relative' in node):
        check.fail('formation', 'give exactly one of offsets (per agent) or relative (per pair)')
        return zeros
    if 'offsets' in node:
        table = check.mapping(node['offsets'], 'formation.offsets', agents)
        if table is None:
            return zeros
        rows = [check.vector(table.get(a), f'formation.offsets.{a}', 2) if a in table else None
                for a in agents]
        if any(r is None for r in rows):
            return zeros
        return centred(np.array(rows))
    relations = _relations(check, node['relative'], agents)
    if relations is None or not agents:
        return zeros
    try:
        return offsets_from_relative(agents, relations)
    except FormationError as exc:
        check.fail('formation.relative', str(exc))
        return zeros


def _relations(check: _Checker, node: Any,
               agents: tuple[str, ...]) -> tuple[RelativeOffset, ...] | None:
    if not isinstance(node, list) or not node:
        check.fail('formation.relative', f'must be a non-empty list of {{a, b, offset}} '
                                         f'(got {_show(node)})')
        return None
    out: list[RelativeOffset] = []
    ok = True
    for i, item in enumerate(node):
        path = f'formation.relative[{i}]'
        rel = check.mapping(item, path, ('a', 'b', 'offset'))
        if rel is None or any(k not in rel for k in ('a', 'b', 'offset')):
            ok = False
            continue
        a = check.agent(rel['a'], f'{path}.a', agents)
        b = check.agent(rel['b'], f'{path}.b', agents)
        vec = check.vector(rel['offset'], f'{path}.offset', 2)
        if a is None or b is None or vec is None:
            ok = False
        elif a == b:
            check.fail(path, f'a relation of {a} with itself')
            ok = False
        else:
            out.append(RelativeOffset(a, b, (vec[0], vec[1])))
    return tuple(out) if ok else None


def _gains(check: _Checker, node: Any) -> ControlGains:
    fallback = ControlGains(1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    gains = check.mapping(node, 'gains', ('lambda', 'altitude'),
                          ('yaw_damping', 'centroid', 'disturbance_observer'))
    if gains is None:
        return fallback
    lam = check.number(gains.get('lambda'), 'gains.lambda', gt=0.0) if 'lambda' in gains else None
    alt = check.mapping(gains.get('altitude'), 'gains.altitude', ('a1', 'a2')) \
        if 'altitude' in gains else None
    a1 = check.number(alt.get('a1'), 'gains.altitude.a1', gt=0.0) if alt and 'a1' in alt else None
    a2 = check.number(alt.get('a2'), 'gains.altitude.a2', gt=0.0) if alt and 'a2' in alt else None
    yaw = check.number(gains['yaw_damping'], 'gains.yaw_damping', gt=0.0) \
        if 'yaw_damping' in gains else lam
    k, sat = 1.0, 1.0
    if 'centroid' in gains:
        cen = check.mapping(gains['centroid'], 'gains.centroid', ('k', 'saturation'))
        if cen is not None:
            k = check.number(cen.get('k'), 'gains.centroid.k', gt=0.0) if 'k' in cen else None
            sat = check.number(cen.get('saturation'), 'gains.centroid.saturation', gt=0.0) \
                if 'saturation' in cen else None
    observer = check.number(gains.get('disturbance_observer', 0.0), 'gains.disturbance_observer',
                            ge=0.0)
    values = (lam, a1, a2, yaw, k, sat, observer)
    if any(v is None for v in values):
        return fallback
    return ControlGains(*values)  # type: ignore[arg-type]


def _vehicle(check: _Checker, node: Any) -> VehicleParams:
    default = VehicleParams()
    veh = check.mapping(node, 'vehicle', (),
                        ('mass', 'inertia', 'gravity', 'max_thrust', 'max_torque'))
    if veh is None:
        return default
    mass = check.number(veh.get('mass', default.mass), 'vehicle.mass', gt=0.0)
    inertia = check.vector(veh.get('inertia', list(default.inertia)), 'vehicle.inertia', 3, gt=0.0)
    gravity = check.number(veh.get('gravity', default.gravity), 'vehicle.gravity', gt=0.0)
    max_thrust = check.number(veh.get('max_thrust', default.max_thrust), 'vehicle.max_thrust', gt=0.0)
    max_torque = check.vector(veh.get('max_torque', list(default.max_torque)),
                              'vehicle.max_torque', 3, gt=0.0)
    if None in (mass, inertia, gravity, max_thrust, max_torque):
        return default
    if max_thrust <= mass * gravity:  # type: ignore[operator]
        check.fail('vehicle.max_thrust', f'must exceed the weight m g = {mass * gravity:.4g} N '
                                         f'or the vehicle cannot hover (got {max_thrust:g})')
        return default
    return VehicleParams(mass, inertia, gravity, max_thrust, max_torque)  # type: ignore[arg-type]


def _initial(check: _Checker, node: Any, agents: tuple[str, ...]) -> tuple[InitialState, ...]:
    table = check.mapping(node, 'initial', agents)
    if table is None:
        return ()
    states: list[InitialState] = []
    for agent in agents:
        if agent not in table:
            continue
        path = f'initial.{agent}'
        item = check.mapping(table[agent], path, ('position',),
                             ('velocity', 'euler', 'angular_velocity'))
        if item is None:
            continue
        pos = check.vector(item.get('position'), f'{path}.position', 3) if 'position' in item else None
        vel = check.vector(item.get('velocity', [0.0, 0.0, 0.0]), f'{path}.velocity', 3)
        euler = check.vector(item.get('euler', [0.0, 0.0, 0.0]), f'{path}.euler', 3)
        if euler is not None and max(abs(euler[0]), abs(euler[1])) >= math.pi / 2:
            check.fail(f'{path}.euler', f'roll and pitch must be within ±π/2 (got {list(euler)})')
            euler = None
        rate = check.vector(item.get('angular_velocity', [0.0, 0.0, 0.0]),
                            f'{path}.angular_velocity', 3)
        if None not in (pos, vel, euler, rate):
            states.append(InitialState(pos, vel, euler, rate))  # type: ignore[arg-type]
    return tuple(states)


REFERENCE_TYPES = ('hover', 'circle', 'waypoints', 'lissajous')


def parse_reference(node: Any, source: str = '<reference>') -> Reference:
    """A reference mapping as under a scenario's ``reference`` key; ScenarioError if invalid."""
    check = _Checker()
    ref = _reference(check, node)
    if check.problems or ref is None:
        raise ScenarioError(source, check.problems or ['reference: invalid'])
    return ref


def parse_formation(node: Any, agents: tuple[str, ...], source: str = '<formation>') -> np.ndarray:
    """Centred offsets (N, 2) of a mapping as under a scenario's ``formation`` key."""
    check = _Checker()
    offsets = _formation(check, node, agents)
    if check.problems:
        raise ScenarioError(source, check.problems)
    return offsets


def _keys(check: _Checker, node: dict, required: tuple[str, ...],
          optional: tuple[str, ...]) -> dict | None:
    """The reference mapping if it has every required key (problems listed otherwise)."""
    ref = check.mapping(node, 'reference', ('type',) + required, optional)
    return None if ref is None or any(k not in ref for k in required) else ref


def _reference(check: _Checker, node: Any) -> Reference | None:
    if not isinstance(node, dict) or 'type' not in node:
        check.fail('reference', f'must be a mapping with a type: {", ".join(REFERENCE_TYPES)} '
                                f'(got {_show(node)})')
        return None
    kind = node['type']
    if kind == 'hover':
        ref = check.mapping(node, 'reference', ('type', 'position', 'altitude'))
        if ref is None or 'position' not in ref or 'altitude' not in ref:
            return None
        pos = check.vector(ref['position'], 'reference.position', 2)
        alt = check.number(ref['altitude'], 'reference.altitude', gt=0.0)
        return None if pos is None or alt is None else HoverReference(pos, alt)  # type: ignore[arg-type]
    if kind == 'circle':
        ref = _keys(check, node, ('center', 'radius', 'speed', 'altitude'), ('phase',))
        if ref is None:
            return None
        center = check.vector(ref['center'], 'reference.center', 2)
        radius = check.number(ref['radius'], 'reference.radius', gt=0.0)
        speed = check.number(ref['speed'], 'reference.speed')
        alt = check.number(ref['altitude'], 'reference.altitude', gt=0.0)
        phase = check.number(ref.get('phase', 0.0), 'reference.phase')
        if None in (center, radius, speed, alt, phase):
            return None
        return CircleReference(center, radius, speed, alt, phase)  # type: ignore[arg-type]
    if kind == 'waypoints':
        ref = check.mapping(node, 'reference', ('type', 'points', 'durations'))
        if ref is None or 'points' not in ref or 'durations' not in ref:
            return None
        points, durations = ref['points'], ref['durations']
        if not isinstance(points, list) or len(points) < 2:
            check.fail('reference.points', f'must be a list of at least 2 [x, y, z] points '
                                           f'(got {_show(points)})')
            return None
        pts = [check.vector(p, f'reference.points[{i}]', 3) for i, p in enumerate(points)]
        if not isinstance(durations, list) or len(durations) != len(points) - 1:
            check.fail('reference.durations', f'must be a list of {len(points) - 1} segment '
                                              f'durations (got {_show(durations)})')
            return None
        durs = [check.number(d, f'reference.durations[{i}]', gt=0.0) for i, d in enumerate(durations)]
        for i, p in enumerate(pts):
            if p is not None and p[2] <= 0.0:
                check.fail(f'reference.points[{i}][2]', f'altitude must be > 0 (got {p[2]:g})')
                return None
        if None in pts or None in durs:
            return None
        return WaypointReference(tuple(pts), tuple(durs))  # type: ignore[arg-type]
    if kind == 'lissajous':
        ref = _keys(check, node, ('center', 'amplitude', 'frequency', 'altitude'), ('phase',))
        if ref is None:
            return None
        center = check.vector(ref['center'], 'reference.center', 2)
        amplitude = check.vector(ref['amplitude'], 'reference.amplitude', 2, ge=0.0)
        frequency = check.vector(ref['frequency'], 'reference.frequency', 2, ge=0.0)
        alt = check.number(ref['altitude'], 'reference.altitude', gt=0.0)
        phase = check.vector(ref.get('phase', [0.0, 0.0]), 'reference.phase', 2)
        if None in (center, amplitude, frequency, alt, phase):
            return None
        return LissajousReference(center, amplitude, frequency, alt, phase)  # type: ignore[arg-type]
    check.fail('reference.type', f'must be one of {", ".join(REFERENCE_TYPES)} (got {_show(kind)})')
    return None


def _timing(check: _Checker, node: Any) -> Timing:
    fallback = Timing(1.0, 100.0, 1000.0)
    tim = check.mapping(node, 'timing', ('duration',), ('control_rate', 'physics_rate'))
    if tim is None or 'duration' not in tim:
        return fallback
    duration = check.number(tim['duration'], 'timing.duration', gt=0.0)
    control = check.number(tim.get('control_rate', 100.0), 'timing.control_rate', gt=0.0, le=10000.0)
    physics = check.number(tim.get('physics_rate', 1000.0), 'timing.physics_rate', gt=0.0, le=1e6)
    if None in (duration, control, physics):
        return fallback
    ratio = physics / control  # type: ignore[operator]
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
        check.fail('timing.physics_rate', f'must be a whole multiple of control_rate {control:g} Hz '
                                          f'(got {physics:g})')
        return fallback
    if abs(1e9 / control - round(1e9 / control)) > 1e-6:  # type: ignore[operator]
        check.fail('timing.control_rate', f'must give a whole number of nanoseconds per tick '
                                          f'(got {control:g})')
        return fallback
    return Timing(duration, control, physics)  # type: ignore[arg-type]


def _logging(check: _Checker, node: Any) -> LoggingConfig:
    log = check.mapping(node, 'logging', (), ('compression', 'chunk_size'))
    if log is None:
        return LoggingConfig()
    compression = check.choice(log.get('compression', 'zstd'), 'logging.compression', COMPRESSIONS,
                               'zstd')
    chunk = check.integer(log.get('chunk_size', 262144), 'logging.chunk_size', ge=1024)
    return LoggingConfig(compression, chunk or 262144)


def plant_config(scenario: Scenario, failsafe: FailsafeConfig = FailsafeConfig()) -> PlantConfig:
    """The plant (formation_core.fleet) of a scenario."""
    return PlantConfig(vehicle=scenario.vehicle, timing=scenario.timing, safety=scenario.safety,
                       failsafe=failsafe, disturbances=scenario.disturbances, seed=scenario.seed)
