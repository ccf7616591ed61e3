"""The process layouts of a flight (formation_tools.process_layout, formation_agent.agent_group):
which agents share a process, what their command lines are, and whether they fit memory.
No process is started here; the layouts are flown in test_graph_live, test_fly_equals_simulate,
test_faults_flown and test_distributed."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import CONFIG

from formation_agent.agent_group import agent_names
from formation_core.scenario import load_scenario
from formation_tools import process_layout as layout
from formation_tools.cli import build_parser
from formation_tools.options import agents_per_process
from formation_tools.processes import Child, node_of

AGENTS = tuple(f'uav{i}' for i in range(1, 8))


def test_groups_keep_scenario_order_and_auto_spreads_over_the_cores():
    assert layout.agent_groups(AGENTS, 1) == [(a,) for a in AGENTS]
    assert layout.agent_groups(AGENTS, 3) == [AGENTS[:3], AGENTS[3:6], AGENTS[6:]]
    assert layout.agent_groups(AGENTS, 10) == [AGENTS]
    assert layout.agent_groups(AGENTS, 0, cores=2) == [AGENTS[:4], AGENTS[4:]]
    assert layout.agent_groups(AGENTS, 0, cores=16) == [(a,) for a in AGENTS]
    # every agent in exactly one process, whatever the layout
    for k in range(0, 9):
        groups = layout.agent_groups(AGENTS, k, cores=3)
        assert [a for g in groups for a in g] == list(AGENTS)


def test_composed_processes_run_the_group_executable_with_one_params_file_and_no_namespace_remap(tmp_path):
    scenario = load_scenario(CONFIG / 'figure8_ring6.yaml')
    kids = layout.node_processes(scenario, tmp_path, agents_per_process=4)
    agents = [k for k in kids if k.agents]
    assert [k.agents for k in agents] == [scenario.agents[:4], scenario.agents[4:]]
    assert [k.name for k in agents] == ['agents[uav1,uav2,uav3,uav4]', 'agents[uav5,uav6]']
    first = agents[0].argv
    assert first[:8] == ['ros2', 'run', 'formation_agent', 'agents', 'uav1', 'uav2', 'uav3', 'uav4']
    assert not any('__ns' in word for word in first)
    assert first[first.index('--params-file') + 1] == str(tmp_path / layout.PARAMS_FILE)
    # the readable name of a running group, as lock_holders and the stop report print it
    assert node_of(['/usr/bin/python3', '/ws/install/formation_agent/lib/formation_agent/agents',
                    'uav5', 'uav6', '--ros-args', '-p', 'use_sim_time:=true']) == 'agents[uav5,uav6]'
    per_process = layout.node_processes(scenario, tmp_path)
    assert [k.name for k in per_process if k.agents] == [f'/{a}/agent' for a in scenario.agents]
    assert {k.name for k in per_process if not k.agents} == {k.name for k in kids if not k.agents}


def test_the_group_executable_refuses_no_agents_a_repeat_a_bad_name_and_a_namespace_remap():
    assert agent_names(['agents', 'uav1', 'uav2', '--ros-args', '-p', 'x:=1']) == ['uav1', 'uav2']
    for argv, culprit in ((['agents', '--ros-args'], 'no agents given'),
                          (['agents', 'uav1', 'uav1'], "'uav1' given twice"),
                          (['agents', 'uav-2'], "'uav-2': not a ROS name"),
                          (['agents', 'uav1', '--ros-args', '-r', '__ns:=/x'], 'namespace remap')):
        with pytest.raises(ValueError, match=culprit):
            agent_names(argv)


def test_agents_per_process_takes_a_count_or_auto_and_names_what_else_it_takes(capsys):
    assert agents_per_process('auto') == 0 and agents_per_process('3') == 3
    for bad in ('0', '-1', 'two', '1.5'):
        with pytest.raises(ValueError, match='whole number >= 1 or auto'):
            agents_per_process(bad)
    parser = build_parser()
    assert parser.parse_args(['fly', 'x.yaml', '--agents-per-process', 'auto']).agents_per_process == 0
    with pytest.raises(SystemExit) as exit_:
        parser.parse_args(['fly', 'x.yaml', '--agents-per-process', '0'])
    assert exit_.value.code == 2
    assert "--agents-per-process: '0': give a whole number >= 1 or auto" in capsys.readouterr().err


def _children(agents: int, per_process: int) -> list[Child]:
    names = tuple(f'uav{i}' for i in range(agents))
    fixed = [Child(n, [], Path('x')) for n in ('/recorder', '/sim', '/leader')]
    return fixed + [Child('g', [], Path('x'), agents=g) for g in layout.agent_groups(names, per_process, cores=2)]


def test_a_layout_beyond_the_memory_available_is_refused_with_what_fits():
    # 500 agents one process each: about 500 x (60 + 2 x 3) MiB, beyond 16 GiB
    refusal = layout.memory_refusal(_children(500, 1), available=16 * 1024.0, cores=2)
    assert refusal.startswith('503 node processes for 500 agents need about 33,580 MiB'), refusal
    assert 'this machine has 16,384 MiB available' in refusal
    assert '--agents-per-process auto: 5 processes, about 3,700 MiB' in refusal
    assert layout.memory_refusal(_children(500, 0), available=16 * 1024.0, cores=2) == ''
    # nothing fits: only the engine is left to suggest
    tight = layout.memory_refusal(_children(500, 0), available=1000.0, cores=2)
    assert tight.endswith('fly it in one process with formation simulate'), tight
    # the paper's three agents fit anywhere this runs
    assert layout.memory_refusal(_children(3, 1)) == ''
