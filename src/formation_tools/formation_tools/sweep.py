"""``formation sweep STUDY.yaml``: parameter studies on the in-process engine.

A study names a base scenario and what to vary (key paths of the scenario file, as its
error messages print them: ``gains.lambda``, ``links.delay``, ``initial.uav1.position[0]``):

.. code-block:: yaml

    name: gain_map
    scenario: ../paper_cyclic.yaml        # relative to the study file
    set: {timing.duration: 20.0}          # the same for every case (optional)
    grid:                                 # every combination (optional)
      gains.lambda: [0.5, 1.0, 2.0]
      gains.centroid.k: [0.25, 0.5]
    monte_carlo:                          # seeded random draws (optional)
      draws: 20
      seed: 7
      keys: {links.drop: {uniform: [0.0, 0.3]}, disturbances.noise.position: {normal: [0.0, 0.01]}}
    seeds: [0, 1, 2]                      # the scenario's seed of each case (optional)

The cases are the grid's combinations times the draws (each draw with each grid point)
times the seeds. Every case's scenario is validated before any runs, with the scenario's
own key-path errors. Each finished case is one row of ``DIR/results.csv`` (its varied
values and the figures of its metrics.json), appended as it finishes, so an interrupted
study keeps its rows and a second run does only the missing cases. Cases run on a local
process pool, or on a Dask cluster (``scheduler``: ``dask.distributed``'s address).
"""

from __future__ import annotations

import copy
import csv
import hashlib
import itertools
import json
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from formation_core.scenario import ScenarioError, parse_scenario
from formation_core.scenario.load import read_yaml
from formation_core.scenario.overrides import Override, set_path

RESULTS = 'results.csv'
STUDY_KEYS = ('name', 'description', 'scenario', 'set', 'grid', 'monte_carlo', 'seeds', 'metrics')
DISTRIBUTIONS = ('uniform', 'normal', 'choice')
DEFAULT_METRICS = ('settling_time_1cm_s', 'formation_error_final_m', 'formation_error_max_steady_m',
                   'centroid_error_max_steady_m', 'max_tilt_deg')
"""what the plots show unless the study's ``metrics`` says otherwise"""


class StudyError(ValueError):
    """A study file with problems; ``problems`` lists every one with its key path."""

    def __init__(self, source: str, problems: list[str]) -> None:
        super().__init__(f'{source}: invalid study\n' + '\n'.join(f'  {p}' for p in problems))
        self.problems = problems


@dataclass(frozen=True)
class Case:
    """One run of a study: ``values`` (key path -> value) applied to the base scenario."""

    id: str
    """stable over reruns (a digest of the values): what resuming compares"""
    values: dict[str, Any]
    text: str
    """the case's scenario YAML"""


@dataclass(frozen=True)
class Study:
    name: str
    base: dict[str, Any]
    varied: tuple[str, ...]
    """the key paths that differ between cases (the plots' x axes), seed last"""
    cases: tuple[Case, ...]
    metrics: tuple[str, ...]


# -- the study file ----------------------------------------------------------------------------
def _draw(rng: np.random.Generator, spec: Any) -> Any:
    (kind, args), = spec.items()
    if kind == 'uniform':
        return float(rng.uniform(float(args[0]), float(args[1])))
    if kind == 'normal':
        return float(rng.normal(float(args[0]), float(args[1])))
    return args[int(rng.integers(len(args)))]


def _distribution_problem(path: str, spec: Any) -> str | None:
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        return f'{path}: must be one of {{uniform: [low, high]}}, {{normal: [mean, std]}}, {{choice: [...]}}'
    kind, args = next(iter(spec.items()))
    if not isinstance(args, list) or not args or (kind != 'choice' and (
            len(args) != 2 or not all(isinstance(a, (int, float)) for a in args))):
        return f'{path}.{kind}: must be a list of two numbers' if kind != 'choice' else \
            f'{path}.choice: must be a non-empty list'
    if kind == 'uniform' and args[0] > args[1]:
        return f'{path}.uniform: low must be <= high (got {args})'
    return None


