"""Property-based: a mutated valid scenario is either accepted or rejected with messages
that name a key, never with a traceback (docs/faults.md, "bad input")."""

from __future__ import annotations

import math
import re

import yaml
from conftest import shipped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formation_core.scenario import Scenario, ScenarioError, parse_scenario

SCENARIOS = {name: shipped(name)
             for name in ('paper_cyclic', 'paper_chain', 'circle_tracking', 'figure8_ring6')}
PROBLEM = re.compile(r'^(\(file\)|\(top level\)|[A-Za-z_][\w.\[\]]*): \S')
"""``key.path: message`` (the path may index lists, e.g. graph.edges[2][0])"""
# keys whose value other sections refer to: a bad value there is reported where it bites
CROSS_CUTTING = ('agents', 'leader', 'reference', 'tracking', 'graph', 'formation', 'initial')

scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from(['', 'uav1', 'uav9', 'circle', 'paper', 'zstd', '1.0']))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.sampled_from(
                                                           ['a', 'b', 'type', 'x', 'uav1']),
                                                           inner, max_size=3)), max_leaves=6)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, prefix + (index,))


def _mutate(tree, path, action, value):
    tree = yaml.safe_load(yaml.safe_dump(tree))
    if not path:
        return value
    parent = tree
    for key in path[:-1]:
        parent = parent[key]
    last = path[-1]
    if action == 'delete':
        del parent[last]
    elif action == 'add' and isinstance(parent, dict):
        parent[f'unknown_{last}'] = value
    else:
        parent[last] = value
    return tree


@settings(settings.default, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          max_examples=max(400, settings.default.max_examples))
@given(data=st.data())
def test_mutated_scenarios_are_accepted_or_rejected_naming_the_key(data):
    name = data.draw(st.sampled_from(sorted(SCENARIOS)))
    base = SCENARIOS[name]
    path = data.draw(st.sampled_from(list(_paths(base))))
    action = data.draw(st.sampled_from(['replace', 'delete', 'add']))
    mutated = _mutate(base, path, action, data.draw(values))
    text = yaml.safe_dump(mutated, sort_keys=False)
    try:
        scenario = parse_scenario(text)
    except ScenarioError as exc:
        assert exc.problems, 'rejected without a reason'
        for problem in exc.problems:
            assert PROBLEM.match(problem), problem
        top = str(path[0]) if path else None
        if action == 'add' and len(path) == 1:
            top = f'unknown_{path[0]}'  # the added key is the culprit
        if top is not None and top not in CROSS_CUTTING:
            assert any(p.startswith(top) or p.startswith('(top level)') for p in exc.problems), \
                (path, exc.problems)
        return
    assert isinstance(scenario, Scenario)
    # whatever was accepted is usable: finite gains, timing and offsets
    assert math.isfinite(scenario.gains.lam) and scenario.timing.ticks > 0
    assert bool((abs(scenario.offsets) < float('inf')).all())
