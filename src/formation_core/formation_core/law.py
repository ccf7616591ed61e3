"""A distributed formation law: the one interface the engine and every agent node run.

A law is a class (:class:`FormationLaw`) that one controller
(formation_core.controller.FormationController) makes once for its receivers: one agent in
its node, every agent at once in the engine. Each tick the controller hands it

* ``states (R, 13)``: the receivers' own measured states (formation_core.dynamics layout);
* :class:`Neighbours`: the samples of the receivers' in-neighbours that the tick uses, one
  row per edge in use (the edge book decided which: formation_core.edge_book), with each
  sample's age in ticks and the edge's weight a_ij;
* the leader node's input (:class:`LeaderInput`) when a receiver is the
  leader agent (``config.leader`` is its row), else None;

and the law returns a :class:`LawCommand`: each receiver's thrust and body torques, and the
values it shares with its out-neighbours this tick, one per name in ``shares``, in that
order. Those values are what the neighbours' next tick gets in ``Neighbours.values``.

Every law shares :data:`CENTROID_SHARES` first: the leader node's centroid observer takes
w = (d/dt + λ)³ (p - d) and its rate from them (formation_core.leader), whatever the law.
A law's own numbers are ``parameters``: a name, a default and a range each; a scenario sets
them under ``controller.params`` and they are checked there, key by key (:func:`law_params`).
The law reads its scenario-given setup from ``self.config`` (offsets, gains, vehicle, leader
row, control period) and its parameters from ``self.params``; the controller replaces
``config`` on a live gain change or a formation change.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from formation_core.control import AttitudeState, ControlGains, attitude_state, commands
from formation_core.dynamics import POSITION, VELOCITY, VehicleParams
from formation_core.edge_book import Edge
from formation_core.formation import OffsetSchedule
from formation_core.tracking import Tracking

CENTROID_SHARES = ('w_x', 'w_y', 'rate_x', 'rate_y')
"""the values every law shares first: w [m/s³] per horizontal axis and the ẇ [m/s⁴] it
expects over the coming period (the leader node's centroid takes them)"""
W, RATE = slice(0, 2), slice(2, 4)
"""the columns of CENTROID_SHARES in every law's shared values"""


DEFAULT_LAW = 'formation_core.paper_law:PaperLaw'
"""the law a scenario without ``controller.law`` flies: the paper's (and its tracking modes)"""


@dataclass(frozen=True)
class LeaderInput:
    """What the leader node sends the leader agent for one tick (formation_core.tracking)."""

    u_cm: np.ndarray
    """(2,) the paper modes' centroid term u_CM [m/s⁴]"""
    w_reference: np.ndarray
    """(2,) consensus mode: w^d at the tick it is applied at [m/s³]"""
    w_reference_rate: np.ndarray
    """(2,) consensus mode: ẇ^d [m/s⁴]"""
    tick: int
    """the tick the input is for: the leader node's message of tick m is for m + LEADER_LAG
    (formation_core.timing). Used later (free-running, a late delivery), the consensus
    mode's w^d is predicted over the lateness with ẇ^d, as a neighbour's sample is."""


@dataclass(frozen=True)
class ControllerConfig:
    """The agents a controller computes (``receivers``) and everything they know."""

    receivers: tuple[str, ...]
    edges: tuple[Edge, ...]
    """every receiver's in-edges, receiver by receiver, each in first-appearance order"""
    offsets: OffsetSchedule
    """the receivers' own offsets d_i(t) (R rows)"""
    leader: int | None
    """the row that receives the leader node's input, if any"""
    altitude: float
    """z^d [m]"""
    gains: ControlGains
    vehicle: VehicleParams
    tracking: Tracking = Tracking()
    control_dt: float = 0.01
    """T [s]"""
    phase_starts: tuple[float, ...] = (0.0,)
    """start [s] of each topology phase"""
    silence_timeout: float = 1.0
    """[s] a neighbour without a new sample for longer is silent (0: never)"""
    seed: int = 0
    """the scenario seed (impaired links' draws)"""
    kernels: str = 'light'
    """control.KERNELS: 'light' in the nodes, 'auto' in the engine"""
    law: str = DEFAULT_LAW
    """the law, ``'package.module:Class'`` (formation_core.law.load_law)"""
    law_params: tuple[tuple[str, float], ...] = ()
    """the law's parameters, every one (formation_core.law.law_params), name and value"""


class LawError(ValueError):
    """A law that cannot be used as named or configured; ``key`` is the scenario key path."""

    def __init__(self, key: str, message: str) -> None:
        self.key, self.message = key, message
        super().__init__(f'{key}: {message}')


@dataclass(frozen=True)
class LawParameter:
    """One of a law's own numbers: its default and the closed range it must lie in."""

    default: float
    low: float = -np.inf
    high: float = np.inf
    description: str = ''

    def __post_init__(self) -> None:
        if not self.low <= self.default <= self.high:
            raise ValueError(f'default {self.default:g} outside [{self.low:g}, {self.high:g}]')


@dataclass(frozen=True)
class Neighbours:
    """The in-neighbour samples one tick uses: one row per edge in use."""

    values: np.ndarray
    """(E, S) each sample's shared values, in the sender's law's ``shares`` order"""
    age: np.ndarray
    """(E,) [ticks] how old each sample is at this tick (1 on an ideal lockstep link)"""
    receivers: np.ndarray
    """(E,) the receiver row each edge feeds"""
    weights: np.ndarray
    """(E,) a_ij in the tick's topology phase, ramped in after an edge comes back"""
    edges: np.ndarray
    """(E,) each row's index in ``config.edges`` (whose ``sender`` names the neighbour)"""


@dataclass(frozen=True)
class LawCommand:
    """What a law returns for one tick, for its R receivers."""

    thrust: np.ndarray
    """(R,) [N]"""
    torque: np.ndarray
    """(R, 3) [N·m] body frame"""
    shared: np.ndarray
    """(R, S) the values each receiver shares, in ``shares`` order"""


class FormationLaw:
    """The base of every law; a law overrides ``shares``, ``parameters`` and :meth:`update`."""

    shares: ClassVar[tuple[str, ...]] = CENTROID_SHARES
    """the names of the values the law's neighbours need, :data:`CENTROID_SHARES` first"""
    parameters: ClassVar[Mapping[str, LawParameter]] = {}
    """the law's own numbers by name (a scenario's ``controller.params``)"""

    def __init__(self, config: ControllerConfig, params: Mapping[str, float]) -> None:
        self.config = config
        self.params = dict(params)

    def update(self, tick: int, states: np.ndarray, neighbours: Neighbours,
               leader: LeaderInput | None) -> LawCommand:
        """The commands of ``tick`` (``t = tick * config.control_dt``); called once per tick,
        ticks in order."""
        raise NotImplementedError(f'{type(self).__name__} does not implement update')


def load_law(name: str, key: str = 'controller.law') -> type[FormationLaw]:
    """The law class of ``'package.module:Class'`` (importable on the Python path);
    :class:`LawError` naming ``key`` when the module, the class or its declarations are wrong."""
    module_name, sep, class_name = name.partition(':')
    if not sep or not module_name or not class_name:
        raise LawError(key, f"must be 'package.module:Class' (got {name!r})")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise LawError(key, f'cannot import module {module_name!r} ({exc}; is its package '
                            'installed, or its directory on PYTHONPATH?)') from None
    law = getattr(module, class_name, None)
    if law is None:
        raise LawError(key, f'module {module_name!r} has no {class_name!r}')
    if not (isinstance(law, type) and issubclass(law, FormationLaw)):
        raise LawError(key, f'{name} is not a formation_core.law.FormationLaw subclass')
    if tuple(law.shares[:len(CENTROID_SHARES)]) != CENTROID_SHARES:
        raise LawError(key, f'{name}.shares must begin with {", ".join(CENTROID_SHARES)} '
                            f'(the leader node\'s centroid takes them; got {", ".join(law.shares)})')
    if len(set(law.shares)) != len(law.shares):
        raise LawError(key, f'{name}.shares names a value twice')
    return law


def law_params(law: type[FormationLaw], given: Mapping[str, object],
               key: str = 'controller.params') -> dict[str, float]:
    """Every parameter of ``law``: its default, or the value ``given`` (checked against the
    parameter's range); :class:`LawError` naming the key of an unknown or bad value."""
    unknown = sorted(set(given) - set(law.parameters))
    if unknown:
        known = ', '.join(law.parameters) or 'none'
        raise LawError(f'{key}.{unknown[0]}', f'{law.__name__} has no such parameter (it has: {known})')
    out = {}
    for name, spec in law.parameters.items():
        value = given.get(name, spec.default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise LawError(f'{key}.{name}', f'must be a finite number (got {value!r})')
        if not spec.low <= value <= spec.high:
            raise LawError(f'{key}.{name}', f'must be in [{spec.low:g}, {spec.high:g}] (got {value:g})')
        out[name] = float(value)
    return out


# -- what a law may build on ---------------------------------------------------------------
def error_chain(config: ControllerConfig, tick: int, states: np.ndarray,
                attitude: AttitudeState | None = None) -> np.ndarray:
    """``(4, R, 2)``: the receivers' horizontal formation error ``e = p - d`` [m] and its
    1st..3rd time derivatives [m/s, m/s², m/s³], world ENU, at ``tick`` (near hover the
    acceleration is g times the world tilt, the jerk g times its rate: formation_core.control).
    ``attitude``: the states' ``attitude_state``, when the caller has it already."""
    att = attitude_state(states, config.kernels) if attitude is None else attitude
    g = config.vehicle.gravity
    measured = np.stack([states[:, POSITION][:, :2], states[:, VELOCITY][:, :2], g * att.tilt,
                         g * att.tilt_rate])
    return measured - config.offsets.stack(tick * config.control_dt)[:4]


def snap_commands(config: ControllerConfig, tick: int, states: np.ndarray, snap: np.ndarray,
                  attitude: AttitudeState | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thrust ``(R,)`` [N], torques ``(R, 3)`` [N·m] and ``ẇ (R, 2)`` [m/s⁴] that fly the
    horizontal error snap ``e⁗ = snap (R, 2)`` [m/s⁴] through the paper's linearisation
    (formation_core.control.commands: altitude held at the scenario's, yaw damped), for a law
    that commands the four-integrator chain directly. ``ẇ`` is the rate of w this command
    gives (what every law shares as ``rate_x, rate_y``). ``attitude`` as in :func:`error_chain`."""
    t = tick * config.control_dt
    att = attitude_state(states, config.kernels) if attitude is None else attitude
    lam, g = config.gains.lam, config.vehicle.gravity
    offset_rate = config.offsets.chain(t, lam)[1]
    # ẇ = (d/dt + λ)³ ṗ - (d/dt + λ)³ ḋ, with p⁗ = e⁗ + d⁗ and p̈, p⃛ from the tilt chain
    rate = (snap + config.offsets.stack(t)[4] + 3.0 * lam * g * att.tilt_rate
            + 3.0 * lam ** 2 * g * att.tilt + lam ** 3 * states[:, VELOCITY][:, :2])
    if offset_rate is not None:
        rate = rate - offset_rate
    r = len(states)
    thrust, torque = commands(states, rate, offset_rate, np.zeros(r), np.full(r, config.altitude),
                              config.gains, config.vehicle, att, config.kernels)
    return thrust, torque, rate
