"""Gains changed in flight: what changes, from which tick, for whom.

A lockstep flight changes gains only at a start time announced ahead (the leader node's
``~/set_gains``, published on ``/formation/gains``), so every agent, the leader node and
the in-process engine apply the same change at the same tick and a tuned flight still
equals ``Engine(..., gain_changes=...)``. A free-running flight also takes ``ros2 param
set`` at the next tick (nothing there is deterministic to keep).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

from formation_core.control import ControlGains

AGENT_GAINS = ('altitude_a1', 'altitude_a2', 'yaw_damping')
"""the ControlGains fields an agent's own loops use"""
LEADER_GAINS = ('centroid_k', 'centroid_saturation')
"""the ControlGains fields of the leader node's centroid term (77)"""
LOCKSTEP_TUNING = ('a lockstep run is deterministic and equals formation simulate: change gains '
                   'from a start time through the leader node (ros2 service call /leader/set_gains '
                   'formation_interfaces/srv/SetGains "{gains: \'{altitude: {a1: 0.3}}\', start: 12.0}"), '
                   'or tune a free-running flight (formation fly --realtime)')
"""why ``ros2 param set`` of a gain is refused in lockstep"""


@dataclass(frozen=True)
class GainChange:
    """New values of some gains (ControlGains field -> value), from ``start`` [s] on."""

    start: float
    values: tuple[tuple[str, float], ...]

    @classmethod
    def of(cls, start: float, names: Iterable[str], values: Iterable[float]) -> GainChange:
        """The change announced as ``start`` [s] and parallel ``names``/``values`` (the
        GainsChange message's layout)."""
        return cls(float(start), tuple(zip(names, (float(v) for v in values), strict=True)))

    def first_tick(self, control_dt: float) -> int:
        """The first tick at or after ``start`` (1 ns of slack for round-off)."""
        return max(0, math.ceil(self.start / control_dt - 1e-9 / control_dt))

    def applied(self, gains: ControlGains, fields: Iterable[str]) -> ControlGains:
        """``gains`` with the values of ``fields`` this change names (the rest kept)."""
        mine = {k: v for k, v in self.values if k in set(fields)}
        return replace(gains, **mine) if mine else gains

    def centroid(self, k: float, saturation: float) -> tuple[float, float]:
        """The leader node's (k [1/s], saturation [m/s³]) after this change."""
        values = dict(self.values)
        return values.get('centroid_k', k), values.get('centroid_saturation', saturation)

    def describe(self) -> str:
        """``gains.altitude_a1 = 0.3, ...`` (ControlGains field names)."""
        return ', '.join(f'gains.{k} = {v:g}' for k, v in self.values)


class GainSchedule:
    """Changes not applied yet, in start order; :meth:`due` hands out those a tick reaches."""

    def __init__(self, control_dt: float) -> None:
        self.control_dt = control_dt
        self.pending: list[GainChange] = []

    def add(self, change: GainChange) -> None:
        """Schedule ``change`` (changes starting together apply in the order added)."""
        self.pending.append(change)
        self.pending.sort(key=lambda c: c.first_tick(self.control_dt))

    def due(self, tick: int) -> list[GainChange]:
        """The changes whose first tick is ``tick`` or earlier, removed from the schedule."""
        out = [c for c in self.pending if c.first_tick(self.control_dt) <= tick]
        self.pending = self.pending[len(out):]
        return out
