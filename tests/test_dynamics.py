"""Physics of the core dynamics against the laws they must obey."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from formation_core.conventions import PITCH_TO_X_SIGN, ROLL_TO_Y_SIGN
from formation_core.dynamics import Multirotor, VehicleParams, Wrench, hover_state, rk4_step, state_derivative
from formation_core.rotation import euler_to_quat, quat_to_euler, quat_to_matrix

PARAMS = VehicleParams()


def test_hover_is_an_equilibrium():
    state = hover_state(np.array([[1.0, -2.0, 1.5], [0.0, 0.0, 3.0]]), yaw=np.array([0.3, -1.0]))
    thrust = np.full(2, PARAMS.hover_thrust)
    after = Multirotor(PARAMS, 1e-3).step(state, Wrench(thrust, np.zeros((2, 3))), 10.0)
    assert np.abs(after - state).max() < 1e-12


def test_free_fall_matches_half_g_t_squared():
    state = hover_state(np.array([[0.0, 0.0, 100.0]]))
    state[0, 3:6] = (0.5, -0.25, 0.0)
    t = 3.0
    after = Multirotor(PARAMS, 1e-3).step(state, Wrench(np.zeros(1), np.zeros((1, 3))), t)
    expected = np.array([0.5 * t, -0.25 * t, 100.0 - 0.5 * PARAMS.gravity * t * t])
    assert np.abs(after[0, 0:3] - expected).max() < 1e-9
    assert abs(after[0, 5] + PARAMS.gravity * t) < 1e-9


def test_torque_free_tumbling_conserves_energy_and_world_angular_momentum():
    rng = np.random.default_rng(7)
    state = hover_state(np.zeros((4, 3)))
    state[:, 6:10] = euler_to_quat(rng.uniform(-1.0, 1.0, (4, 3)))
    state[:, 10:13] = rng.uniform(-3.0, 3.0, (4, 3))
    inertia = np.asarray(PARAMS.inertia)

    def invariants(s):
        omega = s[:, 10:13]
        energy = 0.5 * np.sum(inertia * omega ** 2, axis=1)
        momentum = np.einsum('nij,nj->ni', quat_to_matrix(s[:, 6:10]), inertia * omega)
        return energy, momentum

    e0, h0 = invariants(state)
    free = Wrench(np.zeros(4), np.zeros((4, 3)))
    after = Multirotor(PARAMS, 1e-3).step(state, free, 10.0)
    e1, h1 = invariants(after)
    assert np.max(np.abs(e1 - e0) / e0) <= 1e-9
    assert np.max(np.linalg.norm(h1 - h0, axis=1) / np.linalg.norm(h0, axis=1)) <= 1e-9
    assert not np.allclose(after[:, 6:10], state[:, 6:10])  # it really tumbled


def test_rk4_converges_with_fourth_order_against_solve_ivp():
    rng = np.random.default_rng(3)
    state = hover_state(np.array([[0.0, 0.0, 1.0]]))
    state[0, 3:6] = (0.3, -0.2, 0.1)
    state[0, 6:10] = euler_to_quat(np.array([0.2, -0.1, 0.5]))
    state[0, 10:13] = rng.uniform(-2.0, 2.0, 3)
    thrust = np.array([1.1 * PARAMS.hover_thrust])
    torque = np.array([[2e-6, -1e-6, 5e-7]])
    horizon = 1.0

    def rhs(_t, y):
        return state_derivative(y[None, :], thrust, torque, PARAMS)[0]

    exact = solve_ivp(rhs, (0.0, horizon), state[0], method='DOP853', rtol=1e-13, atol=1e-14).y[:, -1]
    errors = []
    steps = (0.04, 0.02, 0.01)
    for dt in steps:
        s = state.copy()
        for _ in range(int(round(horizon / dt))):
            s = rk4_step(s, thrust, torque, dt, PARAMS, normalize=False)
        errors.append(np.linalg.norm(s[0] - exact))
    orders = [np.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    assert all(3.7 < p < 4.3 for p in orders), (errors, orders)


@pytest.mark.parametrize('yaw', [0.0, 0.7])
def test_sign_conventions_match_the_nonlinear_dynamics(yaw):
    """ẍ = g(θ cosψ + φ sinψ)·s_θ..., i.e. the signs in conventions are the dynamics' own."""
    for roll, pitch in ((0.0, 0.01), (0.01, 0.0)):
        state = hover_state(np.zeros((1, 3)))
        state[0, 6:10] = euler_to_quat(np.array([roll, pitch, yaw]))
        thrust = np.array([PARAMS.hover_thrust / (np.cos(roll) * np.cos(pitch))])
        accel = state_derivative(state, thrust, np.zeros((1, 3)), PARAMS)[0, 3:5]
        alpha = np.array([PITCH_TO_X_SIGN * pitch, ROLL_TO_Y_SIGN * roll])
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        assert np.allclose(accel, PARAMS.gravity * rot @ alpha, rtol=1e-3, atol=1e-9)


