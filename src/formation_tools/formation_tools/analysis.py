"""``formation analyze``: the numbers of a run, from its MCAP log alone.

The scenario is read back from the log's ``formation`` metadata record, so a log can be
studied without its scenario file. Every metric is defined in ``docs/metrics.md``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from formation_core.control import attitude_state, consensus_variables, drag_compensated, fixed_offset_chain
from formation_core.dynamics import POSITION, QUATERNION, VELOCITY
from formation_core.fleet import Status
from formation_core.formation import OffsetSchedule, ShapeChange
from formation_core.rotation import quat_to_euler
from formation_core.scenario import Scenario, ScenarioError, parse_scenario
from formation_core.tuning import GainChange
from formation_log.reader import (
    ODOMETRY_TYPE,
    POSE_TYPE,
    WRENCH_TYPE,
    LogError,
    LogSummary,
    decode,
    deserialize_all,
    read_log,
    read_series,
    summarize,
)
from formation_ros import topics as T
from formation_ros.layouts import WRENCH_THRUST, WRENCH_TORQUE
from formation_tools.run_data import RunData, crash_ticks, crashed_by, flying_centroid, formation_error_series
from formation_tools.run_metadata import free_running
from formation_tools.verdicts import Outcome, decide, rate_note

SETTLE_THRESHOLDS = (0.05, 0.01)
"""[m] formation-error levels whose settling times are reported"""


def scenario_of(path: Path, summary: LogSummary) -> Scenario:
    """The scenario stored in a log's ``formation`` metadata; LogError naming what the file holds instead."""
    record = summary.metadata.get('formation')
    if record is None or 'scenario_yaml' not in record:
        found = ', '.join(f'{t} [{ty}]' for t, (ty, _) in sorted(summary.topics.items())) or 'no topics'
        raise LogError(f'{path}: nothing formation-related in it (no "formation" metadata record; '
                       f'profile {summary.profile!r}, written by {summary.library!r}; found: {found})')
    try:
        return parse_scenario(record['scenario_yaml'], source=f'{path} (embedded scenario)')
    except ScenarioError as exc:
        raise LogError(str(exc)) from None


def _aligned(series, topics_by_agent: list[str], stamps: np.ndarray, columns: slice):
    """Values of each agent's topic at the given stamps (T, N, K), NaN where an agent sent
    nothing for a stamp (lost, crashed, not yet started); None if a topic is missing."""
    out = []
    for topic in topics_by_agent:
        s = series.get(topic)
        if s is None:
            return None
        idx = np.clip(np.searchsorted(s.stamps, stamps), 0, len(s.stamps) - 1)
        found = s.stamps[idx] == stamps
        values = s.values[idx, columns].astype(float)
        values[~found] = np.nan
        out.append(values)
    return np.stack(out, axis=1)


DECODED_TOPICS = (T.EVENTS, T.SHAPE, T.HEALTH)
"""the variable-layout topics the analysis decodes (with rclpy)"""


def load_run(path: str | Path) -> RunData:
    """A run log (MCAP) read for analysis in one pass over its chunks: the scenario it
    carries, the ground truth, commands, reference, events, shape changes and health."""
    path = Path(path)
    summary = summarize(path)
    scenario = scenario_of(path, summary)
    odometry = [T.vehicle_topic(a, T.ODOM) for a in scenario.agents]
    rotors = scenario.vehicle.has_rotors
    motors = [T.vehicle_topic(a, T.MOTORS) for a in scenario.agents] if rotors else []
    contents = read_log(path, series_types=[WRENCH_TYPE, POSE_TYPE, ODOMETRY_TYPE], stamps_only=odometry,
                        states=True, raw_topics=DECODED_TOPICS + tuple(motors))
    truth = contents.states
    if truth is None:
        raise LogError(f'{path}: no /formation/states in it (the simulator\'s ground truth, which '
                       'the analysis measures)')
    if sorted(truth.agents) != sorted(scenario.agents):
        raise LogError(f'{path}: /formation/states has {", ".join(truth.agents)}, the scenario '
                       f'{", ".join(scenario.agents)}')
    if len(truth.stamps) < 2:
        raise LogError(f'{path}: fewer than two ground-truth samples')
    messages = decode(contents, DECODED_TOPICS)
    rotor_speeds = _rotor_speeds(decode(contents, motors), motors, truth.stamps) if motors else None
    series = contents.series
    del contents  # the raw messages: decoded
    order = [truth.agents.index(a) for a in scenario.agents]
    stamps, states, status = truth.stamps, truth.states, truth.status
    if order != list(range(len(order))):
        states, status = states[:, order], status[:, order]
    del truth
    cmd = _aligned(series, [T.vehicle_topic(a, T.CMD) for a in scenario.agents], stamps, slice(0, 6))
    shape = shape_schedule(path, scenario, messages)
    times = stamps * 1e-9
    if shape.changes:
        offsets = np.stack([shape.offsets_at(t) for t in times])
    else:
        offsets = np.broadcast_to(scenario.offsets, (len(times),) + scenario.offsets.shape)
    w = _consensus_w(states, shape, times, scenario)
    reference = None
    ref = series.get(T.REFERENCE)
    if ref is not None:
        idx = np.clip(np.searchsorted(ref.stamps, stamps, side='right') - 1, 0, len(ref.stamps) - 1)
        reference = ref.values[idx, 0:3]
    return RunData(scenario=scenario, summary=summary, times=times,
                   positions=states[..., POSITION], quaternions=states[..., QUATERNION],
                   thrust=None if cmd is None else cmd[..., WRENCH_THRUST],
                   torque=None if cmd is None else cmd[..., WRENCH_TORQUE],
                   reference=reference, consensus_w=w, offsets=offsets, status=status,
                   flying=status == Status.FLYING, **_declared(messages, scenario),
                   stamps={topic: s.stamps for topic, s in series.items()}, rotor_speeds=rotor_speeds,
                   messages=messages)


