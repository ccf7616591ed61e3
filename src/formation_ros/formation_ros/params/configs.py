"""A node's parameter values turned into the core's configurations, which check
themselves (formation_core.errors.ConfigError)."""

from __future__ import annotations

from dataclasses import fields
from functools import partial
from itertools import pairwise
from typing import Any

import numpy as np
import yaml

from formation_core.control import ControlGains
from formation_core.controller import ControllerConfig
from formation_core.disturbance import Disturbances, NoiseConfig, WindConfig
from formation_core.dynamics import VehicleParams
from formation_core.edge_book import Edge
from formation_core.failsafe import FailsafeConfig
from formation_core.fleet import PlantConfig
from formation_core.formation import OffsetSchedule
from formation_core.law import law_params, load_law
from formation_core.leader import CentroidObserver
from formation_core.links import LinkConfig
from formation_core.safety import SafetyConfig
from formation_core.scenario import ScenarioError, parse_reference
from formation_core.timing import Timing, control_grid
from formation_core.tracking import Tracking, members
from formation_ros.params.specs import checked


def names(values: dict[str, Any], key: str) -> tuple[str, ...]:
    """A string-array parameter without its [''] placeholder."""
    return tuple(v for v in values[key] if v)


def triples(values: dict[str, Any], key: str, n: int) -> list[tuple[float, float, float]]:
    """An array parameter of 3 values per agent."""
    flat = list(values[key])
    if len(flat) != 3 * n:
        raise ValueError(f'parameter {key}: needs 3 values per agent ({3 * n}), got {len(flat)}')
    return [(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]) for i in range(n)]


def display_edges(agents: tuple[str, ...], texts: tuple[str, ...]) -> list[tuple[int, int]]:
    """Undirected pairs of agent indices of the ``display_edges`` parameter (sender>receiver)."""
    out: list[tuple[int, int]] = []
    for text in texts:
        sender, _, receiver = text.partition('>')
        if sender not in agents or receiver not in agents:
            raise ValueError(f'parameter display_edges: {text!r} is not sender>receiver of two agents')
        a, b = sorted((agents.index(sender), agents.index(receiver)))
        if (a, b) not in out:
            out.append((a, b))
    return out


def vehicle_from(values: dict[str, Any]) -> VehicleParams:
    """VehicleParams of the ``vehicle.*`` parameter values."""
    given: dict[str, Any] = {}
    for f in fields(VehicleParams):
        value = values[f'vehicle.{f.name}']
        given[f.name] = tuple(value) if isinstance(value, list) else value
    return VehicleParams(**given)


def gains_from(values: dict[str, Any]) -> ControlGains:
    """Control gains of an agent or leader (the other node's gains take defaults)."""
    return ControlGains(lam=values['gains.lambda'],
                        altitude_a1=values.get('gains.altitude_a1', 0.0),
                        altitude_a2=values.get('gains.altitude_a2', 0.0),
                        yaw_damping=values.get('gains.yaw_damping', 0.0),
                        centroid_k=values.get('gains.centroid_k', 0.0),
                        centroid_saturation=values.get('gains.centroid_saturation', 0.0),
                        observer_time=values.get('gains.disturbance_observer', 0.0),
                        drag=values.get('gains.drag', 0.0))


def plant_from(values: dict[str, Any]) -> PlantConfig:
    """The simulator's plant configuration."""
    timing = Timing(values['duration'], values['control_rate'], values['physics_rate'])
    safety = checked(lambda: SafetyConfig(
        max_tilt=values['safety.max_tilt'], min_altitude=values['safety.min_altitude'],
        max_altitude=values['safety.max_altitude'], on_crash=values['safety.on_crash'],
        max_impact_speed=values['safety.max_impact_speed'], command_timeout=values['command_timeout']),
        'safety.')
    if len(values['wind.mean']) != 3:
        raise ValueError(f'parameter wind.mean: needs 3 values (got {len(values["wind.mean"])})')
    disturbances = Disturbances(
        NoiseConfig(values['noise.position'], values['noise.velocity'], values['noise.attitude'],
                    values['noise.angular_velocity']),
        WindConfig(tuple(values['wind.mean']), values['wind.gust_std'], values['wind.gust_time'],
                   values['wind.drag']))
    return PlantConfig(vehicle_from(values), timing, safety,
                       FailsafeConfig(values['failsafe.hold_time'], values['failsafe.descent_rate'],
                                      values['failsafe.ground']), disturbances, values['seed'])


