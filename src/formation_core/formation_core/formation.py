"""Formation shapes: per-agent offsets ``d_i`` or edge-relative offsets (66)-(75).

A shape is a set of horizontal offsets ``d_i`` [m], world frame, with ``Σ d_i = 0`` so
that the centroid of the vehicles is the centroid reference. The formation error of a
pair is ``|(p_i - p_j) - (d_i - d_j)|``.

Edge-relative offsets ``p_a - p_b = r_ab`` (the paper's form) define the shape only if
they agree around every cycle: summed around a closed walk the relative offsets must
vanish. :func:`offsets_from_relative` checks every independent cycle and names the
first one that does not close together with its residual.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from formation_core.smooth import DERIVATIVES, blend, chain

CYCLE_TOLERANCE = 1e-9
"""[m] largest residual accepted around a cycle (round-off of printed decimals)."""


@dataclass(frozen=True)
class RelativeOffset:
    """``p_a - p_b = offset`` [m] (horizontal, world frame)."""

    a: str
    b: str
    offset: tuple[float, float]


class FormationError(ValueError):
    """An inconsistent or incomplete formation; the message names the culprit."""


def centred(offsets: np.ndarray) -> np.ndarray:
    """Offsets ``(N, 2)`` shifted so that their mean is zero."""
    offsets = np.asarray(offsets, dtype=float)
    if len(offsets) == 0:
        return offsets  # no agents (an invalid scenario still being checked): nothing to centre
    return offsets - offsets.mean(axis=0)


def offsets_from_relative(agents: tuple[str, ...], relations: tuple[RelativeOffset, ...],
                          tolerance: float = CYCLE_TOLERANCE) -> np.ndarray:
    """Per-agent offsets ``(N, 2)`` (mean zero) from edge-relative offsets.

    Raises :class:`FormationError` naming the cycle and its residual when the
    relations do not close, or naming the agents the relations do not reach.
    """
    index = {a: i for i, a in enumerate(agents)}
    links: dict[str, list[tuple[str, np.ndarray]]] = {a: [] for a in agents}
    for rel in relations:
        vec = np.asarray(rel.offset, dtype=float)
        links[rel.a].append((rel.b, -vec))   # p_b = p_a - r_ab
        links[rel.b].append((rel.a, vec))    # p_a = p_b + r_ab
    position: dict[str, np.ndarray] = {agents[0]: np.zeros(2)}
    parent: dict[str, str | None] = {agents[0]: None}
    queue = deque([agents[0]])
    while queue:
        here = queue.popleft()
        for there, step in links[here]:
            if there not in position:
                position[there] = position[here] + step
                parent[there] = here
                queue.append(there)
    missing = [a for a in agents if a not in position]
    if missing:
        raise FormationError(
            f'the relative offsets do not connect {", ".join(missing)} to {agents[0]}: '
            'every agent needs a path of relations to fix its place in the shape')
    for rel in relations:
        residual = (position[rel.a] - position[rel.b]) - np.asarray(rel.offset, dtype=float)
        if np.linalg.norm(residual) > tolerance:
            cycle = _cycle_through(rel.a, rel.b, parent)
            raise FormationError(
                f'relative offsets are inconsistent around the cycle {" -> ".join(cycle)}: '
                f'they sum to ({residual[0]:+.6g}, {residual[1]:+.6g}) m instead of 0 '
                f'(check the relation {rel.a} - {rel.b})')
    result = np.array([position[a] for a in agents])
    assert result.shape == (len(index), 2)
    return centred(result)


def _cycle_through(a: str, b: str, parent: dict[str, str | None]) -> list[str]:
    """The closed walk a -> ... -> b -> a made of tree paths and the edge (a, b)."""
    def path_to_root(node: str) -> list[str]:
        path = [node]
        up = parent[node]
        while up is not None:
            path.append(up)
            up = parent[up]
        return path

    up_a, up_b = path_to_root(a), path_to_root(b)
    common = next(n for n in up_a if n in set(up_b))
    walk = up_a[:up_a.index(common) + 1] + list(reversed(up_b[:up_b.index(common)]))
    return walk + [a]


def formation_errors(positions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Pairwise horizontal formation errors ``(T, P)`` [m] for positions ``(T, N, 2|3)``.

    ``offsets``: the shape, ``(N, 2)`` or per sample ``(T, N, 2)`` [m].
    ``P = N (N - 1) / 2`` pairs ``i < j``; entry ``|(p_i - p_j) - (d_i - d_j)|``.
    """
    pos = np.asarray(positions, dtype=float)[..., :2]
    offsets = np.asarray(offsets, dtype=float)
    rel = pos - (offsets[None, :, :] if offsets.ndim == 2 else offsets)
    i, j = np.triu_indices(pos.shape[1], k=1)
    return np.linalg.norm(rel[:, i, :] - rel[:, j, :], axis=-1)


BRUTE_FORCE_AGENTS = 64
"""up to this many vehicles the largest pair error is taken over every pair; beyond, over
the pairs of the convex hull's corners (where the farthest pair always is)"""


def _diameter(points: np.ndarray) -> float:
    """Largest distance [m] between two of ``points (M, 2)``, M >= 2."""
    if len(points) > BRUTE_FORCE_AGENTS:
        from scipy.spatial import ConvexHull, QhullError
        try:
            points = points[ConvexHull(points).vertices]
        except QhullError:  # every point on one line (or one point): the hull is flat
            direction = points[np.argmax(np.linalg.norm(points - points[0], axis=1))] - points[0]
            if not np.any(direction):
                return 0.0
            along = points @ direction
            points = points[[np.argmin(along), np.argmax(along)]]
    i, j = np.triu_indices(len(points), k=1)
    return float(np.linalg.norm(points[i] - points[j], axis=1).max())


