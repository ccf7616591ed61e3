"""Control laws against the theory of the paper (with the errata applied)."""

import subprocess
import sys

import numpy as np
import pytest
import yaml

from formation_core.control import (
    ConsensusVariables,
    ControlGains,
    attitude_state,
    commands,
    consensus_variables,
    disagreement,
    fixed_offset_chain,
    kernel_backend,
    linearizing_torque,
)
from formation_core.controller import FormationController, controller_config
from formation_core.dynamics import VehicleParams, hover_state, state_derivative
from formation_core.engine import Engine
from formation_core.fleet import initial_states
from formation_core.paper_law import PAPER_SHARES, PREDICTION_HORIZON, predict_numpy
from formation_core.rotation import (
    euler_rate_matrix,
    euler_rate_matrix_derivative,
    euler_rate_matrix_inverse,
    euler_to_quat,
    quat_to_euler,
)
from formation_core.scenario import parse_scenario

PARAMS = VehicleParams()


def test_feedback_linearisation_gives_phi_ddot_equal_tau_tilde():
    rng = np.random.default_rng(5)
    n = 200
    state = hover_state(rng.normal(size=(n, 3)))
    euler = rng.uniform([-0.6, -0.6, -3.0], [0.6, 0.6, 3.0], (n, 3))
    state[:, 6:10] = euler_to_quat(euler)
    state[:, 10:13] = rng.uniform(-2.0, 2.0, (n, 3))
    tau = rng.uniform(-5.0, 5.0, (n, 3))
    euler_now = quat_to_euler(state[:, 6:10])
    h = euler_rate_matrix(euler_now)
    rate = np.einsum('nij,nj->ni', h, state[:, 10:13])
    torque = linearizing_torque(state, euler_now, rate, tau, PARAMS)
    omega_dot = state_derivative(state, np.zeros(n), torque, PARAMS)[:, 10:13]
    h_dot = euler_rate_matrix_derivative(euler_now, rate)
    phi_ddot = np.einsum('nij,nj->ni', h_dot, state[:, 10:13]) + np.einsum('nij,nj->ni', h, omega_dot)
    assert np.abs(phi_ddot - tau).max() < 1e-9

    # The paper's printed order H^-1 J does not linearise (J is not a multiple of I).
    inertia = np.asarray(PARAMS.inertia)
    inner = tau - np.einsum('nij,nj->ni', h_dot, state[:, 10:13])
    printed = (np.cross(state[:, 10:13], state[:, 10:13] * inertia)
               + np.einsum('nij,nj->ni', euler_rate_matrix_inverse(euler_now), inertia * inner))
    omega_dot_p = state_derivative(state, np.zeros(n), printed, PARAMS)[:, 10:13]
    phi_ddot_p = np.einsum('nij,nj->ni', h_dot, state[:, 10:13]) + np.einsum('nij,nj->ni', h, omega_dot_p)
    assert np.abs(phi_ddot_p - tau).max() > 1e-2


def _chain_closed_loop(scenario) -> np.ndarray:
    """Jacobian of the x-axis chains (x, ẋ, θ, θ̇) of every agent, rows agent-major,
    under the controller itself (formation_core.controller.FormationController: its
    neighbour sum, weights and prediction, as the engine and the nodes run it).

    Linear model ẍ = g θ, θ̈ = τ̃_θ, with τ̃_θ recovered from the controller's torque through
    the exact linearisation. The neighbours' samples are of the tick before, from the same
    state: at the scenario's control rate (set high here) the one-period prediction is
    negligible, and the loop is the paper's continuous-time one.
    """
    n = scenario.n_agents
    vehicle = scenario.vehicle
    g = vehicle.gravity

    def theta_accel(chain):
        state = hover_state(np.zeros((n, 3)))
        state[:, 0] = chain[0::4]
        state[:, 3] = chain[1::4]
        euler = np.zeros((n, 3))
        euler[:, 1] = chain[2::4]
        state[:, 6:10] = euler_to_quat(euler)
        state[:, 11] = chain[3::4] / np.cos(euler[:, 0])  # θ̇ = cos φ Q at φ = 0
        controller = FormationController(controller_config(scenario, scenario.agents, kernels='light'))
        before = controller.command(0, state)
        for row, agent in enumerate(scenario.agents):
            if agent in controller.senders:
                controller.deliver(agent, before.sample(row, 0))
        torque = controller.command(1, state).torque
        euler_now = quat_to_euler(state[:, 6:10])
        rate = np.einsum('nij,nj->ni', euler_rate_matrix(euler_now), state[:, 10:13])
        omega_dot = state_derivative(state, np.zeros(n), torque, vehicle)[:, 10:13]
        h_dot = euler_rate_matrix_derivative(euler_now, rate)
        phi_ddot = (np.einsum('nij,nj->ni', h_dot, state[:, 10:13])
                    + np.einsum('nij,nj->ni', euler_rate_matrix(euler_now), omega_dot))
        return phi_ddot[:, 1]

    def flow(chain):
        out = np.empty_like(chain)
        out[0::4] = chain[1::4]
        out[1::4] = g * chain[2::4]
        out[2::4] = chain[3::4]
        out[3::4] = theta_accel(chain)
        return out

    size = 4 * n
    jac = np.empty((size, size))
    step = 1e-6
    base = flow(np.zeros(size))  # the offsets shift the equilibrium, not the Jacobian
    for k in range(size):
        e = np.zeros(size)
        e[k] = step
        jac[:, k] = (flow(e) - base - (flow(-e) - base)) / (2 * step)
    return jac


