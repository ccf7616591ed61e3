"""Reading a scenario file: YAML to a validated :class:`Scenario`, every problem at once."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from formation_core.disturbance import Disturbances
from formation_core.safety import SafetyConfig
from formation_core.scenario.checker import Checker, show
from formation_core.scenario.graph import read_agents, read_leader, read_topology
from formation_core.scenario.model import Scenario, ScenarioError
from formation_core.scenario.overrides import KeyPathError, Override, apply, as_flown
from formation_core.scenario.reference import read_reference
from formation_core.scenario.sections import (
    read_controller,
    read_disturbances,
    read_formation,
    read_gain_change,
    read_gains,
    read_initial,
    read_links,
    read_logging,
    read_safety,
    read_timing,
    read_tracking,
    read_vehicle,
)

TOP_REQUIRED = ('agents', 'graph', 'formation', 'gains', 'initial', 'timing')
TOP_OPTIONAL = ('name', 'description', 'seed', 'leader', 'reference', 'vehicle', 'logging',
                'tracking', 'links', 'disturbances', 'safety', 'controller')


STALE_PERIODS = 2
"""Control periods a neighbour's newest sample may be old without counting stale: the
shortest neighbour timeout (¼ of ``safety.command_timeout``) a scenario may ask for"""


def load_scenario(path: str | Path, overrides: Sequence[Override] = ()) -> Scenario:
    """Read and validate a scenario file, with ``overrides`` (``--set``) applied first;
    :class:`ScenarioError` on any problem. A changed scenario's ``source_text`` is the
    document as changed (``overrides.as_flown``), so a run stores what it flew."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), [f'(file): cannot be read: {exc}']) from None
    if not overrides:
        return parse_scenario(text, source=str(path), default_name=path.stem)
    try:
        document = apply(read_yaml(text, str(path)), overrides)
    except KeyPathError as exc:
        raise ScenarioError(str(path), [str(exc)]) from None
    changes = ' '.join(o.text for o in overrides)
    return parse_scenario(as_flown(str(path), document, overrides), source=f'{path} with {changes}',
                          default_name=path.stem)


LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it (15 of 20 s of checking a 10 000-agent file
went to the pure-Python parser), the same documents otherwise"""


def read_yaml(text: str, source: str, what: str = 'scenario') -> Any:
    """The YAML document of ``text``; ScenarioError naming the line of a syntax error."""
    try:
        data = yaml.load(text, Loader=LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise ScenarioError(source, [f'(file): not valid YAML{where}: '
                                     f'{getattr(exc, "problem", None) or exc}']) from None
    if data is None:
        raise ScenarioError(source, [f'(file): empty {what} file'])
    return data


def parse_scenario(text: str, source: str = '<scenario>', default_name: str = 'scenario') -> Scenario:
    """Validate scenario YAML text; :class:`ScenarioError` lists every problem."""
    data = read_yaml(text, source)
    check = Checker()
    top = check.mapping(data, '(top level)', TOP_REQUIRED, TOP_OPTIONAL)
    if top is None:
        raise ScenarioError(source, check.problems)
    check.problems = [p.replace('(top level).', '') for p in check.problems]

    name = check.string(top.get('name', default_name), 'name', default_name)
    description = top.get('description', '')
    if not isinstance(description, str):
        check.fail('description', f'must be a string (got {show(description)})')
        description = ''
    seed = check.integer(top.get('seed', 0), 'seed', ge=0)

    agents = read_agents(check, top.get('agents'))
    leader = read_leader(check, top, agents)
    tracking = read_tracking(check, top.get('tracking', {}))
    law, law_params = read_controller(check, top.get('controller', {}))
    topology = read_topology(check, top.get('graph'), agents, leader, tracking.mode)
    offsets = read_formation(check, top.get('formation'), agents)
    vehicle = read_vehicle(check, top.get('vehicle', {}))
    gains = read_gains(check, top.get('gains'), vehicle)
    initial = read_initial(check, top.get('initial'), agents)
    reference = read_reference(check, top['reference']) if 'reference' in top else None
    if leader is not None and 'reference' not in top:
        check.fail('reference', 'a leader is set but there is no reference for it to track')
    timing = read_timing(check, top.get('timing'))
    logging = read_logging(check, top.get('logging', {}))
    links = read_links(check, top['links'], topology) if 'links' in top else {}
    disturbances = read_disturbances(check, top['disturbances']) if 'disturbances' in top \
        else Disturbances()
    safety = read_safety(check, top['safety']) if 'safety' in top else SafetyConfig()
    if 0.0 < safety.neighbour_timeout < STALE_PERIODS * timing.control_dt:
        check.fail('safety.command_timeout', f'must be 0 (never) or at least {STALE_PERIODS * 4} control '
                   f'periods, {STALE_PERIODS * 4 * timing.control_dt:g} s (got {safety.command_timeout:g}): '
                   'an agent counts a neighbour whose newest sample is older than a quarter of it '
                   f'silent, and a sample in use is a period old or two')

    if check.problems:
        raise ScenarioError(source, check.problems)
    return Scenario(name=name, description=description, seed=seed, agents=agents, leader=leader,
                    graph=topology.graphs[0], offsets=offsets, gains=gains, vehicle=vehicle,
                    initial=initial, reference=reference, timing=timing, logging=logging,
                    tracking=tracking, topology=topology if topology.switching else None,
                    links=links, disturbances=disturbances, safety=safety, law=law,
                    law_params=law_params, source_text=text)


def parse_gain_change(node: Any, source: str = '<gains>') -> dict[str, float]:
    """ControlGains field -> new value of a mapping as under a scenario's ``gains`` key (only
    the gains a flight may change: ``sections.LIVE_GAIN_PATHS``)."""
    check = Checker()
    change = read_gain_change(check, node)
    if check.problems:
        raise ScenarioError(source, check.problems)
    return change


def parse_formation(node: Any, agents: tuple[str, ...], source: str = '<formation>') -> np.ndarray:
    """Centred offsets (N, 2) [m] of a mapping as under a scenario's ``formation`` key."""
    check = Checker()
    offsets = read_formation(check, node, agents)
    if check.problems:
        raise ScenarioError(source, check.problems)
    return offsets
