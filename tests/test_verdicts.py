"""Verdicts that say what happened, and metrics that follow the formation error's rule.

Synthetic logs with known contents (a pair hovering at its offsets, with the events,
statuses and health a run of each kind writes) go through ``formation analyze``: each
verdict, its exit code and its reason; then real runs of the engine (crash, abort, a log
cut short) for the same words."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from conftest import shipped
from ros_helpers import short_scenario

from formation_core.events import sim_event
from formation_core.fleet import Status
from formation_core.scenario import parse_scenario
from formation_log.reader import RUN_LOG
from formation_log.writer import RunLogWriter
from formation_ros import conversions as C
from formation_ros import exit_codes as X
from formation_ros import qos
from formation_ros.reporting import diagnostic_status
from formation_tools.cli import main
from formation_tools.run_metadata import FLY_FREE_RUNNING, FLY_LOCKSTEP, SIMULATE, run_metadata
from formation_tools.verdicts import OVERLOAD_MISS_SHARE

PERIOD = 10_000_000
"""[ns] the pair's control period (100 Hz)"""


def _pair(duration: float = 3.0):
    data = shipped('paper_chain')
    data['agents'], data['leader'] = ['a', 'b'], 'a'
    data['graph'] = {'directed': False, 'edges': [['a', 'b']]}
    data['formation'] = {'offsets': {'a': [0.5, 0.0], 'b': [-0.5, 0.0]}}
    data['initial'] = {'a': {'position': [0.5, 0.0, 1.0]}, 'b': {'position': [-0.5, 0.0, 1.0]}}
    data['timing'] = {'duration': duration}
    return parse_scenario(yaml.safe_dump(data))


def _log(path, sc, *, ticks=None, mode=SIMULATE, rate=0.0, status=None, events=(), health=None,
         states=None):
    """A hovering pair's log: ``status(k) -> (2,) Status``, ``states(k) -> (2, 13)``,
    ``events``: (tick, kind, agent), ``health``: the sim's values at the end."""
    ticks = sc.timing.ticks + 1 if ticks is None else ticks
    with RunLogWriter(path) as log:
        log.add_metadata('formation', run_metadata(sc, mode, rate))
        log.add_topic('/formation/states', 'formation_interfaces/msg/VehicleStates', [qos.STREAM])
        log.add_topic('/formation/events', 'formation_interfaces/msg/Event', [qos.EVENTS])
        log.add_topic('/formation/health', 'diagnostic_msgs/msg/DiagnosticArray', [qos.EVENTS])
        for k in range(ticks):
            if states is None:
                s = np.zeros((2, 13))
                s[:, 0:3] = ((0.5, 0.0, 1.0), (-0.5, 0.0, 1.0))
                s[:, 9] = 1.0
            else:
                s = states(k)
            st = np.array(status(k) if status else [Status.FLYING] * 2, dtype=np.uint8)
            log.write_message('/formation/states', C.vehicle_states(['a', 'b'], s, st, k * PERIOD), k * PERIOD)
            for tick, kind, agent in events:
                if tick == k:
                    log.write_message('/formation/events', C.event(sim_event(k, 'WARN', kind, agent, ''), PERIOD),
                                      k * PERIOD)
        if health is not None:
            from diagnostic_msgs.msg import DiagnosticArray
            msg = DiagnosticArray(status=[diagnostic_status('sim', 'sim', {k: str(v) for k, v in health.items()})])
            msg.header.stamp = C.stamp((ticks - 1) * PERIOD)
            log.write_message('/formation/health', msg, (ticks - 1) * PERIOD)
    return path


def _analyse(tmp_path, capsys):
    code = main(['analyze', str(tmp_path / RUN_LOG), '--no-figures'])
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    return code, metrics, capsys.readouterr().err


def _failsafe(agent_index, start, end=None):
    def status(k):
        out = [Status.FLYING, Status.FLYING]
        if k >= start and (end is None or k < end):
            out[agent_index] = Status.FAILSAFE
        return out
    return status


