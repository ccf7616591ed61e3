"""What a live view shows of one tick, ROS-free: the vehicles, the formation error, the
centroid error, the commands; decimated to a display rate (formation_tools.live_node)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.formation import formation_error_stats
from formation_core.timing import NS_PER_S


@dataclass(frozen=True)
class Frame:
    """One displayed tick."""

    stamp: int
    """[ns] simulation time"""
    positions: np.ndarray
    """(N, 3) world ENU [m]"""
    formation_error: float | None
    """[m] max over pairs of flying vehicles (None: fewer than two fly)"""
    centroid_error: float | None
    """[m] horizontal centroid of the flying vehicles to the reference (None: no reference)"""
    thrust: dict[str, float]
    """[N] each agent's latest command"""

    def plain(self, agents: tuple[str, ...]) -> dict:
        """As JSON: the live view's ``/live/metrics`` message."""
        return {'time': self.stamp / NS_PER_S, 'stamp_ns': self.stamp,
                'formation_error': self.formation_error, 'centroid_error': self.centroid_error,
                'positions': {a: [float(v) for v in self.positions[i]] for i, a in enumerate(agents)},
                'thrust': self.thrust}


class Decimator:
    """Keeps one tick per display period: the first at or after each multiple of it."""

    def __init__(self, rate: float) -> None:
        self.period_ns = int(round(NS_PER_S / rate))
        self.next_ns = 0

    def due(self, stamp: int) -> bool:
        """Whether the tick stamped ``stamp`` [ns] is shown: the first at or after each display period."""
        if stamp < self.next_ns:
            return False
        self.next_ns = (stamp // self.period_ns + 1) * self.period_ns
        return True


def frame(stamp: int, positions: np.ndarray, flying: np.ndarray, offsets: np.ndarray,
          reference: np.ndarray | None, thrust: dict[str, float]) -> Frame:
    """A Frame of the true positions ``(N, 3)`` [m]; ``flying (N,)`` bool; ``offsets (N, 2)``;
    ``reference`` the horizontal set-point ``(2,)`` or None."""
    keep = np.nonzero(flying)[0]
    error = None
    if len(keep) >= 2:
        error = float(formation_error_stats(positions[None, keep], offsets[keep])[0][0])
    centroid = None
    if reference is not None and len(keep):
        centroid = float(np.linalg.norm(positions[keep, :2].mean(axis=0) - reference[:2]))
    return Frame(stamp, positions.copy(), error, centroid, dict(thrust))
