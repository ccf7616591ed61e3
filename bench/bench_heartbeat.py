"""Side by side: the cost of ``formation fly --heartbeat`` on a loss-free host.

Flies the same lockstep ring with ``--heartbeat PERIOD`` and without (Fast DDS's 3 s; a
large flight keeps its discovery profile either way), alternately, ``--repeats`` times per
agent count, and prints per run and as medians the real-time factor and the CPU of all
node processes per control tick (figures ``heartbeat_real_time_factor``,
``heartbeat_cpu_per_tick``; ``profile`` = ``fast`` or ``default``).

    python bench/bench_heartbeat.py [--agents 3,16] [--period 0.02] [--repeats 3] [--duration 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lockstep import fly  # noqa: E402
from common import emit  # noqa: E402

from formation_tools.transport.fastdds import LOSSY_HEARTBEAT  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', default='3,16')
    parser.add_argument('--period', type=float, default=LOSSY_HEARTBEAT, help='heartbeat [s]')
    parser.add_argument('--repeats', type=int, default=3, help='A/B pairs per agent count')
    parser.add_argument('--duration', type=float, default=5.0, help='simulated seconds per flight')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.agents.split(',')):
            extra = {'fast': ('--heartbeat', str(args.period)), 'default': ()}
            rtf: dict[str, list[float]] = {k: [] for k in extra}
            cpu: dict[str, list[float]] = {k: [] for k in extra}
            for rep in range(args.repeats):
                for profile, options in extra.items():
                    r = fly(n, args.duration, Path(tmp), extra=options, tag=f'{profile}{rep}')
                    rtf[profile].append(r['rtf'])
                    cpu[profile].append(sum(r['cpu_per_tick'].values()))
                    emit('heartbeat_run', round(r['rtf'], 3), 'x', agents=n, profile=profile, repeat=rep,
                         period=args.period, cpu_per_tick_us=round(cpu[profile][-1], 1))
            for profile in extra:
                emit('heartbeat_real_time_factor', round(statistics.median(rtf[profile]), 3), 'x',
                     agents=n, profile=profile, runs=[round(v, 3) for v in rtf[profile]])
                emit('heartbeat_cpu_per_tick', round(statistics.median(cpu[profile]), 1), 'us',
                     agents=n, profile=profile, runs=[round(v, 1) for v in cpu[profile]])
    return 0


if __name__ == '__main__':
    sys.exit(main())
