"""Tracking laws side by side: each scenario flown with every tracking mode, measured the
same way from its log (``formation analyze``'s metrics after t = 30 s).

Default: the distributed system (``formation fly``, lockstep, 100 Hz control); with
``--engine`` the in-process engine (``formation simulate``, the same numbers to 1e-14 m,
30x faster). Prints a JSON line per figure and a markdown table (docs/tracking.md).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, emit  # noqa: E402

from formation_tools.analysis import compute_metrics, load_run  # noqa: E402

MODES = ('paper', 'paper_feedforward', 'consensus')
STEADY_FROM = 30.0
COLUMNS = (('formation_error_max_steady_m', 'formation error max [m]', 'm'),
           ('formation_error_rms_steady_m', 'formation error rms [m]', 'm'),
           ('centroid_error_max_steady_m', 'centroid error max [m]', 'm'),
           ('max_tilt_deg', 'max tilt [deg]', 'deg'),
           ('thrust_deviation_rms_n', 'thrust dev. rms, whole run [N]', 'N'),
           ('torque_rms_nm', 'torque rms, whole run [N m]', 'N m'))


def measure(scenario: Path, mode: str, workdir: Path, engine: bool, duration: float | None) -> dict:
    data = yaml.safe_load(scenario.read_text())
    data.setdefault('tracking', {})['mode'] = mode
    if duration is not None:
        data['timing']['duration'] = duration
    path = workdir / f'{scenario.stem}_{mode}.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    out_dir = workdir / f'{scenario.stem}_{mode}'
    command = ['formation', 'simulate' if engine else 'fly', str(path), '--out', str(out_dir)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f'{" ".join(command)} failed: {done.stderr[-800:]}')
    return compute_metrics(load_run(out_dir / 'run.mcap'), settle_from=STEADY_FROM)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--scenarios', default='circle_tracking,figure8_ring6')
    parser.add_argument('--engine', action='store_true', help='in-process engine instead of fly')
    parser.add_argument('--duration', type=float, help='override the scenarios\' duration [s]')
    args = parser.parse_args()
    system = 'formation simulate' if args.engine else 'formation fly (lockstep)'
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios.split(','):
            for mode in MODES:
                m = measure(ROOT / 'config' / f'{name}.yaml', mode, Path(tmp), args.engine,
                            args.duration)
                for key, _, unit in COLUMNS:
                    emit(f'tracking_{key}', m[key], unit, scenario=name, mode=mode)
                rows.append((name, mode, m))
    print(f'\n{system}, metrics after t = {STEADY_FROM:g} s\n')
    print('| scenario | mode | ' + ' | '.join(label for _, label, _ in COLUMNS) + ' |')
    print('|---|---|' + '---:|' * len(COLUMNS))
    for name, mode, m in rows:
        print(f'| {name} | {mode} | ' + ' | '.join(f'{m[key]:.3g}' for key, _, _ in COLUMNS) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
