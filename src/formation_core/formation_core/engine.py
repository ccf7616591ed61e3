"""In-process reference engine: the whole closed loop in one process, with the timing
model of the distributed system (docs/timing.md) and the same parts as its nodes.

The plant is the simulator node's (:class:`~formation_core.fleet.Fleet`), the agents'
law is the agent nodes' (:class:`~formation_core.controller.FormationController`, here
with every agent as a receiver at once) and the centroid law is the leader node's
(:class:`~formation_core.leader.CentroidObserver`). What the engine adds is only the
order of a tick, the order in which the lockstep nodes compute it:

1. the vehicles report their (measured) states of tick k;
2. every agent computes its command of tick k from its state and its in-neighbours'
   samples of tick k-1 (the leader agent also from the leader node's message of tick
   k-2), and sends its sample of tick k;
3. the leader node computes its message of tick k from the agents' samples of tick k;
4. the plant integrates ``s_k -> s_{k+1}`` with the commands held.

Faults are inputs, as they happen to a flight: ``losses`` gives the tick at which the
simulator declared an agent lost (its vehicle flies the failsafe from then), and
``silent_from`` the first tick for which that agent sent no sample (default: its loss
tick, the agent died before computing it; one tick earlier when it died between sending
that tick's command and its sample). Crashes follow from the physics. So are gain
changes: ``gain_changes`` (formation_core.tuning) apply from their first tick, before that
tick's commands and centroid message, as the nodes apply ``/formation/gains``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from formation_core.controller import FormationController, LeaderInput, Output, Sample, controller_config
from formation_core.events import LEADER, Event, agent_event, edge_event, saturation_event
from formation_core.failsafe import FailsafeConfig
from formation_core.fleet import CRASHED, FAILSAFE, FLYING, Fleet, initial_states
from formation_core.formation import OffsetSchedule
from formation_core.leader import CentroidObserver, CentroidOutput, observer_for
from formation_core.scenario import Scenario, plant_config
from formation_core.simulator import crash_events, lose
from formation_core.timing import LEADER_LAG
from formation_core.tuning import AGENT_GAINS, GainChange, GainSchedule


@dataclass(frozen=True)
class TickRecord:
    """Everything of tick k, for N agents."""

    tick: int
    time: float
    """t_k [s]"""
    states: np.ndarray
    """(N, 13) s_k, the true states"""
    sensed: np.ndarray
    """(N, 13) the vehicles' estimates (true state + sensor noise)"""
    sensed_body_velocity: np.ndarray
    """(N, 3) [m/s] their velocity in the body frame (odometry's twist)"""
    measured: np.ndarray
    """(N, 13) the same as the agents read them back (the agents act on these)"""
    status: np.ndarray
    """(N,) fleet.Status of each vehicle at t_k"""
    output: Output
    """the agents' commands and samples of tick k (every row computed; see ``commanded``)"""
    commanded: np.ndarray
    """(N,) bool: the agent computed and sent a command for this tick"""
    sent: np.ndarray
    """(N,) bool: the agent sent a sample for this tick"""
    centroid: CentroidOutput | None
    """the leader node's message of tick k (None without a leader)"""
    events: tuple[Event, ...]
    """what happened at this tick, as the nodes report it"""
    rotor_speeds: np.ndarray | None = None
    """(N, 4) [rad/s] the rotor speeds at t_k (None: a model without rotors)"""

    @property
    def thrust(self) -> np.ndarray:
        """(N,) [N] the agents' commands"""
        return self.output.thrust

    @property
    def torque(self) -> np.ndarray:
        """(N, 3) [N·m]"""
        return self.output.torque

    @property
    def w(self) -> np.ndarray:
        """(N, 2) each agent's w_i,k [m/s³]"""
        return self.output.w

    @property
    def reference(self) -> np.ndarray | None:
        """(5, 3) x^d(t_k) and its derivatives, None without a reference"""
        return None if self.centroid is None else self.centroid.reference

    def sample(self, i: int, flying: bool = True) -> Sample:
        """Agent i's sample of this tick."""
        return self.output.sample(i, self.tick, flying)


