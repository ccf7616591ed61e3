"""What the simulator node decides, without ROS: which commands it takes, when it advances,
who it declares lost, and the events all that raises.

The node (formation_sim.sim_node) only converts messages, calls these methods and
publishes what they return; the plant itself is :class:`formation_core.fleet.Fleet`.

* **Commands** (:meth:`Simulator.command`): a command for a vehicle that is not flying is
  ignored (or, from a lost agent with ``rejoin``, readmits it from the next tick); an
  invalid one is refused with its reason and the vehicle keeps its last valid command.
* **Lockstep**: a tick is integrated once every flying vehicle's command for it is in
  (:class:`~formation_core.lockstep.LockstepGate`), as pacing allows; the watchdog
  declares lost whoever keeps it waiting for ``safety.command_timeout``.
* **Free-running**: each pacing period integrates the current tick with the newest
  commands, counting deadline misses and declaring lost the agents silent for the timeout.
  The first period waits until every flying agent's command is heard, as lockstep waits
  for a peer never heard: at most FIRST_CONTACT of wall time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation_core.events import Event, saturation_event, sim_event
from formation_core.fleet import CRASHED, FAILSAFE, FLYING, Crash, Fleet, PlantConfig, Status
from formation_core.lockstep import CommandLedger, LockstepGate, Pacer
from formation_core.safety import ABORT_ON_CRASH, FIRST_CONTACT

NO_STATUS = 255
"""no status announced yet (outside every Status)"""
COMPLETE, ABORTED = 'complete', 'aborted'
"""how a run ends: its last tick flown, or a crash with ``safety.on_crash: abort``"""


@dataclass
class Step:
    """What one integration did: its events, and how the run ended if it did."""

    events: list[Event] = field(default_factory=list)
    finished: str | None = None


class Simulator:
    """The simulator's decisions around a :class:`Fleet` of ``agents``."""

    def __init__(self, config: PlantConfig, initial: np.ndarray, agents: tuple[str, ...],
                 lockstep: bool = True, paced: bool = False, rejoin: bool = True) -> None:
        self.fleet = Fleet(config, initial)
        self.agents = agents
        self.lockstep, self.rejoin = lockstep, rejoin
        n = len(agents)
        self.gate: LockstepGate[tuple[float, np.ndarray]] = LockstepGate(n)
        self.ledger = CommandLedger(n)
        self.pacer = Pacer(paced)
        self.rejected = np.zeros(n, dtype=np.int64)
        self._rejoining = np.zeros(n, dtype=bool)
        self._ignored: set[int] = set()
        self.started = False
        self.started_at = 0.0
        """[s] wall time (monotonic) the run started"""
        self._announced = np.full(n, NO_STATUS, dtype=np.uint8)
        """the status last announced of each vehicle (NO_STATUS: none yet)"""
        self.finished: str | None = None

    @property
    def tick(self) -> int:
        """The tick the plant is at (s_k is the state at its start)."""
        return self.fleet.tick

    @property
    def timeout(self) -> float:
        """[s] an agent silent this long is declared lost (0: never)."""
        return self.fleet.config.safety.command_timeout

    def start(self, now: float) -> list[Event]:
        """Start the run at wall time ``now`` [s] (monotonic); the run_started event."""
        self.started, self.started_at = True, now
        self.gate.started(now)
        return [sim_event(0, 'INFO', 'run_started', '', f'{len(self.agents)} vehicles, '
                          f'{"lockstep" if self.lockstep else "free-running"}')]

    def command(self, index: int, tick: int, thrust: float, torque: np.ndarray) -> list[Event]:
        """A command of vehicle ``index`` for ``tick`` arrived."""
        fleet = self.fleet
        status = fleet.status[index]
        if status != FLYING:
            if status == FAILSAFE and self.rejoin:
                # flies again from the next tick on. In lockstep only once it has caught up
                # (a command for the tick under way): a restarted agent first answers the
                # old ticks replayed to it, and readmitted then it would be awaited at once
                # and could be declared lost again while it catches up.
                if tick >= fleet.tick or not self.lockstep:
                    self._rejoining[index] = True
                return []
            if index in self._ignored:
                return []
            self._ignored.add(index)
            return [sim_event(fleet.tick, 'WARN', 'command_ignored', self.agents[index],
                              f'command of tick {tick} ignored: the vehicle is '
                              f'{Status(status).name.lower()}')]
        events = []
        why = fleet.refusal(thrust, torque)
        if why:
            self.rejected[index] += 1
            events.append(sim_event(fleet.tick, 'WARN', 'command_rejected', self.agents[index],
                                    why + '; keeping the last valid command'))
            thrust, torque = float(fleet.thrust[index]), fleet.torque[index].copy()
        self.ledger.heard(index, tick)
        if not self.lockstep:
            fleet.command(index, thrust, torque)
        else:
            self.gate.offer(tick, fleet.tick, index, (thrust, torque))
        return events

    def ready(self) -> bool:
        """Lockstep: the current tick may be integrated now."""
        return (self.started and self.finished is None and self.pacer.allows()
                and self.gate.complete(self.fleet.tick, self.fleet.flying))

    def advance(self) -> Step:
        """Lockstep: integrate the current tick with the commands the gate holds; the wait
        for the next tick's commands starts once its data is out (:meth:`published`)."""
        fleet = self.fleet
        taken = self.gate.take(fleet.tick)
        if taken:  # held at once: one check of all rows instead of one per vehicle
            thrust, torque = fleet.thrust.copy(), fleet.torque.copy()
            for i, (held_thrust, held_torque) in taken.items():
                thrust[i], torque[i] = held_thrust, held_torque
            fleet.command_all(np.fromiter(taken, dtype=np.intp, count=len(taken)), thrust, torque)
        result = self.step()
        self.pacer.spend()
        return result

    def published(self, now: float) -> None:
        """Lockstep: the current tick's odometry went out at wall time ``now`` [s]: from here
        its commands are waited for. A long step (the first one may compile the plant's
        kernels; the host may stall) never counts against the agents: timed from before
        the step, a 2 s compile of a fresh checkout declared every agent lost at tick 1."""
        self.gate.started(now)

    def status_changes(self) -> np.ndarray:
        """The vehicles whose status changed since it was last announced, now counted
        announced (at the first call all of them: an agent that joins later always finds its
        vehicle's status latched): their indices (K,)."""
        changed = np.nonzero(self.fleet.status != self._announced)[0]
        self._announced[changed] = self.fleet.status[changed]
        return changed

    def watchdog(self, now: float, alive: np.ndarray | None = None) -> list[Event]:
        """Lockstep: declare lost every agent the current tick waited for too long, by
        :func:`formation_core.safety.silent` (``alive``: N bools, which agents DDS holds
        alive; None: none)."""
        if not self.started or self.finished is not None:
            return []
        fleet = self.fleet
        return [self.declare_lost(i, f'no command for tick {fleet.tick} within {self.timeout:g} s')
                for i in self.gate.overdue(fleet.tick, fleet.flying, now, self.timeout,
                                           self.ledger.last >= 0, alive)]

    def pace(self, now: float) -> Step | None:
        """Free-running: one period of wall time passed, at wall time ``now`` [s]; integrate
        the current tick. None (nothing integrated) while tick 0 still waits for a flying
        agent never heard, for at most FIRST_CONTACT from the start: a command proves the
        whole way from the simulator to that agent and back works. Matching is per side:
        across a lossy link an agent's command writer may learn of our subscription seconds
        after our subscription learnt of it, and a clock started before then declared that
        agent lost at the command timeout, without a command sent."""
        fleet = self.fleet
        if fleet.tick == 0 and now - self.started_at < FIRST_CONTACT \
                and bool(np.any(fleet.flying & (self.ledger.last < 0))):
            return None
        self.ledger.advance(fleet.tick, fleet.flying)
        lost = [self.declare_lost(i, f'no command for {self.timeout:g} s')
                for i in self.ledger.silent(fleet.tick, fleet.flying,
                                            fleet.config.timing.control_dt, self.timeout)]
        result = self.step()
        result.events[:0] = lost
        return result

    def declare_lost(self, index: int, why: str) -> Event:
        """Vehicle ``index``'s agent is lost (``why``): the failsafe flies it; the agent_lost event."""
        return lose(self.fleet, self.agents, index, why)

    def step(self) -> Step:
        """Integrate the current tick (or end the run at its last tick)."""
        fleet = self.fleet
        if fleet.tick >= fleet.config.timing.ticks:
            self.finished = COMPLETE
            return Step([], COMPLETE)
        out = Step()
        crashes = fleet.step()
        for i in np.nonzero(self._rejoining)[0]:
            self._rejoining[i] = False
            fleet.readmit(int(i))
            self.ledger.readmitted(int(i), fleet.tick)
            out.events.append(sim_event(fleet.tick, 'INFO', 'agent_rejoined', self.agents[i],
                                        f'heard again; flies its vehicle from tick {fleet.tick} on'))
        out.events += [saturation_event(fleet.tick - 1, self.agents[s.index], s.started, s.ticks)
                       for s in fleet.saturations]
        events, aborted = crash_events(fleet.tick, self.agents, crashes, fleet.config.safety.on_crash)
        out.events += events
        if aborted:
            self.finished = out.finished = ABORTED
        return out

    def summary(self, wall: float) -> Event:
        """The run_complete event: ticks flown in ``wall`` [s], misses, refusals, losses and crashes."""
        fleet = self.fleet
        return sim_event(fleet.tick, 'INFO', 'run_complete', '',
                         f'{fleet.tick} ticks in {wall:.3f} s wall; deadline misses '
                         f'{int(self.ledger.misses.sum())}, rejected commands {int(self.rejected.sum())}, '
                         f'lost agents {int((fleet.loss_tick >= 0).sum())}, '
                         f'crashed vehicles {int((fleet.status == CRASHED).sum())}')


