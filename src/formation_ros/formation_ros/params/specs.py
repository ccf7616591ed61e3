"""Every node's parameters as :class:`Spec` tuples (name, default from the core, meaning,
range), declared once on a node by :func:`declare`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node

from formation_core.control import GAIN_DEFAULTS
from formation_core.disturbance import NoiseConfig, WindConfig
from formation_core.dynamics import VehicleParams
from formation_core.errors import ConfigError
from formation_core.failsafe import FailsafeConfig
from formation_core.law import DEFAULT_LAW, FormationLaw
from formation_core.safety import SafetyConfig
from formation_core.scenario import LoggingConfig
from formation_core.timing import Timing
from formation_core.tracking import Tracking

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


def parameter_value(value: Any) -> Any:
    """A config field's value as a ROS parameter takes it (a tuple becomes a list)."""
    return list(value) if isinstance(value, tuple) else value


VEHICLE = tuple(Spec(f'vehicle.{f.name}', parameter_value(getattr(_VEHICLE, f.name)),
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

LAW = Spec('law', DEFAULT_LAW, "the law the agents fly, 'package.module:Class' (formation_core.law); "
                               "an agent's own parameters of it are law.<name>")

AGENT = VEHICLE + (CONTROL_RATE, LOCKSTEP, SEED, SILENCE, LAW) + (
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

LEADER = (CONTROL_RATE, LOCKSTEP, SILENCE, LAW) + (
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


def law_specs(law: type[FormationLaw]) -> tuple[Spec, ...]:
    """The parameters ``law.<name>`` of a law's own numbers (formation_core.law.LawParameter),
    with their defaults and ranges (an unbounded side as ±BIG)."""
    return tuple(Spec(f'law.{name}', float(p.default), p.description or f'{law.__name__} parameter',
                      max(p.low, -BIG), min(p.high, BIG))
                 for name, p in law.parameters.items())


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
