"""``formation compare``: how far apart the ground truth of two runs is.

Two runs are comparable when the scenarios stored in their logs agree in everything but
the seed, the output settings and the labels (SETTINGS_THAT_MAY_DIFFER), whatever their
names; the comparison is their largest position difference over the stamps both logged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from formation_core.dynamics import POSITION
from formation_log.reader import LogError, StateTrack, log_path, read_metadata, read_states

SETTINGS_THAT_MAY_DIFFER = ('seed', 'logging', 'name', 'description')
"""top-level scenario keys two comparable runs may differ in: the noise draw, how the log is
written, and what the run is called"""
SHOWN_DIFFERENCES = 8
"""differing keys named in full before the rest are counted"""


@dataclass(frozen=True)
class Comparison:
    """The outcome of comparing run a with run b."""

    max_position_difference: float
    """[m] over the shared stamps and vehicles"""
    samples: int
    """vehicle states compared"""
    agents: tuple[str, ...]
    """vehicles both runs flew"""
    only_in_a: tuple[str, ...]
    only_in_b: tuple[str, ...]
    unmatched_samples: int
    """vehicle states of a shared vehicle with no counterpart at the same stamp"""
    scenarios: tuple[str, str]
    """the scenario names the logs' metadata give ('' when a log has none)"""
    differences: tuple[str, ...] = ()
    """``key.path: value in a, value in b`` for each scenario setting that differs (beyond
    SETTINGS_THAT_MAY_DIFFER), or why the scenarios could not be compared"""

    @property
    def comparable(self) -> bool:
        """Same scenario content, same agents: a difference means the runs differ, not the setups."""
        return not self.problems()

    def problems(self) -> list[str]:
        """Why the two runs are not comparable (empty when they are)."""
        out = []
        if self.differences:
            shown = list(self.differences[:SHOWN_DIFFERENCES])
            more = len(self.differences) - len(shown)
            out.append(f'the scenarios differ ({self.scenarios[0] or "?"} and {self.scenarios[1] or "?"}): '
                       + '; '.join(shown) + (f'; and {more} more' if more else ''))
        if self.only_in_a:
            out.append(f'agents only in the first run: {", ".join(self.only_in_a)}')
        if self.only_in_b:
            out.append(f'agents only in the second run: {", ".join(self.only_in_b)}')
        return out


def _track(path: Path) -> StateTrack:
    track = read_states(path)
    if track is None:
        raise LogError(f'{path}: no /formation/states (the ground truth runs are compared on)')
    return track


def _flatten(value: object, prefix: str = '') -> dict[str, object]:
    """``{key.path[i]: leaf}`` of a YAML document."""
    if isinstance(value, dict):
        out: dict[str, object] = {}
        for key, item in value.items():
            out.update(_flatten(item, f'{prefix}.{key}' if prefix else str(key)))
        return out
    if isinstance(value, list):
        out = {}
        for index, item in enumerate(value):
            out.update(_flatten(item, f'{prefix}[{index}]'))
        return out if value else {prefix: []}
    return {prefix: value}


def scenario_differences(text_a: str, text_b: str) -> list[str]:
    """The settings two scenario YAML texts differ in, beyond SETTINGS_THAT_MAY_DIFFER."""
    a, b = (yaml.safe_load(text) or {} for text in (text_a, text_b))
    for doc in (a, b):
        for key in SETTINGS_THAT_MAY_DIFFER:
            doc.pop(key, None)
    flat_a, flat_b = _flatten(a), _flatten(b)
    unset = '(not set)'
    pairs = {key: (flat_a.get(key, unset), flat_b.get(key, unset)) for key in flat_a.keys() | flat_b.keys()}
    return [f'{key}: {va!r} and {vb!r}' for key, (va, vb) in sorted(pairs.items()) if va != vb]


def _scenario_record(path: Path) -> dict[str, str]:
    return read_metadata(path).get('formation', {})


def compare_logs(path_a: str | Path, path_b: str | Path) -> Comparison:
    """Compare two runs (files or run directories); LogError when one cannot be read."""
    first, second = log_path(path_a), log_path(path_b)
    a, b = _track(first), _track(second)
    record_a, record_b = _scenario_record(first), _scenario_record(second)
    missing = [str(p) for p, r in ((first, record_a), (second, record_b)) if 'scenario_yaml' not in r]
    differences = ([f'no scenario recorded in {", ".join(missing)}: cannot tell what was flown']
                   if missing else scenario_differences(record_a['scenario_yaml'], record_b['scenario_yaml']))
    common = tuple(agent for agent in a.agents if agent in b.agents)
    stamps, ia, ib = np.intersect1d(a.stamps, b.stamps, return_indices=True)
    worst = 0.0
    if common and len(stamps):
        ca = [a.agents.index(v) for v in common]
        cb = [b.agents.index(v) for v in common]
        diff = np.linalg.norm(a.states[ia][:, ca, POSITION] - b.states[ib][:, cb, POSITION], axis=2)
        worst = float(diff.max())
    return Comparison(
        max_position_difference=worst, samples=len(stamps) * len(common), agents=common,
        only_in_a=tuple(v for v in a.agents if v not in b.agents),
        only_in_b=tuple(v for v in b.agents if v not in a.agents),
        unmatched_samples=(len(a.stamps) + len(b.stamps) - 2 * len(stamps)) * len(common),
        scenarios=(record_a.get('scenario_name', ''), record_b.get('scenario_name', '')),
        differences=tuple(differences))
