"""Soak test of the whole run life cycle: many short flights back to back.

100 flights of 3 agents (a few seconds each, lockstep and free-running alternately) and,
every tenth flight, one of 16 and one of 32 agents. A flight fails when `formation fly`
exits non-zero or any node had to be stopped by SIGTERM or SIGKILL. Prints one line per
failure with the nodes concerned, then the totals as JSON lines; the leftover Fast DDS
shared-memory files are counted before and after. Exit code 1 if any flight failed.

    python bench/soak.py [--flights 100] [--seconds 2] [--large 16,32] [--every 10]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, emit  # noqa: E402
from scenarios import write_ring  # noqa: E402

ESCALATED = re.compile(r'^\s+(\S+): (killed by SIG\w+|exited with code \d+ \(after SIG(TERM|KILL)\))',
                       re.MULTILINE)


def shm_files() -> int:
    try:
        return len(os.listdir('/dev/shm'))
    except OSError:
        return -1


def short_paper(path: Path, seconds: float) -> Path:
    data = yaml.safe_load((ROOT / 'config' / 'paper_cyclic.yaml').read_text())
    data['timing']['duration'] = seconds
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def flight(scenario: Path, out: Path, realtime: bool) -> tuple[bool, str, float]:
    """(ok, why not, wall seconds) of one `formation fly`."""
    start = time.monotonic()
    done = subprocess.run(['formation', 'fly', str(scenario), '--out', str(out), '--no-analysis',
                           '--ready-timeout', '120'] + (['--realtime'] if realtime else []),
                          capture_output=True, text=True, timeout=900)
    wall = time.monotonic() - start
    escalated = [f'{node} {how}' for node, how, _ in ESCALATED.findall(done.stdout)]
    if done.returncode != 0 or escalated:
        why = f'exit {done.returncode}' + (f'; {", ".join(escalated)}' if escalated else '')
        tail = done.stderr.strip().splitlines()[-1:] if done.stderr.strip() else []
        return False, why + (f'; {tail[0]}' if tail else ''), wall
    return True, '', wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--flights', type=int, default=100, help='3-agent flights')
    parser.add_argument('--seconds', type=float, default=2.0, help='simulated seconds per flight')
    parser.add_argument('--large', default='16,32', help='agent counts flown every --every flights')
    parser.add_argument('--every', type=int, default=10)
    parser.add_argument('--keep', default='/tmp/formation-soak-failures',
                        help='where the run directories of failed flights are kept')
    args = parser.parse_args()
    large = [int(n) for n in args.large.split(',') if n]
    failures: list[str] = []
    flown = 0
    shm_before = shm_files()
    started = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        small = short_paper(work / 'paper.yaml', args.seconds)
        rings = {n: write_ring(work / f'ring{n}.yaml', n, args.seconds) for n in large}
        for i in range(args.flights):
            plan = [(small, i % 2 == 1, 3)]
            if args.every and (i + 1) % args.every == 0:
                plan += [(rings[n], False, n) for n in large]
            for scenario, realtime, agents in plan:
                out = work / f'run{flown}'
                ok, why, wall = flight(scenario, out, realtime)
                flown += 1
                mode = 'free-running' if realtime else 'lockstep'
                if not ok:
                    kept = Path(args.keep) / f'{time.strftime("%Y%m%d-%H%M%S")}-flight{flown}'
                    kept.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copytree(out, kept, dirs_exist_ok=True)
                    failures.append(f'flight {flown} ({agents} agents, {mode}): {why} (logs kept in '
                                    f'{kept})')
                    print(failures[-1], flush=True)
                print(f'flight {flown}: {agents} agents, {mode}, {"ok" if ok else "FAILED"}, '
                      f'{wall:.1f} s', file=sys.stderr, flush=True)
                subprocess.run(['rm', '-rf', str(out)], check=False)
    emit('soak_flights', flown, 'flights')
    emit('soak_failures', len(failures), 'flights')
    emit('soak_wall', round(time.monotonic() - started, 1), 's')
    emit('soak_shm_files_before', shm_before, 'files')
    emit('soak_shm_files_after', shm_files(), 'files')
    print(f'{len(failures)} of {flown} flights ended with a non-zero exit or a node stopped by '
          'SIGTERM/SIGKILL')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
