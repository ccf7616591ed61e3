"""The distributed system over real DDS: real processes, own ROS domain per test."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from conftest import CONFIG
from ros_helpers import (
    fly,
    flying,
    fresh_domain,
    interrupt_all,
    processes_mentioning,
    ros_env,
    short_scenario,
)

from formation_core.formation import formation_errors
from formation_core.scenario import load_scenario
from formation_log.reader import RUN_LOG, deserialize_all, read_states
from formation_ros import exit_codes as X
from formation_tools.analysis import analyze
from formation_tools.simulate import simulate


@pytest.fixture(scope='module')
def paper_flight(tmp_path_factory):
    """The paper scenario flown by `formation fly`, and the same run in process."""
    root = tmp_path_factory.mktemp('paper')
    run = fly(CONFIG / 'paper_cyclic.yaml', root / 'fly')
    sim = subprocess.run(['formation', 'simulate', str(CONFIG / 'paper_cyclic.yaml'), '--out',
                          str(root / 'sim')], capture_output=True, text=True, timeout=240)
    return root, run, sim


@pytest.mark.flight
def test_fly_converges_with_separate_processes_and_leaves_none(paper_flight):
    root, run, _ = paper_flight
    assert run.returncode == 0, run.stdout + run.stderr
    # six node processes: recorder, sim, leader, three agents, each with its own log
    logs = sorted(p.name for p in (root / 'fly' / 'logs').iterdir())
    assert logs == ['leader.log', 'recorder.log', 'sim.log', 'uav1.log', 'uav2.log', 'uav3.log']
    for node in ('/sim', '/leader', '/recorder', '/uav1/agent', '/uav2/agent', '/uav3/agent'):
        assert f'{node}: exited with code 0' in run.stdout
    assert processes_mentioning(str(root / 'fly')) == []
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    truth = read_states(root / 'fly' / 'run.mcap')
    pos, t = truth.states[..., 0:3], truth.stamps * 1e-9
    assert len(t) == 3001
    err = formation_errors(pos, scenario.offsets).max(axis=1)
    assert err[t >= 20.0].max() < 0.01 and err[0] > 1.0


@pytest.mark.flight
def test_lockstep_run_equals_the_in_process_engine(paper_flight):
    root, run, sim = paper_flight
    assert run.returncode == 0 and sim.returncode == 0, sim.stderr
    out = subprocess.run(['formation', 'compare', str(root / 'fly' / 'run.mcap'),
                          str(root / 'sim' / 'run.mcap'), '--tolerance', '1e-6'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout
    assert 'compared 9003 vehicle states of 3 vehicles' in out.stdout
    diff = float(out.stdout.split('max position difference:')[1].split()[0])
    assert diff <= 1e-6


@pytest.mark.flight
def test_two_lockstep_runs_are_identical(tmp_path):
    scenario = short_scenario(tmp_path, 4.0)
    a, b = fly(scenario, tmp_path / 'a'), fly(scenario, tmp_path / 'b')
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    out = subprocess.run(['formation', 'compare', str(tmp_path / 'a' / 'run.mcap'),
                          str(tmp_path / 'b' / 'run.mcap'), '--tolerance', '0'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout
    assert 'max position difference: 0.000e+00 m' in out.stdout


@pytest.mark.flight
def test_fly_rejects_an_invalid_scenario_before_starting_anything(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text((CONFIG / 'paper_cyclic.yaml').read_text().replace('lambda: 1.0', 'lambda: -1.0'))
    out = fly(bad, tmp_path / 'run')
    assert out.returncode == 2 and 'gains.lambda: must be > 0' in out.stderr
    assert not (tmp_path / 'run').exists()


HAND_START_SECTIONS = ('## The commands', '## Composed agents')
"""the sections of docs/hand-start.md whose ``ros2 run`` lines start a whole flight"""


def _hand_start_commands(section: str = HAND_START_SECTIONS[0]) -> list[list[str]]:
    """The ``ros2 run`` lines of one section of docs/hand-start.md, as argument lists."""
    text = (CONFIG.parent / 'docs' / 'hand-start.md').read_text()
    body = text.split(section + '\n', 1)[1].split('\n## ', 1)[0]
    return [line.split() for line in body.splitlines() if line.startswith('ros2 run ')]


@pytest.mark.flight
@pytest.mark.parametrize('section', HAND_START_SECTIONS, ids=['per_process', 'composed'])
def test_the_documented_hand_start_all_at_once_records_every_sample_and_every_node_exits_0(tmp_path, section):
    """docs/hand-start.md to the letter, each command of a section started at once in the
    documented order (one process per agent; two agents composed into one process): the
    simulator waits for the recorder to subscribe every recorded topic, so the log holds
    every sample from tick 0 and the recorder exits 0 (it lost 7 samples of the start and
    exited 5 before); the flight equals the engine."""
    scenario = short_scenario(tmp_path, 2.0)
    params = tmp_path / 'run' / 'params.yaml'
    made = subprocess.run(['formation', 'params', str(scenario), '--out', str(params)],
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    env = ros_env(fresh_domain())
    commands = _hand_start_commands(section)
    assert [c[2:4] for c in commands][:3] == [['formation_log', 'recorder'], ['formation_sim', 'sim'],
                                              ['formation_leader', 'leader']]
    logs = [tmp_path / f'node{i}.log' for i in range(len(commands))]
    procs = [subprocess.Popen([str(params) if w == 'run/params.yaml' else w for w in cmd], env=env,
                              start_new_session=True, stdout=open(log, 'w'), stderr=subprocess.STDOUT)
             for cmd, log in zip(commands, logs, strict=True)]
    try:
        procs[1].wait(timeout=180)  # the simulator ends its process when the run is complete
    finally:
        interrupt_all(procs)
    codes = [p.returncode for p in procs]
    assert codes == [0] * len(procs), [(c, log.read_text()[-600:]) for c, log in zip(codes, logs, strict=True)
                                       if c != 0]
    metrics, _ = analyze(tmp_path / 'run' / RUN_LOG, figures=False)
    assert metrics['missing_samples_total'] == 0 and metrics['lost_samples'] == {}, metrics['missing_samples']
    assert metrics['verdict'] == 'completed'
    engine = subprocess.run(['formation', 'simulate', str(scenario), '--out', str(tmp_path / 'sim'),
                             '--no-analysis'], capture_output=True, text=True, timeout=240)
    assert engine.returncode == 0, engine.stderr
    same = subprocess.run(['formation', 'compare', str(tmp_path / 'run'), str(tmp_path / 'sim'),
                           '--tolerance', '0'], capture_output=True, text=True, timeout=240)
    assert same.returncode == 0, same.stdout + same.stderr


@pytest.mark.flight
def test_nodes_started_by_hand_from_the_docs_fly_and_analyse_like_formation_fly(tmp_path):
    """Every node started by hand with the commands of docs/hand-start.md; the last agent
    only once the others are in the graph: the simulator waits for it (observed: no
    run_started before), the flight equals the engine and its log analyses."""
    scenario = short_scenario(tmp_path, 3.0)
    run_dir = tmp_path / 'run'  # `formation params --out run/params.yaml` makes it, as the docs say
    params = run_dir / 'params.yaml'
    made = subprocess.run(['formation', 'params', str(scenario), '--out', str(params)],
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    commands = [[str(params) if word == 'run/params.yaml' else word for word in cmd]
                for cmd in _hand_start_commands()]
    assert [c[2:4] for c in commands] == [['formation_log', 'recorder'], ['formation_sim', 'sim'],
                                          ['formation_leader', 'leader']] + [['formation_agent', 'agent']] * 3
    env = ros_env(fresh_domain())
    logs = {}

    def start(cmd: list[str]) -> subprocess.Popen:
        name = cmd[3] if cmd[3] != 'agent' else cmd[cmd.index('-r') + 1].split('/')[-1]
        logs[name] = tmp_path / f'{name}.log'
        return subprocess.Popen(cmd, env=env, start_new_session=True, stdout=open(logs[name], 'w'),
                                stderr=subprocess.STDOUT)

    procs = [start(cmd) for cmd in commands[:-1]]
    try:
        expected = {'/recorder', '/sim', '/leader', '/uav1/agent', '/uav2/agent'}
        deadline = time.monotonic() + 60
        while True:
            listed = subprocess.run(['ros2', 'node', 'list'], env=env, capture_output=True, text=True,
                                    timeout=60).stdout.split()
            if expected <= set(listed) or time.monotonic() > deadline:
                break
        assert expected <= set(listed), listed
        assert 'run_started' not in logs['sim'].read_text()  # uav3's command is missing
        # a lockstep run stays deterministic: no live tuning, and it says what to do instead
        for node, name in (('/uav1/agent', 'gains.yaw_damping'), ('/leader', 'gains.centroid_k')):
            tuned = subprocess.run(['ros2', 'param', 'set', node, name, '2.0'], env=env,
                                   capture_output=True, text=True, timeout=60)
            assert tuned.returncode == 1 and 'lockstep run is deterministic' in tuned.stderr \
                and '/leader/set_gains' in tuned.stderr, tuned.stderr
        refused = subprocess.run(['ros2', 'service', 'call', '/leader/set_gains',
                                  'formation_interfaces/srv/SetGains', '{gains: "{lambda: 2.0}", start: 5.0}'],
                                 env=env, capture_output=True, text=True, timeout=60)
        assert 'accepted=False' in refused.stdout and 'gains.lambda: λ defines' in refused.stdout, refused
        procs.append(start(commands[-1]))
        procs[1].wait(timeout=120)
        assert procs[1].returncode == 0, logs['sim'].read_text()[-2000:]
        sim_log = logs['sim'].read_text()
        assert 'run_started: 3 vehicles, lockstep' in sim_log and 'run_complete: 300 ticks' in sim_log
    finally:
        interrupt_all(procs)
    assert procs[0].returncode == 0, logs['recorder'].read_text()[-2000:]
    analysed = subprocess.run(['formation', 'analyze', str(run_dir)], capture_output=True, text=True,
                              timeout=240)
    assert analysed.returncode == 0, analysed.stderr
    metrics = json.loads((run_dir / 'metrics.json').read_text())
    assert metrics['scenario'] == 'paper_cyclic'
    engine = subprocess.run(['formation', 'simulate', str(scenario), '--out', str(tmp_path / 'sim'),
                             '--no-analysis'], capture_output=True, text=True, timeout=240)
    assert engine.returncode == 0, engine.stderr
    same = subprocess.run(['formation', 'compare', str(run_dir), str(tmp_path / 'sim'), '--tolerance', '0'],
                          capture_output=True, text=True, timeout=240)
    assert same.returncode == 0, same.stdout + same.stderr


@pytest.mark.flight
def test_ros2_cli_works_from_a_second_shell_and_ctrl_c_leaves_nothing(tmp_path):
    scenario = short_scenario(tmp_path, 600.0)
    run_dir = tmp_path / 'live'
    with flying(scenario, run_dir, '--rate', '1.0') as flight:
        def ros2(*args, limit=60):
            return subprocess.run(['ros2', *args], env=flight.env, capture_output=True, text=True,
                                  timeout=limit)

        echo = ros2('topic', 'echo', '/uav1/odom', '--once')
        assert echo.returncode == 0, echo.stderr
        assert 'child_frame_id: uav1/base_link' in echo.stdout
        assert 'frame_id: world' in echo.stdout and echo.stdout.rstrip().endswith('---')
        assert 'orientation:' in echo.stdout and 'covariance:' in echo.stdout
        field = ros2('topic', 'echo', '/uav2/odom', '--once', '--field', 'pose.pose.position')
        assert field.returncode == 0 and 'x: ' in field.stdout and 'orientation' not in field.stdout
        topics = ros2('topic', 'list', '-t').stdout.splitlines()
        assert '/uav1/odom [nav_msgs/msg/Odometry]' in topics
        assert '/formation/states [formation_interfaces/msg/VehicleStates]' in topics
        assert '/uav3/consensus [formation_interfaces/msg/ConsensusState]' in topics
        nodes = ros2('node', 'list').stdout.splitlines()
        for node in ('/sim', '/leader', '/recorder', '/uav1/agent', '/uav2/agent', '/uav3/agent'):
            assert node in nodes, nodes
        info = ros2('topic', 'info', '/uav1/cmd', '-v')
        assert 'Type: geometry_msgs/msg/WrenchStamped' in info.stdout
        assert 'Publisher count: 1' in info.stdout and 'Node name: agent' in info.stdout
        assert 'Durability: TRANSIENT_LOCAL' in info.stdout
        got = ros2('param', 'get', '/uav2/agent', 'neighbours')
        assert got.stdout.strip() == "String values are: ['uav1']", got.stdout + got.stderr
        out, err = flight.interrupt(30)
    assert flight.process.returncode == 130, err
    assert 'stopped by SIGINT' in err
    assert processes_mentioning(str(run_dir)) == []
    # the log was finalized and holds the flight up to the interruption
    assert len(read_states(run_dir / 'run.mcap').stamps) > 100


@pytest.mark.flight
def test_ros2_run_reports_unknown_package_and_executable_like_ros2cli():
    pkg = subprocess.run(['ros2', 'run', 'no_such_pkg', 'x'], capture_output=True, text=True, timeout=30)
    assert pkg.returncode == 1 and pkg.stderr.strip() == "Package 'no_such_pkg' not found"
    exe = subprocess.run(['ros2', 'run', 'formation_sim', 'nope'], capture_output=True, text=True,
                         timeout=30)
    assert exe.returncode == 1 and exe.stderr.strip() == 'No executable found'


@pytest.mark.flight
def test_fly_writes_params_metadata_and_scenario(paper_flight):
    root, run, _ = paper_flight
    meta = json.loads((root / 'fly' / 'metadata.json').read_text())
    assert meta['scenario_name'] == 'paper_cyclic' and meta['mode'] == 'fly lockstep'
    # sim, leader, three agents, the live view and the recorder
    assert (root / 'fly' / 'params.yaml').read_text().count('ros__parameters') == 7


@pytest.mark.flight
@pytest.mark.solo
def test_a_free_running_run_the_machine_cannot_keep_up_with_is_overloaded_not_completed(tmp_path):
    """Free-running at 50x real time (a 0.2 ms tick for three processes exchanging samples
    over DDS) is beyond two cores: the physics no longer waits for the commands, so the run
    is no evidence of the law, and its verdict and exit code say so."""
    out = fly(short_scenario(tmp_path, 4.0), tmp_path / 'rt', '--realtime', '--rate', '50')
    assert out.returncode == X.OVERLOADED, out.stdout + out.stderr
    metrics = json.loads((tmp_path / 'rt' / 'metrics.json').read_text())
    assert metrics['verdict'] == 'overloaded'
    assert 'formation: overloaded: ' in out.stderr
    assert metrics['real_time_factor'] < 0.75 * 50 or metrics['deadline_misses'] > 0.5 * 3 * 400


@pytest.mark.flight
@pytest.mark.solo
def test_free_running_mode_never_runs_ahead_of_the_wall_clock_and_reports_deadline_misses(tmp_path):
    """Free-running, the simulator advances on its own wall-clock timer: it can fall behind
    its rate on a busy machine (the figure is bench/bench_lockstep.py's
    realtime_real_time_factor), never run ahead of it. Flown at half real time: a host
    that cannot keep up is overloaded (the test above), and at 1x this one was, once (a
    fresh clone on 2026-12-21, when lockstep ran the paper scenario at 0.94x: real-time
    factor 0.67, 952 deadline misses, verdict overloaded)."""
    scenario = short_scenario(tmp_path, 6.0)
    rate = 0.5
    out = fly(scenario, tmp_path / 'rt', '--realtime', '--rate', str(rate))
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'free-running' in out.stdout
    metrics = json.loads((tmp_path / 'rt' / 'metrics.json').read_text())
    assert 0.0 < metrics['real_time_factor'] <= 1.02 * rate
    # the log's count of missed deadlines is the simulator's own
    sim_log = (tmp_path / 'rt' / 'logs' / 'sim.log').read_text()
    assert f"deadline misses {metrics['deadline_misses']}," in sim_log, sim_log[-600:]
    # it converges as the model does: the engine's final formation error (the same law,
    # sampled exactly) within 6 % (measured 0.9 %). Free-running agents answer with the
    # newest samples, predicted over their age, so the flight follows the model closely:
    # this is not a delay test (agents fed a state 5 ticks old still pass), it catches a
    # free-running flight that does not fly the scenario's law
    expected = analyze(simulate(load_scenario(scenario), tmp_path / 'engine'), figures=False)[0][
        'formation_error_final_m']
    assert abs(metrics['formation_error_final_m'] - expected) <= 0.06 * expected, (metrics, expected)
    # samples in use are never older than the neighbour timeout (¼ of 2 s: an older one
    # counts silent, and no edge was dropped)
    assert 0.0 <= metrics['neighbour_age_p50_ms'] <= metrics['neighbour_age_p99_ms'] <= 500.0, metrics
    events = deserialize_all(tmp_path / 'rt' / RUN_LOG, ['/formation/events'])['/formation/events']
    assert not [m for _, m in events if m.kind == 'edge_dropped']
    health = deserialize_all(tmp_path / 'rt' / RUN_LOG, ['/formation/health'])['/formation/health']
    for agent in ('uav1', 'uav2', 'uav3'):  # an agent's reports carry the ticks they cover
        stamps = [msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec for _, msg in health
                  if msg.status and msg.status[0].name == f'{agent}/agent']
        assert stamps == sorted(stamps) and stamps[-1] > 3.0, (agent, stamps)
