"""The ``reference`` section: the centroid trajectory ``x^d(t)`` the leader tracks.

A reference mapping has a ``type`` (formation_core.reference.REFERENCE_TYPES) and the
fields of its class as keys, exactly what the class's ``to_mapping`` writes.
"""

from __future__ import annotations

from typing import Any

from formation_core.reference import REFERENCE_TYPES, FileReference, WaypointReference
from formation_core.scenario.checker import Checker, show
from formation_core.scenario.model import ScenarioError
from formation_core.scenario.sections import keys, read_flat


def read_reference(check: Checker, node: Any) -> FileReference | None:
    """The reference of a mapping, or None (and problems)."""
    kinds = ', '.join(REFERENCE_TYPES)
    if not isinstance(node, dict) or 'type' not in node:
        check.fail('reference', f'must be a mapping with a type: {kinds} (got {show(node)})')
        return None
    cls = REFERENCE_TYPES.get(node['type']) if isinstance(node['type'], str) else None
    if cls is None:
        check.fail('reference.type', f'must be one of {kinds} (got {show(node["type"])})')
        return None
    if cls is WaypointReference:
        return _waypoints(check, node)
    return read_flat(check, node, 'reference', cls, extra=('type',))


def _waypoints(check: Checker, node: dict) -> FileReference | None:
    section = check.mapping(node, 'reference', ('type',) + keys(WaypointReference))
    if section is None or any(k not in section for k in keys(WaypointReference)):
        return None
    points, durations = section['points'], section['durations']
    if not isinstance(points, list) or not isinstance(durations, list):
        check.fail('reference', f'points must be a list of [x, y, z] and durations a list of '
                                f'segment durations [s] (got {show(points)}, {show(durations)})')
        return None
    before = check.count
    parsed_points = tuple(_point(check.vector(p, f'reference.points[{i}]', 3))
                          for i, p in enumerate(points))
    parsed_durations = tuple(check.number(d, f'reference.durations[{i}]')
                             for i, d in enumerate(durations))
    if check.count > before:
        return None
    return check.config('reference', lambda: WaypointReference(parsed_points, parsed_durations))


def _point(values: tuple[float, ...]) -> tuple[float, float, float]:
    return values[0], values[1], values[2]


def parse_reference(node: Any, source: str = '<reference>') -> FileReference:
    """A reference mapping as under a scenario's ``reference`` key; ScenarioError if invalid."""
    check = Checker()
    reference = read_reference(check, node)
    if check.problems or reference is None:
        raise ScenarioError(source, check.problems or ['reference: invalid'])
    return reference
