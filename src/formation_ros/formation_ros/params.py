"""Node parameters: declared once with descriptors and ranges, read once, and made
from a scenario by the orchestrator (``params.yaml`` of a run).

Each node's parameters are a tuple of :class:`Spec`; :func:`declare` declares them on
a node and returns their values, :func:`scenario_params` writes the values a scenario
gives every node, so a node started by hand with ``--params-file params.yaml`` behaves
exactly as under ``formation fly``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from formation_core.agent import agent_config
from formation_core.control import ControlGains
from formation_core.dynamics import VehicleParams
from formation_core.scenario import Scenario

BIG = 1e9


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default (its type is the parameter's), meaning, range."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None

    @property
    def type(self) -> int:
        d = self.default
        if isinstance(d, bool):
            return ParameterType.PARAMETER_BOOL
        if isinstance(d, int):
            return ParameterType.PARAMETER_INTEGER
        if isinstance(d, float):
            return ParameterType.PARAMETER_DOUBLE
        if isinstance(d, str):
            return ParameterType.PARAMETER_STRING
        if isinstance(d, list) and d and isinstance(d[0], str) or self.name in _STRING_ARRAYS:
            return ParameterType.PARAMETER_STRING_ARRAY
        return ParameterType.PARAMETER_DOUBLE_ARRAY

    def descriptor(self) -> ParameterDescriptor:
        desc = ParameterDescriptor(name=self.name, type=self.type, description=self.description,
                                   read_only=True)
        if self.low is not None and self.type == ParameterType.PARAMETER_DOUBLE:
            desc.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                            to_value=float(self.high), step=0.0)]
        elif self.low is not None and self.type == ParameterType.PARAMETER_INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high),
                                               step=1)]
        return desc


_STRING_ARRAYS = frozenset(('agents', 'neighbours', 'topics', 'display_edges'))
TRACKING_MODE = Spec('tracking.mode', 'paper', 'tracking law: paper, paper_feedforward or consensus')

VEHICLE = (
    Spec('vehicle.mass', 0.030, 'vehicle mass [kg]', 1e-6, BIG),
    Spec('vehicle.inertia', [1.43e-5, 1.43e-5, 2.89e-5], 'principal inertia Jx, Jy, Jz [kg m^2]'),
    Spec('vehicle.gravity', 9.81, 'gravity [m/s^2]', 0.0, 100.0),
    Spec('vehicle.max_thrust', 0.575, 'largest collective thrust [N]', 0.0, BIG),
    Spec('vehicle.max_torque', [1.0e-2, 1.0e-2, 3.0e-3], 'largest |torque| per body axis [N m]'),
)
CONTROL_RATE = Spec('control_rate', 100.0, 'control ticks per simulated second [Hz]', 0.1, 10000.0)
TIMING = (
    CONTROL_RATE,
    Spec('lockstep', True, 'wait for every tick\'s inputs (deterministic) instead of free-running'),
)

SIM = VEHICLE + TIMING + (
    Spec('agents', [''], 'names of the vehicles (one namespace each)'),
    Spec('initial_position', [0.0], 'initial positions, 3 per agent, world ENU [m]'),
    Spec('initial_velocity', [0.0], 'initial velocities, 3 per agent, world ENU [m/s]'),
    Spec('initial_euler', [0.0], 'initial ZYX roll, pitch, yaw, 3 per agent [rad]'),
    Spec('initial_angular_velocity', [0.0], 'initial body rates, 3 per agent [rad/s]'),
    Spec('physics_rate', 1000.0, 'RK4 steps per simulated second [Hz]', 1.0, 1e6),
    Spec('duration', 30.0, 'simulated time to run [s]', 0.0, 1e7),
    Spec('rate', 0.0, 'real-time factor to pace at; 0 runs as fast as the graph allows', 0.0, 1e4),
    Spec('autostart', True, 'start on its own once every agent\'s command publisher is seen; '
                            'false waits for the ~/start service'),
    Spec('health_period', 0.5, 'wall-clock period of /formation/health [s]', 0.01, 60.0),
    Spec('command_timeout', 2.0, 'an agent silent this long is declared lost and its vehicle '
                                 'flies the failsafe (lockstep: wall time waiting on a tick; '
                                 'free-running: simulation time) [s]; 0: never', 0.0, 1e6),
    Spec('rejoin', True, 'a lost agent heard again flies its vehicle again (else it is ignored)'),
    Spec('failsafe.hold_time', 2.0, 'failsafe: hover in place this long before landing [s]',
         0.0, 1e6),
    Spec('failsafe.descent_rate', 0.3, 'failsafe: landing speed [m/s]', 1e-3, 10.0),
    Spec('failsafe.ground', 0.0, 'failsafe: altitude of the landing point [m]', -BIG, BIG),
    Spec('safety.max_tilt', 1.2, 'crash when |roll| or |pitch| exceeds this [rad]', 1e-6, 3.1416),
    Spec('safety.min_altitude', -0.5, 'crash below this altitude [m]', -BIG, BIG),
    Spec('safety.max_altitude', 100.0, 'crash above this altitude [m]', -BIG, BIG),
    Spec('safety.on_crash', 'continue', 'after a crash: continue or abort the run'),
    Spec('seed', 0, 'the scenario seed (sensor noise and wind gusts)', 0, 2 ** 31 - 1),
    Spec('noise.position', 0.0, 'σ of the broadcast positions [m]', 0.0, BIG),
    Spec('noise.velocity', 0.0, 'σ of the broadcast velocities [m/s]', 0.0, BIG),
    Spec('noise.attitude', 0.0, 'σ of the broadcast attitude error per axis [rad]', 0.0, BIG),
    Spec('noise.angular_velocity', 0.0, 'σ of the broadcast body rates [rad/s]', 0.0, BIG),
    Spec('wind.mean', [0.0, 0.0, 0.0], 'mean wind, world ENU [m/s]'),
    Spec('wind.gust_std', 0.0, 'gusts: σ per axis [m/s]', 0.0, BIG),
    Spec('wind.gust_time', 2.0, 'gusts: correlation time [s]', 1e-6, BIG),
    Spec('wind.drag', 0.01, 'force per unit wind speed [N s/m]', 0.0, BIG),
    Spec('clock_period_ticks', 1, 'ticks between /clock messages', 1, 1_000_000),
    Spec('marker_period_ticks', 10, 'ticks between /formation/markers (0: none)', 0, 1_000_000),
    Spec('display_edges', [''], 'graph edges to draw, as sender>receiver (display only)'),
)

AGENT = VEHICLE + TIMING + (
    Spec('agent', '', 'this agent\'s name (its namespace)'),
    Spec('neighbours', [''], 'agents whose consensus data this agent uses (graph in-neighbours); '
                             "[''] for none"),
    Spec('neighbour_weights', [1.0], 'edge weight a_ij of each neighbour from t = 0 (0: no edge)'),
    Spec('offset', [0.0, 0.0], 'formation offset d_i, world frame [m]'),
    Spec('neighbour_offsets', [0.0], 'formation offset d_j of each neighbour, 2 values each [m]'),
    Spec('is_leader', False, 'receives the centroid term u_CM from the leader node'),
    Spec('altitude', 1.0, 'desired altitude z^d [m]', -BIG, BIG),
    Spec('gains.lambda', 1.0, 'lambda of (30)-(47) [1/s]', 1e-6, BIG),
    Spec('gains.altitude_a1', 0.12, 'a1 of (20) [N s/m]', 0.0, BIG),
    Spec('gains.altitude_a2', 0.12, 'a2 of (20) [N/m]', 0.0, BIG),
    Spec('gains.yaw_damping', 1.0, 'lambda of (57) [1/s]', 0.0, BIG),
    Spec('gains.disturbance_observer', 0.0, 'time constant of the disturbance observer [s]; '
                                            '0: off', 0.0, BIG),
    TRACKING_MODE,
    Spec('tracking.gamma', 1.0, 'consensus mode: convergence rate of w_i to w^d [1/s]', 1e-9, BIG),
    Spec('switch_times', [-1.0], 'topology switches: start time of each phase after the first [s]; '
                                 '[-1.0] for none'),
    Spec('switch_weights', [0.0], 'topology switches: the weight of each neighbour in each of '
                                  'those phases, phase after phase (0: no edge)'),
    Spec('health_period', 1.0, 'wall-clock period of the neighbour-age report [s]', 0.01, 60.0),
    Spec('seed', 0, 'the scenario seed (random draws of impaired links)', 0, 2 ** 31 - 1),
    Spec('links.delay', [0.0], 'impaired links: latency of each neighbour\'s link [s]; [0.0] for '
                               'ideal links'),
    Spec('links.jitter', [0.0], 'impaired links: extra latency, uniform in [0, jitter) [s]'),
    Spec('links.drop', [0.0], 'impaired links: probability that a sample is lost'),
    Spec('links.range', [0.0], 'impaired links: the edge exists only within this distance [m]; '
                               '0 for any distance'),
)

LEADER = (
    CONTROL_RATE,
    Spec('agents', [''], 'every agent of the formation'),
    Spec('leader_agent', '', 'the agent that receives u_CM'),
    Spec('offsets', [0.0], 'formation offsets d_i of every agent, 2 values each [m]'),
    Spec('vehicle.gravity', 9.81, 'gravity [m/s^2]', 0.0, 100.0),
    Spec('gains.lambda', 1.0, 'lambda of (30)-(47) [1/s]', 1e-6, BIG),
    Spec('gains.centroid_k', 0.5, 'k of (77) [1/s]', 0.0, BIG),
    Spec('gains.centroid_saturation', 1.0, 'bound of sat() in (77) [m/s^3]', 0.0, BIG),
    TRACKING_MODE,
    Spec('reference', '{type: hover, position: [0.0, 0.0], altitude: 1.0}',
         'centroid reference as a scenario-file mapping (YAML): hover, circle, waypoints, lissajous'),
)

RECORDER = (
    Spec('output', 'run.mcap', 'MCAP file to write'),
    Spec('topics', ['all'], 'topics to record, or [all]'),
    Spec('compression', 'zstd', 'chunk compression: zstd, lz4 or none'),
    Spec('chunk_size', 262144, 'uncompressed chunk size [bytes]', 1024, 1 << 30),
    Spec('metadata_file', '', 'JSON file of run metadata to store in the log (optional)'),
    Spec('discovery_period', 0.5, 'wall-clock period of topic discovery [s]', 0.01, 60.0),
)


def declare(node: Node, specs: tuple[Spec, ...]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the values, read once."""
    values: dict[str, Any] = {}
    for spec in specs:
        param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        values[spec.name] = param.value
    return values


