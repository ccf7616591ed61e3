"""Smooth (C⁴) transitions: the degree-9 rest-to-rest profile and blends built on it.

Everything the control laws differentiate (references up to the 4th derivative,
formation offsets up to the 4th) changes through :func:`blend`, so that no command
jumps when a reference or a shape is switched mid-flight.
"""

from __future__ import annotations

from math import comb

import numpy as np

DERIVATIVES = 5
"""Rows of every derivative stack: the value and its 1st..4th time derivatives."""

_SMOOTHSTEP9 = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
"""s(τ) of degree 9: s(0)=0, s(1)=1, derivatives 1..4 zero at both ends."""


def smoothstep(tau: float) -> np.ndarray:
    """``(s, s', s'', s⁽³⁾, s⁽⁴⁾)`` at τ (clamped to [0, 1]), derivatives in τ; (5,)."""
    tau = min(max(tau, 0.0), 1.0)
    out = np.zeros(DERIVATIVES)
    for order in range(DERIVATIVES):
        total = 0.0
        for power, coef in enumerate(_SMOOTHSTEP9):
            if coef and power >= order:
                falling = 1.0
                for i in range(order):
                    falling *= power - i
                total += coef * falling * tau ** (power - order)
        out[order] = total
    return out


RESTORE_RAMP = 2.0
"""[s] a vehicle heard again after a gap (an agent that rejoins) regains its weight, in
its neighbours' laws and in the leader's centroid, over this"""


def ramp_up(elapsed: float, duration: float = RESTORE_RAMP) -> float:
    """Weight ``elapsed`` [s] into a C⁴ rise from 0 to 1 over ``duration`` [s]."""
    return float(smoothstep(elapsed / duration)[0])


class RestoreRamp:
    """Weights of members (an agent's neighbours, the leader's vehicles) that can go
    silent and come back: 1 while a member is heard every tick, rising C⁴ from 0 to 1
    over ``RESTORE_RAMP`` after a gap, so that a member coming back makes no jump."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        """[s] one tick"""
        self._heard: dict[object, int] = {}
        """member -> the last tick it was heard"""
        self._back: dict[object, int] = {}
        """member -> the tick it came back (while its weight ramps up)"""

    def weight(self, member: object, tick: int) -> float:
        """``member`` is heard at ``tick`` (ticks in order): its weight now."""
        last = self._heard.get(member)
        if last is not None and last < tick - 1:
            self._back[member] = tick
        self._heard[member] = tick
        since = self._back.get(member)
        if since is None:
            return 1.0
        elapsed = (tick - since) * self.dt
        if elapsed >= RESTORE_RAMP:
            del self._back[member]
            return 1.0
        return ramp_up(elapsed)


def blend(old: np.ndarray, new: np.ndarray, t: float, start: float, duration: float) -> np.ndarray:
    """Derivative stack of ``old + s((t - start)/duration) (new - old)``.

    ``old``, ``new``: stacks ``(5, ...)`` of two signals at time t (value and 1st..4th
    derivatives); returns ``old`` before ``start``, ``new`` from ``start + duration`` on,
    and in between the product-rule derivatives, so the result is C⁴ when both are.
    """
    if t <= start:
        return old
    if t >= start + duration:
        return new
    s = smoothstep((t - start) / duration)
    delta = new - old
    out = old.copy()
    for n in range(DERIVATIVES):
        for k in range(n + 1):
            if s[k]:
                out[n] = out[n] + comb(n, k) * s[k] / duration ** k * delta[n - k]
    return out


def chain(stack: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """``(d/dt + λ)³ x`` and its time derivative from the derivative stack of x (5, ...)."""
    value = stack[3] + 3.0 * lam * stack[2] + 3.0 * lam ** 2 * stack[1] + lam ** 3 * stack[0]
    rate = stack[4] + 3.0 * lam * stack[3] + 3.0 * lam ** 2 * stack[2] + lam ** 3 * stack[1]
    return value, rate
