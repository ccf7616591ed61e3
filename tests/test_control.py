"""Control laws against the theory of the paper (with the errata applied)."""

import subprocess
import sys

import numpy as np
import pytest
import yaml

from formation_core.control import (
    ControlGains,
    attitude_state,
    commands,
    consensus_variables,
    fixed_offset_chain,
    linearizing_torque,
)
from formation_core.dynamics import VehicleParams, hover_state, state_derivative
from formation_core.engine import Engine
from formation_core.fleet import initial_states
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


def _chain_closed_loop(laplacian: np.ndarray, lam: float) -> np.ndarray:
    """Jacobian of the x-axis chain (x, ẋ, θ, θ̇) per agent under the core's law.

    Linear model ẍ = g θ, θ̈ = τ̃_θ, with τ̃_θ from the core's commands (recovered from its
    torque through the exact linearisation) and continuous-time consensus.
    """
    n = laplacian.shape[0]
    g = PARAMS.gravity
    adj = np.diag(np.diag(laplacian)) - laplacian
    senders, receivers = np.nonzero(adj.T)  # adj[r, s] > 0  <=> edge s -> r

    def theta_accel(chain):
        state = hover_state(np.zeros((n, 3)))
        state[:, 0] = chain[0::4]
        state[:, 3] = chain[1::4]
        euler = np.zeros((n, 3))
        euler[:, 1] = chain[2::4]
        state[:, 6:10] = euler_to_quat(euler)
        state[:, 11] = chain[3::4] / np.cos(euler[:, 0])  # θ̇ = cos φ Q at φ = 0
        shared = consensus_variables(state, np.zeros((n, 2)), lam, g)
        w = shared.w
        w_term = np.zeros((n, 2))
        for s, r in zip(senders, receivers, strict=True):
            w_term[r] += adj[r, s] * (w[r] - w[s])
        _, torque = commands(state, -w_term, None, np.zeros(n), np.zeros(n),
                             ControlGains(lam, 0.12, 0.12, 1.0, 0.5, 1.0),
                             VehicleParams(max_torque=(1e9, 1e9, 1e9)))
        euler_now = quat_to_euler(state[:, 6:10])
        rate = np.einsum('nij,nj->ni', euler_rate_matrix(euler_now), state[:, 10:13])
        omega_dot = state_derivative(state, np.zeros(n), torque, PARAMS)[:, 10:13]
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
    for k in range(size):
        e = np.zeros(size)
        e[k] = step
        jac[:, k] = (flow(e) - flow(-e)) / (2 * step)
    return jac


def test_linearised_closed_loop_has_the_predicted_eigenvalues():
    lam = 1.3
    laplacian = np.array([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0], [-1.0, 0.0, 1.0]])  # directed cycle
    eig = np.linalg.eigvals(_chain_closed_loop(laplacian, lam))
    expected = np.concatenate([np.full(3 * 3, -lam), -np.linalg.eigvals(laplacian)])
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
    data['timing'] = {'duration': 40.0, 'control_rate': 1000.0, 'physics_rate': 1000.0}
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


def test_yaw_consensus_agrees(cyclic_data):
    data = dict(cyclic_data)
    data['initial']['uav1']['euler'] = [0.0, 0.0, 0.6]
    data['initial']['uav2']['euler'] = [0.0, 0.0, -0.4]
    data['timing'] = {'duration': 25.0}
    scenario = parse_scenario(yaml.safe_dump(data))
    *_, last = Engine(scenario).run()
    yaw = attitude_state(last.states).euler[:, 2]
    assert np.ptp(yaw) < 1e-4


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
    for field in ('euler', 'euler_rate', 'tilt', 'tilt_rate', 'body_tilt', 'body_tilt_rate'):
        np.testing.assert_allclose(getattr(fast, field), getattr(slow, field), rtol=1e-12, atol=1e-14)
    for rate in (offset_rate, None):
        thrust, torque = commands(states, u_bar, rate, yaw_term, altitude, gains, params,
                                  kernels=kernels)
        thrust_ref, torque_ref = commands(states, u_bar, rate, yaw_term, altitude, gains, params,
                                          kernels='numpy')
        np.testing.assert_allclose(thrust, thrust_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(torque, torque_ref, rtol=1e-12, atol=1e-15)
        saturated = np.abs(torque_ref) >= np.asarray(params.max_torque)
        assert saturated.any() and (~saturated).any()


def test_light_kernels_never_load_numba():
    """What the nodes use: a node must not pay numba's import in the middle of a run."""
    probe = ('import sys, numpy as np\n'
             'from formation_core.control import attitude_state\n'
             'attitude_state(np.tile(np.eye(1, 13, 9), (40, 1)), "light")\n'
             'attitude_state(np.tile(np.eye(1, 13, 9), (3, 1)), "light")\n'
             'assert "numba" not in sys.modules\n')
    done = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
