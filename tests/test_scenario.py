"""Scenario validation: every problem is named by its key path, never a traceback."""

import copy
import subprocess

import pytest
import yaml
from conftest import CONFIG

from formation_core.scenario import ScenarioError, load_scenario, parse_scenario


def mutate(data, path, value):
    """Set (or delete, for value is DELETE) the key path ``a.b[0].c`` in a copy."""
    out = copy.deepcopy(data)
    node = out
    parts = path.replace('[', '.[').split('.')
    for part in parts[:-1]:
        node = node[int(part[1:-1])] if part.startswith('[') else node[part]
    last = parts[-1]
    key = int(last[1:-1]) if last.startswith('[') else last
    if value is DELETE:
        del node[key]
    else:
        node[key] = value
    return out


DELETE = object()

INVALID = [
    # (key path to change, new value, text the message must contain)
    ('agents', DELETE, 'agents: missing required key'),
    ('gains.lambda', -1, 'gains.lambda: must be > 0 (got -1)'),
    ('gains.lambda', 'fast', "gains.lambda: must be a number (got 'fast')"),
    ('gains.lambda', True, 'gains.lambda: must be a number'),
    ('gains.altitude.a1', 0.0, 'gains.altitude.a1: must be > 0'),
    ('gains.centroid.k', -0.5, 'gains.centroid.k: must be > 0'),
    ('gains.centroid.saturation', DELETE, 'gains.centroid.saturation: missing required key'),
    ('gains.gamma', 1.0, 'gains.gamma: unknown key'),
    ('colour', 'red', 'colour: unknown key'),
    ('agents', [], 'agents: must be a non-empty list'),
    ('agents', ['uav1', 'uav1', 'uav3'], "agents[1]: duplicate agent 'uav1'"),
    ('agents', ['uav1', '2nd', 'uav3'], 'agents[1]: must be a name'),
    ('graph.edges[0]', ['uav1', 'uav9'], "graph.edges[0][1]: unknown agent 'uav9'"),
    ('graph.edges[0]', ['uav1', 'uav1'], 'graph.edges[0]: self-loop on uav1'),
    ('graph.edges[0]', ['uav1', 'uav2', -2.0], 'graph.edges[0][2]: must be > 0'),
    ('graph.edges[0]', 'uav1->uav2', 'graph.edges[0]: must be [sender, receiver]'),
    ('graph.edges', [['uav1', 'uav2'], ['uav2', 'uav3']], 'graph.edges: the centroid term (77) needs a balanced graph'),
    ('graph.edges', [['uav1', 'uav2']], 'graph.edges: the graph has no spanning tree'),
    ('graph.directed', 'yes', 'graph.directed: must be true or false'),
    ('formation.relative[0].offset', [0.9, -0.5], 'formation.relative: relative offsets are inconsistent around the cycle'),
    ('formation.relative[1].a', 'uav7', "formation.relative[1].a: unknown agent 'uav7'"),
    ('formation.relative[0].offset', [1.0], 'formation.relative[0].offset: must be a list of 2 numbers'),
    ('formation', {'offsets': {'uav1': [0.0, 0.0], 'uav2': [1.0, 0.0]}}, 'formation.offsets.uav3: missing required key'),
    ('formation', {}, 'formation: give exactly one of offsets'),
    ('initial.uav2', DELETE, 'initial.uav2: missing required key'),
    ('initial.uav9', {'position': [0.0, 0.0, 0.0]}, 'initial.uav9: unknown key'),
    ('initial.uav1.position', [2.0, -1.0], 'initial.uav1.position: must be a list of 3 numbers'),
    ('initial.uav1.euler', [0.0, 2.0, 0.0], 'initial.uav1.euler: roll and pitch must be within'),
    ('timing.duration', 0, 'timing.duration: must be > 0'),
    ('timing.duration', 1.8e306, 'timing.duration: must be at most 1e+06 s (got 1.8e+306)'),
    ('timing.physics_rate', 150.0, 'timing.physics_rate: must be a whole multiple of control_rate'),
    ('reference.type', 'spiral', "reference.type: must be one of hover, circle, waypoints, lissajous (got 'spiral')"),
    ('reference.altitude', -1.0, 'reference.altitude: must be > 0'),
    ('reference', DELETE, 'reference: a leader is set but there is no reference'),
    ('leader', 'uav5', "leader: unknown agent 'uav5'"),
    ('vehicle', {'mass': 0.1}, 'vehicle.max_thrust: must exceed the weight'),
    ('vehicle', {'inertia': [1e-5, 0.0, 2e-5]}, 'vehicle.inertia[1]: must be > 0'),
    ('logging.compression', 'gzip', 'logging.compression: must be one of zstd, lz4, none'),
    ('seed', -3, 'seed: must be >= 0'),
    ('safety', {'command_timeout': 0.02}, 'safety.command_timeout: must be 0 (never) or at least 8 control periods, 0.08 s'),
    ('safety', {'min_altitude': -0.5}, 'min_altitude: must be at or above the ground'),
]


