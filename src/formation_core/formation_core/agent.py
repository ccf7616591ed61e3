"""One agent's controller: what an agent node computes each tick, with only local data.

It is the engine's vectorised law evaluated for a single agent; its inputs are the
agent's own state and the consensus variables its graph in-neighbours sent. Data of
any other agent is refused, so locality holds by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.control import (ConsensusVariables, ControlGains, attitude_state, commands,
                                    consensus_variables, disagreement)
from formation_core.dynamics import VehicleParams


@dataclass(frozen=True)
class NeighbourDatum:
    """Consensus variables received from one neighbour: w (2,) [m/s³], yaw [rad], yaw rate [rad/s]."""

    w: tuple[float, float]
    yaw: float
    yaw_rate: float


@dataclass(frozen=True)
class AgentConfig:
    name: str
    neighbours: tuple[str, ...]
    weights: tuple[float, ...]
    offset: tuple[float, float]
    """d_i [m]"""
    is_leader: bool
    altitude: float
    """z^d [m]"""
    gains: ControlGains
    vehicle: VehicleParams


class AgentController:
    """``shared(state)`` then ``command(state, shared, neighbours, u_cm)`` once per tick."""

    def __init__(self, config: AgentConfig) -> None:
        if len(config.neighbours) != len(config.weights):
            raise ValueError(f'{config.name}: {len(config.neighbours)} neighbours but '
                             f'{len(config.weights)} weights')
        self.config = config
        self._offset = np.asarray(config.offset, dtype=float).reshape(1, 2)
        self._altitude = np.array([config.altitude])

    def shared(self, state: np.ndarray) -> ConsensusVariables:
        """This tick's consensus variables (N = 1) of own state ``(13,)``."""
        return consensus_variables(state.reshape(1, 13), self._offset, self.config.gains.lam,
                                   self.config.vehicle.gravity)

    def command(self, state: np.ndarray, shared: ConsensusVariables,
                neighbours: dict[str, NeighbourDatum],
                centroid_input: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """Thrust [N] and body torque (3,) [N·m].

        ``neighbours`` holds the data available this tick, by sender; an in-neighbour
        missing from it contributes nothing (its edge is absent this tick); a sender that
        is not an in-neighbour is an error.
        """
        strangers = set(neighbours) - set(self.config.neighbours)
        if strangers:
            raise ValueError(f'{self.config.name}: data from {", ".join(sorted(strangers))}, '
                             'which are not its neighbours')
        present = [(n, w) for n, w in zip(self.config.neighbours, self.config.weights)
                   if n in neighbours]
        states = state.reshape(1, 13)
        if present:
            data = [neighbours[n] for n, _ in present]
            # index 0 is this agent, 1..k its neighbours
            table = ConsensusVariables(
                w=np.vstack([shared.w, np.array([d.w for d in data])]),
                yaw=np.concatenate([shared.yaw, [d.yaw for d in data]]),
                yaw_rate=np.concatenate([shared.yaw_rate, [d.yaw_rate for d in data]]))
            senders = np.arange(1, len(data) + 1)
            receivers = np.zeros(len(data), dtype=np.intp)
            weights = np.array([w for _, w in present])
            w_term, yaw_term = disagreement(shared, table, senders, receivers, weights, 1)
        else:
            w_term, yaw_term = np.zeros((1, 2)), np.zeros(1)
        external = np.zeros((1, 2))
        if self.config.is_leader and centroid_input is not None:
            external[0] = centroid_input
        thrust, torque = commands(states, shared, w_term, yaw_term, external, self._altitude,
                                  self.config.gains, self.config.vehicle, attitude_state(states))
        return float(thrust[0]), torque[0]
