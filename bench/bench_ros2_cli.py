"""How long a ``ros2`` call of the subset takes: ``ros2 node list`` and ``ros2 topic info
-v`` on an empty domain and on a live 3-agent flight, with a cold daemon (the call
starts it), a warm one, and ``--no-daemon``.

Figures (seconds, median of ``--repeats`` calls; each call is a fresh process):
  ros2_cli_<verb>_<domain>_<mode>   verb: node_list, topic_info; domain: empty, live;
                                    mode: cold, warm, no_daemon
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import ROOT, emit  # noqa: E402

VERBS = {'node_list': ['node', 'list'], 'topic_info': ['topic', 'info', '/uav1/odom', '-v']}


def timed(argv: list[str], env: dict[str, str]) -> float:
    start = time.monotonic()
    out = subprocess.run(['ros2', *argv], env=env, capture_output=True, text=True, timeout=120)
    elapsed = time.monotonic() - start
    if out.returncode not in (0, 1):  # 1: an unknown topic on the empty domain
        raise RuntimeError(f'ros2 {" ".join(argv)}: exit {out.returncode}: {out.stderr}')
    return elapsed


def measure(domain_kind: str, env: dict[str, str], repeats: int) -> None:
    for verb, argv in VERBS.items():
        subprocess.run(['ros2', 'daemon', 'stop'], env=env, capture_output=True, timeout=60)
        cold = timed(argv, env)
        warm = statistics.median(timed(argv, env) for _ in range(repeats))
        direct = statistics.median(timed([*argv, '--no-daemon'], env) for _ in range(max(1, repeats // 3)))
        for mode, value in (('cold', cold), ('warm', warm), ('no_daemon', direct)):
            emit(f'ros2_cli_{verb}_{domain_kind}_{mode}', round(value, 3), 's')
    subprocess.run(['ros2', 'daemon', 'stop'], env=env, capture_output=True, timeout=60)


def wait_for_start(run_dir: Path, limit: float = 90.0) -> None:
    sim_log = run_dir / 'logs' / 'sim.log'
    deadline = time.monotonic() + limit
    while not (sim_log.is_file() and 'run_started' in sim_log.read_text()):
        if time.monotonic() > deadline:
            raise RuntimeError('the flight did not start')
        time.sleep(0.2)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--repeats', type=int, default=5, help='warm calls per figure (default 5)')
    parser.add_argument('--no-live', action='store_true',
                        help='the empty domain only (no flight: the harness smoke run)')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', FORMATION_ROS2_DAEMON_DIR=tmp)
        measure('empty', dict(env, ROS_DOMAIN_ID='231'), args.repeats)
        if args.no_live:
            return 0
        live = dict(env, ROS_DOMAIN_ID='232')
        flight = subprocess.Popen(
            ['formation', 'fly', str(ROOT / 'config' / 'paper_cyclic.yaml'), '--out', f'{tmp}/fly',
             '--domain', '232', '--rate', '1.0', '--no-analysis'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            wait_for_start(Path(tmp) / 'fly')
            measure('live', live, args.repeats)
        finally:
            os.killpg(flight.pid, signal.SIGINT)
            flight.wait(timeout=60)
    return 0


if __name__ == '__main__':
    sys.exit(main())
