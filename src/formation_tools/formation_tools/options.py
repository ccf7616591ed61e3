"""Choices the ``formation`` parser offers and the tools act on: one home, importable
without the tools' own dependencies (the parser must start fast: formation_tools.cli)."""

from dataclasses import dataclass

ON_NODE_EXIT = ('continue', 'abort')
"""what ``formation fly --on-node-exit`` may say about an agent or the leader node that
exits mid-flight, the default first: go on (its vehicle flies the failsafe) or stop the run"""
ABORT_ON_EXIT = ON_NODE_EXIT[1]

AUTO = 'auto'
"""``formation fly --agents-per-process auto``: as many agent processes as this machine has cores"""


def agents_per_process(text: str) -> int:
    """``--agents-per-process``'s value: a count >= 1, or 0 for AUTO (argparse type: a
    ValueError names what is accepted)."""
    if text == AUTO:
        return 0
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        raise ValueError(f'{text!r}: give a whole number >= 1 or {AUTO}')
    return count


SHAPES = ('ring', 'line', 'grid', 'wedge', 'random')
"""``formation scenario new --shape``: the formation's shapes (formation_tools.scenario_new)"""
GRAPHS = ('cycle', 'ring', 'complete', 'k-nearest', 'random')
"""``--graph``: who hears whom"""
REFERENCES = ('hover', 'circle', 'figure8')
"""``--reference``: the centroid's trajectories"""
VEHICLES = ('paper', 'crazyflie')
"""``--vehicle``: the vehicle presets (formation_core.vehicles)"""


@dataclass(frozen=True)
class NewScenarioDefaults:
    """``formation scenario new``'s defaults (formation_tools.scenario_new.Choices)."""

    agents: int = 6
    shape: str = SHAPES[0]
    spacing: float = 1.0
    graph: str = GRAPHS[0]
    k: int = 2
    reference: str = REFERENCES[0]
    vehicle: str = VEHICLES[0]
    seed: int = 0


NEW_SCENARIO = NewScenarioDefaults()
