"""Lockstep stays deterministic when a node is slow: service requests, refused and accepted,
and nodes whose Python thread stalls for longer than the timeouts cost nobody a tick, and the
flight equals the engine given the same changes, bit for bit.

A peer that keeps a tick waiting counts silent only once DDS lost its liveliness
(formation_core.safety.silent, formation_ros.liveliness); before, a wall-clock timeout
alone decided, and a host busy answering a request (or starting the ``ros2`` CLI that
sends it) could make a live node miss it: the leader agent then flew a tick without the
leader node's input, and the flight left the engine's by micrometres.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import replace

import numpy as np
import pytest
import yaml
from ros_helpers import (
    flying,
    leader_service,
    pids_mentioning,
    reply_start,
    short_scenario,
    stop_python_thread,
)

from formation_core.engine import Engine
from formation_core.reference import BlendedReference
from formation_core.scenario import load_scenario, parse_gain_change, parse_reference
from formation_log.reader import deserialize_all
from formation_tools.analysis import compute_metrics, gain_changes, load_run, shape_schedule

WIDER = '{offsets: {uav1: [0.8, 0.0], uav2: [-0.4, 0.7], uav3: [-0.4, -0.7]}}'
NEW_REFERENCE = '{type: circle, center: [0.0, 0.0], radius: 2.5, speed: 0.4, altitude: 1.0}'
GAINS = '{yaw_damping: 2.0, centroid: {k: 1.2}}'
LEADER_STALL = 1.0
"""[s] twice the leader agent's wait for the leader node (¼ of command_timeout, 2 s)"""
AGENT_STALL = 2.5
"""[s] longer than the simulator's wait for a command (all of command_timeout): a stalled
agent keeps the simulator waiting, and nobody else (no odometry, no tick due)"""
SILENCES = ('edge_dropped', 'member_dropped', 'leader_silent', 'agent_lost')
FREEZE = 2.0
"""[s] a whole-process stop of the leader node: its liveliness (0.5 s lease) lapses, and the
leader agent flies on without it (after ¼ of command_timeout, 0.5 s)"""
GROUP_FREEZE = 5.0
"""[s] a whole-process stop of a group of agents, longer than twice command_timeout (2 s):
the simulator declares both lost, also when one had sent its command of the tick the
freeze caught and is waited for only at the next (then 2 s after the other; fcT)"""


@pytest.mark.flight
@pytest.mark.solo
def test_requests_and_stalled_nodes_cost_no_tick_and_the_flight_equals_the_engine(tmp_path):
    scenario_path = short_scenario(tmp_path, 30.0, 'circle_tracking')
    run_dir = tmp_path / 'fly'
    with flying(scenario_path, run_dir, '--rate', '1.0', '--no-analysis') as flight:
        env = flight.env
        refused = [leader_service(env, 'formation', '{formation: "{offsets: {uav1: [0.0, 0.0]}}", duration: 2.0}'),
                   leader_service(env, 'reference', f'{{reference: "{NEW_REFERENCE.replace("1.0}", "2.0}")}", '
                                           'blend_duration: 4.0}'),
                   leader_service(env, 'gains', '{gains: "{lambda: 2.0}", start: 20.0}')]
        assert all('accepted=False' in r for r in refused), refused
        leader = pids_mentioning(str(run_dir), 'formation_leader')
        agent = pids_mentioning(str(run_dir), 'formation_agent', 'uav2')
        assert len(leader) == 1 and len(agent) == 1, (leader, agent)
        stop_python_thread(leader[0], LEADER_STALL)
        shape = leader_service(env, 'formation', f'{{formation: "{WIDER}", duration: 3.0, start: 12.0}}')
        reference = leader_service(env, 'reference', f'{{reference: "{NEW_REFERENCE}", blend_duration: 4.0, start: 16.0}}')
        gains = leader_service(env, 'gains', f'{{gains: "{GAINS}", start: 20.0}}')
        assert all('accepted=True' in r for r in (shape, reference, gains)), (shape, reference, gains)
        stop_python_thread(agent[0], AGENT_STALL)
        out, err = flight.finish()
    assert flight.process.returncode == 0, out + err

    log = run_dir / 'run.mcap'
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    kinds = [m.kind for m in events]
    assert [k for k in kinds if k in SILENCES] == [], [(m.kind, m.detail) for m in events if m.kind in SILENCES]
    assert kinds.count('formation_refused') == kinds.count('reference_refused') == kinds.count('gains_refused') == 1
    assert kinds.count('formation_changed') == kinds.count('reference_changed') == kinds.count('gains_changed') - 3 == 1

    scenario = load_scenario(scenario_path)
    changes = gain_changes(log)
    assert [dict(c.values) for c in changes] == [parse_gain_change(yaml.safe_load(GAINS))]
    blended = BlendedReference(scenario.reference, parse_reference(yaml.safe_load(NEW_REFERENCE)),
                               reply_start(reference), 4.0)
    engine = Engine(replace(scenario, reference=blended), shape_schedule(log, scenario), gain_changes=changes)
    replayed = np.stack([r.states for r in engine.run()])
    run = load_run(log)
    assert replayed.shape[0] == len(run.times)
    # bit for bit: nothing in the flight depended on when a request came or a node stalled
    assert np.array_equal(replayed[:, :, :3], run.positions), np.abs(replayed[:, :, :3] - run.positions).max()


