"""Run directories: one run each, never overwritten by accident, never a mix of two runs.

``formation fly`` and ``formation simulate`` write a whole run into one directory (its log,
params, metadata, layout, node logs, metrics, figures). :func:`claim` gives them a
directory for a new run: a directory that already holds a run is refused, naming it,
unless the user said ``--overwrite``; then the old run is removed whole before anything of
the new one is written, so no directory ever mixes files of two runs.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from formation_log.run_files import RUN_LOG, UNFINISHED_SUFFIX

RUN_FILES = (RUN_LOG, RUN_LOG + UNFINISHED_SUFFIX, 'metrics.json', 'metadata.json', 'params.yaml')
"""files whose presence makes a directory a run directory (what fly, simulate and analyze
write; the first two are the log and the original of a recovered log)"""


class RunDirError(ValueError):
    """A run directory that cannot be used (bad input: exit 2)."""


def holds_run(path: Path) -> bool:
    """Whether ``path`` is a directory holding (part of) a run."""
    return path.is_dir() and any((path / name).exists() for name in RUN_FILES)


def default_run_dir(root: Path = Path('runs')) -> Path:
    """``runs/<date-time>``, with ``-2``, ``-3`` ... when runs start within the same second."""
    base = root / time.strftime('%Y%m%d-%H%M%S')
    candidate, n = base, 1
    while candidate.exists():
        n += 1
        candidate = base.with_name(f'{base.name}-{n}')
    return candidate


def claim(path: Path, overwrite: bool, option: str = '--out') -> Path:
    """``path``, checked to be free for a new run (the caller creates it: an unwritable
    place is its error to word).

    RunDirError when it holds a run and ``overwrite`` is false, or when it is a file; with
    ``overwrite`` the old run's directory is removed whole first. A directory that is the
    working directory or one of its parents is never removed (the run would take the
    user's files with it): that is refused too.
    """
    if path.exists() and not path.is_dir():
        raise RunDirError(f'{option} {path}: exists and is not a directory')
    if holds_run(path):
        if not overwrite:
            raise RunDirError(f'{option} {path}: already holds a run ({_found(path)}); choose another '
                              'directory, or give --overwrite to replace that run whole')
        here = Path.cwd().resolve()
        target = path.resolve()
        if target == here or target in here.parents:
            raise RunDirError(f'{option} {path}: holds a run but is the working directory or one of '
                              'its parents; --overwrite removes a run directory whole, so give a '
                              'directory of its own')
        shutil.rmtree(target)
    return path


def _found(path: Path) -> str:
    return ', '.join(name for name in RUN_FILES if (path / name).exists())
