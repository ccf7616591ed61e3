"""A run's verdict: what happened, in one word, its exit code and one line of why.

Every verdict is defined in docs/metrics.md. They are tried in this order and the first
that holds is the run's:

- ``aborted``: the simulator ended the run early (``safety.on_crash: abort``);
- ``interrupted``: the log ends before the scenario's last tick (the run was stopped or
  killed);
- ``overloaded``: free-running, the machine did not keep up: more than
  OVERLOAD_MISS_SHARE of the flying vehicles' ticks missed their command's deadline, or
  the real-time factor held was below OVERLOAD_RATE_SHARE of the one asked (tried before
  crashes and losses: a vehicle whose commands came too late crashes or is lost as a
  consequence, not by the law; the reason names them);
- ``crashed``: a vehicle left the safe envelope;
- ``no_formation``: fewer than two vehicles (of two or more) fly the formation at the end;
- ``degraded``: agents were lost (their vehicles flew the failsafe) at some time;
- ``completed``: the whole duration flown with every agent.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from formation_ros import exit_codes as X

OVERLOAD_MISS_SHARE = 0.5
"""share of the flying vehicles' ticks whose command missed its deadline above which a
free-running run's physics no longer shows the law (a missed command is the previous one
held a tick longer). Measured on this 2-core machine, healthy 3-agent free-running runs of
the paper scenario miss 7-21 % (most while the agents' first samples are discovered)"""
OVERLOAD_RATE_SHARE = 0.75
"""share of the asked real-time factor below which a free-running run did not hold its pace"""
RATE_NOTE_SHARE = 0.95
"""a paced run holding less than this share of its rate says so (lockstep: the result is
unchanged, only slower)"""


class Verdict(enum.StrEnum):
    """The verdicts, in the order they are tried."""

    ABORTED = 'aborted'
    INTERRUPTED = 'interrupted'
    OVERLOADED = 'overloaded'
    CRASHED = 'crashed'
    NO_FORMATION = 'no_formation'
    DEGRADED = 'degraded'
    COMPLETED = 'completed'


EXIT_CODES = {Verdict.ABORTED: X.RUN_ABORTED, Verdict.INTERRUPTED: X.RUN_INTERRUPTED,
              Verdict.CRASHED: X.VEHICLE_CRASHED, Verdict.NO_FORMATION: X.NO_FORMATION,
              Verdict.DEGRADED: X.AGENTS_LOST, Verdict.OVERLOADED: X.OVERLOADED,
              Verdict.COMPLETED: X.OK}
"""the exit code of ``formation analyze`` (and of ``fly`` / ``simulate``) for each verdict"""


@dataclass(frozen=True)
class Outcome:
    """What a log says about how its run went (times [s])."""

    last_tick: int
    planned_ticks: int
    aborted_at: float | None
    crashes: dict[str, float]
    losses: dict[str, float]
    agents: int
    flying_at_end: int
    free_running: bool
    deadline_misses: int | None
    vehicle_ticks: int
    """flying vehicle-ticks: what the deadline misses are a share of"""
    rate_asked: float
    """real-time factor asked for (0: as fast as possible)"""
    rate_held: float | None


def _times(events: dict[str, float]) -> str:
    return ', '.join(f'{a} at {t:.2f} s' for a, t in sorted(events.items(), key=lambda kv: kv[1]))


def _meanwhile(o: Outcome) -> str:
    """What else happened in an overloaded run, for its reason line."""
    parts = ([f'crashed: {_times(o.crashes)}'] if o.crashes else []) + (
        [f'lost: {_times(o.losses)}'] if o.losses else [])
    return f'; meanwhile {"; ".join(parts)}' if parts else ''


def decide(o: Outcome, dt: float) -> tuple[Verdict, str]:
    """The verdict of a run whose control period is ``dt`` [s], and why (one line)."""
    if o.aborted_at is not None:
        return Verdict.ABORTED, (f'the simulator aborted the run at {o.aborted_at:.2f} s '
                                 f'({_times(o.crashes)} crashed)')
    if o.last_tick < o.planned_ticks:
        return Verdict.INTERRUPTED, (f'the log ends at {o.last_tick * dt:.2f} s of '
                                     f'{o.planned_ticks * dt:.2f} s: the run was stopped early')
    if o.free_running:
        share = (o.deadline_misses or 0) / max(o.vehicle_ticks, 1)
        if share > OVERLOAD_MISS_SHARE:
            return Verdict.OVERLOADED, (f'{o.deadline_misses} deadline misses, {share:.0%} of the '
                                        f'vehicle ticks (more than {OVERLOAD_MISS_SHARE:.0%})'
                                        + _meanwhile(o))
        if o.rate_asked > 0 and o.rate_held is not None and o.rate_held < OVERLOAD_RATE_SHARE * o.rate_asked:
            return Verdict.OVERLOADED, (f'real-time factor {o.rate_held:.2f}x held of {o.rate_asked:g}x '
                                        f'asked (less than {OVERLOAD_RATE_SHARE:.0%})' + _meanwhile(o))
    if o.crashes:
        return Verdict.CRASHED, f'vehicles crashed: {_times(o.crashes)}'
    if o.agents >= 2 and o.flying_at_end < 2:
        return Verdict.NO_FORMATION, 'no formation at the end: lost ' + (_times(o.losses) or 'nothing')
    if o.losses:
        return Verdict.DEGRADED, (f'{len(o.losses)} of {o.agents} agents lost (failsafe): '
                                  f'{_times(o.losses)}')
    return Verdict.COMPLETED, 'flew its whole duration with every agent'


def rate_note(o: Outcome) -> str | None:
    """A line for a paced run that did not hold its rate, naming the rate achieved."""
    if o.rate_asked > 0 and o.rate_held is not None and o.rate_held < RATE_NOTE_SHARE * o.rate_asked:
        return f'--rate {o.rate_asked:g} was not held: the run achieved {o.rate_held:.2f}x'
    return None