def _rotor_speeds(decoded: dict[str, list], motors: list[str], stamps: np.ndarray) -> np.ndarray:
    """(T, N, 4) [rad/s] of the /<agent>/motors JointStates at ``stamps`` [ns] (NaN: none)."""
    out = np.full((len(stamps), len(motors), 4), np.nan)
    for column, topic in enumerate(motors):
        for _, msg in decoded.get(topic, []):
            row = np.searchsorted(stamps, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            if row < len(stamps) and len(msg.velocity) == 4:
                out[row, column] = msg.velocity
    return out


CONSENSUS_BLOCK = 2000
"""samples whose consensus variables are computed at once (bounds the temporaries)"""


def _consensus_w(states: np.ndarray, shape: OffsetSchedule, times: np.ndarray,
                 scenario: Scenario) -> np.ndarray:
    """w (T, N, 2) [m/s³] of the logged states (T, N, 13), as the agents compute it, in
    blocks of samples."""
    lam, n = scenario.gains.lam, scenario.n_agents
    fixed = None if shape.changes else fixed_offset_chain(scenario.offsets, lam)
    out = np.empty((len(times), n, 2))
    step = max(1, CONSENSUS_BLOCK // max(n, 1))
    for lo in range(0, len(times), step):
        hi = min(lo + step, len(times))
        if fixed is None:
            chains = np.concatenate([shape.chain(t, lam)[0] for t in times[lo:hi]])
        else:
            chains = np.tile(fixed, (hi - lo, 1))
        rows = states[lo:hi].reshape(-1, 13)
        att = attitude_state(rows)
        if scenario.gains.drag > 0.0:  # the chain the agents evaluate (docs/vehicle.md)
            att = drag_compensated(att, rows[:, VELOCITY][:, :2], scenario.gains.drag,
                                   scenario.vehicle.gravity)
        out[lo:hi] = consensus_variables(rows, chains, lam, scenario.vehicle.gravity,
                                         att).w.reshape(hi - lo, n, 2)
    return out


def _declared(messages: dict[str, list], scenario: Scenario) -> dict[str, dict[str, float]]:
    """When the simulator declared each agent lost and each vehicle crashed (its events):
    agent -> the first such time [s]."""
    out: dict[str, dict[str, float]] = {'losses': {}, 'crashes': {}}
    for _, msg in messages.get(T.EVENTS, []):
        key = {'agent_lost': 'losses', 'vehicle_crashed': 'crashes'}.get(msg.kind)
        if key is not None and msg.agent in scenario.agents:
            out[key].setdefault(msg.agent, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
    return out


def engine_faults(path: str | Path, scenario: Scenario) -> dict[str, dict[str, int]]:
    """The faults of a flown run as the in-process engine takes them (the ``losses`` and
    ``silent_from`` of formation_core.engine.Engine), from its events: the tick at which
    the simulator declared an agent lost, and the first tick for which that agent sent
    no sample (the tick the leader left it out of the centroid as silent, or the tick
    before its neighbours dropped its edges as silent). The first silence of each agent."""
    losses: dict[str, int] = {}
    leader: dict[str, int] = {}
    neighbours: dict[str, int] = {}
    for _, msg in deserialize_all(Path(path), [T.EVENTS]).get(T.EVENTS, []):
        tick = scenario.timing.tick_of(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        if msg.kind == 'agent_lost':
            losses.setdefault(msg.agent, tick)
        elif msg.kind == 'member_dropped' and 'silent' in msg.detail:
            leader.setdefault(msg.agent, tick)
        elif msg.kind == 'edge_dropped' and ' silent ' in msg.detail:
            sender = msg.detail.split(' -> ')[0]
            neighbours[sender] = min(neighbours.get(sender, tick), tick)
    silent = {a: leader[a] if a in leader else neighbours[a] - 1 for a in set(leader) | set(neighbours)}
    return {'losses': losses, 'silent_from': silent}


def shape_schedule(path: Path, scenario: Scenario, messages: dict[str, list] | None = None) -> OffsetSchedule:
    """The scenario's shape followed by every change logged on /formation/shape (read from
    ``path`` unless ``messages`` holds the decoded topic already)."""
    shape = OffsetSchedule(scenario.offsets)
    index = {a: i for i, a in enumerate(scenario.agents)}
    if messages is None:
        messages = deserialize_all(path, [T.SHAPE])
    for _, msg in messages.get(T.SHAPE, []):
        offsets = np.reshape(msg.offsets, (-1, 2))
        if sorted(msg.agents) != sorted(scenario.agents) or len(offsets) != len(msg.agents):
            raise LogError(f'{path}: shape change {msg.sequence} does not list every agent')
        order = np.empty((len(msg.agents), 2))
        for row, agent in enumerate(msg.agents):
            order[index[agent]] = offsets[row]
        shape = shape.then(ShapeChange(msg.start, msg.duration, order))
    return shape


def gain_changes(path: Path, messages: dict[str, list] | None = None) -> list[GainChange]:
    """Every gain change logged on /formation/gains (the leader's ~/set_gains), in order: what
    the engine needs to replay a tuned lockstep flight."""
    if messages is None:
        messages = deserialize_all(path, [T.GAINS])
    return [GainChange.of(msg.start, msg.names, msg.values) for _, msg in messages.get(T.GAINS, [])]


def settling_time(times: np.ndarray, error: np.ndarray, level: float) -> float | None:
    """First time after which ``error`` stays below ``level`` [s]; None if it never does."""
    above = np.nonzero(error >= level)[0]
    if len(above) == 0:
        return float(times[0])
    if above[-1] == len(error) - 1:
        return None
    return float(times[above[-1] + 1])


def health_metrics(path: Path | None, messages: dict[str, list] | None = None,
                   free: bool = True) -> dict[str, float | int | None]:
    """Deadline misses, real-time factor and neighbour-data age from /formation/health
    (read from ``path`` unless ``messages`` holds the decoded topic already). Deadline
    misses only where they can occur (``free``: a free-running run; None otherwise)."""
    if messages is None:
        assert path is not None
        messages = deserialize_all(path, [T.HEALTH])
    health = messages.get(T.HEALTH, [])
    out: dict[str, float | int | None] = {'deadline_misses': None, 'real_time_factor': None,
                                          'neighbour_age_p50_ms': None, 'neighbour_age_p99_ms': None,
                                          'neighbour_age_max_ticks': None,
                                          'tick_wall_p50_ms': None, 'tick_wall_p99_ms': None}
    p50s, p99s, max_ticks = [], [], []
    for _, msg in health:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == 'sim':
                out['deadline_misses'] = int(values.get('deadline_misses', 0)) if free else None
                out['real_time_factor'] = float(values.get('real_time_factor', 0.0))
                if 'tick_wall_p50_ms' in values:
                    out['tick_wall_p50_ms'] = float(values['tick_wall_p50_ms'])
                    out['tick_wall_p99_ms'] = float(values['tick_wall_p99_ms'])
            elif status.name.endswith('/agent') and values.get('neighbour_age_p50_ms'):
                p50s.append(float(values['neighbour_age_p50_ms']))
                p99s.append(float(values['neighbour_age_p99_ms']))
                if values.get('neighbour_age_max_ticks'):
                    max_ticks.append(int(values['neighbour_age_max_ticks']))
    # each report covers one window of the agent's health period: the run's p50 is the
    # median of the windows' medians, its p99 the worst window's p99
    out['neighbour_age_p50_ms'] = float(np.median(p50s)) if p50s else None
    out['neighbour_age_p99_ms'] = float(max(p99s)) if p99s else None
    out['neighbour_age_max_ticks'] = max(max_ticks) if max_ticks else None
    return out


def _defined(values: np.ndarray, reduce) -> float | None:
    """``reduce`` of the defined (not NaN) values; None when there are none."""
    kept = values[~np.isnan(values)]
    return float(reduce(kept)) if len(kept) else None


def _nanmax_rows(values: np.ndarray) -> np.ndarray:
    """(T,) the largest defined value of each row of ``values (T, N)``, NaN for a row with none."""
    defined = ~np.isnan(values)
    out = np.full(len(values), np.nan)
    rows = defined.any(axis=1)
    out[rows] = np.where(defined[rows], values[rows], -np.inf).max(axis=1)
    return out


def _number(value: float) -> float | None:
    """A metric value for metrics.json: None where it is undefined (NaN)."""
    return None if not np.isfinite(value) else float(value)


def outcome(run: RunData, health: dict) -> Outcome:
    """What the log says about how the run went, for :func:`verdicts.decide`."""
    meta = run.summary.metadata.get('formation', {})
    dt = run.scenario.timing.control_dt
    aborted = [msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
               for _, msg in run.messages.get(T.EVENTS, []) if msg.kind == 'run_aborted']
    return Outcome(last_tick=int(round(run.times[-1] / dt)), planned_ticks=run.scenario.timing.ticks,
                   aborted_at=min(aborted) if aborted else None, crashes=run.crashes, losses=run.losses,
                   agents=run.scenario.n_agents, flying_at_end=int(run.flying[-1].sum()),
                   free_running=free_running(meta.get('mode', '')),
                   deadline_misses=health.get('deadline_misses'),
                   vehicle_ticks=int(run.flying[1:].sum()), rate_asked=float(meta.get('rate', 0.0)),
                   rate_held=health.get('real_time_factor'))


def saturated_ticks(run: RunData) -> dict[str, int]:
    """agent -> control ticks on which its rotors could not make its command (the
    simulator's rotors_saturated / rotors_unsaturated events; a run of cut ticks still open
    at the end counts to the last sample)."""
    dt = run.scenario.timing.control_dt
    out = dict.fromkeys(run.scenario.agents, 0)
    since: dict[str, float] = {}
    for _, msg in run.messages.get(T.EVENTS, []):
        at = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if msg.kind == 'rotors_saturated' and msg.agent in out:
            since[msg.agent] = at
        elif msg.kind == 'rotors_unsaturated' and msg.agent in since:
            out[msg.agent] += int(round((at - since.pop(msg.agent)) / dt))
    for agent, at in since.items():
        out[agent] += int(round((run.times[-1] - at) / dt)) + 1
    return out


def compute_metrics(run: RunData, settle_from: float | None = None) -> dict:
    """Every metric of ``docs/metrics.md`` (values in SI units, None where not logged)."""
    sc, t = run.scenario, run.times
    err_max, err_rms = formation_error_series(run)
    # after a crash nothing counts as settled, and neither does a tick without a formation
    unsettled = np.where(crashed_by(run) | np.isnan(err_max), np.inf, err_max)
    settle = {f'settling_time_{int(round(level * 100))}cm_s': settling_time(t, unsettled, level)
              for level in SETTLE_THRESHOLDS}
    start = settle_from if settle_from is not None else (settle['settling_time_1cm_s'] or t[-1])
    late = t >= start
    cut = saturated_ticks(run) if sc.vehicle.has_rotors else None
    euler = quat_to_euler(run.quaternions)
    # the tilt that crashed a vehicle counts: its crash sample is the state that left the envelope
    tilted = run.flying | crash_ticks(run)
    tilt = np.where(tilted, np.abs(euler[..., :2]).max(axis=2), np.nan)
    altitude_err = _nanmax_rows(np.where(run.flying, np.abs(run.positions[..., 2] - sc.altitude), np.nan))
    health = health_metrics(None, run.messages, free_running(
        run.summary.metadata.get('formation', {}).get('mode', '')))
    how = outcome(run, health)
    judged, why = decide(how, sc.timing.control_dt)
    m = {
        'scenario': sc.name, 'agents': sc.n_agents, 'duration_s': float(t[-1] - t[0]),
        'samples': int(len(t)),
        'verdict': judged.value, 'verdict_reason': why, 'rate_note': rate_note(how),
        'formation_error_initial_m': _number(err_max[0]),
        'formation_error_final_m': _number(err_max[-1]),
        'formation_error_rms_final_m': _number(err_rms[-1]),
        **settle,
        'steady_state_from_s': float(start),
        'formation_error_max_steady_m': _defined(err_max[late], np.max),
        'formation_error_rms_steady_m': _defined(err_rms[late], lambda v: np.sqrt((v ** 2).mean())),
        'max_tilt_deg': _defined(np.degrees(tilt).ravel(), np.max),
        'altitude_error_final_m': _number(altitude_err[-1]),
        'altitude_error_max_steady_m': _defined(altitude_err[late], np.max),
        'lost_agents': {a: float(at) for a, at in sorted(run.losses.items())},
        'crashed_agents': {a: float(at) for a, at in sorted(run.crashes.items())},
        'saturated_ticks': cut,
        'saturated_ticks_total': None if cut is None else sum(cut.values()),
    }
    m.update(_centroid_metrics(run, late))
    m.update(health)
    m.update(_consensus_metrics(run))
    m.update(_effort_metrics(run))
    return m


def _centroid_metrics(run: RunData, late: np.ndarray) -> dict[str, float | None]:
    """The flying vehicles' centroid against the reference [m] (None without one);
    ``late``: the ticks of the steady state."""
    if run.reference is None:
        return {'centroid_error_final_m': None, 'centroid_error_max_steady_m': None,
                'centroid_error_rms_steady_m': None}
    c_err = np.linalg.norm(flying_centroid(run) - run.reference[:, :2], axis=1)
    return {'centroid_error_final_m': _number(c_err[-1]),
            'centroid_error_max_steady_m': _defined(c_err[late], np.max),
            'centroid_error_rms_steady_m': _defined(c_err[late], lambda v: np.sqrt((v ** 2).mean()))}


def _consensus_metrics(run: RunData) -> dict[str, float | None]:
    """The consensus states' spread over the vehicles flying the formation, as the
    formation error counts them (NaN: none flies)."""
    mask = run.flying[..., None]
    spread = (np.where(mask, run.consensus_w, -np.inf).max(axis=1)
              - np.where(mask, run.consensus_w, np.inf).min(axis=1)).max(axis=1)
    spread[~run.flying.any(axis=1)] = np.nan
    return {'consensus_disagreement_initial': _number(spread[0]),
            'consensus_disagreement_final': _number(spread[-1])}


def _effort_metrics(run: RunData) -> dict[str, float | None]:
    """Thrust about hover [N], torque [N m] and the control effort [N^2 s] (None when
    the log holds no commands); commands missing while an agent was lost are NaN and left
    out."""
    if run.thrust is None or run.torque is None:
        return {'thrust_deviation_rms_n': None, 'torque_rms_nm': None, 'control_effort_n2s': None}
    dt = np.diff(run.times).mean()
    hover = run.scenario.vehicle.hover_thrust
    return {'thrust_deviation_rms_n': float(np.sqrt(np.nanmean((run.thrust - hover) ** 2))),
            'torque_rms_nm': float(np.sqrt(np.nanmean((run.torque ** 2).sum(axis=2)))),
            'control_effort_n2s': float((np.nansum((run.thrust - hover) ** 2, axis=1) * dt).sum())}


def completeness(path: Path, run: RunData) -> dict[str, object]:
    """What the log lacks: per topic, the samples of a tick it should hold but does not
    (the ground truth every tick; the reference every tick of a run with a leader; each
    vehicle's odometry while it has not crashed; each agent's command while its vehicle
    flies, now and at the next tick), and what the recorder itself counted as lost."""
    ticks = np.round(run.times / run.scenario.timing.control_dt).astype(np.int64)
    full = np.arange(ticks[0], ticks[-1] + 1)
    expected: dict[str, np.ndarray] = {T.STATES: full}
    if run.reference is not None:
        expected[T.REFERENCE] = full
    status = run.status
    for i, agent in enumerate(run.scenario.agents):
        expected[T.vehicle_topic(agent, T.ODOM)] = ticks[status[:, i] != Status.CRASHED]
        flying = status[:, i] == Status.FLYING
        expected[T.vehicle_topic(agent, T.CMD)] = ticks[:-1][flying[:-1] & flying[1:]]
    present = run.stamps or {t: s.stamps for t, s in read_series(path, topics=list(expected)).items()}
    missing = {}
    for topic, wanted in expected.items():
        if topic == T.STATES:
            have = ticks
        elif topic in present:
            have = np.round(present[topic] / (run.scenario.timing.control_period_ns)).astype(np.int64)
        else:
            have = np.zeros(0, dtype=np.int64)
        count = int(len(np.setdiff1d(wanted, have)))
        if count:
            missing[topic] = count
    recording = run.summary.metadata.get('formation_recording', {})
    lost = json.loads(recording['lost_samples']) if 'lost_samples' in recording else {}
    return {'missing_samples': missing, 'missing_samples_total': sum(missing.values()),
            'lost_samples': lost}


ANALYSIS_STEPS = 4
"""what ``analyze`` reports to its ``progress``: load, metrics, completeness, figures"""


def analyze(path: str | Path, out_dir: str | Path | None = None, figures: bool = True,
            progress: Callable[[int, int], Any] | None = None) -> tuple[dict, list[Path]]:
    """Metrics (also written to ``metrics.json``) and figures of a run; ``progress(steps
    done, ANALYSIS_STEPS)`` after each step."""
    def step(done: int) -> None:
        if progress is not None:
            progress(done, ANALYSIS_STEPS)
    path = Path(path)
    out = Path(out_dir) if out_dir is not None else path.parent
    run = load_run(path)
    step(1)
    metrics = compute_metrics(run)
    step(2)
    metrics.update(completeness(path, run))
    step(3)
    meta = run.summary.metadata.get('formation', {})
    metrics['mode'] = meta.get('mode', '')
    out.mkdir(parents=True, exist_ok=True)
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2) + '\n')
    made: list[Path] = []
    if figures:
        from formation_tools.figures import make_figures
        made = make_figures(run, metrics, out)
    step(4)
    return metrics, made


def metrics_table(metrics: dict) -> str:
    """A short terminal table of the headline metrics."""
    rows = [
        ('verdict', metrics['verdict'].upper() if metrics['verdict'] != 'completed' else 'completed', ''),
        ('vehicles crashed at', ', '.join(f'{a} {t:.2f} s' for a, t in
                                          metrics['crashed_agents'].items()) or 'none', ''),
        ('formation error, initial', metrics['formation_error_initial_m'], 'm'),
        ('formation error, final (max pair)', metrics['formation_error_final_m'], 'm'),
        ('settling time to 5 cm', metrics['settling_time_5cm_s'], 's'),
        ('settling time to 1 cm', metrics['settling_time_1cm_s'], 's'),
        (f'formation error, max after {metrics["steady_state_from_s"]:.2f} s',
         metrics['formation_error_max_steady_m'], 'm'),
        ('centroid error vs reference, final', metrics['centroid_error_final_m'], 'm'),
        ('consensus disagreement, final', metrics['consensus_disagreement_final'], 'm/s^3'),
        ('max tilt', metrics['max_tilt_deg'], 'deg'),
        ('altitude error, final', metrics['altitude_error_final_m'], 'm'),
        ('thrust deviation from hover, rms', metrics['thrust_deviation_rms_n'], 'N'),
        ('torque, rms', metrics['torque_rms_nm'], 'N m'),
        ('neighbour-data age p50 / p99',
         None if metrics['neighbour_age_p50_ms'] is None else
         f'{metrics["neighbour_age_p50_ms"]:.3f} / {metrics["neighbour_age_p99_ms"]:.3f}', 'ms'),
        ('deadline misses', metrics['deadline_misses'], ''),
        ('real-time factor', metrics['real_time_factor'], 'x'),
        ('rotor-saturated ticks', 'n/a' if metrics.get('saturated_ticks') is None else
         ', '.join(f'{a} {n}' for a, n in metrics['saturated_ticks'].items()), ''),
        ('agents lost (failsafe) at', ', '.join(f'{a} {t:.2f} s' for a, t in
                                                metrics['lost_agents'].items()) or 'none', ''),
        ('samples missing from the log', metrics.get('missing_samples_total', 0), ''),
        ('wall time per tick p50 / p99',
         None if metrics['tick_wall_p50_ms'] is None else
         f'{metrics["tick_wall_p50_ms"]:.3f} / {metrics["tick_wall_p99_ms"]:.3f}', 'ms'),
    ]
    lines = []
    for name, value, unit in rows:
        if value is None:
            shown = 'n/a'
        elif isinstance(value, str):
            shown = value
        elif isinstance(value, int):
            shown = str(value)
        else:
            shown = f'{value:.4g}' if abs(value) >= 1e-3 or value == 0 else f'{value:.3e}'
        lines.append(f'  {name:<42} {shown:>14} {unit}')
    return '\n'.join(lines)
