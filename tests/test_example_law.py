"""The example law of examples/laws (docs/laws.md) against its own theory, flown by the
engine on the 6-DOF vehicle: where leaderless agents meet, and how fast they agree."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import CONFIG, shipped
from scipy.linalg import expm

from formation_core.controller import controller_config
from formation_core.engine import Engine
from formation_core.law import LawError, error_chain, law_params, load_law
from formation_core.scenario import ScenarioError, parse_scenario

LAW = 'formation_example_laws.high_order:HighOrderConsensus'


def _leaderless(edges: list[list[str]], seed: int, duration: float = 30.0) -> tuple[dict, np.ndarray, np.ndarray]:
    """The example scenario without its leader and reference, on ``edges``, from level
    flight at random positions and velocities; returns (data, e(0) (N, 2), ė(0) (N, 2))."""
    data = shipped('high_order_cyclic')
    data['leader'] = None
    data.pop('reference')
    data['graph'] = {'directed': True, 'edges': edges}
    # 250 Hz: the meeting point is a continuous-time claim, and the control period moves it
    data['timing'] = {'duration': duration, 'control_rate': 250.0, 'physics_rate': 1000.0}
    rng = np.random.default_rng(seed)
    for agent in data['agents']:
        data['initial'][agent] = {'position': [float(v) for v in rng.uniform(-0.3, 0.3, 2)] + [1.0],
                                  'velocity': [float(v) for v in rng.uniform(-0.2, 0.2, 2)] + [0.0]}
    scenario = parse_scenario(yaml.safe_dump(data))
    p0 = np.array([data['initial'][a]['position'][:2] for a in scenario.agents])
    v0 = np.array([data['initial'][a]['velocity'][:2] for a in scenario.agents])
    return data, p0 - scenario.offsets, v0


def _left_null_vector(scenario) -> np.ndarray:
    """ν with ν L = 0, Σ ν = 1 (the graph has a spanning tree: ν is unique)."""
    values, vectors = np.linalg.eig(scenario.graph.laplacian.T)
    nu = np.real(vectors[:, np.argmin(np.abs(values))])
    return nu / nu.sum()


@pytest.mark.parametrize('edges, weights_described', [
    ([['uav1', 'uav2'], ['uav2', 'uav3'], ['uav3', 'uav1']], 'balanced cycle: the plain mean'),
    ([['uav1', 'uav2'], ['uav2', 'uav3']], 'chain from uav1: uav1 alone'),
])
def test_leaderless_agents_meet_where_the_conserved_quantity_says(edges, weights_described):
    """ν · (e⃛ + κ₃ ë + κ₂ ė + κ₁ e) is conserved, so from level flight (ë = e⃛ = 0) the
    agents meet at e* = ν · (e(0) + κ₂/κ₁ ė(0)). A law without the own damping it claims,
    or coupling with the wrong sign, meets elsewhere or not at all."""
    data, e0, v0 = _leaderless(edges, seed=3)
    scenario = parse_scenario(yaml.safe_dump(data))
    p = dict(scenario.law_params)
    nu = _left_null_vector(scenario)
    predicted = nu @ (e0 + p['kappa2'] / p['kappa1'] * v0)
    without_velocities = nu @ e0
    assert np.linalg.norm(predicted - without_velocities) > 0.1, weights_described  # not a trivial claim
    *_, last = Engine(scenario).run()
    final = last.states[:, 0:2] - scenario.offsets
    assert np.abs(final - predicted).max() < 2e-3, (weights_described, final, predicted)


def _closed_loop(laplacian: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """The law's linear closed loop on the four-integrator chains of one axis, state
    (e, ė, ë, e⃛) of every agent: ξ̇ = (I ⊗ (A - b κᵀ) - L ⊗ b γᵀ) ξ. Its eigenvalues are
    the roots of s⁴ + (κ₃ + μγ₃) s³ + (κ₂ + μγ₂) s² + (κ₁ + μγ₁) s + μγ₀ over the
    eigenvalues μ of L."""
    chain = np.diag(np.ones(3), 1)
    b = np.eye(4)[:, 3:]
    kappa = np.array([[0.0, p['kappa1'], p['kappa2'], p['kappa3']]])
    gamma = np.array([[p['gamma0'], p['gamma1'], p['gamma2'], p['gamma3']]])
    n = len(laplacian)
    return np.kron(np.eye(n), chain - b @ kappa) - np.kron(laplacian, b @ gamma)


def test_the_disagreement_follows_the_linear_closed_loop_whose_poles_the_theory_gives():
    """From the flight's own state at 6 s, the linear closed loop (its eigenvalues: the
    per-mode roots of the theory) predicts the shape error of the next 12 s, over which it
    falls 300-fold, within 2 % of its size at each time (measured: 0.5 % at most): the 6-DOF vehicle under the paper's
    linearisation is the four-integrator chain the law is designed on."""
    data, *_ = _leaderless([['uav1', 'uav2'], ['uav2', 'uav3'], ['uav3', 'uav1']], seed=5, duration=18.0)
    scenario = parse_scenario(yaml.safe_dump(data))
    p = dict(scenario.law_params)
    matrix = _closed_loop(scenario.graph.laplacian, p)
    mu = np.linalg.eigvals(scenario.graph.laplacian)
    roots = np.concatenate([np.roots([1.0, p['kappa3'] + m * p['gamma3'], p['kappa2'] + m * p['gamma2'],
                                      p['kappa1'] + m * p['gamma1'], m * p['gamma0']]) for m in mu])
    assert np.allclose(np.sort_complex(np.linalg.eigvals(matrix)), np.sort_complex(roots), atol=1e-6)
    config = controller_config(scenario, scenario.agents)
    records = list(Engine(scenario).run())
    start = next(i for i, r in enumerate(records) if r.time >= 6.0)
    chain0 = error_chain(config, records[start].tick, records[start].measured)  # (4, N, 2)
    for r in records[start::250]:
        predicted = np.stack([expm(matrix * (r.time - records[start].time)) @ chain0[:, :, axis].T.ravel()
                              for axis in (0, 1)], axis=-1).reshape(-1, 4, 2)[:, 0]  # e (N, 2)
        flown = r.states[:, 0:2] - scenario.offsets

        def spread(e):
            return e - e.mean(axis=0)
        size = np.linalg.norm(spread(flown))
        assert np.linalg.norm(spread(predicted) - spread(flown)) < 0.02 * size, (r.time, size)
    assert np.linalg.norm(spread(flown)) < np.linalg.norm(spread(chain0[0])) / 300


def test_the_scenario_names_the_law_and_its_parameters_are_checked_with_key_paths():
    law = load_law(LAW)
    assert law.shares[:4] == ('w_x', 'w_y', 'rate_x', 'rate_y')
    assert law_params(law, {})['gamma0'] == law.parameters['gamma0'].default
    with pytest.raises(LawError, match=r'controller.params.kappa1: must be in \[0.001, 100\]'):
        law_params(law, {'kappa1': 0.0})
    data = shipped('high_order_cyclic')
    for change, expected in [
        ({'law': 'formation_example_laws.high_order:Nope'}, "controller.law: module "
                                                             "'formation_example_laws.high_order' has no 'Nope'"),
        ({'law': 'no_such_package.laws:Law'}, "controller.law: cannot import module 'no_such_package.laws'"),
        ({'law': LAW, 'params': {'gamma9': 1.0}}, 'controller.params.gamma9: HighOrderConsensus has no such'),
        ({'law': LAW, 'params': {'gamma1': 'fast'}}, "controller.params.gamma1: must be a finite number"),
    ]:
        with pytest.raises(ScenarioError) as raised:
            parse_scenario(yaml.safe_dump(dict(data, controller=change)))
        assert expected in str(raised.value), (change, str(raised.value))


def test_the_law_and_its_parameters_are_the_nodes_parameters_with_their_ranges():
    """What ``formation fly`` and ``formation params`` hand every agent (and the leader
    node, which decodes the agents' samples by the law's names)."""
    from formation_ros.params import law_specs, scenario_params
    scenario = parse_scenario((CONFIG / 'high_order_cyclic.yaml').read_text())
    params = scenario_params(scenario)
    agent = params['/uav2/agent']
    assert agent['law'] == LAW and params['/leader']['law'] == LAW
    assert {k: v for k, v in agent.items() if k.startswith('law.')} == {
        f'law.{name}': value for name, value in scenario.law_params}
    kappa1 = next(s for s in law_specs(load_law(LAW)) if s.name == 'law.kappa1')
    descriptor = kappa1.descriptor()
    assert descriptor.read_only and descriptor.floating_point_range[0].from_value == 1e-3

