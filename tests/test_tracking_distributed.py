"""Consensus tracking flown as the distributed system, with a formation change, a new
reference and refused requests made mid-flight through the leader's services, from a
second shell."""

from __future__ import annotations

from dataclasses import replace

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
from formation_core.formation import OffsetSchedule, ShapeChange
from formation_core.reference import BlendedReference
from formation_core.scenario import load_scenario, parse_reference
from formation_log.reader import deserialize_all
from formation_tools.analysis import compute_metrics, load_run, shape_schedule

WIDER = {'uav1': [0.8, 0.0], 'uav2': [-0.4, 0.6928203230275509], 'uav3': [-0.4, -0.6928203230275509]}
CHANGE_AT, CHANGE_FOR = 35.0, 5.0
NEW_REFERENCE = '{type: circle, center: [0.0, 0.0], radius: 2.5, speed: 0.4, altitude: 1.0}'
BLEND_AT, BLEND_FOR = 42.0, 10.0


def _call(env, shape: str, duration: float, start: float) -> str:
    return leader_service(env, 'formation', f'{{formation: "{shape}", duration: {duration}, start: {start}}}')


def _call_reference(env, reference: str, duration: float, start: float) -> str:
    return leader_service(env, 'reference',
                    f'{{reference: "{reference}", blend_duration: {duration}, start: {start}}}')


@pytest.mark.flight
def test_circle_tracking_distributed_with_mid_flight_shape_and_reference_changes(tmp_path):
    scenario_path = short_scenario(tmp_path, 60.0, 'circle_tracking')
    run_dir = tmp_path / 'fly'
    with flying(scenario_path, run_dir, '--rate', '2.0') as flight:
        env = flight.env
        refused = _call(env, '{offsets: {uav1: [0.0, 0.0]}}', 5.0, 0.0)
        assert 'accepted=False' in refused and 'formation.offsets.uav2: missing required key' in refused
        shape = '{offsets: {' + ', '.join(f'{a}: {v}' for a, v in WIDER.items()) + '}}'
        accepted = _call(env, shape, CHANGE_FOR, CHANGE_AT)
        assert 'accepted=True' in accepted, accepted
        change_at = reply_start(accepted)
        higher = NEW_REFERENCE.replace('altitude: 1.0', 'altitude: 2.0')
        refused = _call_reference(env, higher, BLEND_FOR, BLEND_AT)
        assert 'accepted=False' in refused and 'reference.altitude: must stay 1 m' in refused
        accepted = _call_reference(env, NEW_REFERENCE, BLEND_FOR, BLEND_AT)
        assert 'accepted=True' in accepted, accepted
        # what follows holds whenever the requests landed: the leader starts a late one at
        # its next tick and says when; the test takes the start it reports
        blend_at = reply_start(accepted)
        assert change_at >= CHANGE_AT and blend_at >= BLEND_AT
        out, err = flight.finish()
    assert flight.process.returncode == 0, out + err

    log = run_dir / 'run.mcap'
    scenario = load_scenario(scenario_path)
    run = load_run(log)
    metrics = compute_metrics(run, settle_from=30.0)
    # the Done-when of the tracking issue, measured on the logged flight
    assert metrics['formation_error_max_steady_m'] < 0.01
    assert metrics['centroid_error_max_steady_m'] < 0.01
    assert metrics['max_tilt_deg'] < 18.0
    wider = np.array([WIDER[a] for a in scenario.agents])
    assert np.allclose(run.offsets[-1], wider - wider.mean(axis=0))

    # visible in the log: the change, and both the refusal and the acceptance as events
    changes = deserialize_all(log, ['/formation/shape'])['/formation/shape']
    assert len(changes) == 1 and changes[0][1].start == change_at
    kinds = [m.kind for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    assert 'formation_refused' in kinds and 'formation_changed' in kinds
    assert 'reference_refused' in kinds and 'reference_changed' in kinds
    radius = np.linalg.norm(run.reference[run.times >= blend_at + BLEND_FOR, :2], axis=1)
    assert len(radius) >= 100 and np.allclose(radius, 2.5), len(radius)  # a second of it at least

    # lockstep with runtime changes is still the engine's run with those changes
    schedule = shape_schedule(log, scenario)
    blended = BlendedReference(scenario.reference, parse_reference(yaml.safe_load(NEW_REFERENCE)),
                               blend_at, BLEND_FOR)
    records = list(Engine(replace(scenario, reference=blended), schedule).run())
    engine_pos = np.stack([r.states[:, :3] for r in records])
    assert np.abs(engine_pos - run.positions).max() <= 1e-6

    # no command jump: the logged torque steps during the change are a tiny fraction of
    # those of the same change made within one tick
    abrupt = OffsetSchedule(scenario.offsets).then(ShapeChange(change_at, 0.01, schedule.changes[0].offsets))
    abrupt_torque = np.stack([r.torque for r in Engine(replace(scenario, reference=blended),
                                                       abrupt).run()])
    window = (run.times[1:] >= change_at - 1.0) & (run.times[1:] <= change_at + CHANGE_FOR + 1.0)
    assert window.sum() >= 100 * CHANGE_FOR  # the change itself is in the window, not an empty one
    logged_step = np.abs(np.diff(run.torque, axis=0)).max(axis=(1, 2))[window].max()
    abrupt_step = np.abs(np.diff(abrupt_torque, axis=0)).max(axis=(1, 2))[window].max()
    assert logged_step < 0.01 * abrupt_step