def _weighted_unbalanced(cyclic_data) -> dict:
    """paper_cyclic with a weighted, unbalanced, strongly connected graph (a directed cycle
    plus one weighted chord), no leader, a control rate high enough to be continuous."""
    data = dict(cyclic_data)
    data['leader'] = None
    data.pop('reference')
    data['graph'] = {'directed': True, 'edges': [['uav1', 'uav2', 1.0], ['uav2', 'uav3', 2.0],
                                                 ['uav3', 'uav1', 0.5], ['uav1', 'uav3', 1.5]]}
    data['timing'] = {'duration': 1.0, 'control_rate': 10000.0, 'physics_rate': 10000.0}
    return data


@pytest.mark.parametrize('graph', ['paper_cycle', 'weighted_unbalanced'])
def test_linearised_closed_loop_has_the_predicted_eigenvalues(cyclic_data, graph):
    """The chains' poles are −λ (three per agent) and −eig(L) for the scenario's weighted
    Laplacian L: the controller's neighbour sum is the paper's, weights included (halve
    them and the consensus poles halve)."""
    data = _weighted_unbalanced(cyclic_data)
    if graph == 'paper_cycle':
        data['graph'] = cyclic_data['graph']
    scenario = parse_scenario(yaml.safe_dump(data))
    lam = scenario.gains.lam
    eig = np.linalg.eigvals(_chain_closed_loop(scenario))
    laplacian = scenario.graph.laplacian
    expected = np.concatenate([np.full(3 * scenario.n_agents, -lam), -np.linalg.eigvals(laplacian)])
    # match each predicted eigenvalue to a computed one (triple roots: accuracy ~ eps^(1/3))
    remaining = list(eig)
    for value in expected:
        best = min(range(len(remaining)), key=lambda i: abs(remaining[i] - value))
        assert abs(remaining[best] - value) < 2e-3, (value, eig)
        remaining.pop(best)


def test_leaderless_consensus_meets_at_mean_w0_over_lambda_cubed(cyclic_data):
    data = dict(cyclic_data)
    data['leader'] = None
    data.pop('reference')
    # the claim is continuous-time; sampling moves the meeting point by about 0.08 m/s times
    # the control period (measured: 9e-5 m at 1 kHz, 3.3e-4 m at 250 Hz, 8e-4 m at 100 Hz),
    # well inside the tolerance at 250 Hz; the meeting is complete by 20 s
    data['timing'] = {'duration': 20.0, 'control_rate': 250.0, 'physics_rate': 1000.0}
    rng = np.random.default_rng(2)
    for agent in data['agents']:
        data['initial'][agent] = {'position': [float(v) for v in rng.uniform(-0.3, 0.3, 2)] + [1.0],
                                  'velocity': [float(v) for v in rng.uniform(-0.2, 0.2, 2)] + [0.0]}
    scenario = parse_scenario(yaml.safe_dump(data))
    start = initial_states(scenario.initial)
    w0 = consensus_variables(start, fixed_offset_chain(scenario.offsets, scenario.gains.lam),
                             scenario.gains.lam, scenario.vehicle.gravity).w
    predicted = w0.mean(axis=0) / scenario.gains.lam ** 3
    mean_position = start[:, 0:2].mean(axis=0)
    assert np.linalg.norm(predicted - mean_position) > 0.1  # the claim is not a trivial one
    *_, last = Engine(scenario).run()
    final = last.states[:, 0:2] - scenario.offsets
    assert np.abs(final - predicted).max() < 2e-3, (final, predicted)


