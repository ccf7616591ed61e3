"""Node parameters: declared once with descriptors and ranges, read once, and made from a
scenario by the orchestrator (``params.yaml`` of a run).

Each node's parameters are a tuple of :class:`Spec`, whose defaults come from the core's
configuration dataclasses (one home for every default); :func:`declare` declares them on
a node and returns their values, :func:`scenario_params` writes the values a scenario
gives every node, so a node started by hand with ``--params-file params.yaml`` behaves
exactly as under ``formation fly``. The ``*_from`` functions turn values into the core's
configurations, which check themselves (formation_core.errors.ConfigError): a node only
prefixes the culprit with ``parameter``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from functools import partial
from itertools import pairwise
from typing import Any, TypeVar

import numpy as np
import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from formation_core.control import GAIN_DEFAULTS, ControlGains
from formation_core.controller import ControllerConfig, Edge, controller_config
from formation_core.disturbance import Disturbances, NoiseConfig, WindConfig
from formation_core.dynamics import ROTORS, VehicleParams
from formation_core.errors import ConfigError
from formation_core.events import LEADER as LEADER_NODE
from formation_core.events import SIM as SIM_NODE
from formation_core.failsafe import FailsafeConfig
from formation_core.fleet import PlantConfig
from formation_core.formation import OffsetSchedule
from formation_core.leader import CentroidObserver
from formation_core.links import LinkConfig
from formation_core.safety import SafetyConfig
from formation_core.scenario import LoggingConfig, Scenario, ScenarioError, parse_gain_change, parse_reference
from formation_core.scenario.sections import LIVE_GAIN_PATHS
from formation_core.timing import Timing, control_grid
from formation_core.tracking import Tracking, members
from formation_core.tuning import AGENT_GAINS, LEADER_GAINS, LOCKSTEP_TUNING, GainChange
from formation_ros import topics

BIG = 1e9
MARKER_PERIOD_TICKS = 10
"""Ticks between two /formation/markers (display rate: a tenth of the control rate)."""
_VEHICLE, _SAFETY, _FAILSAFE = VehicleParams(), SafetyConfig(), FailsafeConfig()
_NOISE, _WIND, _TRACKING, _LOGGING = NoiseConfig(), WindConfig(), Tracking(), LoggingConfig()
_TIMING = Timing(30.0)


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default (its type is the parameter's), meaning, range."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    strings: bool = False
    """a string array (its default may be [''])"""
    tunable: bool = False
    """settable on a running node (``ros2 param set``); every other parameter is read-only"""

    @property
    def type(self) -> int:
        """The ParameterType of the default's Python type."""
        d = self.default
        if isinstance(d, bool):
            return ParameterType.PARAMETER_BOOL
        if isinstance(d, int):
            return ParameterType.PARAMETER_INTEGER
        if isinstance(d, float):
            return ParameterType.PARAMETER_DOUBLE
        if isinstance(d, str):
            return ParameterType.PARAMETER_STRING
        if self.strings:
            return ParameterType.PARAMETER_STRING_ARRAY
        return ParameterType.PARAMETER_DOUBLE_ARRAY

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor: description, read-only unless tunable, and the range."""
        desc = ParameterDescriptor(name=self.name, type=self.type, description=self.description,
                                   read_only=not self.tunable)
        if self.low is None or self.high is None:
            return desc
        if self.type == ParameterType.PARAMETER_DOUBLE:
            desc.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                            to_value=float(self.high), step=0.0)]
        elif self.type == ParameterType.PARAMETER_INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high),
                                               step=1)]
        return desc


def _names(name: str, description: str) -> Spec:
    return Spec(name, [''], description, strings=True)


TRACKING_MODE = Spec('tracking.mode', _TRACKING.mode,
                     'tracking law: paper, paper_feedforward or consensus')
_VEHICLE_MEANINGS = {
    'mass': ('vehicle mass [kg]', 1e-6, BIG),
    'inertia': ('principal inertia Jx, Jy, Jz [kg m^2]', None, None),
    'gravity': ('gravity [m/s^2]', 0.0, 100.0),
    'max_thrust': ('largest collective thrust a command may ask for [N]', 0.0, BIG),
    'max_torque': ('largest |torque| per body axis a command may ask for [N m]', None, None),
    'model': ('vehicle model: rigid_body (the paper\'s) or rotors', None, None),
    'inertia_products': ('products of inertia Jxy, Jxz, Jyz [kg m^2] (rotors)', None, None),
    'arm_length': ('centre of mass to rotor hub, X configuration [m] (rotors)', 0.0, BIG),
    'rotor_directions': ('spin of rotors 1-4, +1 or -1 (rotors)', None, None),
    'k_eta': ('rotor thrust coefficient [N/(rad/s)^2] (rotors)', 0.0, BIG),
    'k_m': ('rotor drag-torque coefficient [N m/(rad/s)^2] (rotors)', 0.0, BIG),
    'tau_m': ('motor time constant [s] (rotors)', 0.0, BIG),
    'rotor_speed_min': ('lowest rotor speed [rad/s] (rotors)', 0.0, BIG),
    'rotor_speed_max': ('highest rotor speed [rad/s] (rotors)', 0.0, BIG),
    'k_d': ('in-plane rotor drag [N/(rad/s m/s)] (rotors)', 0.0, BIG),
    'k_z': ('induced-inflow rotor drag [N/(rad/s m/s)] (rotors)', 0.0, BIG),
    'c_d': ('parasitic body drag per body axis [N/(m/s)^2] (rotors)', None, None),
}
"""VehicleParams field -> its parameter's meaning and range (every field is a parameter)"""


