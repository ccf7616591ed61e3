"""Gains changed in flight: checked as the scenario checker checks them, applied from a
common tick by every agent, the leader node and the engine, refused in lockstep without
a start time."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from ros_helpers import (
    flying,
    leader_service,
    reply_start,
    short_scenario,
)

from formation_core.engine import Engine
from formation_core.requests import REPEAT_WINDOW, answering_repeats
from formation_core.scenario import ScenarioError, load_scenario, parse_gain_change
from formation_core.tuning import GainChange, GainSchedule
from formation_log.reader import deserialize_all
from formation_tools.analysis import gain_changes, load_run
from formation_tools.ros2.api import CALL_LIMIT

TUNED = '{altitude: {a1: 0.3, a2: 0.5}, yaw_damping: 2.0, centroid: {k: 1.2, saturation: 0.5}}'
TUNE_AT = 3.0
"""[s] the start asked for: the request lands before it at half real time (else the leader
takes the next start it can and says so; the test uses that)"""


@pytest.mark.parametrize('text, problem', [
    ('{lambda: 2.0}', 'gains.lambda: λ defines the consensus variable'),
    ('{disturbance_observer: 0.5}', 'gains.disturbance_observer: the observer'),
    ('{altitude: {a1: -1}}', 'gains.altitude.a1: must be > 0 (got -1)'),
    ('{centroid: {k: fast}}', "gains.centroid.k: must be a number (got 'fast')"),
    ('{altitude: {a3: 1}}', 'gains.altitude.a3: unknown key'),
    ('{}', 'gains: names no gain to change'),
])
def test_a_gain_change_is_checked_as_the_scenario_checker_checks_gains(text, problem):
    with pytest.raises(ScenarioError, match=problem.replace('(', r'\(').replace(')', r'\)')):
        parse_gain_change(yaml.safe_load(text))
    assert parse_gain_change(yaml.safe_load(TUNED)) == {
        'altitude_a1': 0.3, 'altitude_a2': 0.5, 'yaw_damping': 2.0, 'centroid_k': 1.2,
        'centroid_saturation': 0.5}


def test_the_schedule_hands_out_a_change_at_its_first_tick_and_once():
    schedule = GainSchedule(0.01)
    late, soon = GainChange(0.125, (('yaw_damping', 2.0),)), GainChange(0.1, (('centroid_k', 1.0),))
    schedule.add(late)
    schedule.add(soon)
    assert late.first_tick(0.01) == 13 and soon.first_tick(0.01) == 10
    assert schedule.due(9) == [] and schedule.due(10) == [soon] and schedule.due(12) == []
    assert schedule.due(20) == [late] and schedule.due(30) == []


def test_the_engine_applies_a_change_from_its_first_tick_and_not_before():
    scenario = load_scenario(short_scenario_path())
    change = GainChange(2.0, tuple(parse_gain_change(yaml.safe_load(TUNED)).items()))
    plain = np.stack([r.states for r in Engine(scenario).run(400)])
    tuned = np.stack([r.states for r in Engine(scenario, gain_changes=[change]).run(400)])
    diff = np.abs(plain - tuned).max(axis=(1, 2))
    assert diff[:201].max() == 0.0 and diff[202:].min() > 0.0


def short_scenario_path():
    from conftest import CONFIG
    return CONFIG / 'paper_cyclic.yaml'


def _set_gains(env, gains: str, start: float) -> str:
    return leader_service(env, 'gains', f'{{gains: "{gains}", start: {start}}}')


@pytest.mark.flight
def test_a_lockstep_flight_tuned_through_set_gains_equals_the_engine_given_the_same_change(tmp_path):
    """~/set_gains with a start time is taken by every agent and the leader node at one tick,
    logged, and the flight equals the engine replaying the logged change (and differs from
    the untuned one). (The refusals, which need no run under way, are in the hand-start test
    of test_distributed.py.)"""
    scenario_path = short_scenario(tmp_path, 12.0)
    run_dir = tmp_path / 'fly'
    with flying(scenario_path, run_dir, '--rate', '0.5') as flight:
        env = flight.env
        accepted = _set_gains(env, TUNED, TUNE_AT)
        assert 'accepted=True' in accepted, accepted
        start = reply_start(accepted)
        out, err = flight.finish()
    assert flight.process.returncode == 0, out + err
    scenario = load_scenario(scenario_path)
    assert TUNE_AT <= start < scenario.timing.duration - 1.0

    log = run_dir / 'run.mcap'
    changes = gain_changes(log)
    assert [(c.start, dict(c.values)) for c in changes] == [(start, parse_gain_change(yaml.safe_load(TUNED)))]
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    tick = changes[0].first_tick(scenario.timing.control_dt)
    applied = sorted(m.agent for m in events if m.kind == 'gains_changed' and f'from tick {tick}' in m.detail)
    assert applied == ['uav1', 'uav2', 'uav3'], [(m.agent, m.detail) for m in events]

    run = load_run(log)
    replayed = np.stack([r.states[:, :3] for r in Engine(scenario, gain_changes=changes).run()])
    untuned = np.stack([r.states[:, :3] for r in Engine(scenario).run()])
    replay_error = np.abs(replayed - run.positions).max()
    assert replay_error <= 1e-6
    # the change took effect: without it the engine is farther off by an order of magnitude
    # (whenever the request landed: 1 mm for a start at 3 s, 15 um at 6 s)
    assert np.abs(untuned - run.positions).max() > 10 * max(replay_error, 1e-9)


def test_a_request_sent_again_gets_the_first_answer_and_is_served_once():
    """A client re-sends a request whose answer was lost: within REPEAT_WINDOW of the first,
    an equal request is answered as the first was; another request, or the same one later, is
    served anew."""
    now = [100.0]
    served = []

    def serve(request, response):
        served.append(request)
        return (response, now[0])  # an answer that depends on when it was served

    once = answering_repeats(serve, clock=lambda: now[0])
    first = once('a', 'r')
    now[0] += REPEAT_WINDOW / 2
    assert once('a', 'r') == first and served == ['a']
    assert once('b', 'r') == ('r', now[0]) and served == ['a', 'b']
    now[0] += 1.0
    assert once('a', 'r') == ('r', now[0])  # 'a' is not the last one served any more
    now[0] += REPEAT_WINDOW + 1.0
    assert once('a', 'r') == ('r', now[0]) and served == ['a', 'b', 'a', 'a']


def test_the_repeat_window_outlasts_the_ros2_clis_wait():
    """Every re-send of our ros2 service call comes within CALL_LIMIT of its first request;
    a window shorter than that would serve a late re-send as a new request."""
    assert REPEAT_WINDOW > CALL_LIMIT
