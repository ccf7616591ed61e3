"""The sections of a scenario file other than the graph and the reference.

Each ``read_*`` reads one section with a :class:`Checker`: the section's keys and types
here, its values' bounds in the core dataclass it makes (one home for each rule and each
default; the dataclass reports the first value out of bounds). A section with problems
returns the dataclass's default so that the rest of the file is still checked.
"""

from __future__ import annotations

from dataclasses import MISSING, fields
from typing import Any

import numpy as np

from formation_core.control import GAIN_DEFAULTS, ControlGains
from formation_core.disturbance import Disturbances, NoiseConfig, WindConfig
from formation_core.dynamics import ROTOR_FIELDS, ROTORS, VehicleParams
from formation_core.fleet import InitialState
from formation_core.formation import FormationError, RelativeOffset, centred, offsets_from_relative
from formation_core.graph import Topology
from formation_core.law import DEFAULT_LAW, LawError, law_params, load_law
from formation_core.links import LinkConfig
from formation_core.rotors import hover_drag_rate
from formation_core.safety import SafetyConfig
from formation_core.scenario.checker import Checker, show
from formation_core.scenario.model import LoggingConfig
from formation_core.timing import Timing
from formation_core.tracking import Tracking
from formation_core.vehicles import DEFAULT_PRESET, PAPER, PRESETS


def keys(cls: type) -> tuple[str, ...]:
    """The YAML keys of a section read with :meth:`Checker.fields`: the field names."""
    return tuple(f.name for f in fields(cls))


def read_flat(check: Checker, node: Any, path: str, cls: type, extra: tuple[str, ...] = ()) -> Any:
    """A section whose keys are the fields of ``cls``; ``cls()`` if it has problems."""
    required = tuple(f.name for f in fields(cls)
                     if f.default is MISSING and f.default_factory is MISSING)
    section = check.mapping(node, path, required, tuple(k for k in keys(cls) if k not in required)
                            + extra)
    if section is None:
        return None
    return check.fields(section, path, cls)


def read_tracking(check: Checker, node: Any) -> Tracking:
    """``tracking``: the tracking law (formation_core.tracking)."""
    return read_flat(check, node, 'tracking', Tracking) or Tracking()


def read_controller(check: Checker, node: Any) -> tuple[str, tuple[tuple[str, float], ...]]:
    """``controller``: the law every agent runs, ``law: package.module:Class``
    (formation_core.law; default the paper's) and its ``params``, every one resolved
    (default or given, in range). Returns (law, params)."""
    section = check.mapping(node, 'controller', (), ('law', 'params'))
    if section is None:
        return DEFAULT_LAW, ()
    name = check.string(section.get('law', DEFAULT_LAW), 'controller.law', DEFAULT_LAW)
    given = section.get('params', {})
    if not isinstance(given, dict):
        check.fail('controller.params', f'must be a mapping of names to numbers (got {show(given)})')
        return name, ()
    try:
        law = load_law(name)
        return name, tuple(law_params(law, given).items())
    except LawError as exc:
        check.fail(exc.key, exc.message)
        return name, ()


def read_safety(check: Checker, node: Any) -> SafetyConfig:
    """``safety``: the flight envelope and the command timeout."""
    return read_flat(check, node, 'safety', SafetyConfig) or SafetyConfig()


def read_vehicle(check: Checker, node: Any) -> VehicleParams:
    """``vehicle``: the quadrotor's model and physical parameters, from a ``preset``
    (formation_core.vehicles.PRESETS, default ``paper``) with any field overridden. A rotor
    field given for a model without rotors is refused: it would do nothing."""
    section = check.mapping(node, 'vehicle', (), keys(VehicleParams) + ('preset',))
    if section is None:
        return PAPER
    preset = section.get('preset', DEFAULT_PRESET)
    if not isinstance(preset, str) or preset not in PRESETS:  # a list is not even hashable
        check.fail('vehicle.preset', f'must be one of {", ".join(PRESETS)} (got {show(preset)})')
        return PAPER
    params = check.fields(section, 'vehicle', VehicleParams, PRESETS[preset])
    if params is None:
        return PAPER
    if not params.has_rotors:
        for key in ROTOR_FIELDS:
            if key in section:
                check.fail(f'vehicle.{key}', f'is a parameter of model: {ROTORS}, and this vehicle '
                           f'is model: {params.model}')
    return params


def read_logging(check: Checker, node: Any) -> LoggingConfig:
    """``logging``: how the run's MCAP file is written."""
    return read_flat(check, node, 'logging', LoggingConfig) or LoggingConfig()


def read_timing(check: Checker, node: Any) -> Timing:
    """``timing``: duration [s], control and physics rates [Hz]."""
    return read_flat(check, node, 'timing', Timing) or Timing(1.0)