def lose(fleet: Fleet, agents: tuple[str, ...], index: int, why: str) -> Event:
    """Vehicle ``index``'s agent is lost (``why``) at the fleet's current tick: the failsafe
    flies it from there; the agent_lost event. The one decision and wording of the simulator
    node and the engine."""
    fleet.declare_lost(index)
    return sim_event(fleet.tick, 'ERROR', 'agent_lost', agents[index],
                     f'{why}; tick {fleet.tick}: failsafe (hold {fleet.config.failsafe.hold_time:g} s '
                     f'at {np.round(fleet.hold[index], 3).tolist()}, then land)')


def crash_events(tick: int, agents: tuple[str, ...], crashes: list[Crash],
                 on_crash: str) -> tuple[list[Event], bool]:
    """The events of the vehicles that crashed in the step to ``tick`` (one vehicle_crashed
    each, and with ``safety.on_crash: abort`` one run_aborted naming them all), and whether
    the run ends there. The one decision and wording of the simulator node and the engine."""
    events = [sim_event(tick, 'ERROR', 'vehicle_crashed', agents[c.index],
                        f'{c.reason} at tick {tick}: stopped where it was') for c in crashes]
    aborted = bool(crashes) and on_crash == ABORT_ON_CRASH
    if aborted:
        events.append(sim_event(tick, 'ERROR', 'run_aborted', '', 'safety.on_crash is abort: '
                                + ', '.join(agents[c.index] for c in crashes) + ' crashed'))
    return events, aborted
