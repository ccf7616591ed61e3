"""The running system's communication graph is the scenario's (issue: neighbour topics).

Each scenario is flown for real (paced at real time, so the graph can be read while it
flies); the test reads the live ROS graph itself through rclpy's graph API, and runs
``formation graph`` on the run directory, which must agree and exit 0. The agents are one
process each, or composed several to a process (``--agents-per-process``): the graph must
not tell the layouts apart.
"""

from __future__ import annotations

import subprocess
import time

import pytest
import yaml
from conftest import CONFIG, shipped
from ros_helpers import flying, processes_mentioning

from formation_core.scenario import load_scenario


def _ring_with_chords(tmp_path):
    """figure8_ring6 with its second phase (ring + chords 1-4, 2-5) as a fixed graph."""
    data = shipped('figure8_ring6')
    data['graph'] = {'directed': False, 'edges': data['graph']['switches'][0]['edges']}
    data['name'] = 'ring6_chords'
    return data


SCENARIOS = {
    'directed_cycle': lambda tmp: shipped('paper_cyclic'),
    'ring6_with_chords': _ring_with_chords,
    'switching_ring6': lambda tmp: shipped('figure8_ring6'),
}


def _declared(node, executor, full_name: str, deadline: float) -> set[str]:
    """The topics node ``full_name`` says it subscribes to: every endpoint of the system
    declares its QoS as ``qos_overrides.<topic>.subscription.*`` parameters
    (formation_ros.qos.DECLARED), read through its list_parameters service."""
    from rcl_interfaces.srv import ListParameters
    client = node.create_client(ListParameters, f'{full_name}/list_parameters')
    try:
        while not client.wait_for_service(timeout_sec=0.5):
            assert time.monotonic() < deadline, f'{full_name}/list_parameters never appeared'
        future = client.call_async(ListParameters.Request(prefixes=['qos_overrides']))
        executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(), 1.0))
        assert future.done(), f'{full_name}/list_parameters never answered'
        names = future.result().result.names
    finally:
        node.destroy_client(client)
    return {n[len('qos_overrides.'):].rsplit('.subscription.', 1)[0] for n in names if '.subscription.' in n}


