"""Node parameters: declared once with descriptors and ranges, read once, and made from a
scenario by the orchestrator (``params.yaml`` of a run).

Each node's parameters are a tuple of :class:`Spec`, whose defaults come from the core's
configuration dataclasses (one home for every default); :func:`declare` declares them on
a node and returns their values, :func:`scenario_params` writes the values a scenario
gives every node, so a node started by hand with ``--params-file params.yaml`` behaves
exactly as under ``formation fly``. The ``*_from`` functions turn values into the core's
configurations, which check themselves (formation_core.errors.ConfigError): a node only
prefixes the culprit with ``parameter``.

Four concerns, one module each: :mod:`.specs` (the Spec tuples and :func:`declare`),
:mod:`.configs` (values to the core's configurations), :mod:`.files` (a scenario's
parameters file) and :mod:`.tuning` (``ros2 param set`` of a gain). The names the nodes
and tools use are re-exported here (``from formation_ros import params as P``).
"""

from formation_ros.params.configs import (
    agent_from,
    display_edges,
    gains_from,
    leader_from,
    names,
    plant_from,
    triples,
    vehicle_from,
)
from formation_ros.params.files import LOCKSTEP_CLOCK_PERIOD, params_file_text, scenario_params
from formation_ros.params.specs import (
    AGENT,
    BIG,
    LEADER,
    LIVE,
    LIVE_PORT,
    MARKER_PERIOD_TICKS,
    RECORDER,
    SIM,
    Spec,
    checked,
    declare,
    law_specs,
)
from formation_ros.params.tuning import LEADER_LIVE_GAINS, LIVE_GAINS, live_change, live_tuning

__all__ = ['AGENT', 'BIG', 'LEADER', 'LEADER_LIVE_GAINS', 'LIVE', 'LIVE_GAINS', 'LIVE_PORT',
           'LOCKSTEP_CLOCK_PERIOD', 'MARKER_PERIOD_TICKS', 'RECORDER', 'SIM', 'Spec', 'agent_from',
           'checked', 'declare', 'display_edges', 'gains_from', 'law_specs', 'leader_from', 'live_change',
           'live_tuning', 'names', 'params_file_text', 'plant_from', 'scenario_params', 'triples',
           'vehicle_from']