def read_disturbances(check: Checker, node: Any) -> Disturbances:
    """``disturbances``: sensor noise and wind."""
    section = check.mapping(node, 'disturbances', (), ('noise', 'wind'))
    if section is None:
        return Disturbances()
    noise = read_flat(check, section['noise'], 'disturbances.noise', NoiseConfig) \
        if 'noise' in section else None
    wind = read_flat(check, section['wind'], 'disturbances.wind', WindConfig) \
        if 'wind' in section else None
    return Disturbances(noise or NoiseConfig(), wind or WindConfig())


def read_links(check: Checker, node: Any, topology: Topology) -> dict[tuple[str, str], LinkConfig]:
    """``links``: the impairment of every edge of every phase; {} when all are ideal."""
    link_keys = keys(LinkConfig)
    table = check.mapping(node, 'links', (), link_keys + ('edges',))
    if table is None:
        return {}
    base = check.fields(table, 'links', LinkConfig) or LinkConfig()
    pairs = {(e.sender, e.receiver) for g in topology.graphs for e in g.edges}
    out = {pair: base for pair in pairs}
    overrides = table.get('edges', [])
    if not isinstance(overrides, list):
        check.fail('links.edges', f'must be a list of {{from, to, ...}} (got {show(overrides)})')
        return out
    for i, item in enumerate(overrides):
        path = f'links.edges[{i}]'
        entry = check.mapping(item, path, ('from', 'to'), link_keys)
        if entry is None or 'from' not in entry or 'to' not in entry:
            continue
        pair = (entry['from'], entry['to'])
        if pair not in pairs:
            check.fail(path, f'{pair[0]} -> {pair[1]} is not an edge of the graph')
            continue
        out[pair] = check.fields(entry, path, LinkConfig, base) or base
    return out if any(link.impaired for link in out.values()) else {}


GAIN_KEYS = {'lambda': 'lam', 'yaw_damping': 'yaw_damping',
             'disturbance_observer': 'observer_time'}
"""scenario key -> ControlGains field of the flat gains"""


def model_drag(vehicle: VehicleParams) -> float:
    """The horizontal drag c [1/s] the vehicle model has near hover (0 on the rigid body)."""
    return hover_drag_rate(vehicle) if vehicle.has_rotors else 0.0


def read_gains(check: Checker, node: Any, vehicle: VehicleParams = PAPER) -> ControlGains:
    """``gains``: λ, the altitude law's a1 and a2, the yaw damping (default λ), the
    centroid term's k and saturation, the disturbance observer's time constant (0: off),
    the chain's drag c [1/s] (default: the vehicle model's, :func:`model_drag`; 0: the
    paper's chain)."""
    fallback = GAIN_DEFAULTS
    gains = check.mapping(node, 'gains', ('lambda', 'altitude'),
                          ('yaw_damping', 'centroid', 'disturbance_observer', 'drag'))
    if gains is None:
        return fallback
    before = check.count
    lam = check.number(gains.get('lambda'), 'gains.lambda', fallback.lam, gt=0.0) if 'lambda' in gains \
        else fallback.lam
    a1, a2 = fallback.altitude_a1, fallback.altitude_a2
    if 'altitude' in gains:
        altitude = check.mapping(gains['altitude'], 'gains.altitude', ('a1', 'a2'))
        if altitude is not None:
            a1 = check.number(altitude.get('a1'), 'gains.altitude.a1', gt=0.0) if 'a1' in altitude else a1
            a2 = check.number(altitude.get('a2'), 'gains.altitude.a2', gt=0.0) if 'a2' in altitude else a2
    yaw = check.number(gains['yaw_damping'], 'gains.yaw_damping', gt=0.0) \
        if 'yaw_damping' in gains else lam
    k, saturation = fallback.centroid_k, fallback.centroid_saturation
    if 'centroid' in gains:
        centroid = check.mapping(gains['centroid'], 'gains.centroid', ('k', 'saturation'))
        if centroid is not None:
            k = check.number(centroid.get('k'), 'gains.centroid.k', gt=0.0) if 'k' in centroid else k
            saturation = check.number(centroid.get('saturation'), 'gains.centroid.saturation',
                                      gt=0.0) if 'saturation' in centroid else saturation
    observer = check.number(gains.get('disturbance_observer', 0.0), 'gains.disturbance_observer',
                            ge=0.0)
    drag = check.number(gains.get('drag', model_drag(vehicle)), 'gains.drag', ge=0.0)
    if check.count > before:
        return fallback
    made = check.config('gains', lambda: ControlGains(lam, a1, a2, yaw, k, saturation, observer, drag))
    return made or fallback