def _yaw_meeting_point(data: dict, yaws: tuple[float, ...]) -> np.ndarray:
    """Final yaws [rad] of a 30 s engine run started at rest at ``yaws``."""
    data = dict(data, initial={a: dict(data['initial'][a], euler=[0.0, 0.0, y])
                               for a, y in zip(data['agents'], yaws, strict=True)})
    data['timing'] = {'duration': 30.0}
    *_, last = Engine(parse_scenario(yaml.safe_dump(data))).run()
    return attitude_state(last.states).euler[:, 2]


YAWS = (0.6, -0.4, 0.1)


def test_yaw_consensus_meets_at_the_average_on_a_balanced_graph(cyclic_data):
    """(57) summed over a balanced graph (the directed cycle: in-degree = out-degree) gives
    Σψ̈ = -λ_ψ Σψ̇, so from rest the mean yaw is conserved: the vehicles meet at the mean
    of their initial yaws (0.1 rad here; a law driving yaw to 0, or to the leader's, fails)."""
    yaw = _yaw_meeting_point(cyclic_data, YAWS)
    assert np.abs(yaw - np.mean(YAWS)).max() < 1e-4, yaw


def test_yaw_consensus_meets_at_the_roots_yaw_on_a_directed_chain(cyclic_data):
    """On uav1 -> uav2 -> uav3 the left null vector of the Laplacian is e_1: uav1 hears no
    one, and the others meet at its yaw (0.6 rad), not at the average. Leaderless: the
    centroid term (77) needs a balanced graph."""
    data = dict(cyclic_data, leader=None,
                graph={'directed': True, 'edges': [['uav1', 'uav2'], ['uav2', 'uav3']]})
    data.pop('reference')
    yaw = _yaw_meeting_point(data, YAWS)
    assert np.abs(yaw - YAWS[0]).max() < 1e-4, yaw


def _altitude_step(data: dict, a1: float, a2: float, start: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """A 6 s engine run of the paper's vehicles already in formation at ``start`` [m] under
    the altitude gains (a1 [N s/m], a2 [N/m]): times (T,) [s] and altitudes (T, N) [m]."""
    offsets = parse_scenario(yaml.safe_dump(data)).offsets
    data = dict(data, gains=dict(data['gains'], altitude={'a1': a1, 'a2': a2}),
                initial={a: {'position': [float(x), float(y), start]}
                         for a, (x, y) in zip(data['agents'], offsets, strict=True)},
                timing={'duration': 6.0})
    records = list(Engine(parse_scenario(yaml.safe_dump(data))).run())
    return np.array([r.time for r in records]), np.array([r.states[:, 2] for r in records])


@pytest.mark.parametrize('a1, a2', [(0.12, 0.12), (0.06, 0.3)])
def test_the_altitude_law_gives_the_second_order_response_of_its_gains(cyclic_data, a1, a2):
    """(20) makes ``m z̈ = -a1 ż - a2 (z - z^d)`` near hover: poles of m s² + a1 s + a2.
    The paper's gains (m = 0.03 kg) give a double pole at -2 (no overshoot); a1 = 0.06,
    a2 = 0.3 give -1 ± 3j: overshoot exp(-πζ/√(1-ζ²)) = 35 % at t = π/ω_d. The 0.2 m step
    flown by the nonlinear engine (100 Hz, ZOH) follows the continuous response within
    2.5 % of the step."""
    times, z = _altitude_step(cyclic_data, a1, a2)
    mass, step = PARAMS.mass, 0.2
    wn, zeta = np.sqrt(a2 / mass), a1 / (2.0 * np.sqrt(a2 * mass))
    if zeta < 1.0:
        wd = wn * np.sqrt(1.0 - zeta ** 2)
        expected = 1.0 - step * np.exp(-zeta * wn * times) * (np.cos(wd * times)
                                                               + zeta * wn / wd * np.sin(wd * times))
    else:
        expected = 1.0 - step * (1.0 + wn * times) * np.exp(-wn * times)
    assert np.abs(z - expected[:, None]).max() < 0.025 * step
    overshoot = (z.max(axis=0) - 1.0) / step
    if zeta < 1.0:
        assert np.abs(overshoot - np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta ** 2))).max() < 0.015
        assert np.abs(times[z.argmax(axis=0)] - np.pi / wd).max() <= 0.02
    else:
        assert overshoot.max() < 1e-3


