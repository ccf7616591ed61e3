"""One agent's controller: what an agent node computes each tick, with only local data.

It is the engine's vectorised law evaluated for one agent. Its inputs are the agent's
own state and the states of its graph in-neighbours (as a motion-capture broadcast
delivers them); the agent knows its own formation offset and its neighbours' (the
edge-relative shape). Data of any other agent is refused, so locality holds by
construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.control import ControlGains, attitude_state, commands, consensus_variables, disagreement
from formation_core.dynamics import VehicleParams


@dataclass(frozen=True)
class AgentConfig:
    name: str
    neighbours: tuple[str, ...]
    """graph in-neighbours, in edge order"""
    weights: tuple[float, ...]
    offset: tuple[float, float]
    """d_i [m]"""
    neighbour_offsets: tuple[tuple[float, float], ...]
    """d_j of each neighbour [m]"""
    is_leader: bool
    altitude: float
    """z^d [m]"""
    gains: ControlGains
    vehicle: VehicleParams


class AgentController:
    """``command(state, neighbour_states, u_cm)`` once per tick."""

    def __init__(self, config: AgentConfig) -> None:
        k = len(config.neighbours)
        if len(config.weights) != k or len(config.neighbour_offsets) != k:
            raise ValueError(f'{config.name}: {k} neighbours but {len(config.weights)} weights '
                             f'and {len(config.neighbour_offsets)} neighbour offsets')
        self.config = config
        self._offsets = np.vstack([np.asarray(config.offset, dtype=float).reshape(1, 2),
                                   np.asarray(config.neighbour_offsets, dtype=float).reshape(k, 2)])
        self._weights = np.asarray(config.weights, dtype=float)

    def command(self, state: np.ndarray, neighbour_states: dict[str, np.ndarray],
                centroid_input: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """Thrust [N] and body torque (3,) [N·m] from own state (13,) and neighbours' states.

        An in-neighbour missing from ``neighbour_states`` contributes nothing (its edge is
        absent this tick); a state of an agent that is not an in-neighbour is an error.
        """
        strangers = set(neighbour_states) - set(self.config.neighbours)
        if strangers:
            raise ValueError(f'{self.config.name}: data from {", ".join(sorted(strangers))}, '
                             'which are not its neighbours')
        present = [i for i, n in enumerate(self.config.neighbours) if n in neighbour_states]
        rows = np.vstack([state.reshape(1, 13)]
                         + [neighbour_states[self.config.neighbours[i]].reshape(1, 13) for i in present])
        offsets = self._offsets[[0] + [i + 1 for i in present]]
        att = attitude_state(rows)
        shared = consensus_variables(rows, offsets, self.config.gains.lam,
                                     self.config.vehicle.gravity, att)
        senders = np.arange(1, len(present) + 1)
        receivers = np.zeros(len(present), dtype=np.intp)
        w_term, yaw_term = disagreement(shared, shared, senders, receivers,
                                        self._weights[present], len(rows))
        external = np.zeros((len(rows), 2))
        if self.config.is_leader and centroid_input is not None:
            external[0] = centroid_input
        # the law is evaluated for every row (vectorised, as cheap as one); row 0 is ours
        thrust, torque = commands(rows, shared, w_term, yaw_term, external,
                                  np.full(len(rows), self.config.altitude),
                                  self.config.gains, self.config.vehicle, att)
        return float(thrust[0]), torque[0]
