"""Centroid references ``x^d(t)`` with analytic derivatives up to the 4th.

Every reference returns, at time t [s], an array ``(5, 3)``: rows are the position
[m] and its 1st..4th time derivatives, columns world (x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np

DERIVATIVES = 5


@dataclass(frozen=True)
class HoverReference:
    """Constant set-point ``(x, y)`` [m] at ``altitude`` [m]."""

    position: tuple[float, float]
    altitude: float

    def sample(self, t: float) -> np.ndarray:
        out = np.zeros((DERIVATIVES, 3))
        out[0] = (self.position[0], self.position[1], self.altitude)
        return out


@dataclass(frozen=True)
class CircleReference:
    """Circle of ``radius`` [m] about ``center`` [m] at tangential ``speed`` [m/s].

    Counter-clockwise for positive speed; starts at angle ``phase`` [rad] at t = 0.
    """

    center: tuple[float, float]
    radius: float
    speed: float
    altitude: float
    phase: float = 0.0

    def sample(self, t: float) -> np.ndarray:
        rate = self.speed / self.radius
        angle = self.phase + rate * t
        out = np.zeros((DERIVATIVES, 3))
        for order in range(DERIVATIVES):
            # d^k/dt^k (cos, sin)(rate t) = rate^k (cos, sin)(rate t + k π/2)
            shifted = angle + order * np.pi / 2.0
            out[order, 0] = self.radius * rate ** order * np.cos(shifted)
            out[order, 1] = self.radius * rate ** order * np.sin(shifted)
        out[0, :2] += self.center
        out[0, 2] = self.altitude
        return out


_SMOOTHSTEP9 = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
"""Coefficients of the degree-9 polynomial s(τ), s(0)=0, s(1)=1, derivatives 1..4 zero at both ends."""


@dataclass(frozen=True)
class WaypointReference:
    """Rest-to-rest polynomial segments through ``points (K, 3)`` [m].

    Segment k goes from ``points[k]`` to ``points[k+1]`` in ``durations[k]`` [s] along the
    straight line with the degree-9 profile whose first four derivatives vanish at
    both ends, so the path is C⁴ everywhere; after the last point it holds.
    """

    points: tuple[tuple[float, float, float], ...]
    durations: tuple[float, ...]

    def sample(self, t: float) -> np.ndarray:
        out = np.zeros((DERIVATIVES, 3))
        pts = np.asarray(self.points, dtype=float)
        start = 0.0
        for k, length in enumerate(self.durations):
            if t < start + length:
                tau = max(0.0, (t - start) / length)
                delta = pts[k + 1] - pts[k]
                for order in range(DERIVATIVES):
                    out[order] = delta * _poly_derivative(tau, order) / length ** order
                out[0] += pts[k]
                return out
            start += length
        out[0] = pts[-1]
        return out


def _poly_derivative(tau: float, order: int) -> float:
    """``d^order s / dτ^order`` of the degree-9 smoothstep at τ."""
    total = 0.0
    for power, coef in enumerate(_SMOOTHSTEP9):
        if coef and power >= order:
            falling = 1.0
            for i in range(order):
                falling *= power - i
            total += coef * falling * tau ** (power - order)
    return total


Reference = HoverReference | CircleReference | WaypointReference


def consensus_reference(reference: np.ndarray, lam: float) -> np.ndarray:
    """``w^d = λ³ x^d`` (paper, Section IV-C) per horizontal axis, (2,) [m/s³]."""
    return lam ** 3 * reference[0, :2]
