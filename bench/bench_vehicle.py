"""The paper's law on the rotor model (docs/vehicle.md): each Crazyflie scenario flown by
the in-process engine with the chain as shipped (``gains.drag`` the model's) and with the
paper's chain (``gains.drag: 0``), and, for the reason, with the rotor drag or the motor lag
taken out. Prints a JSON line per figure and the markdown table of docs/vehicle.md.

Run: ``python bench/bench_vehicle.py`` (about two minutes).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, emit  # noqa: E402

from formation_core.engine import Engine  # noqa: E402
from formation_core.fleet import CRASHED  # noqa: E402
from formation_core.formation import formation_error_stats  # noqa: E402
from formation_core.scenario import Scenario, load_scenario  # noqa: E402


def fly(scenario: Scenario) -> dict:
    """Formation error at 20 s and at the end, settling to 1 cm, centroid error at the end
    (against the reference's position), the first crash, saturated vehicle-ticks."""
    engine = Engine(scenario)
    times, positions, flying, centroid, crash = [], [], [], [], None
    for record in engine.run():
        times.append(record.time)
        positions.append(record.states[:, :2].copy())
        flying.append(record.status != CRASHED)
        if crash is None and (record.status == CRASHED).any():
            crash = record.time
        if record.centroid is not None:
            mean = record.states[:, :2].mean(axis=0)
            centroid.append(float(np.linalg.norm(mean - record.centroid.reference[0][:2])))
    t = np.array(times)
    error, _ = formation_error_stats(np.array(positions), scenario.offsets, np.array(flying))
    above = np.nonzero(~(error < 0.01))[0]
    if not len(above):
        settled: float | None = 0.0
    else:
        settled = None if above[-1] == len(t) - 1 else float(t[above[-1] + 1])
    return {'error_20s_m': float(error[np.searchsorted(t, 20.0)]), 'error_final_m': float(error[-1]),
            'settling_1cm_s': settled, 'centroid_final_m': centroid[-1] if centroid else None,
            'crash_s': crash, 'saturated_ticks': int(engine.fleet.saturated_ticks.sum())}


def cases(name: str) -> list[tuple[str, Scenario]]:
    base = load_scenario(ROOT / 'config' / f'{name}.yaml')
    v, g = base.vehicle, base.gains
    return [
        ('as shipped: drag-aware chain', base),
        ("paper's chain (gains.drag: 0)", replace(base, gains=replace(g, drag=0.0))),
        ("paper's chain, no rotor drag (k_d = k_z = 0)",
         replace(base, vehicle=replace(v, k_d=0.0, k_z=0.0), gains=replace(g, drag=0.0))),
        ('drag-aware chain, no induced-inflow drag (k_z = 0)', replace(base, vehicle=replace(v, k_z=0.0))),
        ('drag-aware chain, motor lag 5 ms', replace(base, vehicle=replace(v, tau_m=0.005))),
        ("paper's vehicle (rigid body)",
         replace(base, vehicle=replace(v, model='rigid_body'), gains=replace(g, drag=0.0))),
    ]


def main() -> int:
    rows = []
    for name in ('paper_cyclic_crazyflie', 'circle_tracking_crazyflie'):
        for label, scenario in cases(name):
            m = fly(scenario)
            for key, value in m.items():
                if value is not None:
                    emit(f'vehicle_{key}', value, 'm' if key.endswith('_m') else 's' if key.endswith('_s')
                         else 'ticks', scenario=name, case=label)
            rows.append((name, label, m))

    def show(value, fmt):
        return 'n/a' if value is None else format(value, fmt)

    print('| scenario | case | formation error at 20 s [m] | final [m] | settling to 1 cm [s] '
          '| centroid error, final [m] | crash at [s] | saturated vehicle-ticks |')
    print('|---|---|---:|---:|---:|---:|---:|---:|')
    for name, label, m in rows:
        print(f"| {name} | {label} | {show(m['error_20s_m'], '.2e')} | {show(m['error_final_m'], '.2e')} "
              f"| {show(m['settling_1cm_s'], '.2f')} | {show(m['centroid_final_m'], '.2e')} "
              f"| {show(m['crash_s'], '.2f')} | {m['saturated_ticks']} |")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