def vehicle_from(values: dict[str, Any]) -> VehicleParams:
    return VehicleParams(mass=values['vehicle.mass'], inertia=tuple(values['vehicle.inertia']),
                         gravity=values['vehicle.gravity'], max_thrust=values['vehicle.max_thrust'],
                         max_torque=tuple(values['vehicle.max_torque']))


def gains_from(values: dict[str, Any]) -> ControlGains:
    """Control gains of an agent or leader (the other node's gains take defaults)."""
    return ControlGains(lam=values['gains.lambda'],
                        altitude_a1=values.get('gains.altitude_a1', 0.0),
                        altitude_a2=values.get('gains.altitude_a2', 0.0),
                        yaw_damping=values.get('gains.yaw_damping', 0.0),
                        centroid_k=values.get('gains.centroid_k', 0.0),
                        centroid_saturation=values.get('gains.centroid_saturation', 0.0),
                        observer_time=values.get('gains.disturbance_observer', 0.0))


def _vehicle_values(v: VehicleParams) -> dict[str, Any]:
    return {'vehicle.mass': v.mass, 'vehicle.inertia': list(v.inertia), 'vehicle.gravity': v.gravity,
            'vehicle.max_thrust': v.max_thrust, 'vehicle.max_torque': list(v.max_torque)}


