"""The sampled closed loop (formation_core.sampled, `formation check`) against an
independent discretisation and against the nonlinear engine."""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
import yaml
from conftest import CONFIG, shipped
from scipy.linalg import expm

from formation_core.engine import Engine, simulate_positions
from formation_core.rotation import quat_to_euler
from formation_core.sampled import _zoh_chain, chain_gain, sampled_loop
from formation_core.scenario import parse_scenario


def test_zoh_chain_is_the_exact_discretisation():
    for order, period in ((2, 0.01), (4, 0.01), (4, 0.3)):
        a = np.diag(np.ones(order - 1), 1)
        block = np.zeros((order + 1, order + 1))
        block[:order, :order] = a
        block[order - 1, order] = 1.0
        exact = expm(block * period)
        got_a, got_b = _zoh_chain(order, period)
        assert np.allclose(got_a, exact[:order, :order], atol=1e-14)
        assert np.allclose(got_b, exact[:order, order], atol=1e-14)


@pytest.mark.parametrize('lam, mu', [(1.0, 1.5 - 0.866j), (3.0, 0.4), (2.0, 0.0)])
def test_sampled_poles_tend_to_the_continuous_design_as_the_period_shrinks(lam, mu):
    """The laws place each mode's poles at −λ (three) and −μ (control.py's design); sampled
    at T they are z = e^{sT}: the characteristic polynomial of log(z) / T is (s + λ)³ (s + μ)
    up to O(T)."""
    period = 1e-4
    a, b = _zoh_chain(4, period)
    z = np.linalg.eigvals(a + np.outer(b, chain_gain(lam, mu)))
    flown = np.poly(np.log(z.astype(complex)) / period)
    designed = np.poly([-lam, -lam, -lam, -mu])
    assert np.allclose(flown, designed, rtol=1e-2, atol=1e-2 * lam ** 3), (flown, designed)


def _paper(lam: float, near_hover: bool = False, duration: float = 4.0):
    data = shipped('paper_cyclic')
    data['gains']['lambda'] = lam
    data['timing']['duration'] = duration
    if near_hover:  # 1 mm from the formation, at rest: the linear regime
        offsets = {a: list(d) for a, d in zip(data['agents'], parse_scenario(
            yaml.safe_dump(data)).offsets.tolist(), strict=True)}
        data['initial'] = {a: {'position': [offsets[a][0] + 0.001 * (i + 1), offsets[a][1], 1.0]}
                           for i, a in enumerate(data['agents'])}
    return parse_scenario(yaml.safe_dump(data))


@pytest.mark.parametrize('lam, diverges', [(65.0, False), (70.0, True)])
def test_the_stability_boundary_at_100_hz_is_where_the_nonlinear_engine_finds_it(lam, diverges):
    """Near hover the nonlinear vehicle is the four-integrator chain: the sampled loop puts
    the boundary between λ = 65 (|z| < 1) and 70 (|z| > 1) at 100 Hz. The engine's vehicles
    never reach their torque limit at 65; at 70 the growing mode is held only by it, at full
    torque on most ticks (measured: 0 and 370 of 400)."""
    scenario = _paper(lam, near_hover=True)
    loop = sampled_loop(scenario)
    assert (loop.horizontal >= 1.0) == diverges, loop
    limit = max(scenario.vehicle.max_torque)
    saturated = sum(np.abs(r.torque).max() >= 0.999 * limit for r in Engine(scenario).run(400))
    assert (saturated > 200) if diverges else saturated == 0, saturated


def test_the_predicted_initial_tilt_is_the_engines_when_the_loop_is_linear():
    """λ = 1 on the paper's initial states: the sampled linear loop's peak tilt against the
    nonlinear vehicle's (within 10 %; the README quotes 1.4°)."""
    scenario = _paper(1.0, duration=10.0)
    predicted = sampled_loop(scenario).peak_tilt
    _, states = simulate_positions(scenario)
    euler = quat_to_euler(states[..., 6:10].reshape(-1, 4))
    flown = float(np.abs(euler[:, :2]).max())
    assert math.isclose(predicted, flown, rel_tol=0.1), (predicted, flown)


@pytest.mark.flight
def test_check_warns_that_lambda_50_crashes_at_100_hz_and_the_engine_agrees(tmp_path):
    scenario = _paper(50.0, duration=1.0)
    path = tmp_path / 'fast.yaml'
    path.write_text(scenario.source_text)
    out = subprocess.run(['formation', 'check', str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert 'warning: gains.lambda: from the initial states the loop asks for' in out.stderr
    assert 'expect crashes' in out.stderr
    _, states = simulate_positions(scenario, 20)
    euler = quat_to_euler(states[-1][:, 6:10])
    assert (np.abs(euler[:, :2]).max(axis=1) > scenario.safety.max_tilt).all() or \
        not np.isfinite(states[-1]).all()
    calm = subprocess.run(['formation', 'check', str(CONFIG / 'paper_cyclic.yaml')], capture_output=True,
                          text=True, timeout=60)
    assert calm.returncode == 0 and calm.stderr == '' and 'largest |z| 0.99' in calm.stdout


@pytest.mark.flight
def test_check_of_a_500_agent_scenario_stays_readable(tmp_path):
    """Lists are cut to a dozen entries, the spectrum says it was not computed (no empty
    list, no nan), and the sampled loop is still judged (Gershgorin circles)."""
    n = 500
    agents = [f'uav{i}' for i in range(1, n + 1)]
    data = shipped('paper_cyclic')
    data['agents'] = agents
    data['graph'] = {'directed': False, 'edges': [[agents[i], agents[(i + 1) % n]] for i in range(n)]}
    data['formation'] = {'offsets': {a: [float(i), 0.0] for i, a in enumerate(agents)}}
    data['initial'] = {a: {'position': [float(i), 0.5, 0.0]} for i, a in enumerate(agents)}
    path = tmp_path / 'ring500.yaml'
    path.write_text(yaml.safe_dump(data))
    out = subprocess.run(['formation', 'check', str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) <= 12 and max(len(line) for line in lines) < 400, lines
    assert 'agents (500): uav1, uav2' in out.stdout and 'uav500 (489 not shown)' in out.stdout
    assert 'not computed above 400 agents' in out.stdout and 'nan' not in out.stdout
    assert 'largest |z| 0.99' in out.stdout and '(stable;' in out.stdout