CASES = {
    'completed': (dict(), 'completed', X.OK, 'whole duration'),
    'interrupted': (dict(ticks=120), 'interrupted', X.RUN_INTERRUPTED, 'the log ends at 1.19 s of 3.00 s'),
    'degraded': (dict(status=_failsafe(1, 100, 150), events=[(100, 'agent_lost', 'b')]),
                 'degraded', X.AGENTS_LOST, '1 of 2 agents lost (failsafe): b at 1.00 s'),
    'no_formation': (dict(status=_failsafe(1, 100), events=[(100, 'agent_lost', 'b')]),
                     'no_formation', X.NO_FORMATION, 'no formation at the end: lost b at 1.00 s'),
    'overloaded_misses': (dict(mode=FLY_FREE_RUNNING, rate=1.0,
                               health={'deadline_misses': 400, 'real_time_factor': 0.97}),
                          'overloaded', X.OVERLOADED, '400 deadline misses, 67% of the vehicle ticks'),
    'overloaded_rate': (dict(mode=FLY_FREE_RUNNING, rate=1.0,
                             health={'deadline_misses': 3, 'real_time_factor': 0.59}),
                        'overloaded', X.OVERLOADED, 'real-time factor 0.59x held of 1x asked'),
    # the crash of a run that did not keep up is not the law's: the verdict says overloaded
    # and names the crash
    'overloaded_with_a_crash': (dict(mode=FLY_FREE_RUNNING, rate=50.0,
                                     status=lambda k: [Status.FLYING, Status.FLYING if k < 170 else Status.CRASHED],
                                     events=[(170, 'vehicle_crashed', 'b')],
                                     health={'deadline_misses': 100, 'real_time_factor': 5.4}),
                                'overloaded', X.OVERLOADED, 'real-time factor 5.40x held of 50x asked (less '
                                'than 75%); meanwhile crashed: b at 1.70 s'),
    'free_running_kept_up': (dict(mode=FLY_FREE_RUNNING, rate=1.0,
                                  health={'deadline_misses': 200, 'real_time_factor': 0.9}),
                             'completed', X.OK, 'whole duration'),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_each_verdict_its_exit_code_and_its_reason(tmp_path, capsys, case):
    options, verdict, code, reason = CASES[case]
    _log(tmp_path / RUN_LOG, _pair(), **options)
    got, metrics, err = _analyse(tmp_path, capsys)
    assert (got, metrics['verdict']) == (code, verdict)
    assert reason in metrics['verdict_reason']
    if verdict != 'completed':
        assert f'formation: {verdict}: {reason}' in err


def test_analyze_without_figures_writes_the_same_metrics_and_no_figure(tmp_path, capsys):
    for run in 'ab':
        (tmp_path / run).mkdir()
        _log(tmp_path / run / RUN_LOG, _pair())
    assert main(['analyze', str(tmp_path / 'a')]) == X.OK
    assert main(['analyze', str(tmp_path / 'b'), '--no-figures']) == X.OK
    assert sorted(tmp_path.glob('a/*.png')) and not sorted(tmp_path.glob('b/*.png'))
    metrics = [json.loads((tmp_path / d / 'metrics.json').read_text()) for d in 'ab']
    assert metrics[0] == metrics[1]
    assert 'figures:' not in capsys.readouterr().out.split('metrics (')[-1]


def test_every_verdict_has_its_own_exit_code():
    from formation_tools.verdicts import EXIT_CODES
    assert len(set(EXIT_CODES.values())) == len(EXIT_CODES)
    assert not set(EXIT_CODES.values()) & {X.FAILED, X.BAD_PARAMETERS, X.INTERRUPTED}
    assert 400 / (2 * 300) > OVERLOAD_MISS_SHARE > 200 / (2 * 300)  # the cases straddle it


def test_deadline_misses_are_na_in_lockstep_and_a_paced_rate_not_held_is_named(tmp_path, capsys):
    _log(tmp_path / RUN_LOG, _pair(), mode=FLY_LOCKSTEP, rate=2.0,
         health={'deadline_misses': 0, 'real_time_factor': 1.31})
    code, metrics, err = _analyse(tmp_path, capsys)
    assert code == X.OK and metrics['verdict'] == 'completed'  # lockstep: slower, not different
    assert metrics['deadline_misses'] is None
    assert '--rate 2 was not held: the run achieved 1.31x' in err


def _tilted(roll):
    s = np.zeros(13)
    s[6], s[9] = np.sin(roll / 2), np.cos(roll / 2)
    return s


def test_crashed_vehicles_leave_the_altitude_centroid_and_tilt_metrics(tmp_path, capsys):
    """b crashes at tick 100 with a 76.6° roll and lies at z = 0; a flies at 1.2 m, level.
    Altitude and centroid count a only; the crashing tilt counts in max_tilt_deg."""
    sc = _pair()

    def states(k):
        s = np.stack([_tilted(0.0), _tilted(np.radians(10.0) if k < 100 else np.radians(76.6))])
        s[0, 0:3] = (0.5, 0.0, 1.2)
        s[1, 0:3] = (-0.5, 0.0, 1.0 if k < 100 else 0.0)
        return s

    def status(k):
        return [Status.FLYING, Status.FLYING if k < 100 else Status.CRASHED]
    _log(tmp_path / RUN_LOG, sc, states=states, status=status, events=[(100, 'vehicle_crashed', 'b')])
    code, m, _ = _analyse(tmp_path, capsys)
    assert code == X.VEHICLE_CRASHED and m['verdict'] == 'crashed'
    assert m['max_tilt_deg'] == pytest.approx(76.6)
    assert m['altitude_error_final_m'] == pytest.approx(0.2)  # a's, not b's 1 m on the ground
    assert m['formation_error_final_m'] is None  # one vehicle is no formation
    assert m['settling_time_1cm_s'] is None


def test_when_every_vehicle_crashed_nothing_is_measured_as_zero(tmp_path, capsys):
    sc = _pair()

    def status(k):
        return [Status.FLYING if k < 9 else Status.CRASHED] * 2

    def states(k):
        s = np.stack([_tilted(np.radians(3.0 * k))] * 2)
        s[:, 0:3] = ((0.5, 0.0, 1.0 - 0.1 * min(k, 9)), (-0.5, 0.0, 1.0 - 0.1 * min(k, 9)))
        return s
    _log(tmp_path / RUN_LOG, sc, states=states, status=status,
         events=[(9, 'vehicle_crashed', 'a'), (9, 'vehicle_crashed', 'b')])
    code, m, _ = _analyse(tmp_path, capsys)
    assert code == X.VEHICLE_CRASHED
    for key in ('altitude_error_final_m', 'altitude_error_max_steady_m', 'formation_error_final_m'):
        assert m[key] is None, key
    assert m['max_tilt_deg'] == pytest.approx(27.0)  # the crash tick's 27°, never after


@pytest.mark.parametrize('on_crash, verdict, code', [('continue', 'crashed', X.VEHICLE_CRASHED),
                                                      ('abort', 'aborted', X.RUN_ABORTED)])
def test_real_runs_that_crash_or_abort(tmp_path, capsys, on_crash, verdict, code):
    """λ = 50 on the paper's scenario crashes every vehicle in 0.1 s: the engine's own log."""
    data = shipped('paper_cyclic')
    data['gains']['lambda'] = 50.0
    data['timing']['duration'] = 1.0
    data.setdefault('safety', {})['on_crash'] = on_crash
    path = tmp_path / 'fast.yaml'
    path.write_text(yaml.safe_dump(data))
    assert main(['simulate', str(path), '--out', str(tmp_path / 'sim')]) == code
    m = json.loads((tmp_path / 'sim' / 'metrics.json').read_text())
    assert m['verdict'] == verdict
    if on_crash == 'continue':  # all crashed: nothing flies to be measured
        assert m['altitude_error_final_m'] is None and m['centroid_error_final_m'] is None
    else:  # the run stopped at the first crash; the others still fly and are measured
        assert m['altitude_error_final_m'] is not None and len(m['crashed_agents']) < 3
    assert m['max_tilt_deg'] > np.degrees(1.2)  # the envelope's 68.8° was passed by the crash tick


def test_a_real_log_cut_short_is_interrupted(tmp_path, capsys):
    from formation_log.recover import recover
    scenario = short_scenario(tmp_path, 2.0)
    assert main(['simulate', str(scenario), '--out', str(tmp_path / 'sim'), '--no-analysis']) == 0
    data = (tmp_path / 'sim' / RUN_LOG).read_bytes()
    (tmp_path / 'sim' / RUN_LOG).write_bytes(data[:len(data) // 2])
    recover(tmp_path / 'sim')
    capsys.readouterr()
    assert main(['analyze', str(tmp_path / 'sim'), '--no-figures']) == X.RUN_INTERRUPTED
    assert 'formation: interrupted: the log ends at' in capsys.readouterr().err


def test_a_real_run_whose_vehicle_hits_the_ground_is_crashed(tmp_path, capsys):
    """uav1 starts 0.3 m up diving at 4 m/s: its agent's climb command brakes it, yet it
    meets the ground faster than safety.max_impact_speed (2 m/s). Before the impact rule it
    stood on the ground FLYING and the run read completed."""
    from formation_log.reader import deserialize_all
    data = shipped('paper_cyclic')
    data['timing']['duration'] = 1.0
    data['initial']['uav1'] = {'position': [2.0, -1.0, 0.3], 'velocity': [0.0, 0.0, -4.0]}
    path = tmp_path / 'dive.yaml'
    path.write_text(yaml.safe_dump(data))
    assert main(['simulate', str(path), '--out', str(tmp_path / 'sim')]) == X.VEHICLE_CRASHED
    m = json.loads((tmp_path / 'sim' / 'metrics.json').read_text())
    assert m['verdict'] == 'crashed' and list(m['crashed_agents']) == ['uav1']
    assert m['crashed_agents']['uav1'] < 0.1
    events = deserialize_all(tmp_path / 'sim' / RUN_LOG, ['/formation/events'])['/formation/events']
    crash = next(msg for _, msg in events if msg.kind == 'vehicle_crashed')
    speed = float(crash.detail.split('hit the ground at ')[1].split()[0])
    assert 2.0 < speed < 4.0 + 9.81 * 0.3 / 4.0 and 'max_impact_speed 2 m/s' in crash.detail


def test_the_consensus_disagreement_counts_flying_vehicles_only(tmp_path, capsys):
    """b crashes far from a at tick 100: its frozen w no longer widens the spread; with no
    vehicle flying there is none to state."""
    sc = _pair()

    def states(k):
        s = np.stack([_tilted(0.0), _tilted(0.0)])
        s[0, 0:3] = (0.5, 0.0, 1.0)
        s[1, 0:3] = (-0.5, 0.0, 1.0) if k < 100 else (-3.0, 2.0, 0.0)
        return s

    def status(k):
        return [Status.FLYING, Status.FLYING if k < 100 else Status.CRASHED]
    _log(tmp_path / RUN_LOG, sc, states=states, status=status, events=[(100, 'vehicle_crashed', 'b')])
    _, m, _ = _analyse(tmp_path, capsys)
    assert m['consensus_disagreement_initial'] == pytest.approx(0.0, abs=1e-9)
    assert m['consensus_disagreement_final'] == 0.0  # a alone: no spread
