"""One agent's controller: what an agent node computes each tick, with only local data.

It is the engine's vectorised law evaluated for one agent. Its inputs are the agent's
own state and the states of its graph in-neighbours (as a motion-capture broadcast
delivers them); the agent knows its own formation offset and its neighbours' (the
edge-relative shape), and the topology schedule (which neighbours count when). Data of
any other agent is refused, so locality holds by construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from formation_core.control import (AttitudeState, ControlGains, attitude_state, commands,
                                    consensus_variables, disagreement, observe_disturbance)
from formation_core.dynamics import VehicleParams
from formation_core.formation import OffsetSchedule, ShapeChange
from formation_core.graph import phase_index
from formation_core.links import ImpairedNeighbourhood, LinkConfig
from formation_core.smooth import RestoreRamp
from formation_core.tracking import Tracking, consensus_tracking_input, neighbour_rate


@dataclass(frozen=True)
class LeaderInput:
    """What the leader node sends the leader agent for one tick (tracking.py)."""

    u_cm: np.ndarray
    """(2,) the paper modes' centroid term u_CM [m/s⁴]"""
    w_reference: np.ndarray
    """(2,) consensus mode: w^d at the tick it is applied to [m/s³]"""
    w_reference_rate: np.ndarray
    """(2,) consensus mode: ẇ^d [m/s⁴]"""


@dataclass(frozen=True)
class AgentConfig:
    name: str
    neighbours: tuple[str, ...]
    """graph in-neighbours (in any phase of the topology), in edge order"""
    weights: tuple[float, ...]
    """a_ij of each neighbour from t = 0 (0: no edge then)"""
    offset: tuple[float, float]
    """d_i [m]"""
    neighbour_offsets: tuple[tuple[float, float], ...]
    """d_j of each neighbour [m]"""
    is_leader: bool
    altitude: float
    """z^d [m]"""
    gains: ControlGains
    vehicle: VehicleParams
    tracking: Tracking = Tracking()
    control_dt: float = 0.01
    """control period T [s] (consensus mode: neighbour rates over one tick)"""
    switches: tuple[tuple[float, tuple[float, ...]], ...] = field(default=())
    """topology switches: (start time [s], weight of each neighbour from then on)"""
    links: tuple[LinkConfig, ...] = field(default=())
    """impairment of each neighbour's link (empty: none; formation_core.links)"""
    seed: int = 0
    """the scenario seed (the links' random draws)"""


def agent_config(scenario, agent: str) -> AgentConfig:
    """The configuration of ``agent`` in a :class:`~formation_core.scenario.Scenario`."""
    topology = scenario.phases
    neighbours = topology.in_neighbours(agent)
    table = topology.weights(agent)
    return AgentConfig(
        name=agent, neighbours=neighbours, weights=table[0],
        offset=tuple(float(v) for v in scenario.offsets[scenario.index(agent)]),
        neighbour_offsets=tuple(tuple(float(v) for v in scenario.offsets[scenario.index(n)])
                                for n in neighbours),
        is_leader=agent == scenario.leader, altitude=float(scenario.altitude), gains=scenario.gains,
        vehicle=scenario.vehicle, tracking=scenario.tracking, control_dt=scenario.timing.control_dt,
        switches=tuple(zip(topology.starts[1:], table[1:])),
        links=tuple(scenario.links.get((n, agent), LinkConfig()) for n in neighbours)
        if scenario.links else (), seed=scenario.seed)


