"""Lockstep speed of the distributed system: `formation fly` of N agents on a ring.

Every agent is its own process, the recorder is on, 100 Hz control, 1 kHz RK4. Reported
per N: real-time factor, wall time per tick p50/p99, start-up to all-ready time, and
the memory (RSS) of one agent process.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402
from scenarios import write_ring  # noqa: E402


def agent_rss_mb(run_dir: Path) -> float | None:
    """RSS of one of this run's agent processes [MB], or None if none is alive."""
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
            if 'formation_agent/agent' in cmd and str(run_dir) in cmd:
                for line in (proc / 'status').read_text().splitlines():
                    if line.startswith('VmRSS:'):
                        return int(line.split()[1]) / 1024.0
        except OSError:
            continue
    return None


def fly(n: int, duration: float, workdir: Path) -> dict:
    scenario = write_ring(workdir / f'ring{n}.yaml', n, duration)
    run_dir = workdir / f'run{n}'
    samples: list[float] = []
    done = threading.Event()

    def sample() -> None:
        while not done.wait(1.0):
            rss = agent_rss_mb(run_dir)
            if rss is not None:
                samples.append(rss)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    out = subprocess.run(['formation', 'fly', str(scenario), '--out', str(run_dir), '--ready-timeout',
                          '120'], capture_output=True, text=True, timeout=duration * 40 + 300)
    done.set()
    sampler.join()
    if out.returncode != 0:
        raise RuntimeError(f'N={n}: formation fly failed: {out.stderr[-800:]}')
    ready = float(re.search(r'ready after ([0-9.]+) s', out.stdout).group(1))
    metrics = json.loads((run_dir / 'metrics.json').read_text())
    return {'rtf': metrics['real_time_factor'], 'p50': metrics['tick_wall_p50_ms'],
            'p99': metrics['tick_wall_p99_ms'], 'ready': ready,
            'rss': max(samples) if samples else None}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', default='3,6,12,16,24,32')
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds per run')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.agents.split(',')):
            r = fly(n, args.duration, Path(tmp))
            emit('lockstep_real_time_factor', round(r['rtf'], 3), 'x', agents=n)
            emit('lockstep_tick_wall_p50', round(r['p50'], 3), 'ms', agents=n)
            emit('lockstep_tick_wall_p99', round(r['p99'], 3), 'ms', agents=n)
            emit('startup_to_ready', round(r['ready'], 2), 's', agents=n)
            if r['rss'] is not None:
                emit('agent_process_rss', round(r['rss'], 1), 'MB', agents=n)
    return 0


if __name__ == '__main__':
    sys.exit(main())
