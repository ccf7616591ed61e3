"""The controller's bookkeeping of its neighbours' samples (formation_core.controller):
which sample a tick uses, when an edge drops, how it comes back."""

import numpy as np
import pytest
import yaml
from conftest import CONFIG

from formation_core.control import FEW_ROWS
from formation_core.controller import FormationController, LeaderInput, Sample, controller_config
from formation_core.engine import Engine
from formation_core.formation import OffsetSchedule, ShapeChange
from formation_core.law import RATE
from formation_core.scenario import load_scenario, parse_scenario
from formation_core.smooth import RESTORE_RAMP
from formation_core.tracking import centroid_reference

SCENARIO = load_scenario(CONFIG / 'paper_cyclic.yaml')   # uav1 hears uav3


def _uav1():
    return FormationController(controller_config(SCENARIO, ('uav1',)))


def _sample(tick, w=(0.0, 0.0), rate=(0.0, 0.0), flying=True):
    return Sample(tick, w, rate, 0.0, 0.0, (0.0, 0.0), flying=flying)


STATE = next(Engine(SCENARIO).run(ticks=0)).measured[0:1]


def test_tick_k_uses_the_newest_sample_older_than_k_predicted_by_its_age():
    ctl = _uav1()
    ctl.deliver('uav3', _sample(4, w=(1.0, 0.0), rate=(10.0, 0.0)))
    ctl.deliver('uav3', _sample(5, w=(9.0, 9.0)))         # arrived early: not for tick 5
    alone = _uav1()
    alone.deliver('uav3', _sample(4, w=(1.0 + 0.01 * 10.0, 0.0)))  # what tick 5 must see
    a, b = ctl.command(5, STATE), alone.command(5, STATE)
    assert np.array_equal(a.torque, b.torque) and a.age.tolist() == [1]
    # predicted over its age: the same sample two ticks old counts twice the rate
    late = _uav1()
    late.deliver('uav3', _sample(3, w=(1.0 - 0.01 * 10.0, 0.0), rate=(10.0, 0.0)))
    assert np.array_equal(late.command(5, STATE).torque, b.torque)


def test_lockstep_awaits_the_previous_ticks_sample_of_every_neighbour_still_flying():
    ctl = _uav1()
    assert ctl.awaited(0) == []            # tick 0 uses no sample
    assert ctl.awaited(1) == ['uav3']      # never heard yet: awaited
    ctl.deliver('uav3', _sample(0))
    assert ctl.awaited(1) == [] and ctl.awaited(2) == ['uav3']
    ctl.silence('uav3')
    assert ctl.awaited(2) == []            # silent: not waited for
    ctl.deliver('uav3', _sample(1, flying=False))
    assert ctl.awaited(5) == []            # it said it leaves the formation


def _weights_over(ctl, ticks):
    """uav1's neighbour term per tick, as the torque difference it makes against no neighbour."""
    out = []
    for k in ticks:
        ctl.deliver('uav3', _sample(k - 1, w=(1.0, 0.0)))
        out.append(ctl.command(k, STATE))
    return out


def test_an_edge_drops_when_its_neighbour_leaves_and_ramps_back_in_when_it_flies_again():
    ctl = _uav1()
    ctl.deliver('uav3', _sample(0, w=(1.0, 0.0)))
    assert ctl.command(1, STATE).changes == ()  # first heard: nothing to report
    ctl.deliver('uav3', _sample(1, flying=False))
    dropped = ctl.command(2, STATE)
    assert dropped.changes == (('uav3', 'uav1', False, 'leaves the formation'),)
    assert dropped.age.tolist() == [0]  # no neighbour sample used
    # back from tick 3: the edge's weight rises C4 from 0 over RESTORE_RAMP
    ramp = int(RESTORE_RAMP / SCENARIO.timing.control_dt)
    outs = _weights_over(ctl, range(3, 3 + ramp + 5))
    assert outs[0].changes == (('uav3', 'uav1', True, ''),)
    full = _weights_over(_uav1(), [1])[0]
    none = _uav1().command(1, STATE)
    span = full.torque[0] - none.torque[0]
    share = [float(((o.torque[0] - none.torque[0]) @ span) / (span @ span)) for o in outs]
    assert share[0] == 0.0 and abs(share[-1] - 1.0) < 1e-9
    assert np.all(np.diff(share[:ramp]) >= -1e-12) and max(np.diff(share)) < 0.02


