"""``formation check``: what a user should know about a scenario before flying it, in a
summary that stays readable at any size, and the warnings of its sampled closed loop."""

from __future__ import annotations

import math

import numpy as np

from formation_core.graph import SPECTRUM_LIMIT
from formation_core.law import DEFAULT_LAW
from formation_core.sampled import SampledLoop, sampled_loop
from formation_core.scenario import Scenario

LISTED = 12
"""at most this many agents, edges, eigenvalues or offsets are listed one by one"""
SMALL_ANGLE = 0.5
"""[rad] tilt beyond which the laws' small-angle chain no longer describes the vehicle"""


def _listed(items: list[str], total: int | None = None) -> str:
    total = len(items) if total is None else total
    if total <= LISTED:
        return ', '.join(items)
    return ', '.join(items[:LISTED - 2]) + f', ... {items[-1]} ({total - LISTED + 1} not shown)'


def _complex(value: complex) -> str:
    return f'{value.real:.4g}' + (f'{value.imag:+.4g}j' if abs(value.imag) > 1e-12 else '')


def summary(scenario: Scenario, loop: SampledLoop | None) -> list[str]:
    """The lines ``formation check`` prints under the file name (``loop`` None: a law of
    the user's, whose sampled loop the paper law's analysis does not describe)."""
    props = scenario.graph.properties()
    edges = scenario.graph.edges
    lines = [f'agents ({scenario.n_agents}): {_listed(list(scenario.agents))}; '
             f'leader: {scenario.leader or "none"}',
             f'edges ({len(edges)}): ' + _listed(
                 [f'{e.sender}->{e.receiver}' + (f' ({e.weight:g})' if e.weight != 1 else '')
                  for e in edges]),
             f'strongly connected: {"yes" if props.strongly_connected else "no"}; '
             f'spanning tree: {"yes" if props.has_spanning_tree else "no"}; '
             f'balanced: {"yes" if props.balanced else "no"}']
    if props.eigenvalues:
        eig = np.array(props.eigenvalues)
        if len(eig) <= LISTED:
            lines.append('Laplacian eigenvalues: ' + ', '.join(_complex(e) for e in eig))
        else:
            lines.append(f'Laplacian eigenvalues ({len(eig)}): real parts {eig.real.min():.4g} .. '
                         f'{eig.real.max():.4g}, largest |imaginary part| {np.abs(eig.imag).max():.4g}')
        lines.append(f'algebraic connectivity: {props.algebraic_connectivity:.4g}')
    else:
        lines.append(f'Laplacian spectrum: not computed above {SPECTRUM_LIMIT} agents (dense, O(N³)); '
                     'the sampled loop below uses its Gershgorin circles')
    lines.append('formation offsets [m]: ' + _listed(
        [f'{a} ({d[0]:+.3f}, {d[1]:+.3f})' for a, d in zip(scenario.agents, scenario.offsets, strict=True)]))
    if scenario.phases.switching:
        lines.append(f'graph schedule: {len(scenario.phases.graphs)} phases from '
                     + ', '.join(f'{s:g} s' for s in scenario.phases.starts))
    t = scenario.timing
    lines.append(f'timing: {t.duration:g} s, control {t.control_rate:g} Hz, physics {t.physics_rate:g} Hz')
    if loop is None:
        given = ', '.join(f'{name} {value:g}' for name, value in scenario.law_params)
        lines.append(f'law: {scenario.law}' + (f' ({given})' if given else ''))
        lines.append("sampled closed loop and initial transient: the paper law's analysis, not this "
                     "law's (check the law against its own theory: docs/laws.md)")
        return lines
    lag = f', motor lag {loop.motor_lag * 1e3:g} ms in the loop' if loop.motor_lag else ''
    lines.append(f'sampled at {t.control_rate:g} Hz{lag}: largest |z| {loop.radius:.4f} '
                 f'({"stable" if loop.radius < 1 else "diverges"}; horizontal {loop.horizontal:.4f}, '
                 f'altitude {loop.altitude:.4f}, yaw {loop.yaw:.4f})')
    if math.isinf(loop.peak_tilt):
        lines.append('initial transient (linear, sampled): unbounded (the loop diverges)')
    else:
        lines.append(f'initial transient (linear, sampled): tilt up to {math.degrees(loop.peak_tilt):.1f}°, '
                     f'torque up to {loop.peak_torque_ratio:.3g} x the limit')
    return lines