class Engine:
    """Runs a scenario's closed loop in one process; see the module docstring.

    ``shape``: the formation offsets over time (default: the scenario's, fixed).
    """

    def __init__(self, scenario: Scenario, shape: OffsetSchedule | None = None,
                 losses: dict[str, int] | None = None, silent_from: dict[str, int] | None = None,
                 failsafe: FailsafeConfig = FailsafeConfig(),
                 gain_changes: Sequence[GainChange] = ()) -> None:
        self.scenario = scenario
        self.tuning = GainSchedule(scenario.timing.control_dt)
        for change in gain_changes:
            self.tuning.add(change)
        never = np.iinfo(np.int64).max
        self.losses = dict(losses or {})
        self.loss_tick = np.full(scenario.n_agents, never, dtype=np.int64)
        for agent, tick in self.losses.items():
            self.loss_tick[scenario.index(agent)] = tick
        self.silent_tick = self.loss_tick.copy()
        for agent, tick in (silent_from or {}).items():
            self.silent_tick[scenario.index(agent)] = tick
        self.fleet = Fleet(plant_config(scenario, failsafe), initial_states(scenario.initial))
        config = controller_config(scenario, scenario.agents, kernels='auto')
        if shape is not None:
            from dataclasses import replace
            config = replace(config, offsets=shape)
        self.controller = FormationController(config)
        self.sender_rows = np.array([scenario.index(s) for s in self.controller.senders],
                                    dtype=np.intp)
        self.observer: CentroidObserver | None = observer_for(scenario)
        self.member_rows = np.array([] if self.observer is None else
                                    [scenario.index(a) for a in self.observer.agents], dtype=np.intp)

    def run(self, ticks: int | None = None) -> Iterator[TickRecord]:
        """Yield the record of every tick ``k = 0 .. ticks`` (the last has no successor step)."""
        sc, fleet, controller, observer = self.scenario, self.fleet, self.controller, self.observer
        ticks = sc.timing.ticks if ticks is None else ticks
        leader_row = controller.config.leader
        messages: dict[int, CentroidOutput] = {}
        pending: list[Event] = []
        for k in range(ticks + 1):
            events, pending = pending, []
            for i in np.nonzero(self.loss_tick == k)[0]:
                events.append(lose(fleet, sc.agents, int(i), f'no command for tick {k}'))
            alive = k < self.silent_tick
            # its commands reach the plant until it is lost, also when its last sample did not
            # go out (killed between publishing the command and the sample: silent_from = loss - 1)
            commanding = k < np.maximum(self.silent_tick, self.loss_tick)
            computing = commanding & ((fleet.status == FLYING) | (fleet.status == FAILSAFE))
            self._silence_and_retune(k)
            leader_input = None
            applied = messages.pop(k - LEADER_LAG, None)
            if applied is not None and leader_row is not None:
                leader_input = LeaderInput(applied.u_cm, applied.w_reference,
                                           applied.w_reference_rate, k)
            measured = fleet.measured
            out = controller.command(k, measured, leader_input)
            for sender, receiver, available, why in out.changes:
                if computing[sc.index(receiver)]:
                    events.append(edge_event(k, sender, receiver, available, why))
            fleet.command_all(np.nonzero(computing)[0], out.thrust, out.torque)
            # an agent whose vehicle is not flying says so in its sample, once it knows: a
            # crash from the crash tick (then it sends no more: a crashed vehicle reports no
            # odometry), a failsafe declared while the tick waited from the next tick
            crashed = fleet.status == CRASHED
            flying = ~crashed & ((fleet.status == FLYING) | (fleet.loss_tick == k))
            sending = alive & (~crashed | (fleet.crash_tick == k))
            shared = out.shared  # every agent's sample values, for its listeners and the leader
            controller.book.deliver_all(k, shared, out.position, sending, flying, self.sender_rows)
            centroid = None if observer is None else self._observe(k, shared, sending, flying, events)
            speeds = fleet.rotor_speeds
            yield TickRecord(k, sc.timing.time(k), fleet.states.copy(), fleet.sensed,
                             fleet.sensed_body_velocity, measured, fleet.status.copy(),
                             out, computing.copy(), sending.copy(), centroid, tuple(events),
                             None if speeds is None else speeds.copy())
            if k == ticks:
                return
            pending, aborted = crash_events(k + 1, sc.agents, fleet.step(), sc.safety.on_crash)
            pending += [saturation_event(k, sc.agents[s.index], s.started, s.ticks)
                        for s in fleet.saturations]
            if aborted:
                none = np.zeros(sc.n_agents, dtype=bool)
                yield TickRecord(k + 1, sc.timing.time(k + 1), fleet.states.copy(), fleet.sensed,
                                 fleet.sensed_body_velocity, fleet.measured, fleet.status.copy(),
                                 out, none, none, None,
                                 tuple(pending))
                return
            if centroid is not None:
                messages[k] = centroid

    def _silence_and_retune(self, k: int) -> None:
        """Before tick ``k``'s commands: the samples no longer awaited are silent, and the
        gain changes due at ``k`` apply, as every agent and the leader node apply them."""
        controller, observer = self.controller, self.observer
        for name in controller.awaited(k):
            controller.silence(name)
        for change in self.tuning.due(k):
            controller.retune(change.applied(controller.config.gains, AGENT_GAINS))
            if observer is not None:
                observer.retune(*change.centroid(observer.k, observer.saturation))

    def _observe(self, k: int, shared: np.ndarray, sending: np.ndarray, flying: np.ndarray,
                 events: list[Event]) -> CentroidOutput | None:
        """The leader's centroid observer takes tick ``k``'s samples of its members
        (``sending``, ``flying``: per agent row) and gives its output; its membership
        changes go to ``events``."""
        observer, rows = self.observer, self.member_rows
        assert observer is not None
        observer.deliver_all(k, shared[rows], sending[rows], flying[rows])
        for name in observer.awaited(k):
            observer.silence(name)
        centroid, changes = observer.output(k)
        events += [agent_event(k, LEADER, agent, member, why) for agent, member, why in changes]
        return centroid


def simulate_positions(scenario: Scenario, ticks: int | None = None,
                       shape: OffsetSchedule | None = None,
                       losses: dict[str, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Times ``(T,)`` [s] and true states ``(T, N, 13)`` of a whole run (tests and studies)."""
    records = list(Engine(scenario, shape, losses).run(ticks))
    return (np.array([r.time for r in records]), np.stack([r.states for r in records]))
