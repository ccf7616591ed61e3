"""The parameters a scenario gives every node: ``params.yaml`` of a run (so that a node
started by hand with ``--params-file`` behaves exactly as under ``formation fly``)."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import yaml

from formation_core.controller import controller_config
from formation_core.dynamics import VehicleParams
from formation_core.events import LEADER as LEADER_NODE
from formation_core.events import SIM as SIM_NODE
from formation_core.scenario import Scenario
from formation_ros import topics
from formation_ros.params.specs import parameter_value


def _vehicle_values(v: VehicleParams) -> dict[str, Any]:
    return {f'vehicle.{f.name}': parameter_value(getattr(v, f.name)) for f in fields(VehicleParams)}


LOCKSTEP_CLOCK_PERIOD = 10
"""Ticks between /clock messages in lockstep: nodes there need simulation time only for
their log stamps (every message carries its tick), and each /clock costs every node one
delivery, so lockstep publishes it at a tenth of the control rate."""


def scenario_params(scenario: Scenario, lockstep: bool = True, rate: float = 0.0,
                    autostart: bool = False, log: str | None = None,
                    metadata: str | None = None, live: bool = False) -> dict[str, dict[str, Any]]:
    """Parameters of every node of a run, keyed by fully qualified node name; the
    recorder's with ``log`` (its output file) and ``metadata`` (the run metadata JSON); with
    ``live``, the simulator starts only once the live view and the recorder hear its states."""
    timing = {'control_rate': scenario.timing.control_rate, 'lockstep': lockstep}
    out = {SIM_NODE: _sim_params(scenario, timing, rate, autostart, log is not None, live)}
    listeners = topics.consensus_listeners(scenario)
    for agent in scenario.agents:
        out[f'/{agent}/agent'] = _agent_params(scenario, agent, timing, listeners[agent])
    if scenario.reference is not None and scenario.has_leader_node:
        out[LEADER_NODE] = _leader_params(scenario, timing)
    out[topics.LIVE] = {'agents': list(scenario.agents),
                        'offsets': [float(v) for v in scenario.offsets.ravel()],
                        'display_edges': out[SIM_NODE]['display_edges'],
                        'rotors': scenario.vehicle.has_rotors}
    if log is not None:
        out[topics.RECORDER] = {'output': log, 'metadata_file': metadata or '',
                                'compression': scenario.logging.compression,
                                'chunk_size': scenario.logging.chunk_size}
    return out


def _sim_params(scenario: Scenario, timing: dict[str, Any], rate: float, autostart: bool,
                recorded: bool, live: bool) -> dict[str, Any]:
    init = scenario.initial
    return {**_vehicle_values(scenario.vehicle), **timing, 'seed': scenario.seed,
            'agents': list(scenario.agents),
            'initial_position': [float(c) for s in init for c in s.position],
            'initial_velocity': [float(c) for s in init for c in s.velocity],
            'initial_euler': [float(c) for s in init for c in s.euler],
            'initial_angular_velocity': [float(c) for s in init for c in s.angular_velocity],
            'physics_rate': scenario.timing.physics_rate,
            'duration': scenario.timing.duration,
            'rate': float(rate), 'autostart': autostart,
            'clock_period_ticks': LOCKSTEP_CLOCK_PERIOD if timing['lockstep'] else 1,
            'display_edges': [f'{e.sender}>{e.receiver}' for e in scenario.graph.edges] or [''],
            'state_listeners': [topics.RECORDER, topics.LIVE] if live else [''],
            'recorded_topics': topics.recorded_topics(scenario) if recorded else [''],
            **_plant_values(scenario)}


def _agent_params(scenario: Scenario, agent: str, timing: dict[str, Any],
                  listeners: list[str]) -> dict[str, Any]:
    g = scenario.gains
    cfg = controller_config(scenario, (agent,))
    phases = list(zip(*(e.weights for e in cfg.edges), strict=True)) if cfg.edges else [()]

    def per_link(value) -> list[float]:
        return [value(e.link) for e in cfg.edges] if scenario.links else [0.0]

    return {**_vehicle_values(scenario.vehicle), **timing,
            'tracking.mode': scenario.tracking.mode,
            'silence_timeout': scenario.safety.neighbour_timeout, 'seed': scenario.seed, 'agent': agent,
            'neighbours': [e.sender for e in cfg.edges] or [''],
            'listeners': listeners or [''],
            'neighbour_weights': list(phases[0]) or [0.0],
            'offset': [float(v) for v in cfg.offsets.initial[0]],
            'is_leader': cfg.leader is not None, 'altitude': cfg.altitude,
            'gains.lambda': g.lam, 'gains.altitude_a1': g.altitude_a1,
            'gains.altitude_a2': g.altitude_a2, 'gains.yaw_damping': g.yaw_damping,
            'gains.disturbance_observer': g.observer_time, 'gains.drag': g.drag,
            'tracking.gamma': scenario.tracking.gamma,
            'switch_times': list(cfg.phase_starts[1:]) or [-1.0],
            'switch_weights': [w for phase in phases[1:] for w in phase] or [0.0],
            'links.delay': per_link(lambda link: link.delay),
            'links.jitter': per_link(lambda link: link.jitter),
            'links.drop': per_link(lambda link: link.drop),
            'links.range': per_link(lambda link: link.range or 0.0),
            'law': scenario.law, **{f'law.{name}': value for name, value in scenario.law_params}}


def _leader_params(scenario: Scenario, timing: dict[str, Any]) -> dict[str, Any]:
    g = scenario.gains
    assert scenario.reference is not None
    return {**timing, 'tracking.mode': scenario.tracking.mode, 'law': scenario.law,
            'silence_timeout': scenario.safety.member_timeout,
            'agents': list(scenario.agents),
            'leader_agent': scenario.leader,
            'offsets': [float(v) for v in scenario.offsets.ravel()],
            'gains.lambda': g.lam, 'gains.centroid_k': g.centroid_k,
            'gains.centroid_saturation': g.centroid_saturation,
            'reference': _flow_yaml(scenario.reference.to_mapping())}


def _plant_values(scenario: Scenario) -> dict[str, Any]:
    noise, wind, safety = scenario.disturbances.noise, scenario.disturbances.wind, scenario.safety
    return {'safety.max_tilt': safety.max_tilt, 'safety.min_altitude': safety.min_altitude,
            'safety.max_altitude': safety.max_altitude, 'safety.on_crash': safety.on_crash,
            'safety.max_impact_speed': safety.max_impact_speed, 'command_timeout': safety.command_timeout,
            'noise.position': noise.position, 'noise.velocity': noise.velocity,
            'noise.attitude': noise.attitude, 'noise.angular_velocity': noise.angular_velocity,
            'wind.mean': [float(v) for v in wind.mean], 'wind.gust_std': wind.gust_std,
            'wind.gust_time': wind.gust_time, 'wind.drag': wind.drag}


def _flow_yaml(mapping: dict) -> str:
    """One-line YAML with floats kept as floats."""
    return yaml.safe_dump(mapping, default_flow_style=True, sort_keys=False).strip()


def params_file_text(params: dict[str, dict[str, Any]]) -> str:
    """A ROS 2 ``--params-file`` YAML of :func:`scenario_params` (floats stay floats)."""
    doc = {node: {'ros__parameters': values} for node, values in params.items()}
    return yaml.dump(doc, Dumper=_PlainDumper, sort_keys=False, default_flow_style=None)


class _PlainDumper(yaml.SafeDumper):
    """YAML without anchors and aliases (the rcl parameter parser knows neither)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True