def load_study(path: str | Path, overrides: Sequence[Override] = ()) -> Study:
    """Read a study and validate every case; StudyError names each problem. ``overrides``
    (the command line's ``--set``) join the study's ``set``, winning over it; one of a key
    that the study varies is refused."""
    path = Path(path)
    source = str(path)
    data = _study_file(path)
    problems = [f'{key}: unknown key (allowed here: {", ".join(STUDY_KEYS)})' for key in data
                if key not in STUDY_KEYS]
    base = _base_scenario(path, data.get('scenario'), problems)
    fixed = data.get('set') or {}
    if overrides and isinstance(fixed, dict):
        fixed = {**fixed, **{o.path: o.value for o in overrides}}
        problems += _varied_overrides(data, overrides)
    grid = data.get('grid') or {}
    seeds = data.get('seeds')
    for key, node in (('set', fixed), ('grid', grid)):
        if not isinstance(node, dict):
            problems.append(f'{key}: must be a mapping of key paths (got {node!r})')
    if isinstance(grid, dict):
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                problems.append(f'grid.{key}: must be a non-empty list of values')
    draws = _monte_carlo_draws(data.get('monte_carlo'), problems)
    if seeds is not None and (not isinstance(seeds, list) or not seeds
                              or not all(isinstance(s, int) and s >= 0 for s in seeds)):
        problems.append(f'seeds: must be a non-empty list of integers >= 0 (got {seeds!r})')
    metrics = data.get('metrics', list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        problems.append('metrics: must be a list of metrics.json names')
    if problems:
        raise StudyError(source, problems)
    cases = _cases(source, base, fixed, grid, draws, seeds or [None], problems)
    if problems:
        raise StudyError(source, list(dict.fromkeys(problems)))
    varied = tuple(grid) + tuple(draws[0]) + (('seed',) if seeds else ())
    return Study(str(data.get('name') or path.stem), base, varied, tuple(cases), tuple(metrics))


def _varied_overrides(data: dict, overrides: Sequence[Override]) -> list[str]:
    """A problem for each override of a key the study varies (its grid, draws or seeds)."""
    grid = data['grid'] if isinstance(data.get('grid'), dict) else {}
    mc = data.get('monte_carlo')
    drawn = mc['keys'] if isinstance(mc, dict) and isinstance(mc.get('keys'), dict) else {}
    varied = {**{k: 'grid' for k in grid}, **{k: 'monte_carlo.keys' for k in drawn}}
    if data.get('seeds') is not None:
        varied['seed'] = 'seeds'
    return [f'{o.text}: the study varies {o.path} (its {varied[o.path]}): '
            'a case cannot have one value of it' for o in overrides if o.path in varied]


def _study_file(path: Path) -> dict:
    """The study file's top-level mapping (StudyError when it cannot be read or is none)."""
    source = str(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(source, [f'(file): cannot be read: {exc}']) from None
    try:
        data = read_yaml(text, source, 'study')
    except ScenarioError as exc:
        raise StudyError(source, exc.problems) from None
    if not isinstance(data, dict):
        raise StudyError(source, ['(file): must be a mapping'])
    return data


def _base_scenario(path: Path, base_path: Any, problems: list[str]) -> Any:
    """The base scenario's YAML document (its file relative to the study's), or None with
    the problem appended."""
    if not isinstance(base_path, str):
        problems.append('scenario: required: the base scenario file (relative to the study)')
        return None
    scenario_file = (path.parent / base_path).resolve()
    try:
        return read_yaml(scenario_file.read_text(encoding='utf-8'), str(scenario_file))
    except OSError as exc:
        problems.append(f'scenario: cannot read {scenario_file}: {exc.strerror or exc}')
    except ScenarioError as exc:
        problems += [f'scenario: {p}' for p in exc.problems]
    return None


def _monte_carlo_draws(mc: Any, problems: list[str]) -> list[dict[str, Any]]:
    """The seeded draws of ``monte_carlo`` (key path -> value, one mapping per draw); one
    empty draw without it (or with problems, appended)."""
    if mc is None:
        return [{}]
    if not isinstance(mc, dict) or set(mc) - {'draws', 'seed', 'keys'} or 'keys' not in mc:
        problems.append('monte_carlo: must be {draws: N, seed: S, keys: {path: distribution}}')
        return [{}]
    count, seed, keys = mc.get('draws', 1), mc.get('seed', 0), mc['keys']
    if not isinstance(count, int) or count < 1:
        problems.append(f'monte_carlo.draws: must be an integer >= 1 (got {count!r})')
    if not isinstance(seed, int) or seed < 0:
        problems.append(f'monte_carlo.seed: must be an integer >= 0 (got {seed!r})')
    if not isinstance(keys, dict) or not keys:
        problems.append('monte_carlo.keys: must be a non-empty mapping of key paths')
    else:
        problems += [p for k, spec in keys.items()
                     if (p := _distribution_problem(f'monte_carlo.keys.{k}', spec))]
    if problems:  # the study is refused: nothing to draw
        return [{}]
    rng = np.random.default_rng(seed)
    return [{k: _draw(rng, spec) for k, spec in keys.items()} for _ in range(count)]


def _cases(source: str, base: Any, fixed: dict, grid: dict, draws: list[dict[str, Any]],
           seeds: list[int | None], problems: list[str]) -> list[Case]:
    """Every case of the grid times the draws times the seeds, each checked as the scenario
    checker checks a file (its problems appended, naming the case)."""
    cases: list[Case] = []
    for combo in itertools.product(*grid.values()):
        for draw in draws:
            for seed in seeds:
                values = {**dict(zip(grid, combo, strict=True)), **draw}
                if seed is not None:
                    values['seed'] = seed
                document = copy.deepcopy(base)
                try:
                    for key, value in {**fixed, **values}.items():
                        set_path(document, key, value)
                except KeyError as exc:
                    problems.append(str(exc.args[0]))
                    continue
                case_text = yaml.safe_dump(document, sort_keys=False)
                label = ', '.join(f'{k}={v!r}' for k, v in values.items()) or 'the base scenario'
                try:
                    parse_scenario(case_text, source=f'{source} ({label})')
                except ScenarioError as exc:
                    problems += [f'case {label}: {p}' for p in exc.problems]
                    continue
                digest = hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode())
                cases.append(Case(digest.hexdigest()[:12], values, case_text))
    return cases


# -- running -----------------------------------------------------------------------------------
def run_case(case: Case) -> dict[str, Any]:
    """Fly one case on the engine (formation simulate into a temporary log) and return its
    row: the case id, its values, and every scalar of its metrics."""
    from formation_tools.analysis import compute_metrics, load_run
    from formation_tools.simulate import simulate
    scenario = parse_scenario(case.text)
    with tempfile.TemporaryDirectory(prefix='formation-sweep-') as tmp:
        metrics = compute_metrics(load_run(simulate(scenario, Path(tmp))))
    row: dict[str, Any] = {'case': case.id, **case.values}
    for key, value in metrics.items():
        if isinstance(value, dict):
            row[f'{key}_count'] = len(value)
        elif value is None or isinstance(value, (int, float, str)):
            row[key] = value
    return row


def done_cases(out: Path) -> set[str]:
    """Ids of the cases ``out/results.csv`` already holds."""
    table = out / RESULTS
    if not table.is_file():
        return set()
    with open(table, newline='') as stream:
        return {row['case'] for row in csv.DictReader(stream) if row.get('case')}


def _columns(study: Study) -> list[str]:
    return ['case', *study.varied]


def _header(table: Path) -> list[str] | None:
    """The columns of an existing results table (None: no table yet)."""
    if not table.is_file() or not table.stat().st_size:
        return None
    with open(table, newline='') as stream:
        return next(csv.reader(stream))


def _append(table: Path, row: dict[str, Any], header: list[str] | None, first: list[str]) -> list[str]:
    """Append one row; with the table's first row, write its header (``first`` and the
    row's own columns). Returns the header in force."""
    if header is None:
        header = first + [k for k in row if k not in first]
        with open(table, 'w', newline='') as stream:
            csv.writer(stream).writerow(header)
    with open(table, 'a', newline='') as stream:
        csv.DictWriter(stream, header, extrasaction='ignore').writerow(row)
    return header


def _local(cases: list[Case], workers: int) -> Iterator[dict[str, Any]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_case, c) for c in cases]
        for future in as_completed(futures):
            yield future.result()