class AgentController:
    """``command(tick, state, neighbour_states, leader_input)`` once per tick, ticks in order."""

    def __init__(self, config: AgentConfig) -> None:
        k = len(config.neighbours)
        if len(config.weights) != k or len(config.neighbour_offsets) != k:
            raise ValueError(f'{config.name}: {k} neighbours but {len(config.weights)} weights '
                             f'and {len(config.neighbour_offsets)} neighbour offsets')
        for start, weights in config.switches:
            if len(weights) != k:
                raise ValueError(f'{config.name}: the switch at t = {start:g} s gives '
                                 f'{len(weights)} weights for {k} neighbours')
        self.config = config
        self.shape = OffsetSchedule(np.vstack([
            np.asarray(config.offset, dtype=float).reshape(1, 2),
            np.asarray(config.neighbour_offsets, dtype=float).reshape(k, 2)]))
        self._starts = (0.0,) + tuple(s for s, _ in config.switches)
        self._phase_weights = [np.asarray(config.weights, dtype=float)] + [
            np.asarray(w, dtype=float) for _, w in config.switches]
        if config.links and len(config.links) != k:
            raise ValueError(f'{config.name}: {len(config.links)} links for {k} neighbours')
        self.links = ImpairedNeighbourhood(config.name, dict(zip(config.neighbours, config.links)),
                                           config.control_dt, config.seed) \
            if any(link.impaired for link in config.links) else None
        self._previous: dict[str, tuple[int, np.ndarray]] = {}
        """neighbour -> (tick, its w then) of the last tick it was heard"""
        self._own: tuple[int, np.ndarray, np.ndarray] | None = None
        """(tick, own w, own ū) of the last command (the disturbance observer)"""
        self._estimate = np.zeros((1, 2))
        self._restore = RestoreRamp(config.control_dt)
        """each edge's weight factor: ramps back in after its neighbour went silent"""

    def change_shape(self, change: ShapeChange) -> None:
        """Follow a formation change; ``change.offsets`` holds own then neighbour rows."""
        self.shape = self.shape.then(change)

    def active_neighbours(self, tick: int) -> tuple[str, ...]:
        """The neighbours whose data the command of ``tick`` uses (non-zero weight)."""
        weights = self._phase_weights[phase_index(self._starts, tick * self.config.control_dt)]
        return tuple(n for n, w in zip(self.config.neighbours, weights) if w > 0.0)

    def command(self, tick: int, state: np.ndarray, neighbour_states: dict[str, np.ndarray],
                leader_input: LeaderInput | None = None) -> tuple[float, np.ndarray]:
        """Thrust [N] and body torque (3,) [N·m] of ``tick`` from own state (13,) and
        the neighbours' states.

        An active neighbour missing from ``neighbour_states`` contributes nothing (its edge
        is absent this tick); a state of an agent that is not an in-neighbour is an error.
        With impaired links the neighbours' states pass through them first (call once per
        tick, ticks in order: the links hold their samples in flight).
        """
        cfg = self.config
        strangers = set(neighbour_states) - set(cfg.neighbours)
        if strangers:
            raise ValueError(f'{cfg.name}: data from {", ".join(sorted(strangers))}, '
                             'which are not its neighbours')
        if self.links is not None:
            neighbour_states = self.links.view(tick, state, neighbour_states)
        t = tick * cfg.control_dt
        weights = self._phase_weights[phase_index(self._starts, t)]
        present = [i for i, n in enumerate(cfg.neighbours) if n in neighbour_states]
        rows = np.vstack([state.reshape(1, 13)]
                         + [neighbour_states[cfg.neighbours[i]].reshape(1, 13) for i in present])
        offset_chain, offset_rate = self.shape.chain(t, cfg.gains.lam)
        selected = [0] + [i + 1 for i in present]
        offset_chain = offset_chain[selected]
        offset_rate = None if offset_rate is None else offset_rate[selected]
        att = attitude_state(rows, 'light')  # an agent's few rows: never numba (KERNELS)
        shared = consensus_variables(rows, offset_chain, cfg.gains.lam, cfg.vehicle.gravity, att)
        # edges of this phase: the neighbours with a non-zero weight now
        active = [row for row, i in enumerate(present, start=1) if weights[i] > 0.0]
        senders = np.array(active, dtype=np.intp)
        receivers = np.zeros(len(active), dtype=np.intp)
        edge_weights = weights[[present[row - 1] for row in active]] * np.array(
            [self._restore.weight(cfg.neighbours[present[row - 1]], tick) for row in active])
        w_term, yaw_term = disagreement(shared, shared, senders, receivers, edge_weights, len(rows))
        if cfg.tracking.mode == 'consensus':
            rates = np.zeros((len(rows), 2))
            for row in active:
                before = self._previous.get(cfg.neighbours[present[row - 1]])
                w_previous = before[1] if before is not None and before[0] == tick - 1 else None
                rates[row] = neighbour_rate(shared.w[row], w_previous, cfg.control_dt)
            pinned = np.zeros(len(rows))
            w_ref = w_ref_rate = np.zeros(2)
            if cfg.is_leader and leader_input is not None:
                pinned[0] = 1.0
                w_ref, w_ref_rate = leader_input.w_reference, leader_input.w_reference_rate
            u_bar = consensus_tracking_input(shared.w, rates, senders, receivers, edge_weights,
                                             pinned, w_ref, w_ref_rate, cfg.tracking.gamma)
            self._previous = {cfg.neighbours[i]: (tick, shared.w[row])
                              for row, i in enumerate(present, start=1)}
        else:
            u_bar = -w_term
            if cfg.is_leader and leader_input is not None:
                u_bar[0] += leader_input.u_cm
        if cfg.gains.observer_time > 0.0:
            own = self._own if self._own is not None and self._own[0] == tick - 1 else None
            self._estimate = observe_disturbance(
                shared.w[:1], None if own is None else own[1], None if own is None else own[2],
                self._estimate, cfg.control_dt, cfg.gains.observer_time)
            u_bar = u_bar.copy()
            u_bar[:1] = u_bar[:1] - self._estimate
            self._own = (tick, shared.w[:1], u_bar[:1])
        # only our own row (0) is flown
        own_attitude = AttitudeState(*(np.ascontiguousarray(getattr(att, f.name)[:1])
                                       for f in fields(att)))
        thrust, torque = commands(rows[:1], u_bar[:1], None if offset_rate is None else offset_rate[:1],
                                  yaw_term[:1], np.array([cfg.altitude]), cfg.gains, cfg.vehicle,
                                  own_attitude, 'light')
        return float(thrust[0]), torque[0]
