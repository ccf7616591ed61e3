"""Key-path problems: the checker every section of a scenario (and a study) is read with.

Every method records what is wrong as ``key.path: what (got ...)`` and returns a value of
the asked type (the default when the node is wrong), so a section can be read to its end
and every problem of a file is reported at once; the caller refuses the file when any
problem was recorded.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, TypeVar

from formation_core.errors import ConfigError

T = TypeVar('T')


def show(node: Any) -> str:
    """A node as a problem message quotes it (shortened)."""
    if node is None:
        return 'nothing'
    text = repr(node) if isinstance(node, str) else str(node)
    return text if len(text) <= 60 else text[:57] + '...'


class Checker:
    """Collects problems with their key paths."""

    def __init__(self) -> None:
        self.problems: list[str] = []
        self._seen: set[str] = set()
        self._sets: dict[int, tuple[tuple[str, ...], frozenset[str]]] = {}

    def _members(self, names: tuple[str, ...]) -> frozenset[str]:
        """``names`` as a set, kept per tuple: membership in O(1) at any scenario size."""
        cached = self._sets.get(id(names))
        if cached is None or cached[0] is not names:
            cached = self._sets[id(names)] = (names, frozenset(names))
        return cached[1]

    def fail(self, path: str, message: str) -> None:
        """Record a problem (once: a check that runs twice reports it once)."""
        problem = f'{path}: {message}'
        if problem not in self._seen:
            self._seen.add(problem)
            self.problems.append(problem)

    def mapping(self, node: Any, path: str, required: tuple[str, ...] = (),
                optional: tuple[str, ...] = ()) -> dict | None:
        """``node`` if it is a mapping with every required key and no unknown one."""
        if not isinstance(node, dict):
            self.fail(path, f'must be a mapping (got {show(node)})')
            return None
        allowed = self._members(required) | self._members(optional)
        for key in node:
            if key not in allowed:
                self.fail(f'{path}.{key}', f'unknown key (allowed here: {", ".join(required + optional)})')
        for key in required:
            if key not in node:
                self.fail(f'{path}.{key}', 'missing required key')
        return node

    def number(self, node: Any, path: str, default: float = 0.0, *, gt: float | None = None,
               ge: float | None = None, lt: float | None = None, le: float | None = None) -> float:
        """``node`` as a finite float within the given bounds, else record the problem at ``path`` and
        return ``default``."""
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            self.fail(path, f'must be a number (got {show(node)})')
            return default
        value = float(node)
        if not math.isfinite(value):
            self.fail(path, f'must be finite (got {node})')
            return default
        for bound, ok, word in ((gt, value > (gt or 0.0), '>'), (ge, value >= (ge or 0.0), '>='),
                                (lt, value < (lt or 0.0), '<'), (le, value <= (le or 0.0), '<=')):
            if bound is not None and not ok:
                self.fail(path, f'must be {word} {bound:g} (got {show(node)})')
                return default
        return value

    def integer(self, node: Any, path: str, default: int = 0, *, ge: int | None = None) -> int:
        """``node`` as an int (>= ``ge`` if given), else record the problem at ``path`` and return
        ``default``."""
        if isinstance(node, bool) or not isinstance(node, int):
            self.fail(path, f'must be an integer (got {show(node)})')
            return default
        if ge is not None and node < ge:
            self.fail(path, f'must be >= {ge} (got {node})')
            return default
        return node

    def vector(self, node: Any, path: str, length: int, default: float = 0.0,
               **bounds: float) -> tuple[float, ...]:
        """``node`` as ``length`` numbers (each checked like :meth:`number`), else record the problem and
        return defaults."""
        if not isinstance(node, (list, tuple)) or len(node) != length:
            self.fail(path, f'must be a list of {length} numbers (got {show(node)})')
            return (default,) * length
        return tuple(self.number(v, f'{path}[{i}]', default, **bounds) for i, v in enumerate(node))

    def string(self, node: Any, path: str, default: str = '') -> str:
        """``node`` if it is a non-empty string, else record the problem at ``path`` and return
        ``default``."""
        if not isinstance(node, str) or not node:
            self.fail(path, f'must be a non-empty string (got {show(node)})')
            return default
        return node

    def choice(self, node: Any, path: str, options: tuple[str, ...], default: str) -> str:
        """``node`` if it is one of ``options``, else record the problem at ``path`` and return
        ``default``."""
        if node not in options:
            self.fail(path, f'must be one of {", ".join(options)} (got {show(node)})')
            return default
        return node

    def agent(self, node: Any, path: str, agents: tuple[str, ...]) -> str | None:
        """The name of one of ``agents``, or None (and a problem)."""
        name = self.string(node, path)
        if not name:
            return None
        if name not in self._members(agents):
            self.fail(path, f'unknown agent {name!r} (agents: {", ".join(agents)})')
            return None
        return name

    @property
    def count(self) -> int:
        """Problems so far (compare before and after reading a part)."""
        return len(self.problems)

    def fields(self, node: dict, path: str, cls: type[T], base: T | None = None) -> T | None:
        """An instance of the frozen dataclass ``cls`` from the keys of ``node`` named like
        its fields; a missing key takes ``base``'s value (or the class default). Each value is
        read as the type of its default (number, integer, string, list of numbers; a None
        default allows null; no bool fields); the bounds are ``cls``'s own (:meth:`config`). None when a
        problem was recorded."""
        before, missing = self.count, False
        values: dict[str, Any] = {}
        for spec in dataclasses.fields(cls):  # type: ignore[arg-type]
            name = spec.name
            default = getattr(base, name) if base is not None else spec.default
            if default is dataclasses.MISSING and name not in node:
                self.fail(f'{path}.{name}', 'missing required key')
                missing = True
                continue
            raw = node.get(name, default)
            where = f'{path}.{name}'
            if raw is None and spec.default is None:
                values[name] = None
            elif isinstance(default, tuple) or (default is dataclasses.MISSING
                                                and str(spec.type).startswith('tuple')):
                length = len(default) if isinstance(default, tuple) else str(spec.type).count('float')
                values[name] = self.vector(raw, where, length)
            elif isinstance(default, int):
                values[name] = self.integer(raw, where)
            elif isinstance(default, str):
                values[name] = self.string(raw, where)
            else:
                values[name] = self.number(raw, where)
        if missing or self.count > before:
            return None
        return self.config(path, lambda: cls(**values))

    def config(self, path: str, make: Callable[[], T]) -> T | None:
        """``make()``, a core configuration that checks itself; its ConfigError becomes a
        problem at ``path.key`` (one home for each rule)."""
        try:
            return make()
        except ConfigError as exc:
            for key, message in exc.problems:
                self.fail(f'{path}.{key}', message)
            return None
