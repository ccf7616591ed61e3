"""Live tuning: a ``ros2 param set`` of a gain, answered and turned into a change from a
start time (formation_core.tuning)."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import (
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from formation_core.scenario import ScenarioError, parse_gain_change
from formation_core.scenario.sections import LIVE_GAIN_PATHS
from formation_core.tuning import AGENT_GAINS, LEADER_GAINS, LOCKSTEP_TUNING, GainChange

LIVE_GAINS = {f'gains.{f}': path for path, f in LIVE_GAIN_PATHS.items() if f in AGENT_GAINS}
"""An agent's parameters that retune its running controller -> their key under a scenario's
``gains`` (the one table: formation_core.scenario.sections.LIVE_GAIN_PATHS). Only the
agent's own loops: λ defines the consensus variable its neighbours share, so it is
read-only (changing it on one agent would change what its samples mean)."""
LEADER_LIVE_GAINS = {f'gains.{f}': path for path, f in LIVE_GAIN_PATHS.items() if f in LEADER_GAINS}
"""The leader node's parameters that retune its centroid term (77) -> their key under ``gains``."""


def live_tuning(node: Node, params: list[Parameter], live: dict[str, str], lockstep: bool,
                start: float) -> tuple[SetParametersResult, GainChange | None]:
    """The answer to a ``ros2 param set`` on ``node`` that may name gains of ``live``, and the
    change from ``start`` [s] to schedule (None when it names none, or only values the node's
    parameters already have, or is refused: in lockstep, saying what to do instead; or as the
    scenario checker words the problem). Setting a gain to its value changes nothing, so a
    request sent again (formation_tools.ros2.api.RESENT_TYPES) is not a second change."""
    if lockstep and any(p.name in live for p in params):
        return SetParametersResult(successful=False, reason=LOCKSTEP_TUNING), None
    changed = [p for p in params if p.name not in live or node.get_parameter(p.name).value != p.value]
    try:
        return SetParametersResult(successful=True), live_change(changed, live, start)
    except ScenarioError as exc:
        return SetParametersResult(successful=False, reason=str(exc)), None


def live_change(params: list[Parameter], live: dict[str, str], start: float) -> GainChange | None:
    """The gain change from ``start`` [s] that a ``ros2 param set`` asks for (None if it names
    none of ``live``), checked as the scenario checker checks ``gains`` (ScenarioError)."""
    tree: dict[str, Any] = {}
    for p in params:
        if p.name in live:
            head, _, tail = live[p.name].partition('.')
            if tail:
                tree.setdefault(head, {})[tail] = p.value
            else:
                tree[head] = p.value
    return GainChange(start, tuple(parse_gain_change(tree, 'parameters').items())) if tree else None
