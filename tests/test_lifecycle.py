"""How a run ends when its terminal goes away, when a domain is still held by a node of an
earlier run, how it starts when the simulator's answer is lost, and what a SIGKILLed
process and the orchestrator leave in /dev/shm."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from ros_helpers import (
    STOP_LIMIT,
    fly,
    flying,
    forgetful_server,
    fresh_domain,
    processes_mentioning,
    ros_env,
    served,
    short_scenario,
    terminate,
)

from formation_log.reader import read_states
from formation_tools.fly import DOMAIN_LOCKS, _Observer
from formation_tools.transport import fastdds_shm as shm


@pytest.mark.flight
@pytest.mark.solo
def test_sighup_stops_the_flight_like_ctrl_c_and_releases_everything(tmp_path):
    """A closed terminal or a dropped SSH session sends SIGHUP to the orchestrator: every
    child gone, the log finalized, the domain free again."""
    run_dir = tmp_path / 'fly'
    with flying(short_scenario(tmp_path, 600.0), run_dir, '--rate', '1.0', '--no-analysis') as flight:
        os.kill(flight.process.pid, signal.SIGHUP)
        _, err = flight.finish(STOP_LIMIT)
    domain = flight.domain
    assert flight.process.returncode == 130, err
    assert 'stopped by SIGHUP' in err
    assert processes_mentioning(str(run_dir)) == []
    assert len(read_states(run_dir / 'run.mcap').stamps) >= 1  # finalized: the summary reads
    with open(DOMAIN_LOCKS / f'{domain}.lock', 'a') as lock:  # nobody holds the domain any more
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)


HOLDER = '''
import fcntl, sys
handle = open(sys.argv[1], 'a')
fcntl.flock(handle, fcntl.LOCK_EX)
print('holding', flush=True)
sys.stdin.read()
'''


@pytest.mark.flight
@pytest.mark.solo
def test_a_domain_still_held_by_a_node_of_an_earlier_run_is_refused_naming_it(tmp_path):
    domain = fresh_domain()
    DOMAIN_LOCKS.mkdir(parents=True, exist_ok=True)
    holder = subprocess.Popen([sys.executable, '-c', HOLDER, str(DOMAIN_LOCKS / f'{domain}.lock')],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == 'holding\n'
        out = fly(short_scenario(tmp_path, 2.0), tmp_path / 'fly', domain=domain, limit=60)
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert out.returncode == 1, out.stdout + out.stderr
    assert f'--domain {domain}: another formation run on this machine uses it' in out.stderr
    assert f'pid {holder.pid}' in out.stderr
    assert not (tmp_path / 'fly' / 'logs').exists()  # no node was started


PARTICIPANT = '''
import rclpy
rclpy.init()
node = rclpy.create_node('doomed')
print('up', flush=True)
while True:
    rclpy.spin_once(node, timeout_sec=1.0)
'''


@pytest.mark.flight
@pytest.mark.solo
def test_a_lost_start_answer_is_asked_again_and_a_run_started_by_someone_else_is_refused(monkeypatch):
    """The orchestrator's ~/start: its first answer lost, "already running" to the request
    sent again means our run started; "already running" to our only request does not."""
    for forget_start in (True, False):
        env = ros_env(fresh_domain())  # each its own: no peer left over from the other
        for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
            monkeypatch.setenv(key, env[key])
        server = forgetful_server(env, forget_start)
        observer = _Observer()
        try:
            started = observer.start_simulator(60.0)
        finally:
            observer.executor.shutdown()
            observer.node.destroy_node()
            observer.context.try_shutdown()
            requests = served(server)
        assert requests == [f'start {i}' for i in range(1, len(requests) + 1)], requests
        if forget_start:
            assert started and len(requests) >= 2, requests
        else:  # a second request only if DDS itself lost the first answer (docs/ros2-cli.md)
            assert started is (len(requests) > 1), requests


@pytest.mark.flight
@pytest.mark.solo
def test_the_shared_memory_a_sigkilled_participant_leaves_is_cleaned(tmp_path):
    before = set(os.listdir(shm.SHM_DIR))
    doomed = subprocess.Popen([sys.executable, '-c', PARTICIPANT], env=ros_env(fresh_domain()), stdout=subprocess.PIPE,
                              text=True, start_new_session=True)
    try:
        assert doomed.stdout is not None and doomed.stdout.readline() == 'up\n'
        deadline = time.monotonic() + 30
        while not (set(os.listdir(shm.SHM_DIR)) - before) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = set(os.listdir(shm.SHM_DIR)) - before
        assert any(shm.SEGMENT_LOCK.match(n) for n in left), left
        # alive: its locks are held, nothing of it may be removed
        assert not set(shm.clean_dead(min_age=0.0, only=left).files) & left
    finally:
        os.killpg(doomed.pid, signal.SIGKILL)
        doomed.wait(timeout=10)
    assert left <= set(os.listdir(shm.SHM_DIR))  # SIGKILL: no teardown, all still there
    cleaned = shm.clean_dead(min_age=0.0, only=left)  # its files only: a flight may start beside
    mine = {n for n in left if n.startswith(('fastrtps_', 'sem.fastrtps_'))}
    assert mine and not mine & set(os.listdir(shm.SHM_DIR)), sorted(mine & set(os.listdir(shm.SHM_DIR)))
    assert mine <= set(cleaned.files)


OBSERVER = '''
import json, os, sys, time
import rclpy
from formation_tools.transport import fastdds_shm as shm
from formation_tools.fly import _Observer

def wait_for(new_locks, spin):
    # a participant opens its segment and listening ports as it starts up
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (any(shm.SEGMENT_LOCK.match(n) for n in new_locks())
                                               and any(shm.PORT_LOCK.match(n) for n in new_locks())):
        spin()

rclpy.init()
other = rclpy.create_node('other')  # another participant of the same process: kept
wait_for(shm.held_locks, lambda: rclpy.spin_once(other, timeout_sec=0.05))
before = shm.held_locks()
observer = _Observer()
wait_for(lambda: shm.held_locks() - before, lambda: observer.spin(0.05))
print(json.dumps([sorted(before), sorted(shm.held_locks() - before)]), flush=True)
sys.stdin.readline()
print(json.dumps(shm.release_own(keep=before).files), flush=True)
os._exit(0)  # as formation fly ends: no DDS teardown
'''


@pytest.mark.flight
@pytest.mark.solo
def test_the_orchestrators_observer_leaves_nothing_in_shared_memory():
    """formation fly's observer outlives the flight's last clean: it removes its own
    segment and ports as it ends, so no dead owner's file is left for the next run."""
    child = subprocess.Popen([sys.executable, '-c', OBSERVER], env=ros_env(fresh_domain()), stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert child.stdin is not None and child.stdout is not None
        kept, locks = json.loads(child.stdout.readline())
        files = {name for lock in locks for name in (lock, lock[:-3])}
        assert any(shm.SEGMENT_LOCK.match(n) for n in locks) and any(shm.PORT_LOCK.match(n) for n in locks), locks
        assert kept and files <= set(os.listdir(shm.SHM_DIR))
        child.stdin.write('end\n')
        child.stdin.flush()
        removed = json.loads(child.stdout.readline())
        assert child.wait(timeout=30) == 0
    finally:
        terminate(child)
    assert files <= set(removed) and not set(kept) & set(removed)
    assert not files & set(os.listdir(shm.SHM_DIR)), sorted(files & set(os.listdir(shm.SHM_DIR)))
    shm.clean_dead(min_age=0.0, only=kept)  # the other participant's, which ended without teardown


def test_a_port_segment_no_listener_holds_is_cleaned_and_a_listened_or_new_one_kept(tmp_path):
    old = time.time() - 60
    for name in ('fastrtps_port7411', 'sem.fastrtps_port7411_mutex',   # orphan: no lock file
                 'fastrtps_port7413', 'fastrtps_port7413_el', 'sem.fastrtps_port7413_mutex',
                 'fastrtps_port7415'):                                # orphan, but just made
        (tmp_path / name).write_bytes(b'')
        if name != 'fastrtps_port7415':
            os.utime(tmp_path / name, (old, old))
    with open(tmp_path / 'fastrtps_port7413_el', 'rb') as held:      # its listener lives
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        cleaned = shm.clean_dead(tmp_path)
    assert sorted(cleaned.files) == ['fastrtps_port7411', 'sem.fastrtps_port7411_mutex']
    assert sorted(os.listdir(tmp_path)) == ['fastrtps_port7413', 'fastrtps_port7413_el', 'fastrtps_port7415',
                                            'sem.fastrtps_port7413_mutex']


def test_a_clean_limited_to_some_lock_files_leaves_every_other_dead_ones(tmp_path):
    """What the tests clean after their own participant: never another flight's files."""
    old = time.time() - 60
    for name in ('fastrtps_port7411', 'fastrtps_port7411_el', 'sem.fastrtps_port7411_mutex',
                 'fastrtps_port7421', 'fastrtps_port7421_el', 'sem.fastrtps_port7421_mutex'):
        (tmp_path / name).write_bytes(b'')
        os.utime(tmp_path / name, (old, old))
    cleaned = shm.clean_dead(tmp_path, min_age=0.0, only={'fastrtps_port7411_el'})
    assert sorted(cleaned.files) == ['fastrtps_port7411', 'fastrtps_port7411_el', 'sem.fastrtps_port7411_mutex']
    assert sorted(os.listdir(tmp_path)) == ['fastrtps_port7421', 'fastrtps_port7421_el',
                                            'sem.fastrtps_port7421_mutex']
