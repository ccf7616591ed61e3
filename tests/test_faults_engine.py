"""Faults in the in-process engine: the failsafe, agent loss, impaired links, wind,
noise and the disturbance observer, against the laws they should obey (docs/faults.md;
the same faults flown as real processes: test_faults_flown.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import CONFIG, scenario_text, shipped

from formation_core.dynamics import Multirotor, VehicleParams, Wrench
from formation_core.engine import Engine, simulate_positions
from formation_core.failsafe import FailsafeConfig, failsafe_commands
from formation_core.formation import formation_errors
from formation_core.rotation import euler_to_quat
from formation_core.scenario import ScenarioError, load_scenario, parse_scenario


def test_failsafe_holds_in_place_then_lands_below():
    params, config = VehicleParams(), FailsafeConfig()
    rotor = Multirotor(params, 0.001)
    state = np.zeros((2, 13))
    state[:, 0:3] = [(1.0, 2.0, 1.5), (-1.0, 0.0, 0.8)]
    state[0, 3:6] = (0.4, -0.3, 0.2)  # lost while moving, and tilted
    state[:, 6:10] = euler_to_quat(np.array([[0.1, -0.1, 0.5], [0.0, 0.05, -1.0]]))
    hold = state[:, 0:3].copy()
    track = []
    for k in range(1500):
        thrust, torque = failsafe_commands(state, hold, np.full(2, k * 0.01), params, config)
        state = rotor.step(state, Wrench(thrust, torque), 0.01)
        track.append(state[:, 0:3].copy())
    track = np.array(track)
    # the hold: back within 3 cm of where it was lost before the descent starts
    assert np.abs(track[190] - hold).max() < 0.03
    # landed below the hold point: 1.5 m at 0.3 m/s after a 2 s hold is down by t = 7 s
    assert np.abs(track[-1, :, :2] - hold[:, :2]).max() < 1e-3
    assert np.abs(track[-1, :, 2] - config.ground).max() < 1e-3
    assert track[:, :, 2].min() > config.ground - 0.06


@pytest.mark.parametrize('silent', [-1, 0, 1])
def test_the_engine_takes_a_killed_agents_commands_until_its_loss_and_its_samples_until_its_silence(silent):
    """Killed between publishing the command and the sample of tick L-1 (silent_from L-1, lost
    at L), its command of L-1 still reached the simulator: the engine applies it and sends no
    sample; killed after both, the same from tick L; one more sample out, sent at L."""
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    loss = 500
    records = {r.tick: r for r in Engine(scenario, losses={'uav3': loss},
                                         silent_from={'uav3': loss + silent}).run(loss + 2)}
    i = scenario.index('uav3')
    for k in (loss - 2, loss - 1, loss, loss + 1):
        assert records[k].commanded[i] == (k < max(loss, loss + silent)), k
        assert records[k].sent[i] == (k < loss + silent), k


@pytest.mark.parametrize('lost', ['uav3', 'uav1'])
def test_losing_an_agent_leaves_the_rest_in_formation(lost):
    """On the cycle uav1 -> uav2 -> uav3 -> uav1, losing uav3 leaves the chain uav1 -> uav2;
    losing the leader uav1 leaves uav2 alone and uav3 following it, holding formation
    near where the reference left them."""
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    records = list(Engine(scenario, losses={lost: 1000}).run())
    pos = np.stack([r.states[:, :3] for r in records])
    kept = [scenario.index(a) for a in scenario.agents if a != lost]
    i = scenario.index(lost)
    assert formation_errors(pos[-1:, kept], scenario.offsets[kept]).max() < 1e-3
    assert abs(pos[-1, i, 2]) < 1e-3 and np.allclose(pos[-1, i, :2], pos[1000, i, :2], atol=0.05)
    # the others stay put: the centroid of the two moves less than 5 cm after the loss
    drift = np.linalg.norm(pos[-1, kept, :2].mean(axis=0) - pos[1000, kept, :2].mean(axis=0))
    assert drift < 0.05
    assert np.all(records[-1].states[kept, 2] > 0.99)


def _with_links(links: dict, duration: float = 30.0):
    data = shipped('paper_cyclic')
    data['links'] = links
    data['timing']['duration'] = duration
    return parse_scenario(yaml.safe_dump(data))


def test_the_paper_scenario_converges_with_20_percent_drops_and_50_ms_delay_on_every_edge():
    scenario = _with_links({'delay': 0.05, 'jitter': 0.02, 'drop': 0.2})
    times, states = simulate_positions(scenario)
    error = formation_errors(states[..., :3], scenario.offsets).max(axis=1)
    assert error[times >= 20.0].max() < 0.01
    # seeded: the same arrivals again, and a different seed gives different ones
    assert np.array_equal(simulate_positions(scenario, ticks=300)[1], states[:301])
    reseeded = replace(scenario, seed=scenario.seed + 1)
    assert not np.array_equal(simulate_positions(reseeded, ticks=300)[1], states[:301])


def test_ideal_links_through_the_agents_controllers_equal_the_vectorised_law():
    """A range limit that never bites routes every command through the per-agent link
    path; it must give the vectorised engine's run exactly."""
    ideal = load_scenario(CONFIG / 'paper_cyclic.yaml')
    routed = _with_links({'range': 1000.0}, ideal.timing.duration)
    assert routed.links and not ideal.links
    assert np.array_equal(simulate_positions(routed, ticks=500)[1],
                          simulate_positions(ideal, ticks=500)[1])


