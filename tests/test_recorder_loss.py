"""The recorder loses nothing it could have received, and says so when samples were lost
before they reached it (the publisher had dropped them)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from ros_helpers import (
    flying,
    fresh_domain,
    pids_mentioning,
    ros_env,
    short_scenario,
    terminate,
    wait_for,
)

from formation_log.reader import read_series, read_states, summarize

STALL = 0.8
"""[s] the recorder is held stopped (stalls beyond about 1 s trip Fast DDS's port health check)"""
SHM_PORT_MESSAGES = 512
"""messages a shared-memory port holds for its reader"""


def _receive_times(log) -> np.ndarray:
    """Every message's receive time [s] in ``log``, in order (read by the mcap library)."""
    with open(log, 'rb') as stream:
        return np.sort([message.log_time / 1e9 for _, _, message in make_reader(stream).iter_messages()])


@pytest.mark.flight
@pytest.mark.solo
def test_a_recorder_stalled_for_seconds_mid_flight_still_records_every_tick(tmp_path):
    """SIGSTOP the recorder for 0.8 s of a lockstep flight flying as fast as it can: more
    than its shared-memory port holds (512 messages) arrives meanwhile; the
    publishers' history re-sends it, so every tick of every per-tick stream is in the log
    and the recorder reports no loss. (Stalls beyond about 1 s trip Fast DDS's port health
    check, after which some writers stop sending to the stalled reader: docs/faults.md.)"""
    run_dir = tmp_path / 'run'
    with flying(short_scenario(tmp_path, 12.0), run_dir, '--no-analysis') as flight:
        # the samples flow from here
        recorder = pids_mentioning(str(run_dir), 'formation_log')
        assert recorder
        for pid in recorder:
            os.kill(pid, signal.SIGSTOP)
        time.sleep(STALL)  # the stall itself: the stimulus, not a wait for anything
        for pid in recorder:
            os.kill(pid, signal.SIGCONT)
        out, err = flight.finish()
    assert flight.process.returncode == 0, out + err
    log = run_dir / 'run.mcap'
    # the stall was real and long: the recorder received nothing for most of it, while (at
    # the rate it received the rest of the flight) more samples were sent than its port
    # holds (measured 1070 in a run on a loaded host)
    times = _receive_times(log)
    gaps = np.diff(times)
    gap = gaps.max()
    rate = len(times) / (times[-1] - times[0] - gap)
    assert gap >= 0.75 * STALL and rate * gap > SHM_PORT_MESSAGES, (gap, rate)
    ticks = np.arange(1201)
    series = read_series(log)
    for agent in ('uav1', 'uav2', 'uav3'):
        for stream in ('odom', 'cmd', 'consensus'):
            got = np.round(series[f'/{agent}/{stream}'].stamps / 1e7).astype(int)
            assert np.array_equal(got, ticks), (agent, stream, len(got))
    assert np.array_equal(np.round(read_states(log).stamps / 1e7).astype(int), ticks)
    assert 'formation_recording' not in summarize(log).metadata  # nothing lost


FLOOD = '''
import sys, time, os, signal, threading
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from geometry_msgs.msg import PoseStamped
rclpy.init()
node = rclpy.create_node('flood')
pub = node.create_publisher(PoseStamped, '/flood', QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE))
victim, stall, needed = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
while pub.get_subscription_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.1)
msg = PoseStamped()
sent = 0
def publish():
    global sent
    msg.header.stamp.nanosec = sent
    pub.publish(msg)
    sent += 1
# matched on both sides: the recorder acknowledged a first sample (one it matched too
# late for would reach it from no history, and be neither received nor counted lost)
publish()
if not pub.wait_for_all_acked(rclpy.duration.Duration(seconds=30)):
    sys.exit('flood: the recorder never acknowledged the first sample')
for _ in range(100):
    publish()
    time.sleep(0.001)
# The stall is timed here, not by the publishing: a publish into the stopped reader's
# full shared-memory port may wait for that port's health check, and a reader stopped
# past the check's 1 s can be taken for dead, its port not written again (docs/faults.md),
# so that no later sample tells it what it lost: stopped over 2000 publishes 1 ms apart
# (2 s at least), the recorder once reported nothing in 60 s, on a loaded host.
os.kill(victim, signal.SIGSTOP)
resume = threading.Timer(stall, os.kill, (victim, signal.SIGCONT))
resume.start()
before = sent
while resume.is_alive() and sent - before < 20 * needed:
    publish()
resume.join()
if sent - before < needed:
    sys.exit(f'flood: only {sent - before} samples published while the recorder was stopped')
for _ in range(100):
    publish()
    time.sleep(0.001)
pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
print(sent, flush=True)
os._exit(0)
'''


@pytest.mark.flight
@pytest.mark.solo
def test_samples_a_publisher_dropped_are_counted_per_topic_in_the_log_and_the_exit_code(tmp_path):
    """A foreign publisher that keeps only 10 samples floods a hand-started recorder that is
    stalled meanwhile: the recorder cannot get those samples back, so it names the topic and
    how many it lost, stores that in the log, and exits SAMPLES_LOST (5)."""
    domain = fresh_domain()
    output = tmp_path / 'hand.mcap'
    log = tmp_path / 'recorder.log'
    recorder = subprocess.Popen(['ros2', 'run', 'formation_log', 'recorder', '--ros-args', '-p',
                                 f'output:={output}', '-p', 'discovery_period:=0.1'],
                                env=ros_env(domain), stdout=open(log, 'w'), stderr=subprocess.STDOUT,
                                text=True, start_new_session=True)
    try:
        wait_for(lambda: output.exists(), 60, 'the recorder to open its file')
        # more published while it is stopped than its port and the writer's history hold
        flood = subprocess.run([sys.executable, '-c', FLOOD, str(recorder.pid), str(STALL),
                                str(2 * SHM_PORT_MESSAGES)], env=ros_env(domain),
                               capture_output=True, text=True, timeout=120)
        assert flood.returncode == 0, flood.stderr
        published = int(flood.stdout.split()[-1])
        # the loss is reported (DDS told the recorder) before the recorder is stopped
        wait_for(lambda: 'samples lost' in log.read_text(), 60, 'the recorder to report the loss')
        os.killpg(recorder.pid, signal.SIGINT)
        recorder.wait(timeout=60)
    finally:
        terminate(recorder)
    out = log.read_text()
    assert recorder.returncode == 5, out
    summary = summarize(output)
    lost = json.loads(summary.metadata['formation_recording']['lost_samples'])
    received = summary.topics['/flood'][1]
    # every sample is either in the file or counted lost
    assert lost['/flood'] > 0 and received + lost['/flood'] == published, (received, lost, published)
    assert f'lost {lost["/flood"]} samples of /flood' in out
