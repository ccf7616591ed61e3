"""What a log records about its run so it can be studied without the scenario file."""

from __future__ import annotations

import json
import platform

from formation_core.scenario import Scenario
from formation_tools import __version__

SIMULATE = 'simulate'
FLY_LOCKSTEP = 'fly lockstep'
FLY_FREE_RUNNING = 'fly free-running'
"""the ``mode`` a log records (a hand-started run adds ' (started by hand)')"""


def free_running(mode: str) -> bool:
    """Whether a log's ``mode`` is a free-running flight (nodes on their own clocks)."""
    return mode.startswith(FLY_FREE_RUNNING)


def run_metadata(scenario: Scenario, mode: str, rate: float = 0.0) -> dict[str, str]:
    """The ``formation`` MCAP metadata record: scenario text, graph, gains, seed, versions,
    and how it was run (``mode``; ``rate``: the real-time factor asked, 0 as fast as possible)."""
    props = scenario.graph.properties()
    gains = scenario.gains
    return {
        'scenario_name': scenario.name,
        'scenario_yaml': scenario.source_text,
        'mode': mode,
        'rate': repr(float(rate)),
        'seed': str(scenario.seed),
        'agents': json.dumps(list(scenario.agents)),
        'leader': scenario.leader or '',
        'edges': json.dumps([[e.sender, e.receiver, e.weight] for e in scenario.graph.edges]),
        'offsets': json.dumps(scenario.offsets.tolist()),
        'gains': json.dumps({'lambda': gains.lam, 'a1': gains.altitude_a1, 'a2': gains.altitude_a2,
                             'yaw_damping': gains.yaw_damping, 'centroid_k': gains.centroid_k,
                             'centroid_saturation': gains.centroid_saturation}),
        'graph_properties': json.dumps({
            'strongly_connected': props.strongly_connected, 'balanced': props.balanced,
            'has_spanning_tree': props.has_spanning_tree,
            'algebraic_connectivity': props.algebraic_connectivity,
            'eigenvalues': [[e.real, e.imag] for e in props.eigenvalues]}),
        'control_rate': repr(scenario.timing.control_rate),
        'physics_rate': repr(scenario.timing.physics_rate),
        'software_version': __version__,
        'python': platform.python_version(),
    }
