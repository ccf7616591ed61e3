"""A run as aligned arrays (:class:`RunData`, made by
:func:`formation_tools.analysis.load_run`) and the series both the metrics and the
figures read from it: the formation error, the flying centroid, the crashes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation_core.fleet import Status
from formation_core.formation import formation_error_stats
from formation_core.scenario import Scenario
from formation_log.reader import LogSummary


@dataclass(frozen=True)
class RunData:
    """A run's aligned arrays: times (T,) [s], positions (T, N, 3) [m], ..."""

    scenario: Scenario
    summary: LogSummary
    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    thrust: np.ndarray | None
    """(T, N) [N] commands at the same ticks, None if not logged"""
    torque: np.ndarray | None
    reference: np.ndarray | None
    """(T, 3) [m] centroid reference x^d at the same ticks, None if not logged"""
    consensus_w: np.ndarray
    """(T, N, 2) [m/s³] w_i = (d/dt + λ)³ (p_i - d_i), from the odometry"""
    offsets: np.ndarray
    """(T, N, 2) [m] the desired shape d_i(t) (the scenario's, then any logged shape change)"""
    status: np.ndarray
    """(T, N) fleet.Status of each vehicle (the simulator's ground truth)"""
    flying: np.ndarray
    """(T, N) bool: the vehicle flies the formation (not while its agent is lost, never
    again once it crashed)"""
    losses: dict[str, float]
    """agent -> simulation time at which its vehicle first flew the failsafe [s]"""
    crashes: dict[str, float]
    """agent -> simulation time at which its vehicle crashed [s]"""
    stamps: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    """topic -> header stamps (T_topic,) [ns] of each vehicle's odometry and command and of
    the reference, as logged (what :func:`completeness` checks)"""
    rotor_speeds: np.ndarray | None = field(default=None, repr=False)
    """(T, N, 4) [rad/s] each vehicle's rotor speeds at the ground truth's stamps (NaN where
    none was logged); None for a model without rotors"""
    messages: dict[str, list] = field(default_factory=dict, repr=False)
    """topic -> (log time [ns], message) of /formation/events, /formation/shape and
    /formation/health, decoded"""


def formation_error_series(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    """Max and RMS over pairs of the formation error (T,) [m]; vehicles in failsafe (agent
    lost) have left the formation, so only pairs of flying vehicles count (NaN where no
    pair flies)."""
    return formation_error_stats(run.positions, run.offsets, run.flying)


def crashed_by(run: RunData) -> np.ndarray:
    """(T,) bool: some vehicle has crashed by then (the formation can no longer settle)."""
    first = min(run.crashes.values(), default=np.inf)
    return run.times >= first - 1e-9


def flying_centroid(run: RunData) -> np.ndarray:
    """Horizontal centroid (T, 2) [m] of the vehicles flying the formation (NaN where none
    flies: an empty formation has no centroid)."""
    count = run.flying.sum(axis=1, keepdims=True)
    weights = run.flying / np.maximum(count, 1)
    centroid = np.einsum('tn,tnk->tk', weights, run.positions[..., :2])
    centroid[count[:, 0] == 0] = np.nan
    return centroid


def crash_ticks(run: RunData) -> np.ndarray:
    """(T, N) bool: the sample at which each vehicle crashed (its last state in flight,
    the one that left the envelope)."""
    crashed = run.status == Status.CRASHED
    first = crashed.copy()
    first[1:] &= ~crashed[:-1]
    return first
