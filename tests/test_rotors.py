"""The rotor model (formation_core.rotors) against RotorPy 3.0.0's Multirotor, the
independent implementation of the same vehicle, and against the laws of mechanics.

RotorPy uses this project's frames (world z up, body z along the thrust, quaternions
(x, y, z, w)), so states map one to one: our 13 rigid-body states and 4 rotor speeds are its
[0:13] and [16:20]; its [13:16] is the wind velocity, which ours takes as an input.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import CONFIG, scenario_text, shipped

from formation_core import rotors
from formation_core.controller import FormationController, controller_config
from formation_core.dynamics import ROTORS, VehicleParams, Wrench
from formation_core.engine import Engine
from formation_core.fast_rotors import _derivative
from formation_core.fleet import initial_states
from formation_core.scenario import Scenario, ScenarioError, parse_scenario
from formation_core.vehicles import CRAZYFLIE

# the Crazyflie, with the two parts RotorPy's preset leaves at zero switched on so that
# their terms are compared too: parasitic drag and products of inertia
DRAGGY = replace(CRAZYFLIE, c_d=(5e-4, 7e-4, 1e-3), inertia_products=(1e-7, -2e-7, 3e-7))


def rotorpy_params(p: VehicleParams) -> dict:
    """RotorPy's parameter dictionary of ``p`` (its Crazyflie file, our values)."""
    # imported where used: RotorPy takes ~4 s to import, and test-fast's workers each
    # collect every module
    from rotorpy.vehicles.crazyflie_params import quad_params
    out = dict(quad_params)
    hubs = rotors.rotor_positions(p)
    out.update(mass=p.mass, Ixx=p.inertia[0], Iyy=p.inertia[1], Izz=p.inertia[2],
               Ixy=p.inertia_products[0], Ixz=p.inertia_products[1], Iyz=p.inertia_products[2],
               c_Dx=p.c_d[0], c_Dy=p.c_d[1], c_Dz=p.c_d[2], k_eta=p.k_eta, k_m=p.k_m, k_d=p.k_d,
               k_z=p.k_z, k_h=0.0, k_flap=0.0, tau_m=p.tau_m, rotor_speed_min=p.rotor_speed_min,
               rotor_speed_max=p.rotor_speed_max,
               rotor_directions=np.asarray(p.rotor_directions, dtype=int),
               rotor_pos={f'r{i + 1}': hubs[i] for i in range(4)})
    return out


def rotorpy_multirotor() -> type:
    """RotorPy's Multirotor class (imported when a test uses it: see rotorpy_params)."""
    from rotorpy.vehicles.multirotor import Multirotor
    return Multirotor


def theirs(p: VehicleParams, abstraction: str = 'cmd_motor_speeds'):
    """RotorPy's Multirotor with ``p``'s parameters."""
    vehicle = rotorpy_multirotor()(rotorpy_params(p), control_abstraction=abstraction, aero=True)
    assert vehicle.g == p.gravity
    return vehicle


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """RotorPy state vectors (n, 20): attitude anywhere, brisk motion, wind, rotor speeds."""
    s = np.zeros((n, 20))
    q = rng.normal(size=(n, 4))
    s[:, 0:3] = rng.normal(size=(n, 3))
    s[:, 3:6] = 3.0 * rng.normal(size=(n, 3))
    s[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    s[:, 10:13] = 5.0 * rng.normal(size=(n, 3))
    s[:, 13:16] = 2.0 * rng.normal(size=(n, 3))
    s[:, 16:20] = rng.uniform(0.0, 2500.0, size=(n, 4))
    return s


def relative(ours: np.ndarray, reference: np.ndarray) -> float:
    """Largest relative difference per block of the derivative (velocity, quaternion, body
    rates, rotor speeds)."""
    return max(np.linalg.norm(ours[b] - reference[b]) / np.linalg.norm(reference[b])
               for b in (slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)))


