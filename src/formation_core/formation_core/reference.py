"""Centroid references ``x^d(t)`` with analytic derivatives up to the 4th.

Every reference returns, at time t [s], an array ``(5, 3)``: rows are the position
[m] and its 1st..4th time derivatives, columns world (x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_core.errors import Requirements
from formation_core.smooth import DERIVATIVES, blend, smoothstep


def _check_altitude(altitude: float) -> Requirements:
    check = Requirements()
    check(altitude > 0.0, 'altitude', f'must be > 0 (got {altitude:g})')
    return check


@dataclass(frozen=True)
class HoverReference:
    """Constant set-point ``(x, y)`` [m] at ``altitude`` [m]."""

    position: tuple[float, float]
    altitude: float

    def __post_init__(self) -> None:
        _check_altitude(self.altitude).done()

    def sample(self, t: float) -> np.ndarray:
        """Rows (DERIVATIVES, 3) at ``t`` [s]: the fixed point [m], every derivative zero."""
        out = np.zeros((DERIVATIVES, 3))
        out[0] = (self.position[0], self.position[1], self.altitude)
        return out

    def to_mapping(self) -> dict:
        """The scenario-file mapping of this reference (``reference:`` key)."""
        return {'type': 'hover', 'position': list(self.position), 'altitude': self.altitude}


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

    def __post_init__(self) -> None:
        check = _check_altitude(self.altitude)
        check(self.radius > 0.0, 'radius', f'must be > 0 (got {self.radius:g})')
        check.done()

    def sample(self, t: float) -> np.ndarray:
        """Position [m] and its derivatives [m/s^k] at ``t`` [s], rows (DERIVATIVES, 3), on the circle."""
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

    def to_mapping(self) -> dict:
        """The scenario-file mapping of this reference (``reference:`` key)."""
        return {'type': 'circle', 'center': list(self.center), 'radius': self.radius,
                'speed': self.speed, 'altitude': self.altitude, 'phase': self.phase}


@dataclass(frozen=True)
class WaypointReference:
    """Rest-to-rest polynomial segments through ``points (K, 3)`` [m].

    Segment k goes from ``points[k]`` to ``points[k+1]`` in ``durations[k]`` [s] along the
    straight line with the degree-9 profile whose first four derivatives vanish at
    both ends, so the path is C⁴ everywhere; after the last point it holds.
    """

    points: tuple[tuple[float, float, float], ...]
    durations: tuple[float, ...]

    def __post_init__(self) -> None:
        check = Requirements()
        check(len(self.points) >= 2, 'points',
              f'must be at least 2 [x, y, z] points (got {len(self.points)})')
        check(len(self.durations) == len(self.points) - 1, 'durations',
              f'must be {len(self.points) - 1} segment durations (got {len(self.durations)})')
        for i, point in enumerate(self.points):
            check(point[2] > 0.0, f'points[{i}][2]', f'altitude must be > 0 (got {point[2]:g})')
        for i, duration in enumerate(self.durations):
            check(duration > 0.0, f'durations[{i}]', f'must be > 0 (got {duration:g})')
        check.done()

    def sample(self, t: float) -> np.ndarray:
        """Position [m] and its derivatives [m/s^k] at ``t`` [s], rows (DERIVATIVES, 3), along the smooth
        legs between the points."""
        out = np.zeros((DERIVATIVES, 3))
        pts = np.asarray(self.points, dtype=float)
        start = 0.0
        for k, length in enumerate(self.durations):
            if t < start + length:
                tau = max(0.0, (t - start) / length)
                delta = pts[k + 1] - pts[k]
                profile = smoothstep(tau)
                for order in range(DERIVATIVES):
                    out[order] = delta * profile[order] / length ** order
                out[0] += pts[k]
                return out
            start += length
        out[0] = pts[-1]
        return out

    def to_mapping(self) -> dict:
        """The scenario-file mapping of this reference (``reference:`` key)."""
        return {'type': 'waypoints', 'points': [list(p) for p in self.points],
                'durations': list(self.durations)}


@dataclass(frozen=True)
class LissajousReference:
    """``center + (A_x sin(ω_x t + φ_x), A_y sin(ω_y t + φ_y))`` at ``altitude`` [m].

    ``amplitude`` [m], ``frequency`` ω [rad/s] and ``phase`` φ [rad] per axis; a
    figure-eight is ``frequency = (ω, 2ω)``.
    """

    center: tuple[float, float]
    amplitude: tuple[float, float]
    frequency: tuple[float, float]
    altitude: float
    phase: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        check = _check_altitude(self.altitude)
        for key in ('amplitude', 'frequency'):
            values = getattr(self, key)
            check(min(values) >= 0.0, key, f'must be >= 0 (got {list(values)})')
        check.done()

    def sample(self, t: float) -> np.ndarray:
        """Position [m] and its derivatives [m/s^k] at ``t`` [s], rows (DERIVATIVES, 3), on the Lissajous
        curve."""
        out = np.zeros((DERIVATIVES, 3))
        for axis in range(2):
            rate = self.frequency[axis]
            angle = rate * t + self.phase[axis]
            for order in range(DERIVATIVES):
                # d^k/dt^k sin(rate t) = rate^k sin(rate t + k π/2)
                out[order, axis] = self.amplitude[axis] * rate ** order * np.sin(angle + order * np.pi / 2.0)
        out[0, :2] += self.center
        out[0, 2] = self.altitude
        return out

    def to_mapping(self) -> dict:
        """The scenario-file mapping of this reference (``reference:`` key)."""
        return {'type': 'lissajous', 'center': list(self.center), 'amplitude': list(self.amplitude),
                'frequency': list(self.frequency), 'altitude': self.altitude, 'phase': list(self.phase)}


@dataclass(frozen=True)
class BlendedReference:
    """A switch from ``old`` to ``new`` over ``[start, start + duration]`` [s], C⁴ (smooth.blend)."""

    old: Reference
    new: Reference
    start: float
    duration: float

    def sample(self, t: float) -> np.ndarray:
        """Rows (DERIVATIVES, 3) at ``t`` [s]: the old reference blended into the new one over the blend
        window."""
        if t >= self.start + self.duration:
            return self.new.sample(t)
        return blend(self.old.sample(t), self.new.sample(t), t, self.start, self.duration)


FileReference = HoverReference | CircleReference | WaypointReference | LissajousReference
"""a reference a scenario file describes (``to_mapping`` writes it back)"""
Reference = FileReference | BlendedReference

REFERENCE_TYPES: dict[str, type[FileReference]] = {
    'hover': HoverReference, 'circle': CircleReference, 'waypoints': WaypointReference,
    'lissajous': LissajousReference}
"""``type`` of a reference mapping -> its class (the other keys are the class's fields)"""