def _dask(cases: list[Case], scheduler: str) -> Iterator[dict[str, Any]]:
    from distributed import Client, as_completed
    with Client(scheduler) as client:
        for future in as_completed(client.map(run_case, cases, pure=False)):
            yield future.result()


def run_study(study: Study, out: Path, workers: int = 1, scheduler: str | None = None,
              progress: Callable[[int, int], Any] | None = None) -> Path:
    """Run every case not in ``out/results.csv`` yet; the table's path. ``progress(done,
    total)`` is called as cases finish."""
    out.mkdir(parents=True, exist_ok=True)
    finished = done_cases(out)
    todo = [c for c in study.cases if c.id not in finished]
    total, count = len(study.cases), len(study.cases) - len(todo)
    if progress:
        progress(count, total)
    table = out / RESULTS
    header = _header(table)  # read once: a resumed study keeps its columns
    if todo:
        rows = _dask(todo, scheduler) if scheduler else _local(todo, max(1, workers))
        for row in rows:
            header = _append(table, row, header, _columns(study))
            count += 1
            if progress:
                progress(count, total)
    return table


def read_table(path: Path) -> list[dict[str, Any]]:
    """The rows of a results table, numbers as floats, sorted by case id."""
    def value(text: str) -> Any:
        if text == '':
            return None
        try:
            return float(text)
        except ValueError:
            return text
    with open(path, newline='') as stream:
        rows = [{k: value(v) for k, v in row.items()} for row in csv.DictReader(stream)]
    return sorted(rows, key=lambda r: str(r['case']))


