"""Message definitions and type hashes from the installed interface files.

rosbag2 stores, per schema, the root ``.msg`` text followed by each dependency once,
in depth-first order of first use, each after a line of 80 ``=`` and ``MSG: pkg/Type``.
The type hash (``RIHS01_...``) is read from the ``share/<pkg>/msg/<Type>.json`` that
rosidl installs beside every ``.msg``.
"""

from __future__ import annotations

import importlib
import json
import os
import re
from functools import cache
from pathlib import Path
from typing import Any

PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
SEPARATOR = '=' * 80
_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+([A-Za-z]\w*)(\s|$)')


class DefinitionError(LookupError):
    """An interface whose files cannot be found in any prefix."""


def prefixes() -> list[Path]:
    """The ament prefixes searched, from ``AMENT_PREFIX_PATH``."""
    return [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def split_type(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``(pkg, Type)``."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise DefinitionError(f'not a message type name: {type_name!r} (expected pkg/msg/Type)')


def _interface_file(package: str, name: str, suffix: str, kind: str = 'msg') -> Path:
    for prefix in prefixes():
        candidate = prefix / 'share' / package / kind / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    raise DefinitionError(f'{package}/{kind}/{name}{suffix} not found under AMENT_PREFIX_PATH '
                          '(is the workspace sourced?)')


@cache
def msg_text(type_name: str) -> str:
    """The ``.msg`` text of a type."""
    package, name = split_type(type_name)
    return _interface_file(package, name, '.msg').read_text(encoding='utf-8')


INTERFACE_KINDS = ('msg', 'srv', 'action')


def interface_text(identifier: str) -> str:
    """The installed ``.msg``, ``.srv`` or ``.action`` text of ``pkg/kind/Name``."""
    parts = identifier.split('/')
    if len(parts) != 3 or parts[1] not in INTERFACE_KINDS:
        raise DefinitionError(f"Invalid name '{identifier}'. Expected three parts separated by '/'")
    package, kind, name = parts
    try:
        return _interface_file(package, name, f'.{kind}', kind).read_text(encoding='utf-8')
    except DefinitionError:
        raise DefinitionError(f'Unknown interface: {identifier}') from None


def field_type(line: str, package: str) -> str | None:
    """The non-primitive type ``pkg/Type`` of the field a ``.msg`` line declares (None for
    comments, constants, primitives and separators); ``package`` resolves bare names."""
    match = _FIELD.match(line.split('#', 1)[0])
    if not match or match.group(1) in PRIMITIVES or '=' in line.split('#', 1)[0]:
        return None
    found = match.group(1)
    if found == 'Header':
        return 'std_msgs/Header'
    return found if '/' in found else f'{package}/{found}'


def dependencies(type_name: str) -> list[str]:
    """Direct non-primitive field types of a message, as ``pkg/Type``, in order of use."""
    package, _ = split_type(type_name)
    found: list[str] = []
    for line in msg_text(type_name).splitlines():
        dep = field_type(line, package)
        if dep is not None and dep not in found:
            found.append(dep)
    return found


@cache
def full_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` schema text of ``pkg/msg/Type``."""
    order: list[str] = []

    def visit(current: str) -> None:
        for dep in dependencies(current):
            if dep not in order:
                order.append(dep)
                visit(dep)

    visit(type_name)
    parts = [msg_text(type_name)]
    for dep in order:
        parts.append(f'{SEPARATOR}\nMSG: {dep}\n{msg_text(dep)}')
    return '\n'.join(parts)


@cache
def type_hash(type_name: str) -> str:
    """``RIHS01_<hex>`` of ``pkg/msg/Type`` from its installed ``.json``."""
    package, name = split_type(type_name)
    data = json.loads(_interface_file(package, name, '.json').read_text(encoding='utf-8'))
    full = f'{package}/msg/{name}'
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == full:
            return entry['hash_string']
    raise DefinitionError(f'no type hash for {full} in its .json')


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (ImportError/AttributeError if not installed)."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)
