"""Lockstep `formation fly` equals `formation simulate` on every shipped scenario, and on a
ring of more agents than the engine evaluates with the plain loops (it compiles them).

These prove the plumbing (both sides run the same plant and controller: the equality
says the distributed timing model is the engine's); the physics and the control are
proven against laws and theory elsewhere. These flights compose the agents into few
processes (``--agents-per-process``); one process per agent, the default, is held equal
to the engine by test_distributed (the paper's cycle), test_faults_flown (impaired links,
noise and wind) and the command-line changes below. The paper's cycle composed is held
equal by test_distributed's hand start of docs/hand-start.md's composed block.
"""

from __future__ import annotations

import math
import subprocess

import pytest
import yaml
from conftest import CONFIG, shipped
from ros_helpers import fly

from formation_core.control import FEW_ROWS
from formation_core.scenario import parse_scenario
from formation_log.reader import deserialize_all


def _square_with_an_edge_removed_and_restored() -> dict:
    """Four agents on an undirected square; the edge uav1-uav2 is off from 3 s to 6 s."""
    ring = [['uav1', 'uav2'], ['uav2', 'uav3'], ['uav3', 'uav4'], ['uav4', 'uav1']]
    return {
        'name': 'square_edge_off', 'agents': ['uav1', 'uav2', 'uav3', 'uav4'], 'leader': 'uav1',
        'graph': {'directed': False, 'edges': ring,
                  'switches': [{'at': 3.0, 'edges': ring[1:]}, {'at': 6.0, 'edges': ring}]},
        'formation': {'offsets': {'uav1': [0.5, 0.5], 'uav2': [-0.5, 0.5], 'uav3': [-0.5, -0.5],
                                  'uav4': [0.5, -0.5]}},
        'gains': {'lambda': 1.0, 'altitude': {'a1': 0.12, 'a2': 0.12},
                  'centroid': {'k': 0.5, 'saturation': 1.0}},
        'initial': {'uav1': {'position': [1.2, 0.4, 0.0]}, 'uav2': {'position': [-0.3, 1.1, 0.0]},
                    'uav3': {'position': [-0.9, -0.2, 0.0]}, 'uav4': {'position': [0.2, -1.0, 0.0]}},
        'reference': {'type': 'hover', 'position': [0.0, 0.0], 'altitude': 1.0},
        'timing': {'duration': 8.0},
    }


def _ring_beyond_the_loops() -> dict:
    """More agents than FEW_ROWS on an undirected ring, hovering into a regular polygon: the
    engine evaluates them with the compiled kernels, each agent node with the plain loops."""
    n = FEW_ROWS + 2
    agents = [f'uav{i + 1}' for i in range(n)]
    radius = 0.5 / math.sin(math.pi / n)
    angles = [2.0 * math.pi * i / n for i in range(n)]
    return {
        'name': f'ring{n}', 'agents': agents, 'leader': 'uav1',
        'graph': {'directed': False, 'edges': [[a, agents[(i + 1) % n]] for i, a in enumerate(agents)]},
        'formation': {'offsets': {a: [radius * math.cos(t), radius * math.sin(t)]
                                  for a, t in zip(agents, angles, strict=True)}},
        # λ = 1.3: λ³ rounds differently as two products and as one power (λ = 1 cannot tell)
        'gains': {'lambda': 1.3, 'altitude': {'a1': 0.12, 'a2': 0.12},
                  'centroid': {'k': 0.5, 'saturation': 1.0}},
        'initial': {a: {'position': [1.2 * radius * math.cos(t + 0.3), radius * math.sin(t), 0.2]}
                    for a, t in zip(agents, angles, strict=True)},
        'reference': {'type': 'hover', 'position': [0.0, 0.0], 'altitude': 1.0},
        'timing': {'duration': 3.0},
    }


def _shipped(name: str, duration: float, **changes) -> dict:
    return shipped(name, {'timing.duration': duration, **changes})


