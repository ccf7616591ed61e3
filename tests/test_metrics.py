"""Metrics of a known synthetic run equal hand-computed values."""

import json
import subprocess

import numpy as np
import pytest
import yaml
from conftest import shipped

from formation_core.fleet import Status
from formation_core.scenario import parse_scenario
from formation_log.writer import RunLogWriter
from formation_ros import qos
from formation_ros.conversions import reference_pose, vehicle_states, wrench
from formation_tools.analysis import analyze, settling_time
from formation_tools.run_metadata import run_metadata


def _two_agent_scenario():
    data = shipped('paper_chain')
    data['agents'] = ['a', 'b']
    data['leader'] = 'a'
    data['graph'] = {'directed': False, 'edges': [['a', 'b']]}
    data['formation'] = {'offsets': {'a': [0.5, 0.0], 'b': [-0.5, 0.0]}}
    data['initial'] = {'a': {'position': [0.0, 0.0, 1.0]}, 'b': {'position': [0.0, 0.0, 1.0]}}
    data['timing'] = {'duration': 10.0}
    return parse_scenario(yaml.safe_dump(data))


def test_metrics_of_a_synthetic_run(tmp_path):
    """b sits at the origin; a approaches its offset: gap(t) = 1 - 0.9 t/10 +..., known exactly."""
    sc = _two_agent_scenario()
    times = np.arange(0, 1001) * 0.01
    # pair error |(p_a - p_b) - (d_a - d_b)| = |x_a - 1|; make it e(t) = 0.5 * 0.5**t
    error = 0.5 * 0.5 ** times
    path = tmp_path / 'run.mcap'
    with RunLogWriter(path) as log:
        log.add_metadata('formation', run_metadata(sc, 'synthetic'))
        log.add_topic('/formation/states', 'formation_interfaces/msg/VehicleStates', [qos.STREAM])
        for agent in sc.agents:
            log.add_topic(f'/{agent}/cmd', 'geometry_msgs/msg/WrenchStamped', [qos.STREAM])
        log.add_topic('/formation/reference', 'geometry_msgs/msg/PoseStamped', [qos.STREAM])
        for k in range(len(times)):
            ns = k * 10_000_000
            sa = np.zeros(13)
            sa[0:3] = (1.0 - error[k], 0.0, 1.2)
            sa[9] = 1.0
            sb = np.zeros(13)
            sb[0:3] = (0.0, 0.0, 1.0)
            sb[6:10] = (np.sin(0.05), 0.0, 0.0, np.cos(0.05))    # roll 0.1 rad
            log.write_message('/formation/states', vehicle_states(['a', 'b'], np.stack([sa, sb]),
                                                                  np.zeros(2, dtype=np.uint8), ns), ns)
            log.write_message('/a/cmd', wrench('a', sc.vehicle.hover_thrust + 0.01, np.zeros(3), ns), ns)
            log.write_message('/b/cmd', wrench('b', sc.vehicle.hover_thrust - 0.01, np.array([3e-6, 0, 4e-6]), ns), ns)
            log.write_message('/formation/reference', reference_pose(np.array([0.0, 0.0, 1.0]), ns), ns)
    metrics, figures = analyze(path, tmp_path)
    assert json.loads((tmp_path / 'metrics.json').read_text()) == json.loads(json.dumps(metrics))
    assert len(figures) == 5 and all(p.stat().st_size > 10_000 for p in figures)
    assert metrics['formation_error_initial_m'] == pytest.approx(0.5)
    assert metrics['formation_error_final_m'] == pytest.approx(0.5 * 0.5 ** 10)
    # e(t) < 0.05 from t > log2(10) = 3.3219 s; first sample after that: 3.33 s
    assert metrics['settling_time_5cm_s'] == pytest.approx(3.33)
    assert metrics['settling_time_1cm_s'] == pytest.approx(5.65)   # log2(50) = 5.6439 -> 5.65
    assert metrics['max_tilt_deg'] == pytest.approx(np.degrees(0.1))
    assert metrics['altitude_error_final_m'] == pytest.approx(0.2)
    # centroid x = (1 - e)/2, reference 0
    assert metrics['centroid_error_final_m'] == pytest.approx((1 - 0.5 * 0.5 ** 10) / 2)
    assert metrics['thrust_deviation_rms_n'] == pytest.approx(0.01)
    assert metrics['torque_rms_nm'] == pytest.approx(np.sqrt((25e-12) / 2))
    # w = g β' + 3λ g β + 3λ² v + λ³ (p - d): b's 0.1 rad roll gives |Δw_y| = 3 g 0.1 (λ = 1)
    assert metrics['consensus_disagreement_final'] == pytest.approx(3 * 9.81 * 0.1)


def test_settling_time_definition():
    t = np.arange(5.0)
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.2, 0.001]), 0.1) == 4.0
    assert settling_time(t, np.array([0.01] * 5), 0.1) == 0.0
    assert settling_time(t, np.array([0.5] * 5), 0.1) is None