LOCKSTEP_CLOCK_PERIOD = 10
"""Ticks between /clock messages in lockstep: nodes there need simulation time only for
their log stamps (every message carries its tick), and each /clock costs every node one
delivery, so lockstep publishes it at a tenth of the control rate."""


def scenario_params(scenario: Scenario, lockstep: bool = True, rate: float = 0.0,
                    autostart: bool = False) -> dict[str, dict[str, Any]]:
    """Parameters of every node of a run, keyed by fully qualified node name."""
    vehicle = _vehicle_values(scenario.vehicle)
    timing = {'control_rate': scenario.timing.control_rate, 'lockstep': lockstep}
    init = scenario.initial
    out: dict[str, dict[str, Any]] = {
        '/sim': {**vehicle, **timing,
                 'agents': list(scenario.agents),
                 'initial_position': [float(c) for s in init for c in s.position],
                 'initial_velocity': [float(c) for s in init for c in s.velocity],
                 'initial_euler': [float(c) for s in init for c in s.euler],
                 'initial_angular_velocity': [float(c) for s in init for c in s.angular_velocity],
                 'physics_rate': scenario.timing.physics_rate,
                 'duration': scenario.timing.duration,
                 'rate': float(rate), 'autostart': autostart,
                 'clock_period_ticks': LOCKSTEP_CLOCK_PERIOD if lockstep else 1,
                 'display_edges': [f'{e.sender}>{e.receiver}' for e in scenario.graph.edges]
                 or [''],
                 **_disturbance_values(scenario)},
    }
    g = scenario.gains
    tracking = {'tracking.mode': scenario.tracking.mode}
    for agent in scenario.agents:
        cfg = agent_config(scenario, agent)
        out[f'/{agent}/agent'] = {
            **vehicle, **timing, **tracking, 'agent': agent,
            'neighbours': list(cfg.neighbours) or [''],
            'neighbour_weights': list(cfg.weights) or [0.0],
            'offset': list(cfg.offset),
            'neighbour_offsets': [v for o in cfg.neighbour_offsets for v in o] or [0.0],
            'is_leader': cfg.is_leader, 'altitude': cfg.altitude,
            'gains.lambda': g.lam, 'gains.altitude_a1': g.altitude_a1,
            'gains.altitude_a2': g.altitude_a2, 'gains.yaw_damping': g.yaw_damping,
            'gains.disturbance_observer': g.observer_time,
            'tracking.gamma': scenario.tracking.gamma,
            'switch_times': [start for start, _ in cfg.switches] or [-1.0],
            'switch_weights': [w for _, weights in cfg.switches for w in weights] or [0.0],
            'seed': scenario.seed,
            'links.delay': [link.delay for link in cfg.links] or [0.0],
            'links.jitter': [link.jitter for link in cfg.links] or [0.0],
            'links.drop': [link.drop for link in cfg.links] or [0.0],
            'links.range': [link.range or 0.0 for link in cfg.links] or [0.0]}
    if scenario.leader is not None and scenario.reference is not None:
        out['/leader'] = {'control_rate': scenario.timing.control_rate, 'agents': list(scenario.agents),
                          'leader_agent': scenario.leader,
                          'offsets': [float(v) for v in scenario.offsets.ravel()],
                          'vehicle.gravity': scenario.vehicle.gravity, 'gains.lambda': g.lam,
                          'gains.centroid_k': g.centroid_k,
                          'gains.centroid_saturation': g.centroid_saturation, **tracking,
                          'reference': _flow_yaml(scenario.reference.to_mapping())}
    return out


def _disturbance_values(scenario: Scenario) -> dict[str, Any]:
    noise, wind, safety = scenario.disturbances.noise, scenario.disturbances.wind, scenario.safety
    return {'safety.max_tilt': safety.max_tilt, 'safety.min_altitude': safety.min_altitude,
            'safety.max_altitude': safety.max_altitude, 'safety.on_crash': safety.on_crash,
            'command_timeout': safety.command_timeout, 'seed': scenario.seed,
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
