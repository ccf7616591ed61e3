"""The plant: N vehicles, their held commands, their status. One implementation, used by
the in-process engine and by the simulator node, so the two cannot drift apart.

Per control tick ``k`` (docs/timing.md):

1. :attr:`Fleet.measured` is what the vehicles' estimators report at ``t_k`` (the true
   state with the seeded sensor noise of this tick);
2. commands come in (:meth:`Fleet.command`: accepted and held, or refused with the
   reason); lost vehicles are flown by the failsafe instead (hold, then land);
3. :meth:`Fleet.step` integrates ``s_k -> s_{k+1}`` with the held commands (zero-order
   hold, RK4, the tick's wind, the ground plane) through the scenario's vehicle model
   (:mod:`formation_core.vehicles`: the rigid body, or rotors that lag and saturate, whose
   cut commands it counts), keeps crashed vehicles where they crashed, and marks every
   vehicle that left the safe envelope crashed.

Status of a vehicle: ``FLYING`` (its agent flies it), ``FAILSAFE`` (its agent was
declared lost: the failsafe flies it, until the agent is readmitted), ``CRASHED`` (it
left the envelope: frozen where it was, commands refused, for good).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from formation_core.conventions import GROUND_ALTITUDE
from formation_core.disturbance import DisturbanceModel, Disturbances
from formation_core.dynamics import (
    ANGULAR_VELOCITY,
    POSITION,
    QUATERNION,
    STATE_SIZE,
    VELOCITY,
    VehicleParams,
    Wrench,
)
from formation_core.errors import require
from formation_core.failsafe import FailsafeConfig, failsafe_commands
from formation_core.rotation import euler_to_quat, quat_to_matrix, rotate, rotate_back
from formation_core.safety import SafetyConfig, envelope_violations, frozen
from formation_core.timing import Timing
from formation_core.vehicles import vehicle_model


class Status(IntEnum):
    """A vehicle's status (the codes of formation_interfaces' messages)."""

    FLYING = 0
    FAILSAFE = 1
    CRASHED = 2


FLYING, FAILSAFE, CRASHED = int(Status.FLYING), int(Status.FAILSAFE), int(Status.CRASHED)
"""The codes as plain ints, for comparisons with status arrays on every tick: numpy compares
an array or its scalar with an IntEnum member ~6-50 times slower than with an int (it looks
for the array protocol's attributes through the enum's metaclass; measured 10 µs against
1.6 µs per comparison of 3 statuses)."""


@dataclass
class StatusSeen:
    """What an agent knows of its vehicle's status: the newest one announced (the simulator
    announces changes only, latched), and the tick from which the vehicle flies the
    formation, or stops flying it. Before that tick it did the other."""

    status: Status = Status.FLYING
    since: int = 0
    """the tick of the newest change between flying the formation and not"""
    known: bool = False
    """a status has been heard (a (re)started agent learns it from the latched one)"""

    def heard(self, status: Status, tick: int) -> None:
        """The simulator's announcement of ``status`` from ``tick`` on."""
        if not self.known or (status == Status.FLYING) != (self.status == Status.FLYING):
            self.since = tick
        self.status, self.known = status, True

    def flying(self, tick: int) -> bool:
        """Whether the vehicle flew the formation at ``tick``: a restarted agent catching
        up on ticks its vehicle flew in failsafe says so, even once it knows that it flies
        again from a later tick."""
        return (self.status == Status.FLYING) == (tick >= self.since)


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant needs to know about a run."""

    vehicle: VehicleParams = VehicleParams()
    timing: Timing = Timing(30.0)
    safety: SafetyConfig = SafetyConfig()
    failsafe: FailsafeConfig = FailsafeConfig()
    disturbances: Disturbances = Disturbances()
    seed: int = 0
    ground: float | None = GROUND_ALTITUDE
    """[m] the ground plane the vehicles cannot pass (None: free space)"""


@dataclass(frozen=True)
class InitialState:
    """One vehicle at t = 0."""

    position: tuple[float, float, float]
    """world ENU [m]"""
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """world ENU [m/s]"""
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """ZYX (φ, θ, ψ) [rad]"""
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """body FLU [rad/s]"""

    def __post_init__(self) -> None:
        # ZYX Euler angles are singular at pitch ±π/2; a vehicle starting upside down or on
        # its side is not a formation flight.
        require(max(abs(self.euler[0]), abs(self.euler[1])) < math.pi / 2, 'euler',
                f'roll and pitch must be within ±π/2 (got {list(self.euler)})')
        require(self.position[2] >= GROUND_ALTITUDE, 'position',
                f'z = {self.position[2]:g} m is below the ground (z = {GROUND_ALTITUDE:g} m)')


def initial_states(initial: tuple[InitialState, ...] | list[InitialState]) -> np.ndarray:
    """States ``(N, 13)`` of initial conditions."""
    out = np.zeros((len(initial), STATE_SIZE))
    for i, init in enumerate(initial):
        out[i, POSITION] = init.position
        out[i, VELOCITY] = init.velocity
        out[i, QUATERNION] = euler_to_quat(np.asarray(init.euler, dtype=float))
        out[i, ANGULAR_VELOCITY] = init.angular_velocity
    return out


def reported(states: np.ndarray, body_velocity: np.ndarray | None = None,
             rotation: np.ndarray | None = None) -> np.ndarray:
    """States (N, 13) as an estimator reports them: the velocity goes through the body frame
    (odometry's twist is body-frame), which rounds it; the agents read back these bits.
    ``body_velocity`` (N, 3) [m/s]: the states' velocity in the body frame, and ``rotation``
    (N, 3, 3) their body→world matrices, if known."""
    out = states.copy()
    if rotation is None:
        rotation = quat_to_matrix(states[:, QUATERNION])
    if body_velocity is None:
        body_velocity = rotate_back(rotation, states[:, VELOCITY])
    out[:, VELOCITY] = rotate(rotation, body_velocity)
    return out


@dataclass(frozen=True)
class Crash:
    """A vehicle that left the envelope in the last step."""

    index: int
    reason: str


@dataclass(frozen=True)
class Saturation:
    """A flying vehicle whose commands the rotors began or ceased to cut in the last step."""

    index: int
    started: bool
    """True: cut from this step on; False: met again"""
    ticks: int
    """False: how many steps in a row were cut"""


@dataclass
class Fleet:
    """The vehicles of a run; see the module docstring. ``initial``: states (N, 13)."""

    config: PlantConfig
    initial: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        cfg = self.config
        n = len(self.initial)
        self.n = n
        self.tick = 0
        self.states = np.array(self.initial, dtype=float).reshape(n, STATE_SIZE)
        """(N, 13) the true states s_k"""
        self.thrust = np.full(n, cfg.vehicle.hover_thrust)
        """(N,) [N] the held commands"""
        self.torque = np.zeros((n, 3))
        """(N, 3) [N·m]"""
        self.status = np.full(n, FLYING, dtype=np.uint8)
        self.loss_tick = np.full(n, -1, dtype=np.int64)
        """tick at which each vehicle went to failsafe, -1 while its agent flies it"""
        self.crash_tick = np.full(n, -1, dtype=np.int64)
        self.hold = np.zeros((n, 3))
        """[m] where each lost vehicle holds"""
        self._wreck = np.zeros((n, STATE_SIZE))
        self._model = vehicle_model(cfg.vehicle, cfg.timing.physics_dt, n, cfg.ground,
                                    cfg.disturbances.wind.drag)
        self.saturated_ticks = np.zeros(n, dtype=np.int64)
        """(N,) ticks on which a flying vehicle's command could not be met exactly (rotor model)"""
        self.saturations: list[Saturation] = []
        """the saturations that began or ended in the last step"""
        self._cut_since = np.full(n, -1, dtype=np.int64)
        self._disturbances = DisturbanceModel(cfg.disturbances, n, cfg.timing.control_dt, cfg.seed)
        self._limit = np.asarray(cfg.vehicle.max_torque) * (1.0 + 1e-9)
        self._max_thrust = cfg.vehicle.max_thrust * (1.0 + 1e-9)
        self._limit_floats = [float(limit) for limit in self._limit]
        self._sense()

    # -- commands --------------------------------------------------------------------------
    def acceptable(self, thrust: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """(M,) bool: which commands, thrust ``(M,)`` [N] and torque ``(M, 3)`` [N m], may be
        flown: finite and within the vehicle's limits. The rule of :meth:`refusal`, for many
        commands at once (a test holds the two equal)."""
        # no isfinite(): NaN fails every comparison and ±inf a finite bound (VehicleParams)
        return ((thrust >= 0.0) & (thrust <= self._max_thrust)
                & (np.abs(torque) <= self._limit).all(axis=1))

    def refusal(self, thrust: float, torque: np.ndarray) -> str:
        """Why one command may not be flown, in words ('' if it may): the rule of
        :meth:`acceptable` in plain floats (numpy costs ~15 µs per call on one row, and the
        simulator checks each command as it arrives)."""
        v = self.config.vehicle
        values = [float(t) for t in np.ravel(torque)]
        if not (math.isfinite(thrust) and all(map(math.isfinite, values))):
            return f'non-finite command (thrust {thrust}, torque {values})'
        if not 0.0 <= thrust <= self._max_thrust:
            return f'thrust {thrust:g} N outside [0, {v.max_thrust:g}]'
        if len(values) != 3 or any(abs(t) > limit
                                   for t, limit in zip(values, self._limit_floats, strict=True)):
            return f'torque {values} N m beyond {list(v.max_torque)}'
        return ''

    def command(self, index: int, thrust: float, torque: np.ndarray) -> str:
        """Hold a vehicle's command for the coming step; returns '' if accepted, else why
        it was refused (the vehicle keeps its last accepted command)."""
        if self.status[index] == CRASHED:
            return f'the vehicle crashed at tick {self.crash_tick[index]}'
        if self.status[index] == FAILSAFE:
            return f'the vehicle flies the failsafe since tick {self.loss_tick[index]}'
        why = self.refusal(thrust, torque)
        if not why:
            self.thrust[index], self.torque[index] = thrust, torque
        return why

    def command_all(self, rows: np.ndarray, thrust: np.ndarray, torque: np.ndarray) -> dict[int, str]:
        """:meth:`command` for the vehicles ``rows`` at once (the engine's tick), with
        ``thrust (N,)`` [N] and ``torque (N, 3)`` [N m] indexed by vehicle; returns why each
        refused row was refused (usually none)."""
        rows = np.asarray(rows, dtype=np.intp)
        t, q = thrust[rows], torque[rows]
        ok = (self.status[rows] == FLYING) & self.acceptable(t, q)
        self.thrust[rows[ok]], self.torque[rows[ok]] = t[ok], q[ok]
        # the refused few through the one-vehicle path: its reasons, word for word
        return {int(i): self.command(int(i), float(thrust[i]), torque[i]) for i in rows[~ok]}

    # -- loss and readmission ------------------------------------------------------------
    def declare_lost(self, index: int) -> None:
        """From this tick the failsafe flies the vehicle (hold where it is, then land)."""
        if self.status[index] != FLYING:
            return
        self.status[index] = FAILSAFE
        self.loss_tick[index] = self.tick
        self.hold[index] = self.states[index, POSITION]

    def readmit(self, index: int) -> None:
        """Its agent flies the vehicle again from this tick (a lost agent heard again)."""
        if self.status[index] == FAILSAFE:
            self.status[index] = FLYING
            self.loss_tick[index] = -1

    @property
    def rotor_speeds(self) -> np.ndarray | None:
        """(N, 4) [rad/s] the rotor speeds at this tick (None: the model has no rotors)."""
        return self._model.speeds

    @property
    def saturated(self) -> np.ndarray:
        """(N,) bool: whose command of the last step the vehicle could not meet exactly."""
        return self._model.saturated

    @property
    def flying(self) -> np.ndarray:
        """(N,) bool: the vehicles whose agents fly them."""
        return self.status == FLYING

    # -- physics ---------------------------------------------------------------------------
    def step(self) -> list[Crash]:
        """Integrate one control period (``s_k -> s_{k+1}``); returns the new crashes."""
        lost = self.status == FAILSAFE
        if lost.any():
            elapsed = (self.tick - self.loss_tick[lost]) * self.config.timing.control_dt
            self.thrust[lost], self.torque[lost] = failsafe_commands(
                self.states[lost], self.hold[lost], elapsed, self.config.vehicle,
                self.config.failsafe)
        self.states = self._model.step(self.states, Wrench(self.thrust, self.torque),
                                       self.config.timing.control_dt, self._disturbances.wind())
        if self._model.speeds is not None:  # only a model with rotors cuts commands
            self._note_saturation(self._model.saturated & (self.status == FLYING))
        self.tick += 1
        crashed = self.status == CRASHED
        self.states[crashed] = self._wreck[crashed]
        self._model.stop(crashed)
        crashes = []
        for i, why in enumerate(envelope_violations(self.states, self.config.safety, self._model.impact)):
            if why and not crashed[i]:
                self.status[i] = CRASHED
                self.crash_tick[i] = self.tick
                self._wreck[i] = frozen(self.states[i])
                self.states[i] = self._wreck[i]
                self._model.stop(np.array([i]))
                crashes.append(Crash(i, why))
        self._sense()
        return crashes

    def _note_saturation(self, cut: np.ndarray) -> None:
        """Count the flying vehicles whose command of this step was cut (``cut (N,)``) and
        note where a run of cut steps began or ended (:attr:`saturations`)."""
        self.saturated_ticks += cut
        self.saturations = []
        if not (cut.any() or (self._cut_since >= 0).any()):
            return
        for i in np.nonzero(cut != (self._cut_since >= 0))[0]:
            if cut[i]:
                self._cut_since[i] = self.tick
                self.saturations.append(Saturation(int(i), True, 0))
            else:
                self.saturations.append(Saturation(int(i), False, int(self.tick - self._cut_since[i])))
                self._cut_since[i] = -1

    def _sense(self) -> None:
        """What the vehicles' estimators report of the current states."""
        self.sensed = self._disturbances.measure(self.states)
        """(N, 13) the vehicles' estimates at this tick: true state + sensor noise"""
        rotation = quat_to_matrix(self.sensed[:, QUATERNION])
        self.sensed_body_velocity = rotate_back(rotation, self.sensed[:, VELOCITY])
        """(N, 3) [m/s] their velocity in the body frame (odometry's twist)"""
        self.measured = reported(self.sensed, self.sensed_body_velocity, rotation)
        """(N, 13) the same as the agents read it back from their odometry"""
