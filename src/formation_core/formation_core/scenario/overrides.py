"""Changing a scenario's keys without editing its file: ``--set KEY.PATH=VALUE``, a study's
``set`` and ``grid``.

A key path is written as the scenario checker prints it in its errors: names joined by dots,
list items as ``[index]`` (``gains.lambda``, ``initial.uav1.position[0]``). A value is read
as YAML, so ``2``, ``0.5``, ``true``, ``[1, 0]`` and ``{k: 0.5}`` mean what they mean in
the file. The changed document is validated exactly like a file: a misspelt key is the
checker's ``unknown key`` error, naming its path.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import yaml

_PART = re.compile(r'^([A-Za-z_]\w*)((?:\[\d+\])*)$')


class KeyPathError(KeyError):
    """A key path that cannot be set in a document; ``str()`` names the path and why."""

    def __str__(self) -> str:
        return str(self.args[0])


def _steps(path: str) -> list[str | int]:
    """``a.b[2].c`` -> ``['a', 'b', 2, 'c']``."""
    steps: list[str | int] = []
    for part in path.split('.'):
        match = _PART.match(part)
        if not match:
            raise KeyPathError(f'{path}: not a key path (names joined by dots, a list item as '
                               '[index]: gains.lambda, initial.uav1.position[0])')
        steps.append(match.group(1))
        steps += [int(i) for i in re.findall(r'\[(\d+)\]', match.group(2))]
    return steps


def set_path(document: dict[str, Any], path: str, value: Any) -> None:
    """Set ``path`` (``a.b[2].c``) in a YAML document in place, creating missing mappings;
    :class:`KeyPathError` when the document's shape has no place for it."""
    steps = _steps(path)
    node: Any = document
    walked = '(top level)'
    for i, step in enumerate(steps):
        last = i == len(steps) - 1
        if isinstance(step, int):
            if not isinstance(node, list) or step >= len(node):
                raise KeyPathError(f'{path}: {walked} has no item [{step}] '
                                   f'(it is {_shape(node)})')
            if not last:
                node, walked = node[step], f'{walked}[{step}]'
            continue
        if not isinstance(node, dict):
            raise KeyPathError(f'{path}: {walked} is {_shape(node)}, not a mapping with a key {step}')
        if last:
            break
        if step not in node or node[step] is None:
            node[step] = [] if isinstance(steps[i + 1], int) else {}
        node = node[step]
        walked = step if walked == '(top level)' else f'{walked}.{step}'
    node[steps[-1]] = value


def _shape(node: Any) -> str:
    if isinstance(node, list):
        return f'a list of {len(node)}'
    return 'a mapping' if isinstance(node, dict) else repr(node)


@dataclass(frozen=True)
class Override:
    """One ``KEY.PATH=VALUE`` of the command line."""

    path: str
    value: Any
    text: str
    """the option as the user gave it (``--set gains.lambda=2``, ``--duration 5``): what the
    stored scenario's header and the errors quote"""


def parse_override(text: str) -> Override:
    """``'gains.lambda=2'`` -> Override('gains.lambda', 2); :class:`KeyPathError` naming
    ``text`` when it has no ``=``, a bad key path or a value that is not YAML."""
    path, sep, raw = text.partition('=')
    path = path.strip()
    if not sep or not path:
        raise KeyPathError(f'--set {text}: must be KEY.PATH=VALUE (gains.lambda=2)')
    try:
        _steps(path)
    except KeyPathError as exc:
        raise KeyPathError(f'--set {text}: {exc}') from None
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise KeyPathError(f'--set {text}: the value is not YAML: '
                           f'{getattr(exc, "problem", None) or exc}') from None
    if value is None:
        raise KeyPathError(f'--set {text}: no value after = (to leave a key out, edit the file)')
    return Override(path, value, f'--set {text}')


def command_line(sets: Iterable[str] = (), duration: float | None = None,
                 seed: int | None = None) -> tuple[Override, ...]:
    """The overrides of ``--set`` (in order), ``--duration S`` (``timing.duration``) and
    ``--seed N`` (``seed``); the shorthand ones last, so they win over a ``--set`` of their key."""
    overrides = [parse_override(text) for text in sets]
    if duration is not None:
        overrides.append(Override('timing.duration', duration, f'--duration {duration:g}'))
    if seed is not None:
        overrides.append(Override('seed', seed, f'--seed {seed}'))
    return tuple(overrides)


def apply(document: Any, overrides: Iterable[Override]) -> dict[str, Any]:
    """A copy of a scenario document with ``overrides`` set in order (the document is left
    as it was); :class:`KeyPathError` naming the first that has no place."""
    if not isinstance(document, Mapping):
        raise KeyPathError('(top level): the scenario is not a mapping, so no key can be set in it')
    changed = copy.deepcopy(dict(document))
    for override in overrides:
        try:
            set_path(changed, override.path, override.value)
        except KeyPathError as exc:
            raise KeyPathError(f'{override.text}: {exc}') from None
    return changed


def as_flown(source: str, document: dict[str, Any], overrides: Iterable[Override]) -> str:
    """The YAML text of a changed scenario, headed by where it came from: what a run stores
    as its ``scenario.yaml`` (the file's comments are not kept)."""
    header = [f'# {source}, changed on the command line:']
    header += [f'#   {o.text}' for o in overrides]
    return '\n'.join(header) + '\n' + yaml.safe_dump(document, sort_keys=False,
                                                      default_flow_style=None)

