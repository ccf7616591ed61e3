"""Trajectory tracking: the three laws against their claims, references, shape changes,
switching topologies (in-process engine; the distributed run is in test_distributed)."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIG, scenario_text, shipped, with_changes

from formation_core.engine import Engine
from formation_core.formation import FormationError, OffsetSchedule, ShapeChange, formation_errors
from formation_core.reference import (
    BlendedReference,
    CircleReference,
    HoverReference,
    LissajousReference,
    WaypointReference,
)
from formation_core.rotation import quat_to_euler
from formation_core.scenario import ScenarioError, load_scenario, parse_scenario
from formation_core.smooth import blend
from formation_core.tracking import Tracking

STEADY_FROM = 30.0
"""[s] issue 5 measures after the start transient, from t = 30 s"""


def _fly(scenario, shape=None, until: float | None = None):
    """The engine's run of ``scenario``, to its end or to ``until`` [s]."""
    ticks = None if until is None else int(round(until / scenario.timing.control_dt))
    records = list(Engine(scenario, shape).run(ticks))
    t = np.array([r.time for r in records])
    states = np.stack([r.states for r in records])
    reference = np.stack([r.reference[0] for r in records])
    torque = np.stack([r.torque for r in records])
    return t, states, reference, torque


def _errors(scenario, t, states, reference, shape=None):
    offsets = (np.stack([shape.offsets_at(x) for x in t]) if shape is not None else scenario.offsets)
    formation = formation_errors(states[..., :3], offsets).max(axis=1)
    centroid = np.linalg.norm(states[..., :2].mean(axis=1) - reference[:, :2], axis=1)
    tilt = np.degrees(np.abs(quat_to_euler(states[..., 6:10])[..., :2]).max())
    return formation, centroid, tilt


@pytest.fixture(scope='module')
def circle_runs():
    """circle_tracking.yaml flown with each law for 60 s (the steady state from 30 s holds
    two laps; ~2 s of CPU each)."""
    base = load_scenario(CONFIG / 'circle_tracking.yaml')
    out = {}
    for mode in ('paper', 'paper_feedforward', 'consensus'):
        scenario = replace(base, tracking=Tracking(mode, base.tracking.gamma))
        t, states, reference, _ = _fly(scenario, until=60.0)
        out[mode] = (t,) + _errors(scenario, t, states, reference)
    return out


def test_consensus_tracking_keeps_the_formation_and_the_centroid_on_a_moving_reference(circle_runs):
    t, formation, centroid, tilt = circle_runs['consensus']
    late = t >= STEADY_FROM
    assert formation[late].max() < 0.01 and centroid[late].max() < 0.01
    assert tilt < 18.0


def test_the_paper_law_lags_and_distorts_on_the_circle_as_errata_6_and_7_predict(circle_runs):
    t, formation, centroid, _ = circle_runs['paper']
    late = t >= STEADY_FROM
    # decimetres of distortion and a centroid far behind the reference, both persisting
    assert formation[late].min() > 0.1 and centroid[late].min() > 0.5
    # the feed-forward cures the lag, not the distortion (only the leader is driven)
    t, formation, centroid, _ = circle_runs['paper_feedforward']
    assert centroid[t >= STEADY_FROM].max() < 0.01 and formation[t >= STEADY_FROM].min() > 0.1


def test_the_paper_law_is_exact_at_a_fixed_set_point_in_every_mode():
    base = load_scenario(CONFIG / 'paper_cyclic.yaml')
    for mode in ('paper', 'paper_feedforward', 'consensus'):
        scenario = replace(base, tracking=Tracking(mode, 1.0))
        t, states, reference, _ = _fly(scenario)
        formation, centroid, _ = _errors(scenario, t, states, reference)
        assert formation[-1] < 1e-4 and centroid[-1] < 1e-4, mode


def test_figure_eight_on_a_switching_ring_of_six():
    scenario = load_scenario(CONFIG / 'figure8_ring6.yaml')
    assert scenario.phases.starts == (0.0, 40.0) and len(scenario.phases.graphs[1].edges) == 16
    t, states, reference, torque = _fly(scenario, until=42.0)  # the steady state, across the switch
    formation, centroid, tilt = _errors(scenario, t, states, reference)
    late = t >= STEADY_FROM
    assert formation[late].max() < 0.01 and centroid[late].max() < 0.01 and tilt < 18.0
    # the switch at 40 s makes no command jump: torque steps around it as small as elsewhere
    steps = np.abs(np.diff(torque, axis=0)).max(axis=(1, 2))
    around = steps[(t[1:] > 39.9) & (t[1:] < 40.2)].max()
    assert around < 5.0 * steps[(t[1:] > 35.0) & (t[1:] < 39.0)].max() + 1e-9