def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(11)
    euler = rng.uniform([-1.5, -1.5, -3.1], [1.5, 1.5, 3.1], (100, 3))
    assert np.allclose(quat_to_euler(euler_to_quat(euler)), euler, atol=1e-12)


def test_compiled_rk4_equals_the_numpy_reference():
    rng = np.random.default_rng(9)
    n = 50
    state = hover_state(rng.normal(size=(n, 3)))
    state[:, 3:6] = rng.normal(size=(n, 3))
    state[:, 6:10] = euler_to_quat(rng.uniform(-0.8, 0.8, (n, 3)))
    state[:, 10:13] = rng.normal(size=(n, 3))
    wrench = Wrench(rng.uniform(0.0, 0.5, n), rng.uniform(-1e-4, 1e-4, (n, 3)))
    wind = rng.normal(scale=0.01, size=(n, 3))
    fast = Multirotor(PARAMS, 1e-3, compiled=True).step(state, wrench, 0.05, wind)
    slow = Multirotor(PARAMS, 1e-3, compiled=False).step(state, wrench, 0.05, wind)
    assert np.abs(fast - slow).max() < 1e-12


def test_the_one_vehicle_body_to_world_gives_the_vectorised_bits():
    """Agents decode their odometry with the scalar form, the engine with the vector one:
    fly == simulate bit for bit needs the same bits."""
    from formation_core.rotation import body_to_world, body_to_world_row, euler_to_quat, world_to_body
    rng = np.random.default_rng(11)
    q = euler_to_quat(rng.uniform(-1.5, 1.5, (500, 3)))
    v = rng.normal(size=(500, 3))
    rows = np.array([body_to_world_row(tuple(q[i]), tuple(v[i])) for i in range(500)])
    assert np.array_equal(rows, body_to_world(q, v))
    assert np.abs(body_to_world(q, world_to_body(q, v)) - v).max() < 1e-14  # a rotation


GROUND = 0.0


@pytest.mark.parametrize('compiled', [False, True])
def test_a_vehicle_falling_onto_the_ground_stops_on_it_and_stays(compiled):
    """Dropped from 1 m with the motors off: free fall (z = 1 - g t²/2) until the ground,
    then at rest on it, never below; the horizontal drift goes on (frictionless contact)."""
    state = hover_state(np.array([[0.0, 0.0, 1.0]]))
    state[0, 3] = 0.2
    rotor = Multirotor(PARAMS, 1e-3, compiled=compiled, ground=GROUND)
    off = Wrench(np.zeros(1), np.zeros((1, 3)))
    t_impact = np.sqrt(2.0 / PARAMS.gravity)
    track, t = [], 0.0
    for _ in range(100):
        state = rotor.step(state, off, 0.01)
        t += 0.01
        track.append((t, *state[0, [0, 2, 5]]))
    times, x, z, vz = np.array(track).T
    falling = times < t_impact - 0.01
    assert np.abs(z[falling] - (1.0 - 0.5 * PARAMS.gravity * times[falling] ** 2)).max() < 1e-9
    assert z.min() == GROUND and np.all(z[times > t_impact + 0.01] == GROUND)
    assert np.all(vz[times > t_impact + 0.01] == 0.0)
    assert np.abs(x - 0.2 * times).max() < 1e-12


@pytest.mark.parametrize('compiled', [False, True])
def test_a_vehicle_on_the_ground_stays_there_until_its_thrust_lifts_it(compiled):
    """The paper's uav3 starts on the ground at -0.5 m/s: it stays at z = 0 under hover
    thrust (no penetration), and from rest 1.2 m g lifts it as z = 0.1 g t²."""
    state = hover_state(np.array([[0.0, 0.0, 0.0]]))
    state[0, 3:6] = (0.2, 0.3, -0.5)
    rotor = Multirotor(PARAMS, 1e-3, compiled=compiled, ground=GROUND)
    hover = Wrench(np.full(1, PARAMS.hover_thrust), np.zeros((1, 3)))
    state = rotor.step(state, hover, 1.0)
    assert state[0, 2] == GROUND and state[0, 5] == 0.0
    assert np.abs(state[0, 0:2] - (0.2, 0.3)).max() < 1e-12  # horizontal motion as published
    under = Wrench(np.full(1, 0.5 * PARAMS.hover_thrust), np.zeros((1, 3)))
    assert rotor.step(state, under, 1.0)[0, 2] == GROUND
    t = 1.0
    lifted = rotor.step(state, Wrench(np.full(1, 1.2 * PARAMS.hover_thrust), np.zeros((1, 3))), t)
    assert abs(lifted[0, 2] - 0.1 * PARAMS.gravity * t * t) < 1e-9


def test_without_a_ground_the_vehicle_falls_through_zero():
    """The plane is the plant's, not the rigid body's: without it z goes negative (this is
    what the ground tests above would see were the contact missing)."""
    state = hover_state(np.array([[0.0, 0.0, 0.0]]))
    after = Multirotor(PARAMS, 1e-3).step(state, Wrench(np.zeros(1), np.zeros((1, 3))), 0.1)
    assert after[0, 2] < -0.04