def _parameter_value(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


VEHICLE = tuple(Spec(f'vehicle.{f.name}', _parameter_value(getattr(_VEHICLE, f.name)),
                     *_VEHICLE_MEANINGS[f.name]) for f in fields(VehicleParams))
CONTROL_RATE = Spec('control_rate', _TIMING.control_rate,
                    'control ticks per simulated second [Hz]', 0.1, 10000.0)
LOCKSTEP = Spec('lockstep', True, "wait for every tick's inputs (deterministic) instead of "
                                  'free-running')
SILENCE = Spec('silence_timeout', _SAFETY.neighbour_timeout,
               'a peer without a new sample this long is left out (lockstep: wall time waiting '
               'on a tick; free-running: simulation time) [s]; 0: never', 0.0, 1e6)
SEED = Spec('seed', 0, 'the scenario seed (every seeded draw)', 0, 2 ** 31 - 1)
_GAINS = GAIN_DEFAULTS
LAMBDA = Spec('gains.lambda', _GAINS.lam, 'lambda of (30)-(47) [1/s]', 1e-6, BIG)

SIM = VEHICLE + (CONTROL_RATE, LOCKSTEP, SEED) + (
    _names('agents', 'names of the vehicles (one namespace each)'),
    Spec('initial_position', [0.0], 'initial positions, 3 per agent, world ENU [m]'),
    Spec('initial_velocity', [0.0], 'initial velocities, 3 per agent, world ENU [m/s]'),
    Spec('initial_euler', [0.0], 'initial ZYX roll, pitch, yaw, 3 per agent [rad]'),
    Spec('initial_angular_velocity', [0.0], 'initial body rates, 3 per agent [rad/s]'),
    Spec('physics_rate', _TIMING.physics_rate, 'RK4 steps per simulated second [Hz]', 1.0, 1e6),
    Spec('duration', _TIMING.duration, 'simulated time to run [s]', 0.0, 1e7),
    Spec('rate', 0.0, 'real-time factor to pace at; 0 runs as fast as the graph allows', 0.0, 1e4),
    Spec('autostart', True, "start on its own once every agent's command publisher is seen; "
                            'false waits for the ~/start service'),
    Spec('health_period', 0.5, 'wall-clock period of /formation/health [s]', 0.01, 60.0),
    Spec('command_timeout', _SAFETY.command_timeout,
         'an agent silent this long is declared lost and its vehicle flies the failsafe '
         '(lockstep: wall time waiting on a tick; free-running: simulation time) [s]; 0: never',
         0.0, 1e6),
    Spec('rejoin', True, 'a lost agent heard again flies its vehicle again (else it is ignored)'),
    Spec('failsafe.hold_time', _FAILSAFE.hold_time,
         'failsafe: hover in place this long before landing [s]', 0.0, 1e6),
    Spec('failsafe.descent_rate', _FAILSAFE.descent_rate, 'failsafe: landing speed [m/s]', 1e-3, 10.0),
    Spec('failsafe.ground', _FAILSAFE.ground, 'failsafe: altitude of the landing point [m]', -BIG, BIG),
    Spec('safety.max_tilt', _SAFETY.max_tilt, 'crash when |roll| or |pitch| exceeds this [rad]',
         1e-6, math.pi),
    Spec('safety.min_altitude', _SAFETY.min_altitude, 'crash below this altitude [m]', -BIG, BIG),
    Spec('safety.max_altitude', _SAFETY.max_altitude, 'crash above this altitude [m]', -BIG, BIG),
    Spec('safety.max_impact_speed', _SAFETY.max_impact_speed,
         'crash when meeting the ground faster than this [m/s]', 1e-6, BIG),
    Spec('safety.on_crash', _SAFETY.on_crash, 'after a crash: continue or abort the run'),
    Spec('noise.position', _NOISE.position, 'σ of the reported positions [m]', 0.0, BIG),
    Spec('noise.velocity', _NOISE.velocity, 'σ of the reported velocities [m/s]', 0.0, BIG),
    Spec('noise.attitude', _NOISE.attitude, 'σ of the reported attitude error per axis [rad]', 0.0, BIG),
    Spec('noise.angular_velocity', _NOISE.angular_velocity, 'σ of the reported body rates [rad/s]',
         0.0, BIG),
    Spec('wind.mean', list(_WIND.mean), 'mean wind, world ENU [m/s]'),
    Spec('wind.gust_std', _WIND.gust_std, 'gusts: σ per axis [m/s]', 0.0, BIG),
    Spec('wind.gust_time', _WIND.gust_time, 'gusts: correlation time [s]', 1e-6, BIG),
    Spec('wind.drag', _WIND.drag, 'force per unit wind speed [N s/m]', 0.0, BIG),
    Spec('clock_period_ticks', 1, 'ticks between /clock messages', 1, 1_000_000),
    Spec('marker_period_ticks', MARKER_PERIOD_TICKS, 'ticks between /formation/markers and /tf (0: none)',
         0, 1_000_000),
    _names('display_edges', 'graph edges to draw, as sender>receiver (display only)'),
    _names('state_listeners', 'full names of the nodes /formation/states must be matched to '
                              'before the run starts (all of them: a live view reads it volatile)'),
    _names('recorded_topics', 'topics a running recorder (/recorder) must subscribe before '
                              'autostart starts the run (a hand start with a recorder: it records '
                              'tick 0; without one in the graph, none is waited for)'),
)

AGENT = VEHICLE + (CONTROL_RATE, LOCKSTEP, SEED, SILENCE) + (
    Spec('agent', '', "this agent's name (its namespace)"),
    _names('neighbours', "in-neighbours: agents whose samples this agent uses (in any phase of "
                         "the topology); [''] for none"),
    _names('listeners', 'full names of the nodes that read this agent\'s consensus topic (its '
                        'out-neighbours, the leader node): its command topic is offered only once '
                        'each is matched (formation_ros.readiness); [\'\'] to wait for none'),
    Spec('neighbour_weights', [1.0], 'edge weight a_ij of each neighbour from t = 0 (0: no edge)'),
    Spec('offset', [0.0, 0.0], 'formation offset d_i, world frame [m]'),
    Spec('is_leader', False, 'receives the leader node\'s input'),
    Spec('altitude', 1.0, 'desired altitude z^d [m]', -BIG, BIG),
    LAMBDA,
    Spec('gains.altitude_a1', _GAINS.altitude_a1, 'a1 of (20) [N s/m]; tunable in flight', 0.0, BIG,
         tunable=True),
    Spec('gains.altitude_a2', _GAINS.altitude_a2, 'a2 of (20) [N/m]; tunable in flight', 0.0, BIG,
         tunable=True),
    Spec('gains.yaw_damping', _GAINS.yaw_damping, 'lambda of (57) [1/s]; tunable in flight', 0.0, BIG,
         tunable=True),
    Spec('gains.drag', 0.0, "c of the chain with drag, p_h'' = g beta - c p_h' [1/s]; 0: the paper's chain",
         0.0, BIG),
    Spec('gains.disturbance_observer', 0.0, 'time constant of the disturbance observer [s]; 0: off',
         0.0, BIG),
    TRACKING_MODE,
    Spec('tracking.gamma', _TRACKING.gamma, 'consensus mode: convergence rate of w_i to w^d [1/s]',
         1e-9, BIG),
    Spec('switch_times', [-1.0], 'topology switches: start time of each phase after the first [s]; '
                                 '[-1.0] for none'),
    Spec('switch_weights', [0.0], 'topology switches: the weight of each neighbour in each of '
                                  'those phases, phase after phase (0: no edge)'),
    Spec('health_period', 1.0, 'wall-clock period of the neighbour-age report [s]', 0.01, 60.0),
    Spec('links.delay', [0.0], "impaired links: latency of each neighbour's link [s]; [0.0] for "
                               'ideal links'),
    Spec('links.jitter', [0.0], 'impaired links: extra latency, uniform in [0, jitter) [s]'),
    Spec('links.drop', [0.0], 'impaired links: probability that a sample is lost'),
    Spec('links.range', [0.0], 'impaired links: the edge exists only within this distance [m]; '
                               '0 for any distance'),
)

LEADER = (CONTROL_RATE, LOCKSTEP, SILENCE) + (
    _names('agents', 'every agent of the formation'),
    Spec('leader_agent', '', 'the agent that receives the leader\'s input'),
    Spec('offsets', [0.0], 'formation offsets d_i of every agent, 2 values each [m] (shape changes '
                           'are checked against them)'),
    LAMBDA,
    Spec('gains.centroid_k', _GAINS.centroid_k, 'k of (77) [1/s]; tunable in flight', 0.0, BIG, tunable=True),
    Spec('gains.centroid_saturation', _GAINS.centroid_saturation, 'bound of sat() in (77) [m/s^3]; tunable '
         'in flight', 0.0, BIG, tunable=True),
    TRACKING_MODE,
    Spec('reference', '{type: hover, position: [0.0, 0.0], altitude: 1.0}',
         'centroid reference as a scenario-file mapping (YAML): hover, circle, waypoints, lissajous'),
)

LIVE_PORT = 8765
"""the Foxglove WebSocket port of the live view (the Foxglove app's default)"""
LIVE = (
    _names('agents', 'names of the vehicles, in the order of /formation/states'),
    Spec('offsets', [0.0], 'formation offsets d_i of every agent, 2 values each [m]'),
    Spec('display_edges', [''], "graph edges to draw, 'sender>receiver'", strings=True),
    Spec('display_rate', 10.0, 'displayed ticks per second of simulation time [Hz]', 0.1, 1000.0),
    Spec('host', '127.0.0.1', 'address the WebSocket server listens on (0.0.0.0: every interface)'),
    Spec('port', LIVE_PORT, 'TCP port of the WebSocket server', 1, 65535),
    Spec('rotors', False, 'the vehicles have rotors: show each /<agent>/motors'),
)

RECORDER = (
    Spec('output', 'run.mcap', 'MCAP file to write'),
    Spec('topics', ['all'], 'topics to record, or [all]', strings=True),
    Spec('compression', _LOGGING.compression, 'chunk compression: zstd, lz4 or none'),
    Spec('chunk_size', _LOGGING.chunk_size, 'uncompressed chunk size [bytes]', 1024, 1 << 30),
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


T = TypeVar('T')


def checked(make: Callable[[], T], prefix: str = '') -> T:
    """``make()``; a ConfigError comes out as ``parameter <prefix><key>: <message>`` for
    each broken rule."""
    try:
        return make()
    except ConfigError as exc:
        raise ValueError('; '.join(f'parameter {prefix}{key}: {message}'
                                   for key, message in exc.problems)) from None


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
    return ControllerConfig(
        receivers=(name,), edges=edges, offsets=OffsetSchedule(np.array([values["offset"]], dtype=float)),
        leader=0 if values['is_leader'] else None, altitude=values['altitude'],
        gains=gains_from(values), vehicle=vehicle_from(values), tracking=tracking,
        control_dt=control_grid(values['control_rate']).control_dt,
        phase_starts=(0.0,) + tuple(times), silence_timeout=values['silence_timeout'],
        seed=values['seed'])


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


def _vehicle_values(v: VehicleParams) -> dict[str, Any]:
    return {f'vehicle.{f.name}': _parameter_value(getattr(v, f.name)) for f in fields(VehicleParams)}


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
    vehicle = _vehicle_values(scenario.vehicle)
    timing = {'control_rate': scenario.timing.control_rate, 'lockstep': lockstep}
    init = scenario.initial
    out: dict[str, dict[str, Any]] = {
        SIM_NODE: {**vehicle, **timing, 'seed': scenario.seed,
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
                 'state_listeners': [topics.RECORDER, topics.LIVE] if live else [''],
                 'recorded_topics': topics.recorded_topics(scenario) if log is not None else [''],
                 **_plant_values(scenario)},
    }
    g = scenario.gains
    tracking = {'tracking.mode': scenario.tracking.mode}
    silence = {'silence_timeout': scenario.safety.neighbour_timeout}
    listeners = topics.consensus_listeners(scenario)
    for agent in scenario.agents:
        cfg = controller_config(scenario, (agent,))
        phases = list(zip(*(e.weights for e in cfg.edges), strict=True)) if cfg.edges else [()]
        out[f'/{agent}/agent'] = {
            **vehicle, **timing, **tracking, **silence, 'seed': scenario.seed, 'agent': agent,
            'neighbours': [e.sender for e in cfg.edges] or [''],
            'listeners': listeners[agent] or [''],
            'neighbour_weights': list(phases[0]) or [0.0],
            'offset': [float(v) for v in cfg.offsets.initial[0]],
            'is_leader': cfg.leader is not None, 'altitude': cfg.altitude,
            'gains.lambda': g.lam, 'gains.altitude_a1': g.altitude_a1,
            'gains.altitude_a2': g.altitude_a2, 'gains.yaw_damping': g.yaw_damping,
            'gains.disturbance_observer': g.observer_time, 'gains.drag': g.drag,
            'tracking.gamma': scenario.tracking.gamma,
            'switch_times': list(cfg.phase_starts[1:]) or [-1.0],
            'switch_weights': [w for phase in phases[1:] for w in phase] or [0.0],
            'links.delay': [e.link.delay for e in cfg.edges] if scenario.links else [0.0],
            'links.jitter': [e.link.jitter for e in cfg.edges] if scenario.links else [0.0],
            'links.drop': [e.link.drop for e in cfg.edges] if scenario.links else [0.0],
            'links.range': [e.link.range or 0.0 for e in cfg.edges] if scenario.links else [0.0]}
    if scenario.reference is not None and scenario.has_leader_node:
        out[LEADER_NODE] = {**timing, **tracking, 'silence_timeout': scenario.safety.member_timeout,
                          'agents': list(scenario.agents),
                          'leader_agent': scenario.leader,
                          'offsets': [float(v) for v in scenario.offsets.ravel()],
                          'gains.lambda': g.lam, 'gains.centroid_k': g.centroid_k,
                          'gains.centroid_saturation': g.centroid_saturation,
                          'reference': _flow_yaml(scenario.reference.to_mapping())}
    out[topics.LIVE] = {'agents': list(scenario.agents),
                    'offsets': [float(v) for v in scenario.offsets.ravel()],
                    'display_edges': out[SIM_NODE]['display_edges'],
                    'rotors': scenario.vehicle.model == ROTORS}
    if log is not None:
        out[topics.RECORDER] = {'output': log, 'metadata_file': metadata or '',
                            'compression': scenario.logging.compression,
                            'chunk_size': scenario.logging.chunk_size}
    return out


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

