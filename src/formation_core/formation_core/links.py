"""Impaired inter-agent links: delay, jitter, drops and a range limit, per edge, seeded.

A scenario's ``links`` section makes the samples crossing an edge behave as if they had
crossed a lossy, late radio link, on top of the real transport: the sample of tick m
sent along edge j -> i, which an ideal link makes usable from tick m + 1 (the timing
model's one-period delay), becomes usable at tick ``m + 1 + round((delay + jitter · u_m) / T)``
(``u_m`` uniform in [0, 1)), or never, with probability ``drop``; the receiver uses
the newest sample that has arrived (samples may overtake each other under jitter) and
holds it until a newer one comes. With a ``range``, the edge exists only while the
receiver and the sample's sender are within that distance (the controller checks it).
Every edge draws from its own ``numpy.random.Generator`` seeded by (scenario seed,
sender, receiver), one draw per sent sample in tick order, so a lockstep run, its
repetition and the in-process engine see the same arrivals. An agent's own state is
never impaired.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from formation_core.errors import Requirements

T = TypeVar('T')


@dataclass(frozen=True)
class LinkConfig:
    """Impairment of one directed edge."""

    delay: float = 0.0
    """[s] latency of every sample"""
    jitter: float = 0.0
    """[s] extra latency, uniform in [0, jitter)"""
    drop: float = 0.0
    """probability that a sample never arrives, in [0, 1)"""
    range: float | None = None
    """[m] the edge exists only within this horizontal distance; None: any distance"""

    def __post_init__(self) -> None:
        check = Requirements()
        check(self.delay >= 0.0, 'delay', f'must be >= 0 (got {self.delay:g})')
        check(self.jitter >= 0.0, 'jitter', f'must be >= 0 (got {self.jitter:g})')
        check(0.0 <= self.drop < 1.0, 'drop', f'must be in [0, 1) (got {self.drop:g})')
        check(self.range is None or self.range > 0.0, 'range',
              f'must be > 0 or null (got {self.range})')
        check.done()

    @property
    def impaired(self) -> bool:
        """Whether the links do anything but deliver every sample at once (delay, jitter, drops or range)."""
        return self.delays_samples or self.range is not None

    @property
    def delays_samples(self) -> bool:
        """Whether samples are held back or lost (a channel is needed)."""
        return self.delay > 0.0 or self.jitter > 0.0 or self.drop > 0.0


def edge_seed(seed: int, sender: str, receiver: str) -> list[int]:
    """Seed sequence of the edge sender -> receiver: the scenario seed and the names'
    CRC-32 (stable across processes, unlike ``hash``)."""
    return [seed, zlib.crc32(sender.encode()), zlib.crc32(receiver.encode())]


class Channel(Generic[T]):
    """One directed edge's link: ``send`` every sample, ``receive`` the newest arrived."""

    def __init__(self, config: LinkConfig, control_dt: float, seed: list[int]) -> None:
        self.config = config
        self.dt = control_dt
        self.rng = np.random.default_rng(seed)
        self.in_flight: list[tuple[int, int, T]] = []
        """(arrival tick, sent tick, sample)"""
        self.newest = -1
        """sent tick of the newest sample handed out"""

    def send(self, tick: int, sample: T) -> None:
        """Offer the sample of ``tick`` (every sample once, in tick order)."""
        dropped = self.rng.random() < self.config.drop
        late = self.config.delay + self.config.jitter * self.rng.random()
        if not dropped:
            self.in_flight.append((tick + 1 + int(round(late / self.dt)), tick, sample))

    def receive(self, tick: int) -> T | None:
        """The newest sample usable at ``tick`` that is newer than any handed out before,
        or None."""
        arrived = [f for f in self.in_flight if f[0] <= tick]
        if not arrived:
            return None
        self.in_flight = [f for f in self.in_flight if f[0] > tick]
        newest = max(arrived, key=lambda f: f[1])
        if newest[1] <= self.newest:
            return None
        self.newest = newest[1]
        return newest[2]
