"""Faults injected for real into flights of separate processes: SIGKILLed and respawned
agents, impaired links, wind and noise flown distributed, vehicles leaving the envelope,
invalid commands, two runs at once, a full disk (docs/faults.md; the same faults in the
engine: test_faults_engine.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import CONFIG, shipped
from ros_helpers import (
    FLY_LIMIT,
    fly,
    flying,
    pids_mentioning,
    processes_mentioning,
    short_scenario,
    terminate,
    wait_for_progress,
)
from test_faults_engine import NOISE

from formation_core.engine import Engine
from formation_core.formation import formation_errors
from formation_core.scenario import parse_scenario
from formation_log.reader import deserialize_all, read_series
from formation_ros import exit_codes as X
from formation_tools.analysis import compute_metrics, engine_faults, load_run


def _time(event) -> float:
    """[s] an event's simulation time."""
    return event.header.stamp.sec + event.header.stamp.nanosec * 1e-9


def _last_stamp(log, topic: str) -> float:
    """[s] the header stamp of the last message of ``topic`` in ``log``."""
    return float(read_series(log, topics=[topic])[topic].stamps[-1]) * 1e-9


def _fly_and_kill(tmp_path, scenario_path, *options: str, at: float, victim: str = 'uav3',
                  process: tuple[str, ...] = ()):
    """Fly with ``options``, SIGKILL ``victim``'s agent process (or the process whose command
    line holds every text of ``process``) once the run's simulation time reached ``at`` [s];
    returns (exit code, stdout, stderr, run directory)."""
    run_dir = tmp_path / 'fly'
    with flying(scenario_path, run_dir, *options) as flight:
        orchestrator = flight.process
        # let it fly for a while first: until the orchestrator's progress line shows ``at``
        # (observed there, not with a ros2 CLI participant, which dies without DDS teardown
        # in the middle of the flight being tested)
        progress = wait_for_progress(orchestrator, at)
        pids = pids_mentioning(str(run_dir.parent), 'formation_agent', *(process or (f'__ns:=/{victim}',)))
        assert pids, f'no {victim} agent process'
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        orchestrator.wait(timeout=FLY_LIMIT)
        out = progress.text()
        err = orchestrator.stderr.read() if orchestrator.stderr else ''
    return orchestrator.returncode, out, err, run_dir


@pytest.mark.flight
def test_a_sigkilled_agent_is_declared_lost_and_the_lockstep_run_goes_on(tmp_path):
    code, out, err, run_dir = _fly_and_kill(tmp_path, short_scenario(tmp_path, 30.0), '--rate', '2.0',
                                            at=6.0)
    # the flight went on to the end; the dead node is named and the exit code says so
    assert code == 1, out + err
    assert 'node exited during the flight: /uav3/agent: killed by SIGKILL' in err
    assert 'formation fly: failed nodes: /uav3/agent' in err
    assert processes_mentioning(str(run_dir)) == []

    log = run_dir / 'run.mcap'
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    lost = [e for e in events if e.kind == 'agent_lost']
    assert [e.agent for e in lost] == ['uav3']
    loss_tick = int(round(_time(lost[0]) * 100))
    # observed, not a window: lockstep waits at the first tick uav3 sent no command for, and
    # that is the tick its loss is declared at; the kill came once the progress showed 6 s
    last_command = _last_stamp(log, '/uav3/cmd')
    assert loss_tick == int(round(last_command * 100)) + 1 and last_command >= 6.0 - 0.01, (loss_tick, last_command)
    dropped = [e for e in events if e.kind == 'edge_dropped']
    assert [(e.agent, e.detail.split(':')[0]) for e in dropped] == [('uav1', 'uav3 -> uav1')]
    assert any(e.kind == 'run_complete' and 'lost agents 1' in e.detail for e in events)

    run = load_run(log)
    metrics = compute_metrics(run, settle_from=25.0)
    assert metrics['lost_agents'] == {'uav3': pytest.approx(loss_tick * 0.01)}
    assert metrics['formation_error_max_steady_m'] < 0.01  # uav1 and uav2 keep their shape
    # flown to the end, but not with every agent: the verdict says so, not 'completed'
    assert metrics['verdict'] == 'degraded' and '1 of 3 agents lost' in metrics['verdict_reason']
    assert json.loads((run_dir / 'metrics.json').read_text())['verdict'] == 'degraded'
    uav3 = run.scenario.index('uav3')
    assert abs(run.positions[-1, uav3, 2]) < 0.05  # landed

    # from the loss on the run is deterministic: the engine with the same faults gives it
    faults = engine_faults(log, run.scenario)
    assert faults['losses'] == {'uav3': loss_tick}
    # the first tick without its sample: the loss tick, or the one before when the kill fell
    # between its command and its sample (the agent publishes them in that order)
    assert faults['silent_from']['uav3'] in (loss_tick - 1, loss_tick, loss_tick + 1)
    records = list(Engine(run.scenario, **faults).run())
    engine = np.stack([r.states[:, :3] for r in records])
    assert np.abs(engine - run.positions).max() <= 1e-6


