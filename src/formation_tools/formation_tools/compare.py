"""``formation compare``: how far apart the ground truth of two runs is.

Two runs are comparable when they fly the same scenario with the same agents; the
comparison is their largest position difference over the stamps both logged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from formation_core.dynamics import POSITION
from formation_log.reader import LogError, StateTrack, log_path, read_metadata, read_states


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

    @property
    def comparable(self) -> bool:
        """Same scenario, same agents: a difference means the runs differ, not the setups."""
        return self.scenarios[0] == self.scenarios[1] and not self.only_in_a and not self.only_in_b

    def problems(self) -> list[str]:
        """Why the two runs are not comparable (empty when they are)."""
        out = []
        if self.scenarios[0] != self.scenarios[1]:
            out.append(f'different scenarios: {self.scenarios[0] or "?"!s} and {self.scenarios[1] or "?"!s}')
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


def _scenario_name(path: Path) -> str:
    return read_metadata(path).get('formation', {}).get('scenario_name', '')


def compare_logs(path_a: str | Path, path_b: str | Path) -> Comparison:
    """Compare two runs (files or run directories); LogError when one cannot be read."""
    first, second = log_path(path_a), log_path(path_b)
    a, b = _track(first), _track(second)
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
        scenarios=(_scenario_name(first), _scenario_name(second)))
