"""``formation scenario new``: every combination it offers is a scenario the checker accepts;
the combinations that cannot be flown are refused saying why; the shapes and graphs are
what their names say; the generated scenarios fly to their formation in the engine."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import yaml

from formation_core.engine import Engine
from formation_core.formation import formation_errors
from formation_core.scenario import parse_scenario
from formation_core.tracking import MODES
from formation_tools.cli import main
from formation_tools.options import GRAPHS, REFERENCES, SHAPES
from formation_tools.scenario_new import (
    Choices,
    GeneratorError,
    graph_edges,
    scenario_text,
    shape_offsets,
    warnings,
)

AGENTS = 5
UNBALANCED_WHEN_DIRECTED = ('k-nearest', 'random')
"""the graphs whose directed form is in general not balanced (every other graph is)"""


def _combinations(shape: str):
    for graph, directed, reference, mode in itertools.product(GRAPHS, (False, True), REFERENCES, MODES):
        yield Choices(agents=AGENTS, shape=shape, graph=graph, directed=directed, reference=reference,
                      tracking=mode, seed=1)


@pytest.mark.parametrize('shape', SHAPES)
def test_every_combination_is_checked_valid_or_refused_saying_why(shape):
    offered = 0
    for choices in _combinations(shape):
        try:
            text = scenario_text(choices)
        except GeneratorError as exc:
            # only a directed graph that may be unbalanced or miss a spanning tree is refused
            assert choices.directed and choices.graph in UNBALANCED_WHEN_DIRECTED, (choices, exc)
            assert 'balanced graph' in str(exc) or 'spanning tree' in str(exc), str(exc)
            continue
        scenario = parse_scenario(text)  # and scenario_text ran fly's sampled-loop check
        assert scenario.n_agents == AGENTS and scenario.tracking.mode == choices.tracking
        assert ('# Warning: tracking paper' in text) == (choices.reference != 'hover'
                                                        and choices.tracking != 'consensus')
        offered += 1
    assert offered >= 60  # 90 per shape; the refused are directed k-nearest / random under (77)


def _pairwise() -> list[Choices]:
    """Few combinations holding every pair of option values (shape, graph, directed,
    reference, tracking) that the generator offers, chosen greedily."""
    factors = (SHAPES, GRAPHS, (False, True), REFERENCES, MODES)
    flyable = [c for c in itertools.product(*factors)
               if not (c[2] and c[1] in UNBALANCED_WHEN_DIRECTED and c[4] != 'consensus')]

    def pairs(combo):
        return {(i, combo[i], j, combo[j]) for i, j in itertools.combinations(range(len(combo)), 2)}
    uncovered = set().union(*(pairs(c) for c in flyable))
    chosen = []
    while uncovered:
        best = max(flyable, key=lambda c: len(pairs(c) & uncovered))
        chosen.append(best)
        uncovered -= pairs(best)
    return [Choices(agents=AGENTS, shape=s, graph=g, directed=d, reference=r, tracking=m, seed=1)
            for s, g, d, r, m in chosen]


PAIRWISE = _pairwise()


@pytest.mark.parametrize('choices', PAIRWISE, ids=lambda c: f'{c.shape}-{c.graph}-'
                         f'{"directed" if c.directed else "undirected"}-{c.reference}-{c.tracking}')
def test_a_generated_scenario_flies_to_its_formation(choices):
    scenario = parse_scenario(scenario_text(choices))
    *_, last = Engine(scenario).run()
    assert last.time == pytest.approx(scenario.timing.duration)
    assert not last.status.any()  # every vehicle flying: none crashed or lost
    error = formation_errors(last.states[None, :, :3], scenario.offsets).max()
    if warnings(choices):  # the paper's law on a moving reference: distorted, as docs/tracking.md
        assert 0.1 < error < 3.0, f'{choices.command()}: formation error {error:.3g} m at the end'
        return
    assert error < 0.01, f'{choices.command()}: formation error {error:.3g} m at the end'


def test_the_shapes_keep_their_spacing():
    rng = np.random.default_rng(0)
    for n in (3, 6, 11):
        ring = shape_offsets('ring', n, 1.5, rng)
        assert np.allclose(np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1), 1.5)
        line = shape_offsets('line', n, 0.5, rng)
        assert np.allclose(np.diff(line[:, 0]), 0.5) and np.allclose(line[:, 1], 0.0)
        grid = shape_offsets('grid', n, 2.0, rng)
        assert len({round(y, 9) for y in grid[:, 1]}) == math.ceil(n / math.ceil(math.sqrt(n)))
        wedge = shape_offsets('wedge', n, 1.0, rng)
        tip, arm = wedge[0], wedge[1::2]  # agents 2, 4, ... on one arm, 1.0 m apart
        assert np.allclose(np.linalg.norm(np.diff(np.vstack([tip, arm]), axis=0), axis=1), 1.0)
        scattered = shape_offsets('random', n, 1.0, rng)
        gaps = np.linalg.norm(scattered[:, None] - scattered[None], axis=2)[np.triu_indices(n, 1)]
        assert gaps.min() >= 1.0
        for shape in SHAPES:
            assert np.allclose(shape_offsets(shape, n, 1.0, rng).mean(axis=0), 0.0)


def test_the_graphs_are_what_their_names_say():
    rng = np.random.default_rng(0)
    n = 8
    offsets = shape_offsets('line', n, 1.0, rng)

    def edges(graph, directed, **extra):
        return set(graph_edges(Choices(agents=n, graph=graph, directed=directed, **extra), offsets, rng))
    assert edges('cycle', True) == {((i - 1) % n, i) for i in range(n)}
    assert edges('cycle', False) == {((i - 1) % n, i) for i in range(n)} | {((i + 1) % n, i) for i in range(n)}
    assert edges('ring', True, k=3) == {((i - h) % n, i) for i in range(n) for h in (1, 2, 3)}
    assert len(edges('complete', False)) == n * (n - 1)
    nearest = edges('k-nearest', True, k=2)
    assert nearest >= {(1, 0), (2, 0), (6, 7), (5, 7)}  # on a line: the two nearest to each end
    assert all(sum(1 for _, r in nearest if r == i) == 2 for i in range(n))
    drawn = [graph_edges(Choices(agents=n, graph='random', p=0.5), offsets, np.random.default_rng(s))
             for s in (4, 4, 5)]
    assert drawn[0] == drawn[1] != drawn[2]
    undirected = set(drawn[0])
    assert all((r, s) in undirected for s, r in undirected)


def test_the_tracking_mode_suits_the_reference_unless_asked_for():
    assert Choices(reference='hover').mode == 'paper' and Choices(reference='circle').mode == 'consensus'
    assert Choices(reference='figure8', tracking='paper').mode == 'paper'
    assert warnings(Choices(reference='figure8', tracking='paper')) and not warnings(Choices(reference='circle'))


def test_the_duration_covers_the_slowest_mode():
    """Directed cycle of 20: slowest mode Re(1 - e^(2πi/20)) = 0.0489/s, 8 time constants is
    163.6 s: 165 s, a multiple of 5; undirected, 2 (1 - cos(2π/20)) = 0.0979/s: 85 s."""
    directed = yaml.safe_load(scenario_text(Choices(agents=20, graph='cycle', directed=True)))
    undirected = yaml.safe_load(scenario_text(Choices(agents=20, graph='cycle')))
    assert directed['timing']['duration'] == 165.0 and undirected['timing']['duration'] == 85.0
    # λ = 1 is the slowest mode on a complete graph: the 20 s floor
    assert yaml.safe_load(scenario_text(Choices(agents=4, graph='complete')))['timing']['duration'] == 20.0


def test_a_graph_without_a_spanning_tree_is_refused_saying_why():
    with pytest.raises(GeneratorError) as err:
        scenario_text(Choices(agents=8, graph='random', directed=True, p=0.1, tracking='consensus'))
    assert 'no spanning tree' in str(err.value) and 'another --seed or a larger --p' in str(err.value)
    with pytest.raises(GeneratorError) as err:
        scenario_text(Choices(agents=8, shape='line', graph='k-nearest', directed=True))
    assert 'needs a balanced graph' in str(err.value) and '--tracking consensus' in str(err.value)


def test_a_graph_the_control_period_cannot_carry_is_refused_saying_why():
    """The complete graph of 200: Laplacian eigenvalue 200, beyond what 100 Hz holds."""
    with pytest.raises(GeneratorError) as err:
        scenario_text(Choices(agents=200, graph='complete'))
    assert 'the sampled closed loop diverges at 100 Hz' in str(err.value)
    assert '--force' not in str(err.value)


@pytest.mark.parametrize(('choices', 'says'), [
    (Choices(agents=1), '--agents must be 2..'),
    (Choices(spacing=0.0), '--spacing must be > 0'),
    (Choices(graph='ring', k=6), '--k must be 1..5 for 6 agents'),
    (Choices(graph='random', p=1.5), '--p must be in (0, 1]'),
    (Choices(tracking='fast'), '--tracking must be one of paper, paper_feedforward, consensus'),
])
def test_a_bad_choice_is_refused_naming_its_option(choices, says):
    with pytest.raises(GeneratorError) as err:
        scenario_text(choices)
    assert says in str(err.value)


def test_the_file_is_written_once_and_says_how_to_make_it_again(capsys, tmp_path):
    out = tmp_path / 'swarm.yaml'
    args = ['scenario', 'new', '--agents', '7', '--shape', 'random', '--graph', 'random', '--seed', '3',
            '--reference', 'figure8', '--tracking', 'consensus', '--out', str(out)]
    assert main(args) == 0
    text = out.read_text()
    assert parse_scenario(text).n_agents == 7
    header = text.splitlines()[0]
    assert header.startswith('# Written by: formation scenario new --agents 7 --shape random')
    # the header's command writes the same file again
    again = header.removeprefix('# Written by: formation ').split() + ['--out', str(tmp_path / 'again.yaml')]
    assert main(again) == 0 and (tmp_path / 'again.yaml').read_text() == text
    # an existing file is not replaced without --overwrite
    capsys.readouterr()
    assert main(args[:-2] + ['--seed', '4', '--out', str(out)]) == 2
    assert 'exists: give --overwrite' in capsys.readouterr().err and out.read_text() == text
    assert main(args + ['--seed', '4', '--overwrite']) == 0 and out.read_text() != text


def test_a_larger_swarm_on_a_moving_reference_flies_to_its_formation():
    """32 scattered agents, each hearing its 3 nearest, the centroid on a circle: the
    reference starts where the formation's centre does (a circle centred on the origin
    would be a step of its radius, 2 x the formation's: the swarm crashed at 8 s)."""
    choices = Choices(agents=32, shape='random', graph='k-nearest', k=3, reference='circle', seed=2)
    scenario = parse_scenario(scenario_text(choices))
    *_, last = Engine(scenario).run()
    assert not last.status.any()
    error = formation_errors(last.states[None, :, :3], scenario.offsets).max()
    assert error < 0.01, f'{choices.command()}: formation error {error:.3g} m at the end'