@pytest.mark.flight
def test_a_run_where_every_vehicle_crashes_reports_no_formation_and_exits_6(tmp_path):
    """λ = 50 at 100 Hz: every vehicle crashes within 0.1 s. No tick after that has a
    formation to measure (None, not 0 m), nothing is settled, and the verdict is the exit code."""
    data = shipped('paper_cyclic')
    data['gains']['lambda'] = 50.0
    data['timing']['duration'] = 2.0
    path = tmp_path / 'fast.yaml'
    path.write_text(yaml.safe_dump(data))
    out = subprocess.run(['formation', 'simulate', str(path), '--out', str(tmp_path / 'sim')],
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 6, out.stdout + out.stderr
    metrics = json.loads((tmp_path / 'sim' / 'metrics.json').read_text())
    assert metrics['verdict'] == 'crashed' and sorted(metrics['crashed_agents']) == ['uav1', 'uav2', 'uav3']
    assert max(metrics['crashed_agents'].values()) < 0.1
    assert metrics['formation_error_final_m'] is None
    assert all(metrics[f'settling_time_{c}cm_s'] is None for c in (1, 5))


def _hover_log(path, sc, failsafe_from: dict[str, int], ticks: int | None = None):
    """Two vehicles hovering at their offsets; each named one in failsafe from its tick on;
    ``ticks`` samples (default: the scenario's whole duration)."""
    ticks = sc.timing.ticks + 1 if ticks is None else ticks
    with RunLogWriter(path) as log:
        log.add_metadata('formation', run_metadata(sc, 'synthetic'))
        log.add_topic('/formation/states', 'formation_interfaces/msg/VehicleStates', [qos.STREAM])
        for k in range(ticks):
            ns = k * 10_000_000
            states = np.zeros((2, 13))
            states[:, 0:3] = ((0.5, 0.0, 1.0), (-0.5, 0.0, 1.0))
            states[:, 9] = 1.0
            status = np.array([Status.FAILSAFE if k >= failsafe_from.get(a, ticks) else Status.FLYING
                               for a in sc.agents], dtype=np.uint8)
            log.write_message('/formation/states', vehicle_states(list(sc.agents), states, status, ns), ns)


@pytest.mark.parametrize('lost, verdict, code', [({}, 'completed', 0), ({'b': 1}, 'no_formation', 7),
                                                 ({'a': 1, 'b': 1}, 'no_formation', 7),
                                                 ({'b': 100}, 'no_formation', 7)])
@pytest.mark.flight
def test_a_run_that_ends_without_a_formation_says_so_and_exits_7(tmp_path, lost, verdict, code):
    """Every agent lost at tick 1 (a start that went wrong) is not a completed flight; nor is a
    pair of which one is lost: fewer than two vehicles fly the formation at the end."""
    sc = _two_agent_scenario()
    path = tmp_path / 'run.mcap'
    _hover_log(path, sc, lost)
    out = subprocess.run(['formation', 'analyze', str(path)], capture_output=True,
                         text=True, timeout=240)
    assert out.returncode == code, out.stdout + out.stderr
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert metrics['verdict'] == verdict
    if code:
        assert 'no formation at the end' in out.stderr and 'NO_FORMATION' in out.stdout


@pytest.mark.parametrize('n', [2, 3, 12, 64, 65, 300])
def test_formation_error_statistics_equal_the_largest_and_rms_of_every_pair(n):
    """formation_error_stats (variance identity and hull diameter, no pairs formed) against
    formation_errors' explicit N (N - 1) / 2 pairs, with vehicles leaving the formation
    and the degenerate shapes the hull cannot take (one point, one line)."""
    from formation_core.formation import formation_error_stats, formation_errors
    rng = np.random.default_rng(n)
    samples = 40
    pos, off = rng.normal(size=(samples, n, 3)), rng.normal(size=(samples, n, 2))
    flying = rng.random((samples, n)) > 0.3
    flying[0], flying[1], flying[2] = True, False, np.arange(n) < 2  # all, none, one pair
    flying[3], flying[4] = True, True
    pos[3], off[3] = pos[3, :1], 0.0  # every vehicle at one point: error 0
    pos[4, :, 0] = np.linspace(0.0, 1.0, n)
    pos[4, :, 1], off[4] = 2.0 * pos[4, :, 0], 0.0  # on one line: error sqrt(5)
    largest, rms = formation_error_stats(pos, off, flying)
    pairs = formation_errors(pos, off)
    i, j = np.triu_indices(n, k=1)
    both = flying[:, i] & flying[:, j]
    for t in range(samples):
        if not both[t].any():
            assert np.isnan(largest[t]) and np.isnan(rms[t])
            continue
        e = pairs[t, both[t]]
        assert abs(largest[t] - e.max()) < 1e-12 and abs(rms[t] - np.sqrt((e ** 2).mean())) < 1e-12, t
    assert largest[3] == 0.0 and abs(largest[4] - np.sqrt(5.0) * np.ptp(pos[4, flying[4], 0])) < 1e-12
