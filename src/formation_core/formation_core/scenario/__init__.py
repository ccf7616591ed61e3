"""Scenario files: one YAML per scenario, the single source of truth of a run.

:func:`load_scenario` / :func:`parse_scenario` validate everything at once and raise
:class:`ScenarioError` listing every problem as ``key.path: what is wrong (got ...)``.
The format is documented in ``docs/scenario-format.md``.

Layout: ``model`` (what a scenario is), ``load`` (file to scenario), ``checker`` (key-path
problems), ``graph`` (agents, leader, graph schedule), ``sections`` (the other sections),
``reference`` (the centroid trajectory).
"""

from formation_core.scenario.load import load_scenario, parse_formation, parse_gain_change, parse_scenario
from formation_core.scenario.model import LoggingConfig, Scenario, ScenarioError, plant_config
from formation_core.scenario.reference import parse_reference

__all__ = ['LoggingConfig', 'Scenario', 'ScenarioError', 'load_scenario', 'parse_formation',
           'parse_gain_change', 'parse_reference', 'parse_scenario', 'plant_config']