def _subscriptions(domain: int, nodes: list[str], limit: float = 90.0) -> dict[str, set[str]]:
    """node -> the topics it subscribes to, read with rclpy's graph API once discovery has
    brought every subscription each node declares (``_declared``: its own word, so the wait
    ends on an observation, not on a quiet spell)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('_graph_test', context=context, start_parameter_services=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + limit
        declared = {n: _declared(node, executor, n, deadline) for n in nodes}
        while True:
            out: dict[str, set[str]] = {n: set() for n in nodes}
            for topic, _ in node.get_topic_names_and_types():
                for info in node.get_subscriptions_info_by_topic(topic):
                    who = info.node_namespace.rstrip('/') + '/' + info.node_name
                    if who in out:
                        out[who].add(topic)
            if all(declared[n] <= out[n] for n in nodes):
                break
            assert time.monotonic() < deadline, {n: declared[n] - out[n] for n in nodes}
            executor.spin_once(timeout_sec=0.1)  # the graph changes as discovery goes on
        node.destroy_node()
        return out
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.flight
@pytest.mark.parametrize(('name', 'per_process'), [(name, '1') for name in SCENARIOS]
                         + [('directed_cycle', '2'), ('ring6_with_chords', '4'), ('switching_ring6', 'auto')])
def test_every_agent_subscribes_exactly_to_its_in_neighbours_samples(tmp_path, name, per_process):
    data = SCENARIOS[name](tmp_path)
    data['timing']['duration'] = 600.0
    path = tmp_path / f'{name}.yaml'
    path.write_text(yaml.safe_dump(data))
    scenario = load_scenario(path)
    run_dir = tmp_path / 'run'
    with flying(path, run_dir, '--rate', '1.0', '--no-analysis', '--agents-per-process', per_process) as flight:
        agents = [f'/{a}/agent' for a in scenario.agents]
        seen = _subscriptions(flight.domain, agents + ['/leader'])
        for agent in scenario.agents:
            heard = {t.split('/')[1] for t in seen[f'/{agent}/agent'] if t.endswith('/consensus')}
            assert heard == set(scenario.phases.in_neighbours(agent)), (agent, heard)
            others = {t for t in seen[f'/{agent}/agent']
                      if t.startswith('/uav') and not t.startswith(f'/{agent}/')
                      and not t.endswith('/consensus')}
            assert not others and '/formation/states' not in seen[f'/{agent}/agent'], others
        leader_hears = {t.split('/')[1] for t in seen['/leader'] if t.endswith('/consensus')}
        expected_leader = ({scenario.leader} if scenario.tracking.mode == 'consensus'
                           else set(scenario.agents))
        assert leader_hears == expected_leader
        # formation graph reads the same and says so
        check = subprocess.run(['formation', 'graph', str(run_dir)], capture_output=True, text=True,
                               timeout=120)
        assert check.returncode == 0, check.stdout + check.stderr
        for agent in scenario.agents:
            row = next(line for line in check.stdout.splitlines() if line.startswith(f'/{agent}/agent'))
            assert row.rstrip().endswith('ok'), row
        assert "exactly the scenario's communication graph" in check.stdout
    assert processes_mentioning(str(run_dir)) == []


@pytest.mark.flight
def test_formation_graph_reports_a_difference_and_exits_1(tmp_path):
    """The flight is the paper's cycle; checked against a chain, uav1's subscriptions differ."""
    data = shipped('paper_cyclic')
    data['timing']['duration'] = 600.0
    path = tmp_path / 'cycle.yaml'
    path.write_text(yaml.safe_dump(data))
    run_dir = tmp_path / 'run'
    with flying(path, run_dir, '--rate', '1.0', '--no-analysis') as flight:
        check = subprocess.run(['formation', 'graph', str(CONFIG / 'paper_chain.yaml'), '--domain',
                                str(flight.domain)], capture_output=True, text=True, timeout=120)
        assert check.returncode == 1, check.stdout + check.stderr
        assert 'differs from the scenario' in check.stderr
        assert any(line.startswith('/uav1/agent') and 'DIFFERENT' in line
                   for line in check.stdout.splitlines()), check.stdout


def _ros2(env: dict[str, str], *words: str) -> str:
    out = subprocess.run(['ros2', *words], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def _graph_as_ros2_shows_it(env: dict[str, str]) -> dict[str, object]:
    """``ros2 node list``, ``ros2 node info`` of every node and ``ros2 topic info -v`` of
    every agent topic, with what differs from run to run (endpoint GIDs, their order) left out."""
    nodes = _ros2(env, 'node', 'list').split()
    seen: dict[str, object] = {'nodes': nodes}
    for node in nodes:
        seen[node] = _ros2(env, 'node', 'info', node)
    for topic in (t for t in _ros2(env, 'topic', 'list').split() if t.startswith('/uav')):
        head, *endpoints = _ros2(env, 'topic', 'info', '-v', topic).split('\n\n')
        seen[topic] = (head, sorted('\n'.join(line for line in e.splitlines() if not line.startswith('GID:'))
                                    for e in endpoints))
    return seen


@pytest.mark.flight
def test_ros2_shows_the_same_graph_whatever_the_process_layout(tmp_path):
    """The paper's cycle flown twice, one process per agent and two agents composed in one
    process: ros2 node list, node info and topic info -v read the same, endpoint by endpoint
    (QoS included), and the composed agents really share one process."""
    data = shipped('paper_cyclic')
    data['timing']['duration'] = 600.0
    path = tmp_path / 'cycle.yaml'
    path.write_text(yaml.safe_dump(data))
    shown = {}
    for per_process in ('1', '2'):
        run_dir = tmp_path / f'run{per_process}'
        with flying(path, run_dir, '--rate', '1.0', '--no-analysis', '--agents-per-process', per_process) as flight:
            agent_processes = [c for c in processes_mentioning(str(run_dir)) if 'formation_agent/' in c]
            assert len(agent_processes) == (3 if per_process == '1' else 2), agent_processes
            # every agent of a shared process has its own parameters (its section of params.yaml)
            for agent in ('uav1', 'uav2', 'uav3'):
                assert _ros2(flight.env, 'param', 'get', f'/{agent}/agent', 'agent').split()[-1] == agent
            shown[per_process] = _graph_as_ros2_shows_it(flight.env)
    assert shown['1']['nodes'] == ['/leader', '/recorder', '/sim', '/uav1/agent', '/uav2/agent', '/uav3/agent']
    assert shown['2'] == shown['1']