FROZEN_FLIGHT = 25.0
"""[s] circle_tracking at real time: the freezes in its first 7 s, 13 s to settle again"""


def _fly_freezing(tmp_path, process: tuple[str, ...], freezes: tuple[tuple[float, float], ...],
                  *options: str):
    """Fly circle_tracking FROZEN_FLIGHT s at real time, freezing (SIGSTOP, every thread)
    the one process whose command line mentions all of ``process``, for each (pause,
    seconds) of ``freezes`` in turn: the run's events and the log's path once it ended well."""
    run_dir = tmp_path / 'fly'
    with flying(short_scenario(tmp_path, FROZEN_FLIGHT, 'circle_tracking'), run_dir, '--rate', '1.0',
                '--no-analysis', *options) as flight:
        pids = pids_mentioning(str(run_dir), *process)
        assert len(pids) == 1, pids
        for pause, seconds in freezes:
            time.sleep(pause)  # the stimulus' spacing, not a wait for anything
            os.kill(pids[0], signal.SIGSTOP)
            try:
                time.sleep(seconds)  # the freeze itself
            finally:
                os.kill(pids[0], signal.SIGCONT)
        out, err = flight.finish()
    assert flight.process.returncode == 0, out + err
    log = run_dir / 'run.mcap'
    return [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']], log


def _tracks_at_the_end(log) -> None:
    """Formation and centroid within 1 cm over the last 5 s."""
    metrics = compute_metrics(load_run(log), settle_from=FROZEN_FLIGHT - 5.0)
    assert metrics['centroid_error_max_steady_m'] < 0.01, metrics
    assert metrics['formation_error_max_steady_m'] < 0.01, metrics


@pytest.mark.flight
def test_a_frozen_leader_node_catches_up_and_the_formation_tracks_again(tmp_path):
    """The leader node's process frozen (SIGSTOP, all its threads: a debugger, Ctrl-Z, a
    paused VM) at the start and again mid-flight: its lease lapses, the leader agent flies
    on without its input, and the others with it. Resumed, the node has only the newest
    samples of each member (its subscriptions keep a few), and answers the ticks it missed
    at once: the leader agent hears it again, and the formation tracks the circle to 1 cm
    over the last 5 s. Before, it waited for the evicted samples for good: the formation
    left the circle by 5-7 m, or, frozen at the start, all three vehicles crashed 27 s
    later."""
    events, log = _fly_freezing(tmp_path, ('formation_leader',), ((0.0, FREEZE), (3.0, FREEZE)))
    kinds = [e.kind for e in events]
    heard = [k for k in kinds if k in ('leader_silent', 'leader_heard')]
    # each silence ends with the node heard again; a freeze may fall within the recovery
    # from the one before (once, heard again 6 s after the first, fcS), so one pair or two
    assert heard in (['leader_silent', 'leader_heard'], ['leader_silent', 'leader_heard'] * 2), kinds
    assert not {'agent_lost', 'vehicle_crashed'} & set(kinds), kinds
    _tracks_at_the_end(log)


@pytest.mark.flight
def test_a_frozen_process_of_composed_agents_with_the_leader_agent_rejoins(tmp_path):
    """The process of two composed agents, the leader agent one of them, frozen (SIGSTOP)
    for over twice the command timeout: both are declared lost and, resumed, catch up and
    rejoin. The leader agent waits for the leader node's input of a tick only if its own
    sample of that tick flew the formation: of the ticks it skipped, or flew out of it, the
    leader node (whose only member it is here) has nothing to answer. Before, it waited for
    that input for good and never rejoined."""
    events, log = _fly_freezing(tmp_path, ('formation_agent', 'uav1'), ((1.0, GROUP_FREEZE),),
                                '--agents-per-process', '2')
    for agent in ('uav1', 'uav2'):
        kinds = [e.kind for e in events if e.agent == agent and e.kind in ('agent_lost', 'agent_rejoined')]
        assert kinds == ['agent_lost', 'agent_rejoined'], [(e.kind, e.agent, e.detail) for e in events]
    assert 'vehicle_crashed' not in [e.kind for e in events]
    _tracks_at_the_end(log)
