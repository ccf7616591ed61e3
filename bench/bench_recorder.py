"""Recorder throughput: N vehicles' odometry and commands at 100 Hz into one MCAP file.

A load process publishes, every 10 ms of wall time, one nav_msgs/Odometry and one
geometry_msgs/WrenchStamped per vehicle (reliable, transient local, as the system does);
the recorder node records them. Reported: messages published, recorded, dropped
(must be 0) and the recorder's CPU use.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit, process_cpu_seconds  # noqa: E402

LOAD = r'''
import sys, time, numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from nav_msgs.msg import Odometry
from geometry_msgs.msg import WrenchStamped
from formation_ros import qos
from formation_ros.conversions import odometry, wrench
n, seconds = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('load')
odom = [node.create_publisher(Odometry, f'/uav{i + 1}/odom', qos.STREAM) for i in range(n)]
cmd = [node.create_publisher(WrenchStamped, f'/uav{i + 1}/cmd', qos.STREAM) for i in range(n)]
state = np.zeros(13); state[9] = 1.0
deadline = time.monotonic() + 30.0
while time.monotonic() < deadline and not all(p.get_subscription_count() for p in odom + cmd):
    rclpy.spin_once(node, timeout_sec=0.05)
sent = 0; start = time.monotonic(); k = 0
while time.monotonic() - start < seconds:
    ns = k * 10_000_000
    for i in range(n):
        odom[i].publish(odometry(f'uav{i + 1}', state, ns))
        cmd[i].publish(wrench(f'uav{i + 1}', 0.3, state[10:13], ns))
        sent += 2
    k += 1
    pause = start + k * 0.01 - time.monotonic()
    if pause > 0:
        time.sleep(pause)
for p in odom + cmd:
    p.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
print(sent, time.monotonic() - start, flush=True)
'''


def measure(agents: int, seconds: float, workdir: Path) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(230), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = workdir / f'rec{agents}.mcap'
    recorder = subprocess.Popen(['ros2', 'run', 'formation_log', 'recorder', '--ros-args', '-p',
                                 f'output:={out}', '-p', 'discovery_period:=0.1'], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
    load = subprocess.run([sys.executable, '-c', LOAD, str(agents), str(seconds)], env=env,
                          capture_output=True, text=True, timeout=seconds + 120)
    cpu = process_cpu_seconds(recorder.pid)
    os.killpg(recorder.pid, signal.SIGINT)
    recorder.wait(timeout=30)
    sent, wall = load.stdout.split()
    from formation_log.reader import summarize
    info = summarize(out)
    recorded = sum(count for topic, (_, count) in info.topics.items()
                   if topic.endswith('/odom') or topic.endswith('/cmd'))
    return {'sent': int(sent), 'recorded': recorded, 'wall': float(wall), 'cpu': cpu}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', type=int, default=16)
    parser.add_argument('--seconds', type=float, default=20.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        r = measure(args.agents, args.seconds, Path(tmp))
    rate = r['sent'] / r['wall']
    emit('recorder_messages_per_second', round(rate, 1), 'msg/s', agents=args.agents)
    emit('recorder_drops', r['sent'] - r['recorded'], 'messages', agents=args.agents)
    emit('recorder_cpu', round(100.0 * r['cpu'] / r['wall'], 1), '% of one core', agents=args.agents)
    return 0 if r['sent'] == r['recorded'] else 1


if __name__ == '__main__':
    sys.exit(main())