LIVE_GAIN_PATHS = {'altitude.a1': 'altitude_a1', 'altitude.a2': 'altitude_a2',
                   'yaw_damping': 'yaw_damping', 'centroid.k': 'centroid_k',
                   'centroid.saturation': 'centroid_saturation'}
"""the gains a flight may change (key path under ``gains`` -> ControlGains field): each
agent's own loops and the leader node's centroid term"""
FIXED_IN_FLIGHT = {'lambda': 'λ defines the consensus variable every agent shares: it is fixed '
                             'for the flight',
                   'disturbance_observer': 'the observer\'s state starts with the flight: it is '
                                           'fixed for the flight',
                   'drag': 'the drag the chain accounts for is the vehicle\'s: it is fixed for the flight'}


def read_gain_change(check: Checker, node: Any, path: str = 'gains') -> dict[str, float]:
    """A change of gains in flight, a mapping as under a scenario's ``gains`` with only the
    keys of LIVE_GAIN_PATHS (checked as :func:`read_gains` checks them); ControlGains field ->
    new value."""
    gains = check.mapping(node, path, (), ('altitude', 'yaw_damping', 'centroid') + tuple(FIXED_IN_FLIGHT))
    if gains is None:
        return {}
    for key, why in FIXED_IN_FLIGHT.items():
        if key in gains:
            check.fail(f'{path}.{key}', why)
    out: dict[str, float] = {}
    for key, keys in (('altitude', ('a1', 'a2')), ('centroid', ('k', 'saturation'))):
        if key in gains:
            group = check.mapping(gains[key], f'{path}.{key}', (), keys) or {}
            for sub in keys:
                if sub in group:
                    out[LIVE_GAIN_PATHS[f'{key}.{sub}']] = check.number(group[sub], f'{path}.{key}.{sub}',
                                                                        gt=0.0)
    if 'yaw_damping' in gains:
        out['yaw_damping'] = check.number(gains['yaw_damping'], f'{path}.yaw_damping', gt=0.0)
    if not out and not check.problems:
        check.fail(path, 'names no gain to change (' + ', '.join(LIVE_GAIN_PATHS) + ')')
    return out


def read_initial(check: Checker, node: Any, agents: tuple[str, ...]) -> tuple[InitialState, ...]:
    """``initial``: every agent's state at t = 0."""
    table = check.mapping(node, 'initial', agents)
    if table is None:
        return ()
    states: list[InitialState] = []
    for agent in agents:
        if agent not in table:
            continue
        state = read_flat(check, table[agent], f'initial.{agent}', InitialState)
        if state is not None:
            states.append(state)
    return tuple(states)


def read_formation(check: Checker, node: Any, agents: tuple[str, ...]) -> np.ndarray:
    """``formation``: the centred offsets (N, 2) [m], per agent or from relative offsets."""
    zeros = np.zeros((len(agents), 2))
    if not isinstance(node, dict):
        check.fail('formation', f'must be a mapping with offsets or relative (got {show(node)})')
        return zeros
    check.mapping(node, 'formation', (), ('offsets', 'relative'))
    if ('offsets' in node) == ('relative' in node):
        check.fail('formation', 'give exactly one of offsets (per agent) or relative (per pair)')
        return zeros
    if 'offsets' in node:
        table = check.mapping(node['offsets'], 'formation.offsets', agents)
        if table is None:
            return zeros
        before = check.count
        rows = [check.vector(table[a], f'formation.offsets.{a}', 2) for a in agents if a in table]
        if check.count > before or len(rows) != len(agents):
            return zeros
        return centred(np.array(rows))
    relations = _relations(check, node['relative'], agents)
    if relations is None or not agents:
        return zeros
    try:
        return offsets_from_relative(agents, relations)
    except FormationError as exc:
        check.fail('formation.relative', str(exc))
        return zeros


def _relations(check: Checker, node: Any,
               agents: tuple[str, ...]) -> tuple[RelativeOffset, ...] | None:
    if not isinstance(node, list) or not node:
        check.fail('formation.relative', f'must be a non-empty list of {{a, b, offset}} '
                                         f'(got {show(node)})')
        return None
    before = check.count
    out: list[RelativeOffset] = []
    for i, item in enumerate(node):
        path = f'formation.relative[{i}]'
        relation = check.mapping(item, path, ('a', 'b', 'offset'))
        if relation is None or any(k not in relation for k in ('a', 'b', 'offset')):
            continue
        a = check.agent(relation['a'], f'{path}.a', agents)
        b = check.agent(relation['b'], f'{path}.b', agents)
        offset = check.vector(relation['offset'], f'{path}.offset', 2)
        if a is not None and a == b:
            check.fail(path, f'a relation of {a} with itself')
        elif a is not None and b is not None:
            out.append(RelativeOffset(a, b, (offset[0], offset[1])))
    return tuple(out) if check.count == before else None
