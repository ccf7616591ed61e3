"""Analysis speed: all odometry of a run into numpy [msg/s]; and `formation analyze` (metrics
and figures) of a large run, its wall time and peak memory (target: 500 agents, 30 s of
flight, under 30 s and 1 GB)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402
from scenarios import write_ring  # noqa: E402

ANALYZE = '''
import json, resource, sys, time
start = time.perf_counter()
from formation_tools.cli import main
code = main(['analyze', sys.argv[1], '--out', sys.argv[2]])
print(json.dumps({'code': code, 'wall': time.perf_counter() - start,
                  'rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''
"""`formation analyze` in a process of its own that reports its wall time and peak RSS"""


def simulate(tmp: Path, agents: int, duration: float) -> Path:
    """A ring of ``agents`` flown by the engine for ``duration`` [s]; its run directory."""
    out = tmp / f'ring{agents}'
    scenario = write_ring(tmp / f'ring{agents}.yaml', agents, duration)
    subprocess.run(['formation', 'simulate', str(scenario), '--out', str(out), '--no-analysis'],
                   check=True, capture_output=True)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', type=int, default=16)
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--analysis-agents', type=int, default=500)
    parser.add_argument('--analysis-duration', type=float, default=30.0)
    args = parser.parse_args()
    from formation_log.reader import read_odometry
    with tempfile.TemporaryDirectory() as tmp:
        run = simulate(Path(tmp), args.agents, args.duration)
        best = 0.0
        for _ in range(3):
            start = time.perf_counter()
            tracks = read_odometry(run / 'run.mcap')
            elapsed = time.perf_counter() - start
            count = sum(len(t.stamps) for t in tracks.values())
            best = max(best, count / elapsed)
        emit('analysis_load_rate', round(best), 'msg/s', agents=args.agents, messages=count)
    with tempfile.TemporaryDirectory() as tmp:
        run = simulate(Path(tmp), args.analysis_agents, args.analysis_duration)
        size = (run / 'run.mcap').stat().st_size
        done = subprocess.run([sys.executable, '-c', ANALYZE, str(run), str(Path(tmp) / 'analysis')],
                              capture_output=True, text=True)
        if done.returncode != 0:
            print(done.stderr[-2000:], file=sys.stderr)
            return 1
        result = json.loads(done.stdout.strip().splitlines()[-1])
        emit('analysis_wall', round(result['wall'], 2), 's', agents=args.analysis_agents,
             seconds=args.analysis_duration, log_mb=round(size / 2 ** 20))
        emit('analysis_peak_rss', round(result['rss_mb']), 'MB', agents=args.analysis_agents,
             seconds=args.analysis_duration)
    return 0


if __name__ == '__main__':
    sys.exit(main())