@pytest.mark.parametrize('path,value,expected', INVALID, ids=[c[0] + ':' + c[2][:30] for c in INVALID])
def test_invalid_scenario_names_the_culprit(cyclic_data, path, value, expected):
    bad = mutate(cyclic_data, path, value)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(yaml.safe_dump(bad), source='bad.yaml')
    assert any(expected in p for p in info.value.problems), info.value.problems


def test_every_problem_is_reported_at_once(cyclic_data):
    bad = mutate(mutate(cyclic_data, 'gains.lambda', -1), 'timing.duration', -5)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(yaml.safe_dump(bad))
    assert len(info.value.problems) == 2


@pytest.mark.parametrize('text,expected', [
    ('', 'empty scenario file'),
    ('agents: [uav1\n  graph: {', 'not valid YAML at line'),
    ('- just\n- a list\n', '(top level): must be a mapping'),
    ('\x00\x01binary', 'not valid YAML'),
])
def test_malformed_files_are_rejected(text, expected):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert any(expected in p for p in info.value.problems), info.value.problems


def test_the_papers_literal_triangle_is_rejected(cyclic_data):
    """(69)-(71) as printed: y1 - y2 = +r sin(π/6) does not close around the cycle."""
    literal = copy.deepcopy(cyclic_data)
    literal['formation'] = {'relative': [
        {'a': 'uav1', 'b': 'uav2', 'offset': [0.8660254037844386, 0.5]},
        {'a': 'uav3', 'b': 'uav1', 'offset': [-0.8660254037844386, -0.5]},
        {'a': 'uav2', 'b': 'uav3', 'offset': [0.0, 1.0]},
    ]}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(yaml.safe_dump(literal))
    message = '\n'.join(info.value.problems)
    assert 'inconsistent around the cycle' in message and '+1 ) m' not in message
    assert '(+0, +1) m' in message or '(+0, -1) m' in message


def test_the_shipped_scenarios_are_equilateral_triangles_of_side_one():
    for name in ('paper_cyclic', 'paper_chain'):
        scenario = load_scenario(CONFIG / f'{name}.yaml')
        d = scenario.offsets
        sides = [((d[i] - d[j]) ** 2).sum() ** 0.5 for i, j in ((0, 1), (1, 2), (0, 2))]
        assert max(abs(s - 1.0) for s in sides) < 1e-12
        assert abs(d.sum(axis=0)).max() < 1e-12


@pytest.mark.flight
def test_formation_check_cli_exit_codes(tmp_path, cyclic_data):
    ok = subprocess.run(['formation', 'check', str(CONFIG / 'paper_cyclic.yaml')],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert 'balanced: yes' in ok.stdout and 'algebraic connectivity: 1.5' in ok.stdout
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(mutate(cyclic_data, 'gains.lambda', -1)))
    out = subprocess.run(['formation', 'check', str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert 'gains.lambda: must be > 0 (got -1)' in out.stderr
    assert 'Traceback' not in out.stderr
    missing = subprocess.run(['formation', 'check', str(tmp_path / 'nope.yaml')],
                             capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and 'cannot be read' in missing.stderr
