"""Analysis load speed: all odometry of a run into numpy, messages per second."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402
from scenarios import write_ring  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', type=int, default=16)
    parser.add_argument('--duration', type=float, default=60.0)
    args = parser.parse_args()
    from formation_log.reader import read_odometry
    with tempfile.TemporaryDirectory() as tmp:
        scenario = write_ring(Path(tmp) / 'ring.yaml', args.agents, args.duration)
        subprocess.run(['formation', 'simulate', str(scenario), '--out', tmp, '--no-analysis'],
                       check=True, capture_output=True)
        best = 0.0
        for _ in range(3):
            start = time.perf_counter()
            tracks = read_odometry(Path(tmp) / 'run.mcap')
            elapsed = time.perf_counter() - start
            count = sum(len(t.stamps) for t in tracks.values())
            best = max(best, count / elapsed)
    emit('analysis_load_rate', round(best), 'msg/s', agents=args.agents, messages=count)
    return 0


if __name__ == '__main__':
    sys.exit(main())
