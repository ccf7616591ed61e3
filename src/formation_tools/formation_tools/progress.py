"""A progress bar for long commands: tqdm on a terminal, silent otherwise (CI logs)."""

from __future__ import annotations

import sys
from typing import Any


class Progress:
    """``with Progress('what', total) as bar: bar.update(done, total)``; quiet unless
    stderr is a terminal. A total of 0 is learnt from the first update."""

    def __init__(self, what: str, total: int, unit: str = 'run') -> None:
        self.what, self.total, self.unit = what, total, unit
        self.bar: Any = None

    def __enter__(self) -> Progress:
        if sys.stderr.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=self.total or None, desc=self.what, unit=self.unit, file=sys.stderr,
                            dynamic_ncols=True, unit_scale=self.unit == 'B')
        return self

    def update(self, done: int, total: int | None = None) -> None:
        """Show ``done`` of ``total`` finished."""
        if self.bar is None:
            return
        if total is not None and total != self.bar.total:
            self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.close()
