"""Faults injected for real: the failsafe, agent loss in the engine and a SIGKILLed agent
process in a lockstep flight (docs/faults.md)."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import numpy as np
import pytest

from formation_core.dynamics import Multirotor, VehicleParams, Wrench
from formation_core.engine import Engine
from formation_core.failsafe import FailsafeConfig, failsafe_commands
from formation_core.formation import formation_errors
from formation_core.rotation import euler_to_quat
from formation_core.scenario import load_scenario
from formation_log.reader import deserialize_all
from formation_tools.analysis import compute_metrics, load_run

from conftest import CONFIG
from ros_helpers import (fresh_domain, pids_mentioning, processes_mentioning, short_scenario,
                         terminate, wait_for)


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


def test_a_sigkilled_agent_is_declared_lost_and_the_lockstep_run_goes_on(tmp_path):
    scenario_path = short_scenario(tmp_path, 30.0)
    run_dir = tmp_path / 'fly'
    orchestrator = subprocess.Popen(['formation', 'fly', str(scenario_path), '--out', str(run_dir),
                                     '--domain', str(fresh_domain()), '--rate', '2.0'],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    start_new_session=True)
    try:
        sim_log = run_dir / 'logs' / 'sim.log'
        wait_for(lambda: sim_log.is_file() and 'run_started' in sim_log.read_text(), 90,
                 'the run to start')
        time.sleep(3.0)  # let it fly for a while (about 6 s of simulated time) first
        pids = pids_mentioning(str(run_dir.parent), 'formation_agent', '__ns:=/uav3')
        assert pids, 'no uav3 agent process'
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        out, err = orchestrator.communicate(timeout=180)
    finally:
        terminate(orchestrator)
    # the flight went on to the end; the dead node is named and the exit code says so
    assert orchestrator.returncode == 1, out + err
    assert 'node exited during the flight: /uav3/agent: killed by SIGKILL' in err
    assert 'formation fly: failed nodes: /uav3/agent' in err
    assert processes_mentioning(str(run_dir)) == []

    log = run_dir / 'run.mcap'
    events = [m for _, m in deserialize_all(log, ['/formation/events'])['/formation/events']]
    lost = [e for e in events if e.kind == 'agent_lost']
    assert [e.agent for e in lost] == ['uav3']
    loss_tick = int(round((lost[0].header.stamp.sec + lost[0].header.stamp.nanosec * 1e-9) * 100))
    assert 300 < loss_tick < 2500
    dropped = [e for e in events if e.kind == 'edge_dropped']
    assert [(e.agent, e.detail.split(':')[0]) for e in dropped] == [('uav1', 'uav3 -> uav1')]
    assert any(e.kind == 'run_complete' and 'lost agents 1' in e.detail for e in events)

    run = load_run(log)
    metrics = compute_metrics(run, settle_from=25.0)
    assert metrics['lost_agents'] == {'uav3': pytest.approx(loss_tick * 0.01)}
    assert metrics['formation_error_max_steady_m'] < 0.01  # uav1 and uav2 keep their shape
    uav3 = run.scenario.index('uav3')
    assert abs(run.positions[-1, uav3, 2]) < 0.05  # landed

    # from the loss on the run is deterministic: the engine with that loss tick gives it
    records = list(Engine(run.scenario, losses={'uav3': loss_tick}).run())
    engine = np.stack([r.states[:, :3] for r in records])
    assert np.abs(engine - run.positions).max() <= 1e-6

