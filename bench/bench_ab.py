"""Side by side: this tree's lockstep speed against an earlier commit's, alternating.

Builds the earlier commit (default: the last one with the motion-capture-like state
broadcast, before the neighbour topics) in a git worktree under ``.bench/`` with this
tree's venv, then flies the same ring scenarios with both, alternately, ``--repeat``
times each, and prints the real-time factor of every run and the median per design as
JSON lines (figure ``ab_real_time_factor``, ``design`` = ``this`` or the commit).

    python bench/bench_ab.py [--baseline COMMIT] [--agents 3,16,32] [--repeat 3]
                             [--agents-per-process K|auto]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, emit  # noqa: E402
from scenarios import write_ring  # noqa: E402

BROADCAST = '9b20218'
"""the last commit whose agents read the simulator's state broadcast"""


def build(commit: str) -> Path:
    """A built workspace of ``commit`` (kept under .bench/ for the next run)."""
    sha = subprocess.run(['git', 'rev-parse', '--short', commit], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    tree = ROOT / '.bench' / f'baseline-{sha}'
    install = tree / 'ros2_ws' / 'install'
    if (install / '.formation-ab-built').is_file():
        return tree
    if not tree.exists():
        subprocess.run(['git', 'worktree', 'add', '--detach', str(tree), sha], cwd=ROOT, check=True,
                       capture_output=True)
    venv = ROOT / '.venv'
    done = subprocess.run(['bash', '-c', f'. {venv}/local_setup.bash && cd {tree}/ros2_ws && '
                                         f'{venv}/bin/colcon build'],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f'building {sha} failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}')
    (install / '.formation-ab-built').write_text(sha)
    return tree


def fly(tree: Path, scenario: Path, out: Path, policy: str, per_process: str | None = None) -> float:
    """Real-time factor of one lockstep flight with the workspace of ``tree``, every
    process under the scheduling ``policy`` (``other`` or ``batch``, inherited from the
    orchestrator: the same for both designs), agents composed ``per_process`` if given."""
    setup = tree / 'ros2_ws' / 'install' / 'setup.bash'
    command = (f'. {setup} && FORMATION_WS={tree / "ros2_ws"} chrt --{policy} 0 '
               f'{ROOT / ".venv" / "bin" / "python"} -m formation_tools.cli fly {scenario} --out {out} '
               '--ready-timeout 120' + (f' --agents-per-process {per_process}' if per_process else ''))
    done = subprocess.run(['bash', '-c', command], capture_output=True, text=True, timeout=1800,
                          env={k: v for k, v in os.environ.items()
                               if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH')})
    if done.returncode != 0:
        raise RuntimeError(f'{tree.name}: formation fly failed:\n{done.stdout[-1500:]}{done.stderr[-1500:]}')
    return float(json.loads((out / 'metrics.json').read_text())['real_time_factor'])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--baseline', default=BROADCAST, help='commit to compare with')
    parser.add_argument('--agents', default='3,16,32')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds per flight')
    parser.add_argument('--policy', default='batch', choices=('batch', 'other'),
                        help='scheduling policy of every process of both designs (default batch: '
                             'what formation fly uses in lockstep)')
    parser.add_argument('--agents-per-process', metavar='K|auto',
                        help='fly both designs with composed agents (both must have the option)')
    args = parser.parse_args()
    baseline = build(args.baseline)
    designs = {'this': ROOT, args.baseline: baseline}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.agents.split(',')):
            scenario = write_ring(Path(tmp) / f'ring{n}.yaml', n, args.duration)
            results: dict[str, list[float]] = {name: [] for name in designs}
            for rep in range(args.repeat):
                for name, tree in designs.items():
                    rtf = fly(tree, scenario, Path(tmp) / f'{name}-{n}-{rep}', args.policy,
                              args.agents_per_process)
                    results[name].append(rtf)
                    print(json.dumps({'figure': 'ab_run', 'design': name, 'agents': n, 'repeat': rep,
                                      'policy': args.policy, 'value': rtf, 'unit': 'x'}), flush=True)
            for name, values in results.items():
                emit('ab_real_time_factor', round(statistics.median(values), 3), 'x', agents=n,
                     design=name, policy=args.policy, runs=[round(v, 3) for v in values])
            ratio = statistics.median(results['this']) / statistics.median(results[args.baseline])
            emit('ab_ratio', round(ratio, 3), 'this / baseline', agents=n, policy=args.policy)
    return 0


if __name__ == '__main__':
    sys.exit(main())