CASES = {
    'paper_chain': lambda: _shipped('paper_chain', 6.0),
    'circle_tracking_paper_feedforward': lambda: _shipped('circle_tracking', 6.0,
                                                          tracking={'mode': 'paper_feedforward'}),
    'circle_tracking_consensus': lambda: _shipped('circle_tracking', 6.0),
    # six agents, consensus mode, across the topology switch (moved from 40 s to 4 s)
    'figure8_ring6_switching': lambda: _shipped('figure8_ring6', 5.0, **{'graph.switches.0.at': 4.0}),
    'edge_removed_and_restored': _square_with_an_edge_removed_and_restored,
    'ring_beyond_the_loops': _ring_beyond_the_loops,
    # the rotor model (docs/vehicle.md): its rotor speeds are plant state the engine and the
    # simulator node must carry alike; the circle in consensus mode, on the drag-aware chain
    'paper_cyclic_crazyflie': lambda: _shipped('paper_cyclic_crazyflie', 6.0),
    'circle_tracking_crazyflie': lambda: _shipped('circle_tracking_crazyflie', 6.0),
    # a control rate whose period the default physics rate (1 kHz) is no multiple of: each
    # node takes its timing from the scenario (the agents and the leader once assumed 1 kHz
    # and refused to start with a physics_rate error)
    # a law of the user's kind (examples/laws, docs/laws.md): its samples go as SharedState
    'high_order_consensus_law': lambda: _shipped('high_order_cyclic', 4.0),
    'paper_cyclic_400hz_control_2khz_physics': lambda: _shipped(
        'paper_cyclic', 2.0, timing={'duration': 2.0, 'control_rate': 400.0, 'physics_rate': 2000.0}),
}


PER_PROCESS = {'figure8_ring6_switching': '4'}
"""agents per process where not ``auto`` (2 processes here): 6 agents as 4 + 2"""


def _fly_and_simulate_alike(tmp_path, scenario: str, *changes: str, layout: tuple[str, ...] = ()) -> None:
    """``formation fly`` (its process ``layout`` options) and ``formation simulate`` of
    ``scenario`` with the same ``changes``: both succeed and their logs are the same to the bit."""
    flown = fly(scenario, tmp_path / 'fly', *changes, *layout, '--no-analysis', limit=600)
    assert flown.returncode == 0, flown.stdout + flown.stderr
    sim = subprocess.run(['formation', 'simulate', scenario, *changes, '--out', str(tmp_path / 'sim'),
                          '--no-analysis'], capture_output=True, text=True, timeout=600)
    assert sim.returncode == 0, sim.stderr
    same = subprocess.run(['formation', 'compare', str(tmp_path / 'fly' / 'run.mcap'),
                           str(tmp_path / 'sim' / 'run.mcap'), '--tolerance', '0'],
                          capture_output=True, text=True, timeout=120)
    assert same.returncode == 0, same.stdout + same.stderr
    assert 'max position difference: 0.000e+00 m' in same.stdout


@pytest.mark.flight
@pytest.mark.parametrize('name', list(CASES))
def test_lockstep_flight_of_composed_agents_equals_the_engine_bit_for_bit(tmp_path, name):
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(CASES[name]()))
    _fly_and_simulate_alike(tmp_path, str(path),
                            layout=('--agents-per-process', PER_PROCESS.get(name, 'auto')))
    assert (tmp_path / 'fly' / 'logs' / 'agents2.log').is_file()  # composed: two agent processes
    if name == 'high_order_consensus_law':
        # the nodes sent the law's samples as SharedState, each value named as the law declares
        from mcap.reader import make_reader

        from formation_core.law import load_law
        with open(tmp_path / 'fly' / 'run.mcap', 'rb') as stream:
            summary = make_reader(stream).get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert schemas['/uav2/consensus'] == 'formation_interfaces/msg/SharedState', schemas
        law = load_law(parse_scenario(path.read_text()).law)
        (_, first), *_ = deserialize_all(tmp_path / 'fly' / 'run.mcap', ['/uav2/consensus'])['/uav2/consensus']
        assert tuple(first.names) == law.shares and len(first.values) == len(law.shares)


@pytest.mark.flight
def test_a_flight_changed_on_the_command_line_equals_the_engine_changed_alike(tmp_path):
    """The shipped chain, its duration and gain changed by --duration and --set on both
    sides: the flight stores the scenario as changed and equals the engine bit for bit."""
    changes = ['--duration', '6', '--set', 'gains.lambda=1.5', '--set', 'gains.centroid.k=0.75']
    _fly_and_simulate_alike(tmp_path, str(CONFIG / 'paper_chain.yaml'), *changes)
    stored = parse_scenario((tmp_path / 'fly' / 'scenario.yaml').read_text())
    assert (stored.timing.duration, stored.gains.lam, stored.gains.centroid_k) == (6.0, 1.5, 0.75)