def _assert_fly_equals_simulate(tmp_path, data: dict) -> None:
    """`formation fly` (lockstep) of ``data`` equals `formation simulate` to 1e-6 m."""
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(data))
    flown = fly(path, tmp_path / 'fly', '--no-analysis')
    assert flown.returncode == 0, flown.stdout + flown.stderr
    sim = subprocess.run(['formation', 'simulate', str(path), '--out', str(tmp_path / 'sim'),
                          '--no-analysis'], capture_output=True, text=True, timeout=240)
    assert sim.returncode == 0, sim.stderr
    out = subprocess.run(['formation', 'compare', str(tmp_path / 'fly' / 'run.mcap'),
                          str(tmp_path / 'sim' / 'run.mcap'), '--tolerance', '1e-6'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout


@pytest.mark.flight
def test_impaired_links_flown_distributed_equal_the_engine(tmp_path):
    """The agents' link model is the engine's: a lockstep flight with delays, jitter and
    drops on every edge equals `formation simulate` of the same scenario."""
    data = shipped('paper_cyclic')
    data['links'] = {'delay': 0.05, 'jitter': 0.02, 'drop': 0.2}
    data['timing']['duration'] = 10.0
    _assert_fly_equals_simulate(tmp_path, data)


@pytest.mark.flight
def test_an_unwritable_output_directory_is_refused_before_anything_starts(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    out = fly(CONFIG / 'paper_cyclic.yaml', blocker / 'run', limit=60)
    assert out.returncode == 1
    assert f'output directory {blocker / "run"}: not writable' in out.stderr
    assert 'Traceback' not in out.stderr and 'ROS_DOMAIN_ID' not in out.stdout


@pytest.mark.flight
def test_noise_wind_and_the_observer_flown_distributed_equal_the_engine(tmp_path):
    """The simulator's noise and gusts and the agents' observer are the engine's."""
    data = shipped('paper_cyclic')
    data['disturbances'] = {'noise': NOISE, 'wind': {'mean': [0.2, 0.1, 0.0], 'gust_std': 0.2}}
    data['gains']['disturbance_observer'] = 0.5
    data['timing']['duration'] = 10.0
    _assert_fly_equals_simulate(tmp_path, data)


def _fragile(policy: str, duration: float = 20.0) -> dict:
    """circle_tracking with a 2° tilt envelope: uav1 leaves it while climbing and turning."""
    data = shipped('circle_tracking')
    data['safety'] = {'max_tilt': 0.035, 'on_crash': policy}
    data['timing']['duration'] = duration
    return data


@pytest.mark.flight
def test_a_vehicle_leaving_the_envelope_is_marked_crashed_and_the_others_fly_on(tmp_path):
    data = _fragile('continue')
    scenario = parse_scenario(yaml.safe_dump(data))
    records = list(Engine(scenario).run())
    assert len(records) == scenario.timing.ticks + 1
    # uav1 stopped where it crashed; uav2 and uav3 kept their pair's shape
    states = np.stack([r.states for r in records])
    i1, i2, i3 = (scenario.index(a) for a in ('uav1', 'uav2', 'uav3'))
    assert np.array_equal(states[-1, i1], states[-50, i1]) and states[-1, i1, 2] < 0.9
    assert formation_errors(states[-1:, [i2, i3], :3], scenario.offsets[[i2, i3]]).max() < 1e-3
    # the distributed run marks it the same way (the engine is the reference) and logs why
    _assert_fly_equals_simulate(tmp_path, data)
    events = deserialize_all(tmp_path / 'fly' / 'run.mcap', ['/formation/events'])['/formation/events']
    crashed = [m for _, m in events if m.kind == 'vehicle_crashed']
    assert [m.agent for m in crashed] == ['uav1'] and 'tilt' in crashed[0].detail
    # the verdict says so: exit code, metrics, table; nothing after the crash counts as settled
    analysed = subprocess.run(['formation', 'analyze', str(tmp_path / 'fly')], capture_output=True,
                              text=True, timeout=240)
    assert analysed.returncode == 6, analysed.stdout + analysed.stderr
    assert 'vehicles crashed: uav1 at' in analysed.stderr and 'CRASHED' in analysed.stdout
    metrics = json.loads((tmp_path / 'fly' / 'metrics.json').read_text())
    assert metrics['verdict'] == 'crashed' and list(metrics['crashed_agents']) == ['uav1']
    assert metrics['settling_time_1cm_s'] is None and metrics['settling_time_5cm_s'] is None


@pytest.mark.flight
def test_on_crash_abort_stops_the_run_and_says_why(tmp_path):
    path = tmp_path / 'abort.yaml'
    path.write_text(yaml.safe_dump(_fragile('abort')))
    flown = fly(path, tmp_path / 'fly', '--no-analysis')
    assert flown.returncode == 1 and 'the simulator failed: /sim: exited with code 3' in flown.stderr
    events = deserialize_all(tmp_path / 'fly' / 'run.mcap', ['/formation/events'])['/formation/events']
    aborted = [m for _, m in events if m.kind == 'run_aborted']
    assert len(aborted) == 1 and 'uav1 crashed' in aborted[0].detail
    assert processes_mentioning(str(tmp_path / 'fly')) == []


INTRUDER = '''
import itertools, math, sys, time
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile
from formation_interfaces.msg import Event
BAD = [(1e9, 0.0), (math.nan, 0.0), (0.3, math.inf), (-1.0, 0.0), (0.3, 50.0)]
"""(thrust [N], roll torque [N m]) pairs no vehicle may integrate"""
topic, sent, until = sys.argv[1], int(sys.argv[2]), time.monotonic() + 60.0
rclpy.init()
node = rclpy.create_node('intruder')
# what the simulator's command subscription asks for (formation_ros.qos.COMMAND_IN); a
# volatile publisher, or one offering no liveliness lease as short as
# formation_ros.qos.LIVELINESS_LEASE, is never matched (the simulator logs the incompatible
# QoS). As deep a
# history as the system's own streams (formation_ros.qos.STREAM_HISTORY): with 10, under
# load the intruder's writer overwrote a sample the recorder had not acknowledged yet, and
# the recorder rightly reported it lost (twice in CI: /uav2/cmd, 1 sample)
pub = node.create_publisher(WrenchStamped, topic,
                            QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                       liveliness=LivelinessPolicy.AUTOMATIC,
                                       liveliness_lease_duration=Duration(seconds=0.5)))
reported = []
node.create_subscription(Event, '/formation/events',
                         lambda e: reported.append(e) if e.kind == 'unknown_agent' else None,
                         QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL))


def spin_until(done, what):
    while not done():
        if time.monotonic() > until:
            sys.exit(f'intruder: {what} within 60 s')
        rclpy.spin_once(node, timeout_sec=0.05)


def send(thrust, roll):
    msg = WrenchStamped()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.wrench.force.z, msg.wrench.torque.x = thrust, roll
    pub.publish(msg)


if sent:
    # every one of them reaches the simulator: first matched by every subscriber the graph
    # shows (the simulator and the recorder), then acknowledged. (Sent for 4 s from its
    # start, how many arrived depended on discovery: once 20 of 80, as a late match whose
    # replayed burst overflowed the simulator's reader history, 10 deep then, would give.)
    spin_until(lambda: pub.get_subscription_count() >= max(2, node.count_subscribers(topic)),
               'not matched by the simulator and the recorder')
    # then all at once, while the test holds the simulator stopped: they queue up for it
    # as behind a stall of its process, and it must still check every one
    print('matched', flush=True)
    sys.stdin.readline()
    for thrust, roll in itertools.islice(itertools.cycle(BAD), sent):
        send(thrust, roll)
    print('sent', flush=True)
    if not pub.wait_for_all_acked(Duration(seconds=30)):
        sys.exit('intruder: its commands were not all acknowledged within 30 s')
else:
    # nobody subscribes to a stranger's topic: sent every 50 ms until the simulator reports it
    for thrust, roll in itertools.cycle(BAD):
        if reported:
            break
        if time.monotonic() > until:
            sys.exit('intruder: not reported by the simulator within 60 s')
        send(thrust, roll)
        rclpy.spin_once(node, timeout_sec=0.05)
node.destroy_node()
rclpy.shutdown()
'''


SENT = 25


"""bad commands the intruder sends on an agent's topic (each one rejected)"""


def _fly_with_intruder(tmp_path, topic: str, sent: int, *options: str):
    """Fly 40 s at double speed while INTRUDER publishes on ``topic`` (``sent`` commands
    once matched, in one burst while the simulator's process is stopped, or, with 0, until
    the simulator reports the topic); returns the run directory and its events."""
    scenario = short_scenario(tmp_path, 40.0)
    with flying(scenario, tmp_path / 'fly', '--rate', '2.0', '--no-analysis', *options) as flight:
        intruder = subprocess.Popen([sys.executable, '-c', INTRUDER, topic, str(sent)], env=flight.env,
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True)
        try:
            if sent:
                _burst_into_a_stopped_simulator(intruder, tmp_path / 'fly')
            _, problem = intruder.communicate(timeout=120)
        finally:
            terminate(intruder)
        assert intruder.returncode == 0, problem
        assert flight.process.poll() is None, 'the flight ended before the intruder was done'
        out, err = flight.finish()
    assert flight.process.returncode == 0, out + err
    events = deserialize_all(tmp_path / 'fly' / 'run.mcap', ['/formation/events'])['/formation/events']
    return tmp_path / 'fly', [m for _, m in events]


def _burst_into_a_stopped_simulator(intruder: subprocess.Popen, run_dir) -> None:
    """SIGSTOP the simulator from the intruder's match until its burst is out (a stall of
    a few ms, well below the 1 s after which Fast DDS would give up on the port)."""
    assert intruder.stdout.readline().strip() == 'matched', intruder.communicate(timeout=120)[1]
    simulator = pids_mentioning(str(run_dir), 'formation_sim')
    assert simulator, 'no simulator process'
    try:
        for pid in simulator:
            os.kill(pid, signal.SIGSTOP)
        intruder.stdin.write('go\n')
        intruder.stdin.flush()
        assert intruder.stdout.readline().strip() == 'sent', intruder.communicate(timeout=120)[1]
    finally:
        for pid in simulator:
            os.kill(pid, signal.SIGCONT)


@pytest.mark.flight
def test_invalid_commands_are_rejected_and_never_integrated(tmp_path):
    """Free-running, so a bad command arriving between two of the agent's would be flown
    for a period if it were accepted: 1e9 N of thrust would throw the vehicle out of the
    envelope at once. Every one sent is rejected, each with its reason, also those that
    queued up behind a stall of the simulator (the burst is more than STREAM_IN's 10)."""
    run_dir, events = _fly_with_intruder(tmp_path, '/uav2/cmd', SENT, '--realtime')
    rejected = [e.detail for e in events if e.kind == 'command_rejected' and e.agent == 'uav2']
    assert len(rejected) == SENT
    for problem in ('thrust 1e+09 N outside', 'non-finite command (thrust nan', 'torque [inf,',
                    'thrust -1 N outside', 'torque [50.0'):
        assert any(problem in r and 'keeping the last valid command' in r for r in rejected), problem
    assert not any(e.kind in ('vehicle_crashed', 'command_rejected') and e.agent != 'uav2' for e in events)
    run = load_run(run_dir / 'run.mcap')
    assert np.all(np.isfinite(run.positions))
    assert compute_metrics(run)['formation_error_final_m'] < 0.01


@pytest.mark.flight
def test_commands_of_a_vehicle_not_in_the_scenario_are_ignored_and_reported(tmp_path):
    run_dir, events = _fly_with_intruder(tmp_path, '/uav9/cmd', 0)
    strangers = [m for m in events if m.kind == 'unknown_agent']
    assert [m.agent for m in strangers] == ['uav9']
    # nothing it sent reached a vehicle: the flight is the undisturbed one
    run = load_run(run_dir / 'run.mcap')
    assert compute_metrics(run)['formation_error_final_m'] < 1e-3


@pytest.mark.flight
def test_two_runs_at_once_never_cross(tmp_path):
    """Both fly uav1..uav3 on one machine at the same time, each on a domain of its own:
    either would be corrupted by the other's messages, yet each equals its engine run."""
    runs = []
    for name in ('paper_cyclic', 'paper_chain'):
        scenario = short_scenario(tmp_path, 8.0, name)
        runs.append((name, scenario, subprocess.Popen(
            ['formation', 'fly', str(scenario), '--out', str(tmp_path / name), '--no-analysis'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)))
    domains = []
    for name, scenario, process in runs:
        try:
            out, err = process.communicate(timeout=240)
        finally:
            terminate(process)
        assert process.returncode == 0, out + err
        domains.append(out.split('ROS_DOMAIN_ID=')[1].split()[0])
        sim = subprocess.run(['formation', 'simulate', str(scenario), '--out', str(tmp_path / f'{name}_sim'),
                              '--no-analysis'], capture_output=True, text=True, timeout=240)
        assert sim.returncode == 0, sim.stderr
        same = subprocess.run(['formation', 'compare', str(tmp_path / name / 'run.mcap'),
                               str(tmp_path / f'{name}_sim' / 'run.mcap'), '--tolerance', '1e-6'],
                              capture_output=True, text=True, timeout=120)
        assert same.returncode == 0, same.stdout
    assert domains[0] != domains[1]


@pytest.mark.flight
@pytest.mark.solo
def test_a_sigkilled_agent_in_free_running_mode_is_declared_lost(tmp_path):
    code, out, err, run_dir = _fly_and_kill(tmp_path, short_scenario(tmp_path, 20.0), '--realtime',
                                            '--no-analysis', at=4.0)
    assert code == 1 and 'killed by SIGKILL' in err, out + err
    events = [m for _, m in deserialize_all(run_dir / 'run.mcap', ['/formation/events'])['/formation/events']]
    lost = [e for e in events if e.kind == 'agent_lost']
    assert [e.agent for e in lost] == ['uav3'] and 'no command for 2 s' in lost[0].detail
    at = _time(lost[0])
    # free-running: declared once 2 s of simulation time passed since its last command (the
    # simulator's check runs every tick: within one period), which came after the kill's 4 s
    last_command = _last_stamp(run_dir / 'run.mcap', '/uav3/cmd')
    assert last_command >= 4.0 - 0.1 and 0.0 <= at - (last_command + 2.0) <= 0.02, (at, last_command)
    assert any(e.kind == 'edge_dropped' and e.agent == 'uav1' for e in events)
    run = load_run(run_dir / 'run.mcap')
    assert abs(run.positions[-1, run.scenario.index('uav3'), 2]) < 0.05  # landed
    assert processes_mentioning(str(run_dir)) == []


@pytest.mark.flight
def test_a_respawned_agent_rejoins_and_its_neighbour_restores_the_edge_smoothly(tmp_path):
    """With a 0.3 s command timeout the restarted process (1-2 s to come up) finds its
    vehicle in failsafe and takes it back. (With the default 2 s a respawn is usually
    back before the timeout: it answers the tick the simulator waits on from the
    replayed broadcasts, and nothing is lost at all.)"""
    data = shipped('paper_cyclic')
    data['timing']['duration'] = 50.0
    data['safety'] = {'command_timeout': 0.3}
    scenario_path = tmp_path / 'respawn.yaml'
    scenario_path.write_text(yaml.safe_dump(data))
    code, out, err, run_dir = _fly_and_kill(tmp_path, scenario_path, '--rate', '2.0', '--respawn',
                                            at=8.0)
    assert 'respawned /uav3/agent' in err, out + err
    # a node died (exit 1, as without --respawn); the analysis still says what happened
    # (the 0.3 s timeout may lose another agent on a busy host too: see the loss rule below)
    assert code == X.FAILED and 'formation: degraded: ' in err and 'uav3 at ' in err, out + err
    assert processes_mentioning(str(run_dir)) == []
    log = run_dir / 'run.mcap'
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    kinds = [(e.kind, e.agent) for e in events]
    # every event with its time in a failure's message (pytest cuts a long list short): a
    # failure seen once on a loaded host (fc14, 2026-12-21) kept only its first six
    history = '\n'.join(f'{_time(e):8.3f} {e.kind} {e.agent}: {e.detail}' for e in events)
    assert ('agent_lost', 'uav3') in kinds and ('agent_rejoined', 'uav3') in kinds, history
    restored = [e for e in events if e.kind == 'edge_restored' and e.agent == 'uav1']
    assert restored, history
    back = _time(restored[0])
    # in order: lost, rejoined through the ramp, then uav1 takes uav3's edge back
    first_loss, first_rejoin = (_time(next(e for e in events if e.kind == kind and e.agent == 'uav3'))
                                for kind in ('agent_lost', 'agent_rejoined'))
    assert first_loss < first_rejoin <= back, history
    # every loss ends in a rejoin, and every drop of uav3's edge at uav1 in its restore.
    # The timeouts are wall-clock limits, so a later stall on a busy host can repeat either,
    # each coming back the same way: the simulator loses an agent after 0.3 s without its
    # command (seen once: no command of tick 1492 for 0.32 s, 3 s after the rejoin), uav1
    # drops the edge by its own silence rule, a quarter of that, with no loss at all (seen
    # once: tick 1120, 0.5 s after the rejoin). That is the watchdogs' behaviour, not a
    # failed respawn
    losses = [e for e in events if e.kind == 'agent_lost' and e.agent == 'uav3']
    rejoins = [e for e in events if e.kind == 'agent_rejoined' and e.agent == 'uav3']
    assert len(losses) == len(rejoins), history
    edge = [e.kind for e in events if e.agent == 'uav1' and e.kind in ('edge_dropped', 'edge_restored')
            and e.detail.startswith('uav3 -> uav1')]
    assert edge == ['edge_dropped', 'edge_restored'] * (len(edge) // 2) and len(edge) >= 2 * len(losses), history
    # the window below holds none of the steps made by design in uav1's command (each at
    # its own tick; a restore ramps instead): uav1's own loss or rejoin, a drop of one of
    # its edges, the leader dropping a vehicle from the centroid. Seen around the respawn,
    # with the 0.3 s wall-clock timeout, on a host running nothing else: the leader
    # dropping uav3 for one tick 1.3 s after the restore, and uav1 lost for two ticks 0.04 s
    # before it (0.3 s without its command while the respawned process was discovered)
    steps = [_time(e) for e in events if e.kind == 'member_dropped' or (
        e.agent == 'uav1' and e.kind in ('agent_lost', 'agent_rejoined', 'edge_dropped'))]
    before = [t for t in steps if t <= back]
    after = [t for t in steps if t > back]
    run = load_run(log)
    # all three fly the triangle again by the end
    final = formation_errors(run.positions[-1:], run.offsets[-1]).max()
    assert final < 0.01, final
    # uav1's command has no jump where the edge comes back: no single tick carries more
    # than a few percent of how much its torque changes over the ramp
    i1 = run.scenario.index('uav1')
    # (from the last step before it, whose own tick is the first after that step, up to the
    # next one, whose own tick is not in it)
    start = max([back - 0.5] + [t - 1e-9 for t in before])
    end = min([back + 3.0 + 1e-9] + [t - 1e-9 for t in after])
    window = (run.times >= start) & (run.times < end)
    torque = run.torque[window, i1]
    span = np.ptp(torque, axis=0).max()
    assert np.abs(np.diff(torque, axis=0)).max() < 0.05 * span


def _hexagon(tmp_path, duration: float, **sections) -> object:
    """figure8_ring6 hovering on its ring (no switch), ``sections`` replaced."""
    data = shipped('figure8_ring6')
    del data['graph']['switches']
    data['reference'] = {'type': 'hover', 'position': [0.0, 0.0], 'altitude': 1.0}
    data['timing']['duration'] = duration
    data.update(sections)
    path = tmp_path / 'hexagon.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


COMPOSED = ('--agents-per-process', '2')
"""the hexagon's agents as three processes: uav1 + uav2, uav3 + uav4, uav5 + uav6"""
MIDDLE_GROUP = ('formation_agent/agents', ' uav3 uav4 ')


@pytest.mark.flight
def test_a_sigkilled_process_of_composed_agents_loses_exactly_its_agents(tmp_path):
    """The process of uav3 and uav4 killed mid-flight: exactly those two are lost, each at
    its own first missing command; their live neighbours (uav2, uav5) drop the edge by their
    own silence rule; lockstep goes on, and from the loss on equals the engine."""
    code, out, err, run_dir = _fly_and_kill(tmp_path, _hexagon(tmp_path, 20.0), '--rate', '2.0', *COMPOSED,
                                            at=6.0, process=MIDDLE_GROUP)
    assert code == 1, out + err
    assert 'node exited during the flight: agents[uav3,uav4]: killed by SIGKILL' in err, err
    assert processes_mentioning(str(run_dir)) == []
    log = run_dir / 'run.mcap'
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    history = '\n'.join(f'{_time(e):8.3f} {e.kind} {e.agent}: {e.detail}' for e in events)
    lost = {e.agent: int(round(_time(e) * 100)) for e in events if e.kind == 'agent_lost'}
    assert sorted(lost) == ['uav3', 'uav4'], history
    for agent, tick in lost.items():
        assert tick == int(round(_last_stamp(log, f'/{agent}/cmd') * 100)) + 1, (agent, tick)
    dropped = sorted((e.agent, e.detail.split(':')[0]) for e in events if e.kind == 'edge_dropped')
    assert dropped == [('uav2', 'uav3 -> uav2'), ('uav5', 'uav4 -> uav5')], history
    assert any(e.kind == 'run_complete' and 'lost agents 2' in e.detail for e in events), history
    run = load_run(log)
    faults = engine_faults(log, run.scenario)
    assert faults['losses'] == lost
    records = list(Engine(run.scenario, **faults).run())
    engine = np.stack([r.states[:, :3] for r in records])
    assert np.abs(engine - run.positions).max() <= 1e-6


@pytest.mark.flight
def test_a_respawned_process_of_composed_agents_brings_both_back(tmp_path):
    """--respawn restarts the killed process with the same two agents; each is lost (0.3 s
    command timeout), rejoins through the ramp, and its live neighbour restores its edge;
    the hexagon is whole again by the end."""
    path = _hexagon(tmp_path, 40.0, safety={'command_timeout': 0.3})
    code, out, err, run_dir = _fly_and_kill(tmp_path, path, '--rate', '2.0', '--respawn', *COMPOSED,
                                            at=8.0, process=MIDDLE_GROUP)
    assert 'respawned agents[uav3,uav4]' in err, out + err
    assert code == X.FAILED, out + err
    assert processes_mentioning(str(run_dir)) == []
    log = run_dir / 'run.mcap'
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    history = '\n'.join(f'{_time(e):8.3f} {e.kind} {e.agent}: {e.detail}' for e in events)
    for agent, neighbour in (('uav3', 'uav2'), ('uav4', 'uav5')):
        kinds = [e.kind for e in events if e.agent == agent and e.kind in ('agent_lost', 'agent_rejoined')]
        assert kinds[:2] == ['agent_lost', 'agent_rejoined'] and len(kinds) % 2 == 0, history
        edge = [e.kind for e in events if e.agent == neighbour and e.kind in ('edge_dropped', 'edge_restored')
                and e.detail.startswith(f'{agent} -> {neighbour}')]
        assert edge[:2] == ['edge_dropped', 'edge_restored'] and len(edge) % 2 == 0, history
    run = load_run(log)
    assert formation_errors(run.positions[-1:], run.offsets[-1]).max() < 0.01


@pytest.fixture
def small_disk(tmp_path):
    """A tmpfs of a given size mounted under tmp_path (root only)."""
    mounts = []

    def mount(size: str):
        point = tmp_path / f'disk_{size}'
        point.mkdir()
        done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(point)],
                              capture_output=True, text=True, timeout=30)
        if done.returncode != 0:
            pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
        mounts.append(point)
        return point

    yield mount
    for point in mounts:
        subprocess.run(['umount', '-l', str(point)], capture_output=True, timeout=30)


@pytest.mark.flight
@pytest.mark.skipif(os.geteuid() != 0, reason='mounting a small disk needs root')
def test_a_full_disk_is_refused_before_the_flight_or_stops_it_keeping_the_log(tmp_path, small_disk):
    tiny = small_disk('1m')
    refused = fly(CONFIG / 'paper_cyclic.yaml', tiny / 'run', limit=60)
    assert refused.returncode == 1 and 'MiB free, the log needs at least' in refused.stderr
    assert 'ROS_DOMAIN_ID' not in refused.stdout  # nothing was started

    disk = small_disk('3m')
    run_dir = disk / 'run'
    flown = fly(short_scenario(tmp_path, 60.0), run_dir)
    assert flown.returncode == 1
    assert 'node died during the flight: /recorder: exited with code 4' in flown.stderr, flown.stderr
    assert 'recording stopped: only' in (run_dir / 'logs' / 'recorder.log').read_text()
    assert processes_mentioning(str(run_dir)) == []
    # what was recorded is a finalized log that every reader opens
    from rosbags.highlevel import AnyReader
    with AnyReader([run_dir / 'run.mcap']) as reader:
        count = sum(1 for _ in reader.messages())
    assert count > 1000
    run = load_run(run_dir / 'run.mcap')
    assert 5.0 < run.times[-1] < 60.0
