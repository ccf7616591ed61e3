"""Impaired inter-agent links: delay, jitter, drops and a range limit, per edge, seeded.

The state broadcast reaches an agent every tick; a scenario's ``links`` section makes the
*neighbour* data an agent uses behave as if it had crossed a lossy, late radio link:
the sample of tick m sent along edge j -> i arrives at tick
``m + round((delay + jitter · u_m) / T)`` (``u_m`` uniform in [0, 1)), or never, with
probability ``drop``; the receiver uses the newest sample that has arrived (samples may
overtake each other under jitter) and holds it until a newer one comes. With a
``range``, the edge exists only while the receiver and the sample's position are within
that distance. Every edge draws from its own ``numpy.random.Generator`` seeded by
(scenario seed, sender, receiver), one draw per sent tick in order, so a lockstep run,
its repetition and the in-process engine see the same arrivals. The agent's own state is
never impaired.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np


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

    @property
    def impaired(self) -> bool:
        return self.delay > 0.0 or self.jitter > 0.0 or self.drop > 0.0 or self.range is not None


def edge_seed(seed: int, sender: str, receiver: str) -> list[int]:
    """Seed sequence of the edge sender -> receiver: the scenario seed and the names'
    CRC-32 (stable across processes, unlike ``hash``)."""
    return [seed, zlib.crc32(sender.encode()), zlib.crc32(receiver.encode())]


class Channel:
    """One directed edge's link: ``send`` every tick's sample, ``receive`` the newest arrived."""

    def __init__(self, config: LinkConfig, control_dt: float, seed: list[int]) -> None:
        self.config = config
        self.dt = control_dt
        self.rng = np.random.default_rng(seed)
        self.in_flight: list[tuple[int, int, np.ndarray]] = []
        """(arrival tick, sent tick, sample)"""
        self.held: tuple[int, np.ndarray] | None = None
        """(sent tick, sample) of the newest sample received"""

    def send(self, tick: int, sample: np.ndarray) -> None:
        """Offer the sample of ``tick`` (called once per tick, ticks in order)."""
        dropped = self.rng.random() < self.config.drop
        late = self.config.delay + self.config.jitter * self.rng.random()
        if not dropped:
            self.in_flight.append((tick + int(round(late / self.dt)), tick, sample))

    def receive(self, tick: int, own_position: np.ndarray) -> np.ndarray | None:
        """The newest sample arrived by ``tick``, None if none yet or out of range."""
        arrived = [f for f in self.in_flight if f[0] <= tick]
        if arrived:
            self.in_flight = [f for f in self.in_flight if f[0] > tick]
            newest = max(arrived, key=lambda f: f[1])
            if self.held is None or newest[1] > self.held[0]:
                self.held = (newest[1], newest[2])
        if self.held is None:
            return None
        if self.config.range is not None and np.hypot(
                *(self.held[1][0:2] - own_position[0:2])) > self.config.range:
            return None
        return self.held[1]


class ImpairedNeighbourhood:
    """An agent's view of its neighbours through their links (one Channel per neighbour)."""

    def __init__(self, receiver: str, links: dict[str, LinkConfig], control_dt: float,
                 seed: int) -> None:
        self.channels = {n: Channel(cfg, control_dt, edge_seed(seed, n, receiver))
                         for n, cfg in links.items() if cfg.impaired}

    def view(self, tick: int, own: np.ndarray, neighbours: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Send this tick's neighbour states down their links; return what has arrived."""
        out = {}
        for name, state in neighbours.items():
            channel = self.channels.get(name)
            if channel is None:
                out[name] = state
                continue
            channel.send(tick, state)
            got = channel.receive(tick, own)
            if got is not None:
                out[name] = got
        return out