def test_a_range_limit_cuts_the_edges_of_distant_vehicles():
    """The paper's vehicles start about 3 m apart: within 1.5 m nobody hears anyone and
    no formation forms; within 10 m it forms as with ideal links."""
    scenario = _with_links({'range': 1.5}, 20.0)
    _, states = simulate_positions(scenario)
    assert formation_errors(states[-1:, :, :3], scenario.offsets).max() > 1.0
    scenario = _with_links({'range': 10.0}, 20.0)
    _, states = simulate_positions(scenario)
    assert formation_errors(states[-1:, :, :3], scenario.offsets).max() < 1e-3


def test_link_settings_are_validated_naming_the_key():
    with pytest.raises(ScenarioError) as info:
        _with_links({'drop': 1.0, 'delay': -0.1, 'edges': [{'from': 'uav1', 'to': 'uav3'}]})
    problems = info.value.problems
    assert 'links.drop: must be in [0, 1) (got 1)' in problems
    assert 'links.delay: must be >= 0 (got -0.1)' in problems
    assert 'links.edges[0]: uav1 -> uav3 is not an edge of the graph' in problems


NOISE = {'position': 0.001, 'velocity': 0.005, 'attitude': 0.002, 'angular_velocity': 0.01}


def _disturbed(disturbances: dict, observer: float = 0.0, duration: float = 30.0):
    return parse_scenario(scenario_text(shipped('paper_cyclic', {
        'disturbances': disturbances, 'gains.disturbance_observer': observer,
        'timing.duration': duration})))


def _late_formation_error(scenario, after: float = 20.0) -> float:
    times, states = simulate_positions(scenario)
    return float(formation_errors(states[..., :3], scenario.offsets).max(axis=1)[times >= after].max())


def test_steady_wind_distorts_the_paper_law_and_the_disturbance_observer_removes_it():
    wind = {'wind': {'mean': [0.2, 0.0, 0.0]}}
    # leader-only injection and w's near-hover model: 0.2 m/s of wind bends the triangle
    assert _late_formation_error(_disturbed(wind)) > 0.2
    assert _late_formation_error(_disturbed(wind, observer=0.5)) < 1e-4
    # and sensor noise costs less with it
    noisy = _late_formation_error(_disturbed({'noise': NOISE}))
    assert _late_formation_error(_disturbed({'noise': NOISE}, observer=0.5)) < 0.7 * noisy


def test_noise_and_gusts_are_seeded():
    scenario = _disturbed({'noise': NOISE, 'wind': {'mean': [0.2, 0.1, 0.0], 'gust_std': 0.2}},
                          duration=3.0)
    first, again = simulate_positions(scenario)[1], simulate_positions(scenario)[1]
    other = simulate_positions(replace(scenario, seed=scenario.seed + 1))[1]
    assert np.array_equal(first, again) and not np.array_equal(first, other)


def test_a_member_heard_again_after_a_gap_ramps_back_in_smoothly():
    from formation_core.smooth import RESTORE_RAMP, RestoreRamp
    ramp = RestoreRamp(0.01)
    assert [ramp.weight('uav3', k) for k in range(5)] == [1.0] * 5  # heard every tick
    back = 50  # silent for ticks 5..49
    weights = np.array([ramp.weight('uav3', k) for k in range(back, back + 300)])
    ramp_ticks = int(round(RESTORE_RAMP / 0.01))
    assert weights[0] == 0.0 and np.all(np.diff(weights[:ramp_ticks]) > 0.0)
    assert np.all(weights[ramp_ticks:] == 1.0)
    assert np.abs(np.diff(weights)).max() < 0.02  # no step: ~1/100 of the rise per tick at most
    assert ramp.weight('uav2', 400) == 1.0  # first heard: nothing to restore


def test_consensus_tracking_holds_formation_and_centroid_on_impaired_links():
    """circle_tracking (consensus mode) with 20 % drops, 50 ms delay and 20 ms jitter on every
    edge: each sample is predicted over its age with the rate it carries, so formation and
    centroid stay under 1 cm after 30 s (5 cm before samples carried their tick and rate)."""
    data = shipped('circle_tracking')
    data['links'] = {'delay': 0.05, 'jitter': 0.02, 'drop': 0.2}
    data['timing']['duration'] = 60.0
    scenario = parse_scenario(yaml.safe_dump(data))
    records = list(Engine(scenario).run())
    times = np.array([r.time for r in records])
    pos = np.stack([r.states[:, :3] for r in records])
    late = times >= 30.0
    formation = formation_errors(pos, scenario.offsets).max(axis=1)[late].max()
    centroid = max(np.linalg.norm(r.states[:, :2].mean(axis=0) - r.reference[0, :2])
                   for r, keep in zip(records, late, strict=True) if keep)
    assert formation < 0.01 and centroid < 0.01, (formation, centroid)


def test_the_age_of_the_neighbour_data_a_command_used_is_the_links_delay_plus_one_period():
    """A 50 ms link (no jitter, no drops) at 100 Hz: every sample is used 1 + 5 ticks after
    its own tick, once the first one has arrived."""
    scenario = _with_links({'delay': 0.05}, duration=2.0)
    ages = [int(r.output.age.max()) for r in Engine(scenario).run()]
    assert ages[:6] == [0] * 6 and set(ages[6:]) == {6}