def ours_both(p: VehicleParams, s: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Our derivative (17,) of one RotorPy state: numpy reference, compiled kernel."""
    d, dw = rotors.state_derivative(s[None, :13], s[None, 16:], cmd[None], p, s[None, 13:16])
    out, out_w = np.empty(13), np.empty(4)
    _derivative(s[:13].copy(), s[16:].copy(), cmd, s[13:16].copy(), *rotors._kernel_constants(p),
                out, out_w)
    return np.concatenate([d[0], dw[0]]), np.concatenate([out, out_w])


def test_the_derivative_equals_rotorpys_at_1000_random_states_and_rotor_commands():
    rng = np.random.default_rng(20261220)
    vehicle = theirs(DRAGGY)
    states, commands = random_states(rng, 1000), rng.uniform(0.0, 2500.0, size=(1000, 4))
    worst = 0.0
    for s, cmd in zip(states, commands, strict=True):
        reference = vehicle._s_dot_fn(0.0, s, cmd)
        reference = np.concatenate([reference[:13], reference[16:]])
        for ours in ours_both(DRAGGY, s, cmd):
            worst = max(worst, relative(ours, reference))
    assert worst < 1e-9


def test_thrust_and_torque_commands_map_to_rotorpys_own_allocation():
    """ctbm: RotorPy turns (T, M) into rotor speeds through its allocation; ours through the
    mixer, which for a command the rotors can make is the inverse allocation."""
    rng = np.random.default_rng(7)
    vehicle = theirs(DRAGGY, 'cmd_ctbm')
    n = 1000
    thrust = rng.uniform(0.15, 0.45, n)
    torque = rng.uniform(-1.0, 1.0, (n, 3)) * np.array([1.5e-3, 1.5e-3, 1.5e-3])
    speeds, saturated = rotors.mix(DRAGGY, thrust, torque)
    assert not saturated.any()
    states = random_states(rng, n)
    worst_speed = worst_derivative = 0.0
    for i in range(n):
        state = rotorpy_multirotor()._unpack_state(states[i])
        cmd = np.clip(vehicle.get_cmd_motor_speeds(state, {'cmd_thrust': thrust[i], 'cmd_moment': torque[i]}),
                      DRAGGY.rotor_speed_min, DRAGGY.rotor_speed_max)
        worst_speed = max(worst_speed, np.abs(speeds[i] - cmd).max() / np.abs(cmd).max())
        reference = vehicle._s_dot_fn(0.0, states[i], cmd)
        ours, _ = ours_both(DRAGGY, states[i], speeds[i])
        worst_derivative = max(worst_derivative, relative(ours, np.concatenate([reference[:13], reference[16:]])))
    assert worst_speed < 1e-9
    assert worst_derivative < 1e-9


def test_the_compiled_loop_equals_the_numpy_reference_over_a_control_period():
    rng = np.random.default_rng(3)
    s = random_states(rng, 16)
    states, wind = s[:, :13], s[:, 13:16]
    thrust, torque = rng.uniform(0.2, 0.4, 16), rng.uniform(-2e-3, 2e-3, (16, 3))
    a = rotors.RotorCraft(DRAGGY, 1e-3, 16, compiled=False)
    b = rotors.RotorCraft(DRAGGY, 1e-3, 16, compiled=True)
    a.speeds[:] = b.speeds[:] = s[:, 16:]
    out_a = a.step(states, Wrench(thrust, torque), 0.01, wind)
    out_b = b.step(states, Wrench(thrust, torque), 0.01, wind)
    np.testing.assert_allclose(out_b, out_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.speeds, a.speeds, rtol=1e-12, atol=0)


def hover(p: VehicleParams) -> np.ndarray:
    return initial_states([_at_rest()])[0]


def _at_rest():
    from formation_core.fleet import InitialState
    return InitialState((0.0, 0.0, 1.0))


@pytest.mark.parametrize('compiled', [False, True])
def test_the_preset_hovers_at_its_hover_rotor_speed(compiled):
    p = CRAZYFLIE
    omega = rotors.hover_speed(p)
    assert omega == pytest.approx(np.sqrt(0.03 * 9.81 / (4 * 2.3e-8)))  # 1788.5 rad/s
    craft = rotors.RotorCraft(p, 1e-3, 1, compiled=compiled)
    state = hover(p)[None]
    after = craft.step(state, Wrench(np.array([p.hover_thrust]), np.zeros((1, 3))), 2.0)
    np.testing.assert_allclose(after, state, atol=1e-12)
    np.testing.assert_allclose(craft.speeds, omega, rtol=1e-12)


def test_a_motor_step_reaches_63_percent_at_its_time_constant():
    p = CRAZYFLIE
    craft = rotors.RotorCraft(p, 1e-4, 1, compiled=True)
    start = craft.speeds[0, 0]
    step_to = 2200.0
    speeds, _ = rotors.mix(p, np.array([4 * p.k_eta * step_to ** 2]), np.zeros((1, 3)))
    assert speeds[0] == pytest.approx(step_to)
    state = hover(p)[None]
    craft.step(state, Wrench(np.array([4 * p.k_eta * step_to ** 2]), np.zeros((1, 3))), p.tau_m)
    reached = (craft.speeds[0, 0] - start) / (step_to - start)
    assert reached == pytest.approx(1.0 - np.exp(-1.0), abs=1e-9)


def test_with_rotors_stopped_and_no_drag_energy_and_angular_momentum_are_conserved():
    """A tumbling body with a full inertia matrix and the rotors at rest: only gravity acts,
    so ½ m v² + ½ Ωᵀ J Ω + m g z and the world-frame angular momentum R J Ω stay constant."""
    p = replace(CRAZYFLIE, k_d=0.0, k_z=0.0, c_d=(0.0, 0.0, 0.0), rotor_speed_min=0.0,
                inertia_products=(2e-6, -1e-6, 1.5e-6))
    rng = np.random.default_rng(11)
    s = random_states(rng, 8)[:, :13]
    craft = rotors.RotorCraft(p, 1e-4, 8, compiled=True)
    craft.speeds[:] = 0.0
    J = p.full_inertia

    def energy(x):
        omega = x[:, 10:13]
        return (0.5 * p.mass * (x[:, 3:6] ** 2).sum(1) + 0.5 * np.einsum('ni,ij,nj->n', omega, J, omega)
                + p.mass * p.gravity * x[:, 2])

    def momentum(x):
        from formation_core.rotation import quat_to_matrix
        return np.einsum('nij,nj->ni', quat_to_matrix(x[:, 6:10]), x[:, 10:13] @ J.T)

    after = craft.step(s, Wrench(np.zeros(8), np.zeros((8, 3))), 1.0)
    assert np.all(craft.speeds == 0.0)
    np.testing.assert_allclose(energy(after), energy(s), rtol=1e-9)
    np.testing.assert_allclose(momentum(after), momentum(s), rtol=1e-8, atol=1e-14)


def test_the_mixer_keeps_roll_and_pitch_then_thrust_then_yaw():
    p = CRAZYFLIE
    allocation = rotors.allocation(p)
    f_max = p.k_eta * p.rotor_speed_max ** 2

    def made(thrust, torque):
        speeds, saturated = rotors.mix(p, np.array([thrust]), np.array([torque]))
        return allocation @ (p.k_eta * speeds[0] ** 2), bool(saturated[0])

    # feasible: made exactly, not saturated
    wrench, saturated = made(0.3, [1e-3, -5e-4, 2e-4])
    np.testing.assert_allclose(wrench, [0.3, 1e-3, -5e-4, 2e-4], rtol=1e-12, atol=1e-15)
    assert not saturated
    # full thrust with a roll torque: roll kept, thrust lowered to make room
    roll = 4e-3
    wrench, saturated = made(4 * f_max, [roll, 0.0, 0.0])
    assert saturated and wrench[1] == pytest.approx(roll, rel=1e-9) and wrench[0] < 4 * f_max
    # roll and pitch beyond the rotors' range: scaled together, the direction kept
    wrench, saturated = made(0.3, [0.02, 0.01, 0.0])
    assert saturated and wrench[1] / wrench[2] == pytest.approx(2.0, rel=1e-9)
    # a yaw torque where roll and thrust use the range: yaw gives way, roll and thrust kept
    wrench, saturated = made(0.3, [roll, 0.0, 5e-3])
    assert saturated
    assert wrench[0] == pytest.approx(0.3, rel=1e-9) and wrench[1] == pytest.approx(roll, rel=1e-9)
    assert 0.0 <= wrench[3] < 5e-3


SCENARIO = """
agents: [uav1]
leader: null
graph: {{directed: true, edges: []}}
formation: {{offsets: {{uav1: [0.0, 0.0]}}}}
gains: {{lambda: 1.0, altitude: {{a1: 0.12, a2: 0.12}}}}
initial: {{uav1: {{position: [0.4, -0.3, 0.6], velocity: [0.3, 0.2, 0.1]}}}}
timing: {{duration: 5.0, control_rate: 100.0, physics_rate: 1000.0}}
vehicle: {{preset: crazyflie{extra}}}
"""


def test_our_controller_flies_our_plant_and_rotorpys_within_a_millimetre_for_5_s():
    """One vehicle under the agent's own controller (FormationController), the loop closed
    once through our plant (the engine) and once through RotorPy's Multirotor, integrated by
    its solve_ivp at a tight tolerance, given the same commands' wrench (its own allocation)."""
    scenario = parse_scenario(SCENARIO.format(extra=''))
    ours = np.stack([r.states for r in Engine(scenario).run()])[:, 0]
    controller = FormationController(controller_config(scenario, scenario.agents))
    vehicle = rotorpy_multirotor()(rotorpy_params(scenario.vehicle), control_abstraction='cmd_ctbm',
                                  aero=True, integrator_kwargs={'method': 'DOP853', 'rtol': 1e-11,
                                                                'atol': 1e-12})
    s = initial_states(scenario.initial)[0]
    state = {'x': s[0:3], 'v': s[3:6], 'q': s[6:10], 'w': s[10:13], 'wind': np.zeros(3),
             'rotor_speeds': np.full(4, rotors.hover_speed(scenario.vehicle))}
    positions = []
    for k in range(scenario.timing.ticks + 1):
        now = np.concatenate([state['x'], state['v'], state['q'], state['w']])[None]
        positions.append(now[0, 0:3].copy())
        out = controller.command(k, now)
        speeds, saturated = rotors.mix(scenario.vehicle, out.thrust, out.torque)
        assert not saturated.any(), f'tick {k}: the comparison needs commands the rotors can make'
        state = vehicle.step(state, {'cmd_thrust': float(out.thrust[0]), 'cmd_moment': out.torque[0]},
                             scenario.timing.control_dt)
    difference = np.abs(np.array(positions) - ours[:, 0:3]).max()
    travelled = np.abs(ours[:, 0:3] - ours[0, 0:3]).max()
    assert travelled > 0.2  # the vehicle did fly somewhere
    print(f"closed loop, ours vs RotorPy: {difference:.3e} m over {travelled:.3f} m travelled")
    assert difference < 1e-3


def test_the_preset_and_its_overrides_are_checked_with_key_paths():
    assert parse_scenario(SCENARIO.format(extra='')).vehicle == CRAZYFLIE
    assert parse_scenario(SCENARIO.format(extra=', tau_m: 0.03')).vehicle.tau_m == 0.03
    with pytest.raises(ScenarioError, match=r'vehicle\.tau_m: must be > 0'):
        parse_scenario(SCENARIO.format(extra=', tau_m: -1'))
    with pytest.raises(ScenarioError, match=r'vehicle\.preset: must be one of paper, crazyflie'):
        parse_scenario(SCENARIO.format(extra='').replace('crazyflie', 'mavic'))
    with pytest.raises(ScenarioError, match=r'vehicle\.preset: must be one of paper, crazyflie \(got \[1\]\)'):
        parse_scenario(SCENARIO.format(extra='').replace('preset: crazyflie', 'preset: [1]'))
    with pytest.raises(ScenarioError, match=r'vehicle\.k_eta: is a parameter of model: rotors'):
        parse_scenario(SCENARIO.format(extra=', model: rigid_body, k_eta: 1.0e-8'))
    with pytest.raises(ScenarioError, match=r'vehicle\.rotor_speed_max: 4 k_eta'):
        parse_scenario(SCENARIO.format(extra=', rotor_speed_max: 1000'))
    assert parse_scenario(SCENARIO.format(extra='').replace('preset: crazyflie', 'preset: paper')
                          ).vehicle.model != ROTORS


def test_saturation_is_counted_logged_as_events_and_read_back_into_the_metrics(tmp_path):
    """Rotors capped at 2000 rad/s make 0.368 N at most: the paper's initial climb asks for
    more, the mixer cuts it for the first ticks. The engine's count, the simulator's events
    and the analysis of the log agree, and the rotor speeds logged on /<agent>/motors are
    the plant's."""
    from formation_tools.analysis import compute_metrics, load_run
    from formation_tools.figures import rotor_speeds
    from formation_tools.simulate import simulate
    data = shipped('paper_cyclic_crazyflie')
    data['vehicle']['rotor_speed_max'] = 2000.0
    data['timing']['duration'] = 3.0
    scenario = parse_scenario(yaml.safe_dump(data))
    engine = Engine(scenario)
    records = list(engine.run())
    counted = dict(zip(scenario.agents, engine.fleet.saturated_ticks.tolist(), strict=True))
    assert all(n > 0 for n in counted.values()), counted
    events = [e for r in records for e in r.events if e.kind.startswith('rotors_')]
    for agent in scenario.agents:
        mine = [e for e in events if e.agent == agent]
        assert [e.kind for e in mine] == ['rotors_saturated', 'rotors_unsaturated']
        assert f'after {counted[agent]} cut ticks' in mine[1].detail
    simulate(scenario, tmp_path)
    run = load_run(tmp_path / 'run.mcap')
    assert compute_metrics(run)['saturated_ticks'] == counted
    np.testing.assert_array_equal(run.rotor_speeds, np.stack([r.rotor_speeds for r in records]))
    assert run.rotor_speeds.max() <= 2000.0
    assert rotor_speeds(run, tmp_path).stat().st_size > 10_000


def test_the_rigid_body_has_no_rotor_metrics_or_topics(tmp_path):
    from formation_tools.analysis import compute_metrics, load_run
    from formation_tools.simulate import simulate
    text = (CONFIG / 'paper_cyclic.yaml').read_text().replace('duration: 30.0', 'duration: 0.5')
    simulate(parse_scenario(text), tmp_path)
    run = load_run(tmp_path / 'run.mcap')
    assert run.rotor_speeds is None and compute_metrics(run)['saturated_ticks'] is None
    assert not any(t.endswith('/motors') for t in run.summary.topics)


def _near_formation(lam: float, preset: str) -> Scenario:
    """The paper's triangle on the Crazyflie scenario, each vehicle 1-3 cm off its place at
    hover: the linear regime, no saturation."""
    data = shipped('paper_cyclic_crazyflie')
    data['gains']['lambda'] = lam
    data['vehicle'] = {'preset': preset}
    data['timing']['duration'] = 4.0
    places = parse_scenario(yaml.safe_dump(data)).offsets
    data['initial'] = {a: {'position': [float(places[i][0]) + 0.01 * (i + 1), float(places[i][1]) - 0.01, 1.0]}
                       for i, a in enumerate(data['agents'])}
    return parse_scenario(yaml.safe_dump(data))


@pytest.mark.parametrize('lam, preset, diverges', [(6.0, 'crazyflie', False), (12.0, 'crazyflie', True),
                                                   (12.0, 'paper', False)])
def test_the_sampled_loop_with_the_motor_lag_predicts_the_engine(lam, preset, diverges):
    """formation check's sampled loop carries the rotors' 72 ms lag: it says λ = 12 cannot be
    flown on the Crazyflie at 100 Hz (|z| 1.019) though the rigid body flies it (0.985), and
    the engine agrees: there the formation error grows, elsewhere it decays."""
    from formation_core.formation import formation_error_stats
    from formation_core.sampled import sampled_loop
    from formation_tools.check import warnings
    scenario = _near_formation(lam, preset)
    loop = sampled_loop(scenario)
    assert (loop.horizontal >= 1.0) == diverges, loop.horizontal
    assert any('cannot be flown' in w for w in warnings(scenario, loop)) == diverges
    records = list(Engine(scenario).run())
    error, _ = formation_error_stats(np.stack([r.states[:, :2] for r in records]), scenario.offsets)
    grew = error[-1] / error[100]  # from 1 s, when the fast decaying modes are gone, to 4 s
    assert (grew > 3.0) if diverges else (grew < 1.0), grew


def test_check_warns_when_the_rotors_cannot_make_the_first_command():
    from formation_tools.check import check
    data = shipped('paper_cyclic_crazyflie')
    assert not [w for w in check(parse_scenario(yaml.safe_dump(data)))[1] if 'saturate' in w]
    data['vehicle']['rotor_speed_max'] = 2000.0
    found = [w for w in check(parse_scenario(yaml.safe_dump(data)))[1] if 'saturate' in w]
    assert [w.split(':')[0] for w in found] == ['initial.uav1', 'initial.uav2', 'initial.uav3']
    assert 'beyond the 0.368 N the rotors make at 2000 rad/s' in found[2]


def test_the_rotors_drag_moment_is_the_plants():
    """hover_drag_moment's G: at hover, rotors at the hover speed, any body rates Ω, the
    plant's moment (J Ω̇ + Ω × J Ω) is −G Ω up to the quadratic terms."""
    p = CRAZYFLIE
    G = rotors.hover_drag_moment(p)
    np.testing.assert_allclose(np.diag(G), rotors.hover_speed(p) * p.arm_length ** 2
                               * np.array([2 * p.k_z, 2 * p.k_z, 4 * p.k_d]), rtol=1e-12)
    rng = np.random.default_rng(5)
    for omega in rng.normal(0.0, 1e-3, (20, 3)):
        s = hover(p)[None].copy()
        s[0, 10:13] = omega
        speeds = np.full((1, 4), rotors.hover_speed(p))
        d, _ = rotors.state_derivative(s, speeds, speeds, p)
        J = p.full_inertia
        moment = J @ d[0, 10:13] + np.cross(omega, J @ omega)
        np.testing.assert_allclose(moment, -G @ omega, rtol=1e-9, atol=1e-18)


def _formation_error_at(scenario: Scenario, t: float) -> tuple[float, float | None]:
    from formation_core.formation import formation_error_stats
    records = list(Engine(scenario).run())
    k = int(round(t / scenario.timing.control_dt))
    error, _ = formation_error_stats(records[k].states[None, :, :2], scenario.offsets)
    centroid = None
    if records[k].centroid is not None:
        centroid = float(np.linalg.norm(records[k].states[:, :2].mean(axis=0)
                                        - records[k].centroid.reference[0][:2]))
    return float(error[0]), centroid


def test_with_its_rotor_drag_accounted_for_the_crazyflie_flies_the_paper_scenario_as_the_paper_vehicle():
    """The paper's chain on the Crazyflie misses by the rotor drag (1.1 cm at 20 s); with the
    drag in the chain and its moment given back (gains.drag, the model's) it is within 10 %
    of the paper's vehicle (3.2e-6 m at 20 s)."""
    drag_aware = parse_scenario(scenario_text(shipped('paper_cyclic_crazyflie', {'timing.duration': 20.0})))
    rigid = replace(drag_aware, vehicle=replace(drag_aware.vehicle, model='rigid_body'),
                    gains=replace(drag_aware.gains, drag=0.0))
    paper_chain = replace(drag_aware, gains=replace(drag_aware.gains, drag=0.0))
    reference, _ = _formation_error_at(rigid, 20.0)
    assert reference < 1e-5
    assert _formation_error_at(paper_chain, 20.0)[0] > 1e-2
    assert _formation_error_at(drag_aware, 20.0)[0] < 1.1 * reference


def test_the_crazyflies_track_the_circle_within_a_centimetre_in_the_consensus_mode():
    data = shipped('circle_tracking_crazyflie')
    data['timing']['duration'] = 30.0
    error, centroid = _formation_error_at(parse_scenario(yaml.safe_dump(data)), 30.0)
    assert error < 1e-2 and centroid is not None and centroid < 1e-2, (error, centroid)


def test_the_loop_shared_over_the_cores_gives_the_same_bits():
    rng = np.random.default_rng(9)
    n = rotors.PARALLEL_ROWS
    s = random_states(rng, n)
    thrust, torque = rng.uniform(0.2, 0.4, n), rng.uniform(-2e-3, 2e-3, (n, 3))
    serial = rotors.RotorCraft(DRAGGY, 1e-3, n - 1, compiled=True)
    shared = rotors.RotorCraft(DRAGGY, 1e-3, n, compiled=True)
    assert serial._compiled.__name__ == 'rk4_steps' and shared._compiled.__name__ == 'rk4_steps_parallel'
    serial.speeds = s[:, 16:].copy()
    shared.speeds = s[:, 16:].copy()
    wrench = Wrench(thrust, torque)
    a = serial.step(s[:, :13], wrench, 0.01, s[:, 13:16])
    b = shared.step(s[:, :13], wrench, 0.01, s[:, 13:16])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(serial.speeds, shared.speeds)