@pytest.mark.parametrize('reference', [
    CircleReference((0.5, -1.0), 2.0, 0.4, 1.0, 0.3),
    LissajousReference((0.0, 0.0), (3.0, 1.5), (0.1, 0.2), 1.0, (0.2, 0.0)),
    WaypointReference(((0.0, 0.0, 1.0), (2.0, 1.0, 1.5), (2.0, 3.0, 1.0)), (4.0, 5.0)),
    BlendedReference(HoverReference((0.0, 0.0), 1.0), CircleReference((0.0, 0.0), 2.0, 0.4, 1.0),
                     1.0, 3.0),
])
def test_reference_derivatives_are_analytic_and_agree_with_finite_differences(reference):
    h = 1e-4
    for t in np.linspace(0.05, 8.95, 37):
        here, ahead, behind = reference.sample(t), reference.sample(t + h), reference.sample(t - h)
        for order in range(4):
            central = (ahead[order] - behind[order]) / (2 * h)
            scale = max(1.0, np.abs(here[order + 1]).max())
            assert np.allclose(central, here[order + 1], atol=2e-5 * scale), (t, order)


def test_a_blend_is_c4_at_both_ends():
    old, new = np.zeros((5, 2)), np.zeros((5, 2))
    new[0] = (1.0, -2.0)
    eps = 1e-9
    for edge in (2.0, 5.0):
        before, after = blend(old, new, edge - eps, 2.0, 3.0), blend(old, new, edge + eps, 2.0, 3.0)
        assert np.allclose(before, after, atol=1e-6)


def test_a_shape_change_is_smooth_and_ends_in_the_new_shape():
    scenario = load_scenario(CONFIG / 'circle_tracking.yaml')
    wider = np.array([[0.8, 0.0], [-0.4, 0.69282032], [-0.4, -0.69282032]])
    shape = OffsetSchedule(scenario.offsets).then(ShapeChange(40.0, 8.0, wider - wider.mean(0)))
    t, states, reference, torque = _fly(scenario, shape, until=60.0)  # 12 s in the new shape
    formation, centroid, tilt = _errors(scenario, t, states, reference, shape)
    late = t >= STEADY_FROM
    # tracked through the change: the desired shape is followed at every tick
    assert formation[late].max() < 0.01 and centroid[late].max() < 0.01
    assert np.allclose(shape.offsets_at(t[-1]), wider - wider.mean(0))
    # no command jump: the largest per-tick torque step is a tiny fraction of what the
    # same change made within one tick causes
    abrupt = OffsetSchedule(scenario.offsets).then(ShapeChange(40.0, 0.01, wider - wider.mean(0)))
    abrupt_t, *_, abrupt_torque = _fly(scenario, abrupt, until=50.0)

    def largest_step(times, torques):  # over the change and the ten seconds after it
        window = (times[1:] >= 39.0) & (times[1:] <= 49.0)
        return np.abs(np.diff(torques, axis=0)).max(axis=(1, 2))[window].max()

    smooth_step, abrupt_step = largest_step(t, torque), largest_step(abrupt_t, abrupt_torque)
    assert smooth_step < 0.01 * abrupt_step
    with pytest.raises(FormationError, match='under way'):
        shape.then(ShapeChange(45.0, 1.0, wider))


def _with(data, **changes):
    return scenario_text(with_changes(data, changes))


def test_a_switch_that_disconnects_the_graph_is_refused_naming_it():
    data = shipped('figure8_ring6')
    text = _with(data, **{'graph.switches': [{'at': 10.0, 'edges': [['uav1', 'uav2'], ['uav3', 'uav4']]}]})
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text)
    assert any(p.startswith('graph.switches[0].edges: the graph has no spanning tree')
               for p in info.value.problems), info.value.problems
    text = _with(data, **{'graph.switches': [{'at': 50.0, 'edges': data['graph']['edges']},
                                             {'at': 20.0, 'edges': data['graph']['edges']}]})
    with pytest.raises(ScenarioError, match=r'graph.switches\[1\].at: must be > 50'):
        parse_scenario(text)


def test_consensus_mode_needs_the_leader_to_reach_everyone_and_paper_modes_a_balanced_graph():
    data = shipped('circle_tracking')
    # a directed chain out of uav2: uav1 (the leader) reaches nobody
    chain = [['uav2', 'uav1'], ['uav2', 'uav3']]
    with pytest.raises(ScenarioError, match="leader uav1's data to reach every agent.*uav2, uav3"):
        parse_scenario(_with(data, **{'graph.edges': chain}))
    # a chain out of the leader is fine for consensus tracking, though not balanced
    parse_scenario(_with(data, **{'graph.edges': [['uav1', 'uav2'], ['uav2', 'uav3']]}))
    with pytest.raises(ScenarioError, match='needs a balanced graph'):
        parse_scenario(_with(data, **{'graph.edges': [['uav1', 'uav2'], ['uav2', 'uav3']],
                                      'tracking.mode': 'paper'}))
    with pytest.raises(ScenarioError, match=r"tracking.mode: must be one of paper, paper_feedforward, "
                                            r"consensus \(got 'fast'\)"):
        parse_scenario(_with(data, **{'tracking.mode': 'fast'}))