def _cell(values: list[Any]) -> str:
    """One table cell: the value, or the median (min-max) over seeds; ``never`` for a
    metric no run reached (a settling time that never came)."""
    numbers = [v for v in values if isinstance(v, float)]
    if not numbers:
        return 'never'
    if len(set(numbers)) == 1:
        return f'{numbers[0]:.4g}'
    text = f'{float(np.median(numbers)):.4g} ({min(numbers):.4g}-{max(numbers):.4g})'
    missing = len(values) - len(numbers)
    return text + (f', {missing} never' if missing else '')


def markdown_table(study: Study, rows: list[dict[str, Any]]) -> str:
    """The results as a Markdown table: one line per combination of the varied keys (the
    seeds folded into each cell as median (min-max)), a column per metric: what the docs'
    tables are (``formation sweep STUDY --table``)."""
    keys = [k for k in study.varied if k != 'seed']
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(k) for k in keys), []).append(row)
    seeds = ' (median (min-max) over the seeds)' if 'seed' in study.varied else ''
    lines = [f'| {" | ".join(keys + list(study.metrics))} |',
             '|' + '---:|' * (len(keys) + len(study.metrics))]
    for combo in sorted(groups, key=lambda c: tuple((str(type(v)), v) for v in c)):
        members = groups[combo]
        cells = [f'{v:g}' if isinstance(v, float) else str(v) for v in combo]
        cells += [_cell([r.get(m) for r in members]) for m in study.metrics]
        lines.append(f'| {" | ".join(cells)} |')
    return f'{study.name}: {len(rows)} runs{seeds}\n\n' + '\n'.join(lines) + '\n'