def agent_from(values: dict[str, Any], name: str) -> ControllerConfig:
    """One agent's controller from its parameters."""
    neighbours = names(values, 'neighbours')
    k = len(neighbours)
    if name in neighbours:
        raise ValueError(f'parameter neighbours: {name} lists itself')
    weights = list(values['neighbour_weights'][:k]) if k else []
    if len(weights) != k:
        raise ValueError(f'parameter neighbour_weights: {len(values["neighbour_weights"])} values '
                         f'for {k} neighbours')
    times = [t for t in values['switch_times'] if t >= 0.0]
    later = list(values['switch_weights']) if times else []
    if len(later) != k * len(times):
        raise ValueError(f'parameter switch_weights: needs {k} values per switch '
                         f'({k * len(times)}), got {len(values["switch_weights"])}')
    if any(b <= a for a, b in pairwise(times)):
        raise ValueError(f'parameter switch_times: must increase (got {times})')
    phases = [weights] + [later[i * k:(i + 1) * k] for i in range(len(times))]
    links = _links(values, k)
    if len(values['offset']) != 2:
        raise ValueError(f'parameter offset: needs 2 values (got {len(values["offset"])})')
    tracking = checked(lambda: Tracking(values['tracking.mode'], values['tracking.gamma']), 'tracking.')
    edges = tuple(Edge(n, 0, tuple(float(p[j]) for p in phases), links[j])
                  for j, n in enumerate(neighbours))
    law = load_law(values['law'], 'parameter law')
    own = law_params(law, {n: values[f'law.{n}'] for n in law.parameters if f'law.{n}' in values},
                     'parameter law')
    return ControllerConfig(
        receivers=(name,), edges=edges, offsets=OffsetSchedule(np.array([values["offset"]], dtype=float)),
        leader=0 if values['is_leader'] else None, altitude=values['altitude'],
        gains=gains_from(values), vehicle=vehicle_from(values), tracking=tracking,
        control_dt=control_grid(values['control_rate']).control_dt,
        phase_starts=(0.0,) + tuple(times), silence_timeout=values['silence_timeout'],
        seed=values['seed'], law=values['law'], law_params=tuple(own.items()))


def leader_from(values: dict[str, Any]) -> tuple[tuple[str, ...], str, CentroidObserver, OffsetSchedule]:
    """The leader node's agents, leader agent, centroid observer and shape from its parameters."""
    agents = names(values, 'agents')
    if not agents:
        raise ValueError('parameter agents: empty')
    leader = values['leader_agent'] or agents[0]
    if leader not in agents:
        raise ValueError(f'parameter leader_agent: {leader!r} is not one of the agents')
    if len(values['offsets']) != 2 * len(agents):
        raise ValueError(f'parameter offsets: needs 2 values per agent ({2 * len(agents)}), '
                         f'got {len(values["offsets"])}')
    mode = checked(lambda: Tracking(values['tracking.mode']), 'tracking.').mode
    try:
        reference = parse_reference(yaml.safe_load(values['reference']), 'parameter reference')
    except (ScenarioError, yaml.YAMLError) as exc:
        raise ValueError(str(exc)) from None
    observer = CentroidObserver(members(agents, leader, mode), mode, values['gains.lambda'],
                                values['gains.centroid_k'], values['gains.centroid_saturation'], reference,
                                control_grid(values['control_rate']).control_dt, values['silence_timeout'])
    return agents, leader, observer, OffsetSchedule(np.reshape(values['offsets'], (len(agents), 2)))


def _links(values: dict[str, Any], k: int) -> list[LinkConfig]:
    """Each neighbour's link impairment from the ``links.*`` parameters."""
    keys = ('delay', 'jitter', 'drop', 'range')
    columns = [list(values[f'links.{key}']) for key in keys]
    if all(len(c) <= 1 and not any(c) for c in columns):
        return [LinkConfig()] * k
    for key, column in zip(keys, columns, strict=True):
        if len(column) != k:
            raise ValueError(f'parameter links.{key}: needs one value per neighbour ({k}), '
                             f'got {len(column)}')
    return [checked(partial(LinkConfig, d, j, p, r or None), 'links.')
            for d, j, p, r in zip(*columns, strict=True)]