def test_a_silent_neighbour_is_dropped_until_a_newer_sample_comes():
    ctl = _uav1()
    ctl.deliver('uav3', _sample(0))
    ctl.command(1, STATE)
    ctl.silence('uav3')
    assert ctl.command(2, STATE).changes == (('uav3', 'uav1', False, 'silent'),)
    ctl.deliver('uav3', _sample(0))          # a replay of what was heard: still silent
    assert ctl.command(3, STATE).changes == ()
    ctl.deliver('uav3', _sample(3))
    assert ctl.command(4, STATE).changes == (('uav3', 'uav1', True, ''),)


def test_without_a_new_sample_for_the_silence_timeout_a_neighbour_is_silent():
    ctl = _uav1()
    timeout_ticks = int(round(ctl.config.silence_timeout / ctl.config.control_dt))
    ctl.deliver('uav3', _sample(0))
    assert ctl.command(1 + timeout_ticks - 1, STATE).changes == ()
    assert ctl.command(1 + timeout_ticks + 1, STATE).changes == (('uav3', 'uav1', False, 'silent'),)


def test_retuned_altitude_gains_change_the_thrust_as_law_20_says():
    """F = (m g − a1 ż − a2 (z − z^d)) / (cos φ cos θ): from the next command on, raising
    a2 by Δ changes F by −Δ (z − z^d) / (cos φ cos θ) (STATE: on the ground, at rest)."""
    from dataclasses import replace

    from formation_core.rotation import quat_to_euler
    ctl = _uav1()
    before = ctl.command(1, STATE).thrust[0]
    ctl.retune(replace(ctl.config.gains, altitude_a2=ctl.config.gains.altitude_a2 + 0.05))
    after = ctl.command(2, STATE).thrust[0]
    roll, pitch, _ = quat_to_euler(STATE[:, 6:10])[0]
    expected = -0.05 * (STATE[0, 2] - SCENARIO.altitude) / (np.cos(roll) * np.cos(pitch))
    limit = SCENARIO.vehicle.max_thrust
    assert 0 < before < limit and 0 < after < limit
    assert after - before == pytest.approx(expected, rel=1e-9)


def test_the_leader_sends_no_nan_when_every_member_comes_back_at_once():
    """Every member leaves (its vehicle not flying), then all return the same tick: each
    ramps in from weight 0, so N of (77) is 0 for that tick. w_CM is then their plain mean
    and u_CM is 0, never 0 / 0 (which once reached the leader agent as NaN torque)."""
    from formation_core.leader import observer_for

    def sample(tick, flying):
        return Sample(tick, (1.0, -2.0), (0.0, 0.0), 0.0, 0.0, (0.0, 0.0), flying=flying)

    observer = observer_for(SCENARIO)
    assert observer is not None
    for tick, flying in ((0, True), (1, False), (2, True)):
        for agent in observer.agents:
            observer.deliver(agent, sample(tick, flying))
        out, _ = observer.output(tick)
    assert out is not None and out.members == len(observer.agents)
    assert np.all(np.isfinite(out.w_centroid)) and np.allclose(out.w_centroid, (1.0, -2.0))
    assert np.array_equal(out.u_cm, np.zeros(2))


