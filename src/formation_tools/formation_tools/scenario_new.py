"""``formation scenario new``: a valid, commented scenario file from a few choices.

A researcher asks for N agents in a shape, on a graph, tracking a reference, and gets a
file that ``formation check`` accepts and ``formation simulate`` flies to the formation:

- **shapes** (the formation's offsets, ``spacing`` [m] between neighbours): ``ring`` (a
  regular polygon), ``line`` (along x), ``grid`` (rows of ⌈√N⌉), ``wedge`` (a V behind the
  first agent, arms at ±30° from −x), ``random`` (seeded points at least ``spacing`` apart);
- **graphs** (who hears whom, every weight 1): ``cycle`` (i hears i−1, around; undirected:
  i−1 and i+1), ``ring`` (the ring lattice: i hears the ``k`` agents before it around the
  ring; undirected: the ``k`` on each side), ``complete``, ``k-nearest`` (i hears the ``k``
  agents nearest to it in the formation; undirected: i and j are linked when either is
  among the other's ``k`` nearest), ``random`` (each ordered pair, or each pair when
  undirected, an edge with probability ``p``, seeded);
- **references** for the centroid, each starting at the origin, where the formation's
  centre starts: ``hover``, ``circle`` (radius twice the formation's, at least 2 m, 0.4 m/s,
  counter-clockwise), ``figure8`` (a 1:2 Lissajous 3 m x 1.5 m, one lap in 63 s).

The file is then read back by the scenario checker and the sampled-loop check that
``fly`` and ``simulate`` run. A graph the tracking law cannot use (no spanning tree;
unbalanced under the centroid term (77); the leader not reaching everyone under consensus
tracking) or a loop that diverges at the control rate is refused with the checker's reason:
:class:`GeneratorError`. The duration covers eight time constants of the slowest mode
(the smaller of λ and the Laplacian's slowest non-zero eigenvalue; ``formation check``
prints both), so the formation has settled when the run ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import yaml

from formation_core.control import GAIN_DEFAULTS
from formation_core.scenario import ScenarioError, parse_scenario
from formation_core.tracking import MODES, TrackingMode
from formation_tools.options import GRAPHS, NEW_SCENARIO, REFERENCES, SHAPES, VEHICLES

MAX_AGENTS = 1024
"""the largest swarm the generator writes (the checker's spectrum stops at SPECTRUM_LIMIT)"""
SETTLING_TIME_CONSTANTS = 8.0
"""the duration in time constants of the slowest mode: e⁻⁸ ≈ 3e-4 of the initial error left"""
MIN_DURATION, MAX_DURATION = 20.0, 600.0
"""[s] the duration's bounds"""
SCATTER = 0.3
"""the initial positions' scatter about the formation, in spacings (uniform, each axis)"""


class GeneratorError(ValueError):
    """A choice the generator cannot turn into a flyable scenario; the message says why."""


@dataclass(frozen=True)
class Choices:
    """What ``formation scenario new`` was asked for."""

    agents: int = NEW_SCENARIO.agents
    shape: str = NEW_SCENARIO.shape
    spacing: float = NEW_SCENARIO.spacing
    """[m] between neighbouring agents of the shape"""
    graph: str = NEW_SCENARIO.graph
    directed: bool = False
    k: int = NEW_SCENARIO.k
    """neighbours per agent of ``ring`` and ``k-nearest``"""
    p: float | None = None
    """edge probability of ``random`` (None: 2 ln N / N, connected with high probability)"""
    reference: str = NEW_SCENARIO.reference
    tracking: str | None = None
    """tracking.mode; None: ``paper`` on ``hover``, ``consensus`` on a moving reference
    (the paper's law distorts the formation there: :func:`warnings`)"""
    vehicle: str = NEW_SCENARIO.vehicle
    seed: int = NEW_SCENARIO.seed
    name: str | None = None

    @property
    def mode(self) -> str:
        """The tracking mode flown."""
        if self.tracking is not None:
            return self.tracking
        return TrackingMode.PAPER.value if self.reference == 'hover' else TrackingMode.CONSENSUS.value

    def command(self) -> str:
        """The ``formation scenario new`` command line that writes this scenario."""
        words = ['formation scenario new', f'--agents {self.agents}', f'--shape {self.shape}',
                 f'--spacing {self.spacing:g}', f'--graph {self.graph}']
        words += ['--directed'] if self.directed else []
        words += [f'--k {self.k}'] if self.graph in ('ring', 'k-nearest') else []
        words += [f'--p {self.p:g}'] if self.graph == 'random' and self.p is not None else []
        words += [f'--reference {self.reference}', f'--tracking {self.mode}',
                  f'--vehicle {self.vehicle}', f'--seed {self.seed}']
        words += [f'--name {self.name}'] if self.name else []
        return ' '.join(words)

    def problems(self) -> list[str]:
        """Each choice out of range, naming its option."""
        out = []
        if not 2 <= self.agents <= MAX_AGENTS:
            out.append(f'--agents must be 2..{MAX_AGENTS} (got {self.agents})')
        for option, value, allowed in (('--shape', self.shape, SHAPES), ('--graph', self.graph, GRAPHS),
                                       ('--reference', self.reference, REFERENCES),
                                       ('--tracking', self.mode, MODES),
                                       ('--vehicle', self.vehicle, VEHICLES)):
            if value not in allowed:
                out.append(f'{option} must be one of {", ".join(allowed)} (got {value!r})')
        if not (self.spacing > 0 and math.isfinite(self.spacing)):
            out.append(f'--spacing must be > 0 [m] (got {self.spacing:g})')
        if self.graph in ('ring', 'k-nearest') and not 1 <= self.k <= self.agents - 1:
            out.append(f'--k must be 1..{self.agents - 1} for {self.agents} agents (got {self.k})')
        if self.p is not None and not 0.0 < self.p <= 1.0:
            out.append(f'--p must be in (0, 1] (got {self.p:g})')
        if self.seed < 0:
            out.append(f'--seed must be >= 0 (got {self.seed})')
        return out


def names(n: int) -> list[str]:
    """``uav1`` .. ``uavN``."""
    return [f'uav{i + 1}' for i in range(n)]


def shape_offsets(shape: str, n: int, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) [m] the formation's offsets, centred on the origin."""
    i = np.arange(n)
    if shape == 'ring':
        radius = spacing / (2.0 * math.sin(math.pi / n))
        angle = 2.0 * math.pi * i / n
        points = radius * np.column_stack([np.cos(angle), np.sin(angle)])
    elif shape == 'line':
        points = np.column_stack([i * spacing, np.zeros(n)])
    elif shape == 'grid':
        columns = math.ceil(math.sqrt(n))
        points = spacing * np.column_stack([i % columns, i // columns]).astype(float)
    elif shape == 'wedge':
        rank = (i + 1) // 2  # 0 (the tip), 1, 1, 2, 2, ...
        side = np.where(i % 2 == 1, 1.0, -1.0)
        points = spacing * np.column_stack([-rank * math.cos(math.pi / 6),
                                            side * rank * math.sin(math.pi / 6)])
    else:
        points = _scattered(n, spacing, rng)
    return points - points.mean(axis=0) + 0.0  # + 0.0: no -0.0 in the file


def _scattered(n: int, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """n seeded points in a square, each at least ``spacing`` from the others (the square's
    area is about 2.5 discs of diameter ``spacing`` per point, so the draw always ends)."""
    side = spacing * math.sqrt(2.5 * n)
    points: list[np.ndarray] = []
    while len(points) < n:
        candidate = rng.uniform(0.0, side, size=2)
        if all(np.hypot(*(candidate - p)) >= spacing for p in points):
            points.append(candidate)
    return np.array(points)


def graph_edges(choices: Choices, offsets: np.ndarray, rng: np.random.Generator) -> list[tuple[int, int]]:
    """(sender, receiver) index pairs: every directed link of the chosen graph."""
    n, k, kind = choices.agents, choices.k, choices.graph
    if kind == 'cycle':
        k = 1
    if kind in ('cycle', 'ring'):
        hops = range(1, k + 1)
        pairs = {((i - h) % n, i) for i in range(n) for h in hops}
        if not choices.directed:
            pairs |= {((i + h) % n, i) for i in range(n) for h in hops}
    elif kind == 'complete':
        pairs = {(j, i) for i in range(n) for j in range(n) if i != j}
    elif kind == 'k-nearest':
        distance = np.linalg.norm(offsets[:, None, :] - offsets[None, :, :], axis=2)
        np.fill_diagonal(distance, np.inf)
        nearest = np.argsort(distance, axis=1, kind='stable')[:, :k]
        pairs = {(int(j), i) for i in range(n) for j in nearest[i]}
        if not choices.directed:
            pairs |= {(i, j) for j, i in pairs}
    else:
        p = choices.p if choices.p is not None else min(1.0, 2.0 * math.log(n) / n)
        draw = rng.random((n, n)) < p
        if not choices.directed:
            draw = np.triu(draw, 1)
            draw = draw | draw.T
        pairs = {(j, i) for i in range(n) for j in range(n) if i != j and draw[j, i]}
    return sorted(pairs, key=lambda e: (e[1], e[0]))


def _root(n: int, edges: list[tuple[int, int]]) -> int:
    """The first agent whose data reaches every agent along the links (the leader: consensus
    tracking needs one); 0 when none does (the checker then says why)."""
    out: dict[int, list[int]] = {}
    for sender, receiver in edges:
        out.setdefault(sender, []).append(receiver)
    for root in range(n):
        reached, frontier = {root}, [root]
        while frontier:
            frontier = [r for s in frontier for r in out.get(s, []) if r not in reached]
            reached.update(frontier)
        if len(reached) == n:
            return root
    return 0


def _graph_section(agents: list[str], edges: list[tuple[int, int]]) -> dict:
    """``graph``: an undirected graph (every link both ways) written as its pairs."""
    links = set(edges)
    if all((r, s) in links for s, r in edges):
        pairs = sorted({(min(e), max(e)) for e in edges})
        return {'directed': False, 'edges': [[agents[a], agents[b]] for a, b in pairs]}
    return {'directed': True, 'edges': [[agents[s], agents[r]] for s, r in edges]}


def _reference(kind: str, offsets: np.ndarray) -> dict:
    """The centroid's reference, starting where the formation's centre starts (the origin):
    a step in it would be a step in every vehicle's command."""
    if kind == 'hover':
        return {'type': 'hover', 'position': [0.0, 0.0], 'altitude': 1.0}
    if kind == 'circle':
        extent = float(np.max(np.linalg.norm(offsets, axis=1)))
        radius = round(max(2.0, 2.0 * extent), 3)
        return {'type': 'circle', 'center': [-radius, 0.0], 'radius': radius, 'speed': 0.4,
                'altitude': 1.0, 'phase': 0.0}
    return {'type': 'lissajous', 'center': [0.0, 0.0], 'amplitude': [3.0, 1.5],
            'frequency': [0.1, 0.2], 'altitude': 1.0, 'phase': [0.0, 0.0]}


def _slowest_rate(n: int, edges: list[tuple[int, int]], lam: float) -> float:
    """[1/s] the smaller of λ and the smallest real part of L's non-zero eigenvalues."""
    laplacian = np.zeros((n, n))
    for sender, receiver in edges:
        laplacian[receiver, sender] -= 1.0
        laplacian[receiver, receiver] += 1.0
    eig = np.linalg.eigvals(laplacian)
    nonzero = [e.real for e in eig if abs(e) > 1e-9]
    return min([lam, *nonzero])


def document(choices: Choices) -> dict:
    """The scenario's YAML document (not yet checked)."""
    rng = np.random.default_rng(choices.seed)
    agents = names(choices.agents)
    offsets = shape_offsets(choices.shape, choices.agents, choices.spacing, rng)
    edges = graph_edges(choices, offsets, rng)
    lam = GAIN_DEFAULTS.lam
    rate = _slowest_rate(choices.agents, edges, lam)
    duration = MIN_DURATION if rate <= 0 else min(MAX_DURATION, max(
        MIN_DURATION, math.ceil(SETTLING_TIME_CONSTANTS / rate / 5.0) * 5.0))
    scatter = rng.uniform(-SCATTER, SCATTER, size=offsets.shape) * choices.spacing
    start = offsets + scatter
    name = choices.name or f'{choices.shape}{choices.agents}_{choices.graph.replace("-", "_")}'
    return {
        'name': name,
        'description': (f'{choices.agents} agents in a {choices.shape}, '
                        f'{"directed" if choices.directed else "undirected"} {choices.graph} graph, '
                        f'{choices.reference} reference, {choices.mode} tracking'),
        'seed': choices.seed,
        'agents': agents,
        'leader': agents[_root(choices.agents, edges)],
        'graph': _graph_section(agents, edges),
        'formation': {'offsets': {a: [round(float(x), 6), round(float(y), 6)]
                                  for a, (x, y) in zip(agents, offsets, strict=True)}},
        'gains': {'lambda': lam, 'altitude': {'a1': GAIN_DEFAULTS.altitude_a1,
                                              'a2': GAIN_DEFAULTS.altitude_a2},
                  'yaw_damping': GAIN_DEFAULTS.yaw_damping,
                  'centroid': {'k': GAIN_DEFAULTS.centroid_k,
                               'saturation': GAIN_DEFAULTS.centroid_saturation}},
        'vehicle': {'preset': choices.vehicle},
        'initial': {a: {'position': [round(float(x), 3), round(float(y), 3), 0.0]}
                    for a, (x, y) in zip(agents, start, strict=True)},
        'reference': _reference(choices.reference, offsets),
        'tracking': {'mode': choices.mode},
        'timing': {'duration': float(duration), 'control_rate': 100.0, 'physics_rate': 1000.0},
    }


COMMENTS = {
    'graph': '# every link [sender, receiver]: the receiver uses the sender\'s data (weight 1)',
    'formation': '# offsets [m] of each agent from the formation\'s centre, world x-y',
    'gains': '# lambda [1/s]: triple pole of each chain; altitude (20) [N s/m], [N/m]; '
             'centroid (77) k [1/s], saturation [m/s^3]',
    'vehicle': '# paper: the idealised rigid body; crazyflie: RotorPy\'s rotor model (docs/vehicle.md)',
    'initial': f'# on the ground, scattered up to {SCATTER:g} spacings about the formation [m]',
    'reference': '# the centroid\'s trajectory [m], [m/s], [rad/s]',
    'tracking': '# paper | paper_feedforward | consensus (docs/tracking.md)',
    'timing': f'# duration: {SETTLING_TIME_CONSTANTS:g} time constants of the slowest mode [s]; '
              'rates [Hz]',
}


def warnings(choices: Choices) -> list[str]:
    """What a user should know before flying the chosen scenario (it flies, but not as one
    might expect)."""
    if choices.reference != 'hover' and choices.mode != TrackingMode.CONSENSUS:
        return [f'tracking {choices.mode} on a moving reference: the paper\'s law distorts the '
                'formation there by a large part of a metre (errata 7; docs/tracking.md has the '
                'table); --tracking consensus holds it to millimetres']
    return []


def scenario_text(choices: Choices) -> str:
    """The commented YAML of the chosen scenario, checked as ``fly`` checks it;
    :class:`GeneratorError` saying why a choice cannot be flown."""
    problems = choices.problems()
    if problems:
        raise GeneratorError('; '.join(problems))
    data = document(choices)
    lines = [f'# Written by: {choices.command()}', *(f'# Warning: {w}.' for w in warnings(choices)),
             f'# {data["description"]}.',
             '# Check it: formation check FILE; fly it: formation simulate FILE --out DIR, or '
             'formation fly FILE']
    for line in yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100).splitlines():
        key = line.split(':', 1)[0]
        if key in COMMENTS and not line.startswith(' '):
            lines.append(COMMENTS[key])
        lines.append(line)
    text = '\n'.join(lines) + '\n'
    _check(text, choices)
    return text


def _check(text: str, choices: Choices) -> None:
    """The scenario checker's and the sampled loop's verdict on the written file."""
    from formation_tools.check import refusal
    try:
        scenario = parse_scenario(text, source='the generated scenario')
    except ScenarioError as exc:
        hint = ''
        if any('balanced graph' in p for p in exc.problems):
            hint += '; a directed graph that is not balanced flies with --tracking consensus'
        if choices.graph == 'random':
            hint += '; another --seed or a larger --p draws another random graph'
        raise GeneratorError(f'a {"directed" if choices.directed else "undirected"} {choices.graph} '
                             f'graph of {choices.agents} agents under {choices.mode} tracking '
                             f'cannot be flown: ' + '; '.join(exc.problems) + hint) from None
    refused, _ = refusal(scenario)
    if refused:
        raise GeneratorError(f'the {choices.graph} graph of {choices.agents} agents: '
                             f'{refused.split(";")[0]}: its Laplacian\'s eigenvalues are too large '
                             'for the control period (fewer neighbours per agent would do)')