def warnings(scenario: Scenario, loop: SampledLoop | None) -> list[str]:
    """What makes the scenario unflyable or doubtful at its control rate (None: a law of
    the user's, for which the paper law's sampled loop says nothing)."""
    out: list[str] = []
    if loop is None:
        return out
    rate = scenario.timing.control_rate
    if loop.horizontal >= 1:
        lag = f' with the rotors\' {loop.motor_lag:g} s lag' if loop.motor_lag else ''
        out.append(f'gains.lambda: {scenario.gains.lam:g} cannot be flown at {rate:g} Hz{lag}: the sampled '
                   f'horizontal loop diverges (|z| = {loop.horizontal:.3f} at Laplacian eigenvalue '
                   f'{_complex(loop.worst_eigenvalue)}) and only the torque limit holds the vehicles; '
                   + ('lower lambda or use faster motors (vehicle.tau_m)' if loop.motor_lag else
                      'raise timing.control_rate or lower lambda'))
    if loop.altitude >= 1:
        out.append(f'gains.altitude: a1, a2 cannot be flown at {rate:g} Hz (|z| = {loop.altitude:.3f})')
    if loop.yaw >= 1:
        out.append(f'gains.yaw_damping: the sampled yaw consensus diverges at {rate:g} Hz '
                   f'(|z| = {loop.yaw:.3f})')
    limit = scenario.safety.max_tilt
    if loop.horizontal < 1 and (loop.peak_tilt > limit or loop.peak_torque_ratio > 1):
        out.append(f'gains.lambda: from the initial states the loop asks for '
                   f'{math.degrees(loop.peak_tilt):.0f}° of tilt (safety.max_tilt '
                   f'{math.degrees(limit):.0f}°) and {loop.peak_torque_ratio:.3g} x the torque limit: '
                   'expect crashes; lower lambda or start closer to the formation')
    elif loop.horizontal < 1 and loop.peak_tilt > SMALL_ANGLE:
        out.append(f'gains.lambda: the initial transient tilts up to {math.degrees(loop.peak_tilt):.0f}°, '
                   'beyond the small-angle model the laws are designed on')
    for agent, why in loop.rotor_cuts.items():
        out.append(f'initial.{agent}: the rotors will saturate at the start: {why}; the mixer keeps '
                   'roll and pitch and cuts the thrust (docs/vehicle.md)')
    return out


def paper_loop(scenario: Scenario) -> SampledLoop | None:
    """The sampled closed loop of a scenario flown by the paper's law (None for another law)."""
    return sampled_loop(scenario) if scenario.law == DEFAULT_LAW else None


def check(scenario: Scenario) -> tuple[list[str], list[str]]:
    """(summary lines, warnings) of a valid scenario."""
    loop = paper_loop(scenario)
    return summary(scenario, loop), warnings(scenario, loop)


def refusal(scenario: Scenario) -> tuple[str | None, list[str]]:
    """What ``fly`` and ``simulate`` say before running: (why they refuse, or None, and the
    warnings). They refuse a sampled closed loop that diverges at the control rate (the run
    would only show the torque limit or the envelope catching it) unless told ``--force``."""
    loop = paper_loop(scenario)
    found = warnings(scenario, loop)
    if loop is None or loop.radius < 1:
        return None, found
    return (f'the sampled closed loop diverges at {scenario.timing.control_rate:g} Hz '
            f'(largest |z| {loop.radius:.3f}); give --force to run it anyway'), found