def test_a_late_leader_input_is_predicted_to_the_tick_it_is_used_at():
    """Consensus mode: the leader node's w^d for tick m, used at tick k > m (free-running,
    a late delivery), counts as w^d + (k - m) T ẇ^d, as a neighbour's late sample does. On
    circle_tracking's circle (ω = 0.2 rad/s, γ = 1) what is left of the lateness is then
    the change of ẇ^d itself, ω / γ = 0.2 of the error of holding the old w^d as current."""
    scenario = load_scenario(CONFIG / 'circle_tracking.yaml')
    leader = scenario.leader
    lam, dt = scenario.gains.lam, scenario.timing.control_dt
    state = next(Engine(scenario).run(ticks=0)).measured[scenario.index(leader):][:1]

    def reference(tick):
        return centroid_reference(scenario.reference.sample(tick * dt), lam, 'consensus')

    def command(w, rate, tick):  # ū, the consensus-tracking input (the rate sent on)
        return FormationController(controller_config(scenario, (leader,))).command(
            1000, state, LeaderInput(np.zeros(2), w, rate, tick)).shared[0, RATE]

    w_old, rate_old = reference(995)
    late = command(w_old, rate_old, 995)
    assert np.allclose(late, command(w_old + 5 * dt * rate_old, rate_old, 1000), rtol=0.0, atol=1e-12)
    current = command(*reference(1000), 1000)
    held = command(w_old, rate_old, 1000)         # the old w^d taken as current
    assert np.linalg.norm(late - current) < 0.25 * np.linalg.norm(held - current)


def _rows_variant(name, **changes):
    data = yaml.safe_load((CONFIG / f'{name}.yaml').read_text())
    for path, value in changes.items():
        node = data
        *parents, leaf = path.split('.')
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    return parse_scenario(yaml.safe_dump(data))


@pytest.mark.parametrize('variant', [
    'paper_cyclic', 'circle_tracking', 'circle_tracking_crazyflie', 'paper_cyclic_crazyflie',
    'figure8_ring6', 'observer', 'late_samples', 'changing_shape', 'consensus_late_samples'])
def test_paper_rows_equal_the_array_path(variant):
    """The paper law row by row on floats (formation_core.paper_rows, what a node runs) and
    its array form (the engine above FEW_ROWS): the same closed loop, bit for bit, in every
    tracking mode, with the rotors' drag, the disturbance observer, samples aged by impaired
    links, a topology switch and a formation changing shape."""
    ticks, shape = 600, None
    if variant == 'observer':
        scenario = _rows_variant('paper_cyclic', **{'gains.disturbance_observer': 0.3})
    elif variant == 'late_samples':
        scenario = _rows_variant('paper_cyclic', links={'delay': 0.05, 'jitter': 0.02, 'drop': 0.2})
    elif variant == 'consensus_late_samples':
        scenario = _rows_variant('circle_tracking', links={'delay': 0.03, 'drop': 0.3})
    elif variant == 'changing_shape':
        scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
        shape = OffsetSchedule(scenario.offsets).then(ShapeChange(1.0, 3.0, 1.5 * scenario.offsets))
        ticks = 500
    elif variant == 'figure8_ring6':
        scenario = _rows_variant('figure8_ring6', **{'graph.switches': [
            {'at': 2.0, 'edges': [['uav1', 'uav2'], ['uav2', 'uav3'], ['uav3', 'uav4'], ['uav4', 'uav5'],
                                  ['uav5', 'uav6'], ['uav6', 'uav1'], ['uav1', 'uav4'], ['uav2', 'uav5']]}]})
    else:
        scenario = load_scenario(CONFIG / f'{variant}.yaml')
    rows, arrays = Engine(scenario, shape), Engine(scenario, shape)
    assert rows.controller.law._rows is not None and len(scenario.agents) <= FEW_ROWS
    arrays.controller.law._rows = None
    used_late = False
    for a, b in zip(rows.run(ticks), arrays.run(ticks), strict=True):
        assert np.array_equal(a.output.thrust, b.output.thrust), a.tick
        assert np.array_equal(a.output.torque, b.output.torque), a.tick
        assert np.array_equal(a.output.shared, b.output.shared), a.tick
        assert np.array_equal(a.states, b.states), a.tick
        used_late |= bool((a.output.age > 1).any())
    assert used_late == ('late' in variant)