def formation_error_stats(positions: np.ndarray, offsets: np.ndarray,
                          flying: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Max and RMS over pairs ``i < j`` of :func:`formation_errors`, ``(T,)`` each [m],
    without forming the ``N (N - 1) / 2`` pairs: with ``e_i = p_i - d_i`` (horizontal),
    ``Σ_{i<j} |e_i - e_j|² = M Σ_i |e_i - ē|²`` over the ``M`` vehicles counted, and the
    largest pair is the diameter of the points ``e_i``. ``flying (T, N)`` bool narrows
    each sample to the vehicles flying (NaN where fewer than two are)."""
    pos = np.asarray(positions, dtype=float)[..., :2]
    offsets = np.asarray(offsets, dtype=float)
    rel = pos - (offsets[None, :, :] if offsets.ndim == 2 else offsets)
    count = len(rel)
    mask = np.ones(rel.shape[:2], dtype=bool) if flying is None else np.asarray(flying, dtype=bool)
    m = mask.sum(axis=1)
    weights = mask / np.maximum(m, 1)[:, None]
    mean = np.einsum('tn,tnk->tk', weights, rel)
    spread = np.where(mask, ((rel - mean[:, None, :]) ** 2).sum(axis=2), 0.0).sum(axis=1)
    rms = np.sqrt(2.0 * spread / np.maximum(m - 1, 1))
    largest = np.full(count, np.nan)
    if rel.shape[1] <= BRUTE_FORCE_AGENTS:
        i, j = np.triu_indices(rel.shape[1], k=1)
        pair = np.linalg.norm(rel[:, i] - rel[:, j], axis=-1)
        largest = np.where(mask[:, i] & mask[:, j], pair, -np.inf).max(axis=1, initial=-np.inf)
    else:
        for t in np.flatnonzero(m >= 2):
            largest[t] = _diameter(rel[t, mask[t]])
    none = m < 2
    return np.where(none, np.nan, largest), np.where(none, np.nan, rms)


@dataclass(frozen=True)
class ShapeChange:
    """A switch to ``offsets (N, 2)`` [m] over ``[start, start + duration]`` [s] (smooth.blend)."""

    start: float
    duration: float
    offsets: np.ndarray


@dataclass(frozen=True, eq=False)
class OffsetSchedule:
    """Formation offsets over time: ``initial (N, 2)`` [m], then each change in turn.

    Changes do not overlap (:meth:`then` refuses it), so at any time at most one
    C⁴ transition is under way and the offsets, with their 1st..4th derivatives, are
    continuous: switching shape mid-flight makes no command jump.
    """

    initial: np.ndarray
    changes: tuple[ShapeChange, ...] = ()
    _held_chains: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def then(self, change: ShapeChange) -> OffsetSchedule:
        """This schedule followed by ``change``; FormationError if it overlaps or mismatches."""
        end = self.changes[-1].start + self.changes[-1].duration if self.changes else -np.inf
        if change.start < end:
            raise FormationError(f'a shape change is under way until t = {end:g} s; '
                                 f'the next can start from then (asked t = {change.start:g} s)')
        if np.shape(change.offsets) != np.shape(self.initial):
            raise FormationError(f'new offsets have shape {np.shape(change.offsets)}, '
                                 f'expected {np.shape(self.initial)}')
        return OffsetSchedule(self.initial, self.changes + (change,))

    def select(self, rows: list[int]) -> OffsetSchedule:
        """The schedule of the agents ``rows`` only (what one agent needs)."""
        return OffsetSchedule(self.initial[rows], tuple(
            ShapeChange(c.start, c.duration, c.offsets[rows]) for c in self.changes))

    def offsets_at(self, t: float) -> np.ndarray:
        """``d_i(t)`` (N, 2) [m]."""
        return self.stack(t)[0]

    def stack(self, t: float) -> np.ndarray:
        """``d_i(t)`` and its 1st..4th derivatives, (5, N, 2)."""
        before = self.initial
        for change in self.changes:
            if t < change.start + change.duration:
                if t <= change.start:
                    break
                return blend(_held(before), _held(change.offsets), t, change.start, change.duration)
            before = change.offsets
        return _held(before)

    def chain(self, t: float, lam: float) -> tuple[np.ndarray, np.ndarray | None]:
        """``(d/dt + λ)³ d_i`` (N, 2) and its rate (None when the shape is not changing).
        Between transitions the shape is constant: that value is computed once."""
        segment = self._segment(t)
        if segment is not None:
            key = (segment, lam)
            held = self._held_chains.get(key)
            if held is None:
                held = self._held_chains[key] = chain(self.stack(t), lam)[0]
            return held, None
        stack = self.stack(t)
        value, rate = chain(stack, lam)
        return value, (rate if stack[1:].any() else None)

    def _segment(self, t: float) -> int | None:
        """The index of the constant shape in force at t (None during a transition)."""
        for i, change in enumerate(self.changes):
            if t <= change.start:
                return i
            if t < change.start + change.duration:
                return None
        return len(self.changes)


def _held(offsets: np.ndarray) -> np.ndarray:
    out = np.zeros((DERIVATIVES,) + np.shape(offsets))
    out[0] = offsets
    return out