def plot_study(study: Study, table: Path, out: Path) -> list[Path]:
    """One figure per varied numeric key: each metric against it, the median over
    everything else (the other keys and the seeds) with its min-max spread; one line per
    value of a varied key that is not a number (a law, a reference type), so two laws are
    compared, never mixed."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = read_table(table)
    written = []
    kinds = [k for k in study.varied if k != 'seed'
             and len({str(r.get(k)) for r in rows if not isinstance(r.get(k), float)}) >= 2]
    series = sorted({tuple(str(r.get(k)) for k in kinds) for r in rows})
    for key in study.varied:
        if key == 'seed':
            continue
        xs = sorted({r[key] for r in rows if isinstance(r.get(key), float)})
        if len(xs) < 2:
            continue
        fig, axes = plt.subplots(len(study.metrics), 1, figsize=(6.5, 2.2 * len(study.metrics)),
                                 sharex=True, squeeze=False)
        for ax, metric in zip(axes[:, 0], study.metrics, strict=True):
            for kind in series:
                chosen = [r for r in rows if tuple(str(r.get(k)) for k in kinds) == kind]
                _metric_against(ax, chosen, key, xs, metric, ', '.join(v.rpartition(':')[2] for v in kind))
        if axes[0, 0].get_legend_handles_labels()[0]:
            axes[0, 0].legend(fontsize=7)
        axes[-1, 0].set_xlabel(key)
        fig.suptitle(f'{study.name}: metrics against {key} ({len(rows)} runs)', fontsize=10)
        fig.tight_layout()
        path = out / f'{study.name}_{_file_part(key)}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    grid = [key for key in study.varied if key != 'seed'
            and len({r[key] for r in rows if isinstance(r.get(key), float)}) >= 2]
    for x_key, y_key in itertools.combinations(grid, 2):
        written.append(heat_map(study, rows, x_key, y_key, out))
    return written


def _metric_against(ax: Any, rows: list[dict[str, Any]], key: str, xs: list[float], metric: str,
                    label: str) -> None:
    """One line of ``metric`` against ``key`` (the median of ``rows`` at each x, the
    min-max band around it) on ``ax``; ``label`` names the line (empty: the only one)."""
    groups = [[r[metric] for r in rows if r.get(key) == x and isinstance(r.get(metric), float)]
              for x in xs]
    kept = [(x, g) for x, g in zip(xs, groups, strict=True) if g]
    if kept:
        gx = [x for x, _ in kept]
        ax.plot(gx, [float(np.median(g)) for _, g in kept], 'o-', lw=1.4,
                label=f'{label}: median' if label else 'median')
        ax.fill_between(gx, [min(g) for _, g in kept], [max(g) for _, g in kept], alpha=0.25,
                        label=None if label else 'min-max over the rest')
    missing = sum(1 for g in groups if not g)
    if metric.endswith('_m') and kept and min(min(g) for _, g in kept) > 0:
        ax.set_yscale('log')  # errors span decades
    ax.set_ylabel(metric, fontsize=8)
    ax.grid(alpha=0.3)
    if missing:
        ax.set_title(f'{missing} value(s) without this metric (never settled / crashed)',
                     fontsize=7, loc='right')


def _file_part(key: str) -> str:
    return key.replace('.', '_').replace('[', '_').replace(']', '')


def grid_cells(rows: list[dict[str, Any]], x_key: str, y_key: str,
               metric: str) -> tuple[list[float], list[float], np.ndarray]:
    """The values of ``x_key`` and ``y_key`` in the table and, for each pair, the median of
    ``metric`` over the rows that have it ``(len(ys), len(xs))``: NaN where none has."""
    xs = sorted({r[x_key] for r in rows if isinstance(r.get(x_key), float)})
    ys = sorted({r[y_key] for r in rows if isinstance(r.get(y_key), float)})
    cells = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            got = [r[metric] for r in rows if r.get(x_key) == x and r.get(y_key) == y
                   and isinstance(r.get(metric), float)]
            if got:
                cells[i, j] = float(np.median(got))
    return xs, ys, cells


def heat_map(study: Study, rows: list[dict[str, Any]], x_key: str, y_key: str, out: Path) -> Path:
    """``<study>_<x>_x_<y>.png``: one heat map per metric over two varied keys, each cell the
    median over everything else (other keys, draws, seeds) and written in the cell; a cell
    without the metric (never settled, crashed) is hatched. Errors on a log colour scale."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    columns = min(2, len(study.metrics))
    lines = -(-len(study.metrics) // columns)
    size = len({r[y_key] for r in rows if isinstance(r.get(y_key), float)})
    fig, axes = plt.subplots(lines, columns, figsize=(5.2 * columns, 0.5 * size + 2.6 * lines),
                             squeeze=False)
    for ax, metric in zip(axes.flat, study.metrics, strict=False):
        xs, ys, cells = grid_cells(rows, x_key, y_key, metric)
        finite = cells[np.isfinite(cells)]
        log = metric.endswith('_m') and finite.size and finite.min() > 0
        image = ax.imshow(np.ma.masked_invalid(cells), origin='lower', aspect='auto', cmap='viridis',
                          norm=LogNorm(finite.min(), finite.max()) if log and finite.min() < finite.max()
                          else None)
        ax.set_facecolor('0.85')
        for i, j in zip(*np.nonzero(~np.isfinite(cells)), strict=True):
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch='//', color='0.5', lw=0))
            ax.text(j, i, 'none', ha='center', va='center', fontsize=7, color='0.3')
        if len(xs) * len(ys) <= 64:
            for i, j in zip(*np.nonzero(np.isfinite(cells)), strict=True):
                red, green, blue, _ = image.cmap(image.norm(cells[i, j]))
                light = 0.299 * red + 0.587 * green + 0.114 * blue > 0.5  # the cell's luminance
                ax.text(j, i, f'{cells[i, j]:.3g}', ha='center', va='center', fontsize=7,
                        color='k' if light else 'w')
        ax.set_xticks(range(len(xs)), [f'{x:g}' for x in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f'{y:g}' for y in ys], fontsize=7)
        ax.set_xlabel(x_key, fontsize=8)
        ax.set_ylabel(y_key, fontsize=8)
        ax.set_title(metric, fontsize=8)
        fig.colorbar(image, ax=ax, shrink=0.85).ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(study.metrics):]:
        ax.set_visible(False)
    fig.suptitle(f'{study.name}: {y_key} x {x_key} ({len(rows)} runs; a cell: the median over '
                 'the rest; hatched: no value)', fontsize=9)
    fig.tight_layout()
    path = out / f'{study.name}_{_file_part(x_key)}_x_{_file_part(y_key)}.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
