"""formation sweep: the same table on a local pool and on a Dask cluster, the scenario's
key-path errors for a bad study, and an interrupted study that resumes."""

from __future__ import annotations

import csv
import itertools
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIG

from formation_tools.sweep import (
    Study,
    done_cases,
    grid_cells,
    load_study,
    markdown_table,
    plot_study,
    read_table,
    run_study,
)


def _study(tmp_path, **extra) -> str:
    data = {'name': 'tiny', 'scenario': str(CONFIG / 'paper_cyclic.yaml'),
            'set': {'timing.duration': 2.0}, 'grid': {'gains.lambda': [1.0, 2.0]}, 'seeds': [0, 3],
            **extra}
    path = tmp_path / 'tiny.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.flight
def test_a_study_gives_the_same_table_on_a_local_pool_and_on_a_dask_cluster(tmp_path):
    from distributed import LocalCluster
    study = load_study(_study(tmp_path, monte_carlo={'draws': 2, 'seed': 5,
                                                     'keys': {'links.drop': {'uniform': [0.0, 0.3]}}}))
    assert len(study.cases) == 2 * 2 * 2 and study.varied == ('gains.lambda', 'links.drop', 'seed')
    local = read_table(run_study(study, tmp_path / 'local', workers=2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = read_table(run_study(study, tmp_path / 'dask', scheduler=cluster.scheduler_address))
    assert len(local) == 8 and local == remote
    # the physics, not just the plumbing: a faster pole settles sooner on the same links
    by = {(r['gains.lambda'], r['links.drop'], r['seed']): r for r in local}
    for (lam, drop, seed), row in by.items():
        if lam == 1.0:
            assert by[(2.0, drop, seed)]['formation_error_final_m'] < row['formation_error_final_m']


@pytest.mark.flight
def test_a_bad_study_gets_the_scenarios_key_path_errors_and_runs_nothing(tmp_path):
    path = _study(tmp_path, grid={'gains.lambda': [1.0, -1.0], 'gains.lamda': [2.0]},
                  monte_carlo={'draws': 1, 'keys': {'links.delay': {'gauss': [0, 1]}}}, colour='red')
    out = subprocess.run(['formation', 'sweep', path, '--out', str(tmp_path / 'out')],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stdout + out.stderr
    assert 'colour: unknown key (allowed here: name, description, scenario' in out.stderr
    assert 'monte_carlo.keys.links.delay: must be one of {uniform: [low, high]}' in out.stderr
    fixed = _study(tmp_path, grid={'gains.lambda': [1.0, -1.0], 'gains.lamda': [2.0]})
    out = subprocess.run(['formation', 'sweep', fixed, '--out', str(tmp_path / 'out')],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and 'Traceback' not in out.stderr
    assert "seed=0: gains.lambda: must be > 0 (got -1" in out.stderr
    assert 'gains.lamda: unknown key (allowed here:' in out.stderr
    assert not (tmp_path / 'out').exists()


@pytest.mark.flight
def test_an_interrupted_study_keeps_every_finished_row_and_resumes(tmp_path):
    study = load_study(_study(tmp_path))
    out = tmp_path / 'out'

    def stop_after_two(done: int, _total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, out, workers=1, progress=stop_after_two)
    first = read_table(out / 'results.csv')
    assert len(first) == 2 and len(done_cases(out)) == 2
    ran: list[int] = []
    table = read_table(run_study(study, out, workers=1, progress=lambda done, _t: ran.append(done)))
    assert ran[0] == 2 and ran[-1] == 4  # only the two missing cases ran
    assert len(table) == 4 and all(row in table for row in first)
    assert {r['case'] for r in table} == {c.id for c in study.cases}


def _table(tmp_path, rows: list[dict]) -> Path:
    path = tmp_path / 'results.csv'
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_a_two_key_grid_gets_a_heat_map_of_medians_with_its_gaps(tmp_path):
    """Cells are the median over the seeds; a pair no row has the metric for stays empty."""
    rows = [{'case': f'c{i}', 'gains.lambda': lam, 'gains.centroid.k': k, 'seed': seed,
             'formation_error_final_m': '' if (lam, k) == (2.0, 0.5) else lam * k * (1 + seed),
             'max_tilt_deg': lam + k}
            for i, (lam, k, seed) in enumerate(itertools.product((1.0, 2.0, 4.0), (0.25, 0.5), (0, 1, 2)))]
    table = _table(tmp_path, rows)
    xs, ys, cells = grid_cells(read_table(table), 'gains.lambda', 'gains.centroid.k',
                               'formation_error_final_m')
    assert xs == [1.0, 2.0, 4.0] and ys == [0.25, 0.5]
    assert cells[0].tolist() == [0.5, 1.0, 2.0]  # lam k (1 + seed), median over seeds 0, 1, 2: lam k 2
    assert cells[1, 0] == 1.0 and np.isnan(cells[1, 1]) and cells[1, 2] == 4.0
    study = Study('tiny', {}, ('gains.lambda', 'gains.centroid.k', 'seed'), (),
                  ('formation_error_final_m', 'max_tilt_deg'))
    written = plot_study(study, table, tmp_path)
    names = sorted(p.name for p in written)
    assert names == ['tiny_gains_centroid_k.png', 'tiny_gains_lambda.png',
                     'tiny_gains_lambda_x_gains_centroid_k.png']
    from matplotlib.image import imread
    assert imread(tmp_path / 'tiny_gains_lambda_x_gains_centroid_k.png').shape[1] > 800
    # one varied key: no heat map
    one = Study('one', {}, ('gains.lambda', 'seed'), (), ('max_tilt_deg',))
    assert [p.name for p in plot_study(one, table, tmp_path)] == ['one_gains_lambda.png']


def test_the_markdown_table_folds_the_seeds_into_median_and_range(tmp_path):
    rows = [{'case': f'c{i}', 'gains.lambda': lam, 'seed': seed,
             'settling_time_1cm_s': '' if (lam, seed) == (2.0, 2) else 10.0 / lam + seed,
             'max_tilt_deg': lam}
            for i, (lam, seed) in enumerate(itertools.product((1.0, 2.0), (0, 1, 2)))]
    rows.append({'case': 'c9', 'gains.lambda': 0.5, 'seed': 0, 'settling_time_1cm_s': '',
                 'max_tilt_deg': 0.5})
    study = Study('tiny', {}, ('gains.lambda', 'seed'), (), ('settling_time_1cm_s', 'max_tilt_deg'))
    assert markdown_table(study, read_table(_table(tmp_path, rows))).splitlines() == [
        'tiny: 7 runs (median (min-max) over the seeds)', '',
        '| gains.lambda | settling_time_1cm_s | max_tilt_deg |',
        '|---:|---:|---:|',
        '| 0.5 | never | 0.5 |',
        '| 1 | 11 (10-12) | 1 |',
        '| 2 | 5.5 (5-6), 1 never | 2 |']