@pytest.mark.parametrize('kernels', ['loops', 'compiled'])
def test_control_kernels_equal_the_numpy_reference(kernels):
    """Tilted, yawing, spinning vehicles and commands that saturate some torques."""
    rng = np.random.default_rng(7)
    n = 50
    states = np.zeros((n, 13))
    states[:, :6] = rng.normal(size=(n, 6))
    euler = rng.uniform(-0.6, 0.6, size=(n, 3)) * np.array([1.0, 1.0, 5.0])
    states[:, 6:10] = euler_to_quat(euler)
    states[:, 10:13] = rng.normal(scale=2.0, size=(n, 3))
    states[:5, 10:13] *= 100.0  # gyroscopic torques beyond the limits
    u_bar, offset_rate = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    yaw_term, altitude = rng.normal(size=n), rng.uniform(0.5, 2.0, size=n)
    gains = ControlGains(lam=1.3, altitude_a1=0.12, altitude_a2=0.1, yaw_damping=1.5,
                         centroid_k=0.5, centroid_saturation=1.0)
    params = VehicleParams()
    fast, slow = attitude_state(states, kernels), attitude_state(states, 'numpy')
    loops = attitude_state(states, 'loops')
    for field in ('euler', 'euler_rate', 'tilt', 'tilt_rate', 'body_tilt', 'body_tilt_rate'):
        np.testing.assert_allclose(getattr(fast, field), getattr(slow, field), rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(getattr(fast, field), getattr(loops, field))
    for rate in (offset_rate, None):
        thrust, torque = commands(states, u_bar, rate, yaw_term, altitude, gains, params,
                                  kernels=kernels)
        thrust_ref, torque_ref = commands(states, u_bar, rate, yaw_term, altitude, gains, params,
                                          kernels='numpy')
        np.testing.assert_allclose(thrust, thrust_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(torque, torque_ref, rtol=1e-12, atol=1e-15)
        saturated = np.abs(torque_ref) >= np.asarray(params.max_torque)
        assert saturated.any() and (~saturated).any()
        # the engine compiles above FEW_ROWS vehicles, a node runs the loops: bit for bit
        loops = commands(states, u_bar, rate, yaw_term, altitude, gains, params, kernels='loops')
        np.testing.assert_array_equal(thrust, loops[0])
        np.testing.assert_array_equal(torque, loops[1])


@pytest.mark.parametrize('kernels', ['loops', 'compiled'])
def test_consensus_kernels_equal_the_numpy_reference(kernels):
    """w, the neighbour sums (yaw differences across ±π, unequal weights, a receiver
    without edges) and the paper law's sample prediction (ages of 1 tick, several, and
    beyond the horizon): bit for bit, since the engine and a node may pick different
    kernels for the same edge and fly == simulate holds bit for bit."""
    rng = np.random.default_rng(11)
    n, e = 40, 90
    states = rng.normal(size=(n, 13))
    states[:, 6:10] = euler_to_quat(rng.uniform(-0.5, 0.5, size=(n, 3)) * np.array([1.0, 1.0, 6.0]))
    chain = rng.normal(size=(n, 2))
    att = attitude_state(states, 'numpy')
    fast = consensus_variables(states, chain, 1.3, 9.81, att, kernels)
    slow = consensus_variables(states, chain, 1.3, 9.81, att, 'numpy')
    for field in ('w', 'yaw', 'yaw_rate'):
        np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field))
    senders, receivers = rng.integers(0, n, e), rng.integers(0, n - 1, e)  # row n-1: no edge
    weights = rng.uniform(0.1, 2.0, e)
    sent = ConsensusVariables(w=rng.normal(size=(n, 2)), yaw=rng.uniform(-np.pi, np.pi, n),
                              yaw_rate=rng.normal(size=n))
    for got, want in zip(disagreement(slow, sent, senders, receivers, weights, n, kernels),
                         disagreement(slow, sent, senders, receivers, weights, n, 'numpy'), strict=True):
        np.testing.assert_array_equal(got, want)
    held, age = rng.normal(size=(e, len(PAPER_SHARES))), rng.integers(1, 40, e)
    backend = kernel_backend(e, kernels)
    for got, want in zip(backend.predict(held, age, 0.01, PREDICTION_HORIZON),
                         predict_numpy(held, age, 0.01, PREDICTION_HORIZON), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.flight
def test_light_kernels_never_load_numba():
    """What the nodes use: a node must not pay numba's import in the middle of a run."""
    probe = ('import sys, numpy as np\n'
             'from formation_core.control import attitude_state\n'
             'attitude_state(np.tile(np.eye(1, 13, 9), (40, 1)), "light")\n'
             'attitude_state(np.tile(np.eye(1, 13, 9), (3, 1)), "light")\n'
             'assert "numba" not in sys.modules\n')
    done = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


# uav1 -> uav2 (1), uav2 -> uav3 (2), uav3 -> uav1 (0.5), uav1 -> uav3 (1.5): strongly
# connected, not balanced (uav1 sends 2.5, receives 0.5), so the meeting point weighs the
# agents by the Laplacian's left null vector, not equally
WEIGHTED_UNBALANCED = [['uav1', 'uav2', 1.0], ['uav2', 'uav3', 2.0], ['uav3', 'uav1', 0.5],
                       ['uav1', 'uav3', 1.5]]


def _laplacian(agents, edges) -> np.ndarray:
    index = {a: i for i, a in enumerate(agents)}
    lap = np.zeros((len(agents), len(agents)))
    for sender, receiver, weight in edges:
        lap[index[receiver], index[sender]] -= weight
        lap[index[receiver], index[receiver]] += weight
    return lap


def test_on_a_weighted_unbalanced_graph_consensus_meets_where_the_left_null_vector_says(cyclic_data):
    """ẇ = -L w (the paper's consensus on its shared variables, here through the engine's
    controller): w meets at Σ v_i w_i(0) / Σ v_i with v^T L = 0, and its disagreement decays
    at the slowest nonzero eigenvalue's real part. A controller that ignores the weights,
    uses the transposed graph or scales them misses one or the other."""
    data = dict(cyclic_data)
    data['leader'] = None
    data.pop('reference')
    data['graph'] = {'directed': True, 'edges': WEIGHTED_UNBALANCED}
    data['timing'] = {'duration': 12.0}
    rng = np.random.default_rng(5)
    for agent in data['agents']:
        data['initial'][agent] = {'position': [float(v) for v in rng.uniform(-0.3, 0.3, 2)] + [1.0],
                                  'velocity': [float(v) for v in rng.uniform(-0.2, 0.2, 2)] + [0.0]}
    scenario = parse_scenario(yaml.safe_dump(data))
    lap = _laplacian(scenario.agents, WEIGHTED_UNBALANCED)
    values, left = np.linalg.eig(lap.T)
    v = np.real(left[:, np.argmin(np.abs(values))])
    v /= v.sum()
    assert np.abs(v - 1 / 3).max() > 0.05  # the weighting matters: not the plain mean
    rate = np.sort(np.real(values))[1]  # slowest decay of the disagreement [1/s]
    chain = fixed_offset_chain(scenario.offsets, scenario.gains.lam)
    lam, g = scenario.gains.lam, scenario.vehicle.gravity
    start = initial_states(scenario.initial)
    w0 = consensus_variables(start, chain, lam, g).w
    meeting = v @ w0
    spread = {}
    for record in Engine(scenario).run():
        if record.tick in (100, 400, 1200):
            w = consensus_variables(record.states, chain, lam, g).w
            spread[record.tick] = np.abs(w - meeting).max()
    # the disagreement decays as exp(-rate t) from 1 s (the fast mode gone) to 4 s, towards
    # v·w(0); later it meets the sampled loop's own meeting point, a little off that
    measured = np.log(spread[100] / spread[400]) / 3.0
    assert measured == pytest.approx(rate, rel=0.1), (measured, rate)
    assert spread[1200] < 1e-2 * np.abs(w0 - meeting).max()
