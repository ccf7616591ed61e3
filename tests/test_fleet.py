"""The plant (formation_core.fleet), the lockstep gates and pacing (formation_core.lockstep):
fast, without processes."""

import math
from dataclasses import replace

import numpy as np
import pytest

from formation_core.disturbance import Disturbances, NoiseConfig
from formation_core.dynamics import MODELS as MODEL_NAMES
from formation_core.dynamics import Multirotor, VehicleParams, Wrench, hover_state
from formation_core.fleet import Fleet, PlantConfig, Status, StatusSeen, reported
from formation_core.lockstep import MAX_CATCH_UP, AgentInputs, CommandLedger, LeaderGate, LockstepGate, Pacer
from formation_core.rotation import euler_to_quat
from formation_core.safety import FIRST_CONTACT, HUNG, SafetyConfig, envelope_violations, silent
from formation_core.timing import LEADER_LAG, Timing
from formation_core.vehicles import vehicle_model

HOVER = VehicleParams().hover_thrust


def _fleet(n=3, **config) -> Fleet:
    return Fleet(PlantConfig(timing=Timing(10.0), **config),
                 hover_state(np.array([[float(i), 0.0, 1.0] for i in range(n)])))


def test_commands_are_held_or_refused_with_the_reason():
    fleet = _fleet()
    assert fleet.command(0, HOVER + 0.01, np.array([1e-4, 0.0, 0.0])) == ''
    for thrust, torque, why in ((math.nan, np.zeros(3), 'non-finite command'),
                                (1e9, np.zeros(3), 'thrust 1e+09 N outside'),
                                (-1.0, np.zeros(3), 'thrust -1 N outside'),
                                (HOVER, np.array([0.0, math.inf, 0.0]), 'non-finite'),
                                (HOVER, np.array([50.0, 0.0, 0.0]), 'torque [50.0')):
        assert fleet.command(0, thrust, torque).startswith(why)
    # the vehicle keeps its last accepted command
    assert fleet.thrust[0] == HOVER + 0.01 and fleet.torque[0, 0] == 1e-4


def test_the_engines_vectorised_commands_follow_the_same_rules_word_for_word():
    cases = [(HOVER + 0.01, (1e-4, 0.0, 0.0)), (math.nan, (0.0, 0.0, 0.0)), (1e9, (0.0, 0.0, 0.0)),
             (-1.0, (0.0, 0.0, 0.0)), (HOVER, (0.0, math.inf, 0.0)), (HOVER, (50.0, 0.0, 0.0)),
             (HOVER, (0.0, 0.0, 0.0))]
    # the bounds themselves, and just beyond them (the 1e-9 tolerance)
    top, limit = VehicleParams().max_thrust, VehicleParams().max_torque
    cases += [(top, (0.0, 0.0, 0.0)), (top * (1 + 3e-9), (0.0, 0.0, 0.0)), (0.0, limit),
              (HOVER, (-limit[0] * (1 + 3e-9), 0.0, 0.0)), (-math.inf, (0.0, 0.0, 0.0)),
              (HOVER, (0.0, 0.0, math.nan)), (-0.0, (-limit[0], -limit[1], -limit[2]))]
    thrust = np.array([c[0] for c in cases])
    torque = np.array([c[1] for c in cases])
    one, many = _fleet(len(cases)), _fleet(len(cases))
    for fleet in (one, many):
        fleet.declare_lost(6)  # a vehicle in failsafe refuses even a good command
    expected = {i: why for i in range(len(cases)) if (why := one.command(i, thrust[i], torque[i]))}
    assert many.command_all(np.arange(len(cases)), thrust, torque) == expected
    assert sorted(expected) == [1, 2, 3, 4, 5, 6, 8, 10, 11, 12]
    assert np.array_equal(one.thrust, many.thrust) and np.array_equal(one.torque, many.torque)


def test_without_faults_the_plant_is_the_multirotor():
    fleet = _fleet()
    start = fleet.states.copy()
    thrust, torque = np.full(3, HOVER * 1.01), np.array([[1e-5, 0, 0], [0, -1e-5, 0], [0, 0, 2e-6]])
    for i in range(3):
        fleet.command(i, thrust[i], torque[i])
    assert fleet.step() == [] and fleet.tick == 1
    expected = Multirotor(VehicleParams(), Timing(10.0).physics_dt).step(start, Wrench(thrust, torque),
                                                                          Timing(10.0).control_dt)
    assert np.array_equal(fleet.states, expected)
    assert np.array_equal(fleet.measured, reported(fleet.states))  # no sensor noise


@pytest.mark.parametrize('model', MODEL_NAMES)
def test_every_model_a_scenario_may_name_flies_hover_in_the_plant(model):
    """Every name the vehicle checker accepts has a model behind it (the seam's two homes:
    a name in dynamics.MODELS, a constructor in vehicles.MODELS), and it holds hover."""
    params = VehicleParams(model=model)
    body = vehicle_model(params, Timing(10.0).physics_dt, 2, ground=None, wind_drag=0.0)
    start = hover_state(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]))
    hover = Wrench(np.full(2, params.hover_thrust), np.zeros((2, 3)))
    after = body.step(start, hover, Timing(10.0).control_dt, None)
    assert np.abs(after - start).max() < 1e-9
    assert (body.speeds is not None) == params.has_rotors


def test_a_lost_vehicle_flies_the_failsafe_until_it_is_readmitted():
    fleet = _fleet()
    fleet.states[1, 3:6] = (0.3, -0.2, 0.0)  # moving when lost
    fleet.declare_lost(1)
    assert fleet.status[1] == Status.FAILSAFE and fleet.loss_tick[1] == 0
    assert np.array_equal(fleet.hold[1], fleet.states[1, 0:3])
    assert 'failsafe since tick 0' in fleet.command(1, HOVER, np.zeros(3))
    for _ in range(150):  # 1.5 s: the failsafe's position loop brings it back to the hold point
        fleet.step()
    assert np.abs(fleet.states[1, 0:3] - fleet.hold[1]).max() < 0.05
    fleet.readmit(1)
    assert fleet.status[1] == Status.FLYING and fleet.command(1, HOVER, np.zeros(3)) == ''


def test_a_vehicle_leaving_the_envelope_crashes_and_stays_where_it_crashed():
    fleet = _fleet(safety=SafetyConfig(max_tilt=0.1))
    fleet.command(2, HOVER, np.array([0.01, 0.0, 0.0]))  # full roll torque
    crashes = []
    while not crashes:
        crashes = fleet.step()
        assert fleet.tick < 100
    assert [c.index for c in crashes] == [2] and 'tilt' in crashes[0].reason
    assert fleet.status[2] == Status.CRASHED and fleet.crash_tick[2] == fleet.tick
    wreck = fleet.states[2].copy()
    assert np.all(wreck[3:6] == 0.0) and np.all(wreck[10:13] == 0.0)  # at rest
    for _ in range(10):
        assert fleet.step() == []  # counted once
    assert np.array_equal(fleet.states[2], wreck)
    assert 'crashed at tick' in fleet.command(2, HOVER, np.zeros(3))
    assert fleet.flying.tolist() == [True, True, False]


def test_sensor_noise_is_seeded_and_leaves_the_truth_alone():
    noisy = Disturbances(NoiseConfig(position=0.01))
    a, b = _fleet(disturbances=noisy, seed=4), _fleet(disturbances=noisy, seed=4)
    other, calm = _fleet(disturbances=noisy, seed=5), _fleet()
    for fleet in (a, b, other, calm):
        fleet.step()
    assert np.array_equal(a.measured, b.measured) and not np.array_equal(a.measured, other.measured)
    assert np.array_equal(a.states, calm.states)  # the noise is in the report, not the physics
    assert 0.0 < np.abs(a.measured[:, 0:3] - a.states[:, 0:3]).max() < 0.05


def test_the_gate_completes_a_tick_once_every_awaited_command_is_in_whatever_the_order():
    gate = LockstepGate(3)
    awaited = np.array([True, True, False])  # vehicle 2 is not flying
    assert gate.offer(1, 0, 0, 'early') and not gate.complete(0, awaited)
    assert gate.offer(0, 0, 1, 'b') and not gate.complete(0, awaited)
    assert gate.offer(0, 0, 0, 'a') and gate.complete(0, awaited)
    assert gate.take(0) == {1: 'b', 0: 'a'}
    assert not gate.offer(0, 1, 1, 'late')  # tick 0 is flown
    assert gate.take(1) == {0: 'early'}


def test_the_watchdog_names_who_kept_the_tick_waiting_and_gives_newcomers_time():
    gate = LockstepGate(3)
    awaited = np.ones(3, dtype=bool)
    gate.started(100.0)
    gate.offer(5, 5, 0, 'x')
    assert gate.overdue(5, awaited, 101.9, 2.0) == []
    assert gate.overdue(5, awaited, 102.1, 2.0) == [1, 2]
    heard = np.array([True, True, False])  # vehicle 2 never sent a command: still discovering
    assert gate.overdue(5, awaited, 102.1, 2.0, heard) == [1]
    assert gate.overdue(5, awaited, 100.1 + FIRST_CONTACT, 2.0, heard) == [1, 2]
    assert gate.overdue(5, awaited, 1e9, 0.0) == []  # timeout 0: never


def test_one_silence_rule_a_heard_peer_after_the_timeout_a_new_one_after_first_contact():
    assert not silent(1.99, 2.0, True) and silent(2.0, 2.0, True)
    assert not silent(FIRST_CONTACT - 0.01, 2.0, False) and silent(FIRST_CONTACT, 2.0, False)
    assert not silent(1e9, 0.0, True) and not silent(1e9, 0.0, False)  # timeout 0: never
    # a peer DDS holds alive is slow, not silent: waited for up to HUNG, whatever the timeout
    assert not silent(2.0, 2.0, True, alive=True) and not silent(HUNG - 0.01, 0.01, True, alive=True)
    assert silent(HUNG, 2.0, True, alive=True)
    assert not silent(FIRST_CONTACT - 0.01, 2.0, False, alive=True)  # still being discovered


def test_the_simulators_watchdog_waits_for_a_live_agent_and_loses_a_dead_one():
    gate = LockstepGate(3)
    gate.started(100.0)
    awaited, alive = np.ones(3, dtype=bool), np.array([True, True, False])
    assert gate.overdue(5, awaited, 102.1, 2.0, None, alive) == [2]
    assert gate.overdue(5, awaited, 100.0 + HUNG, 2.0, None, alive) == [0, 1, 2]


class _Neighbours:
    """The controller's side of AgentInputs: tick k awaits each in-neighbour's sample of k - 1."""

    def __init__(self, *senders: str) -> None:
        self.newest = dict.fromkeys(senders, -1)
        self.silent: set[str] = set()

    def deliver(self, sender: str, tick: int) -> None:
        self.newest[sender] = tick
        self.silent.discard(sender)

    def awaited(self, tick: int) -> list[str]:
        return [s for s, k in self.newest.items() if s not in self.silent and k < tick - 1]

    def heard(self, sender: str) -> bool:
        return self.newest[sender] >= 0

    def silence(self, sender: str) -> None:
        self.silent.add(sender)


def _computed(inputs: AgentInputs, known: bool = True, now: float = 0.0, flying: bool = True) -> list:
    """The ticks computed now, each with what AgentInputs says its next tick is meanwhile;
    each one's sample sent as the agent node does, saying whether it flies (``flying``)."""
    out = []
    for k, _, leader in inputs.due(known, lambda: now):
        out.append((k, inputs.next_tick, leader))
        inputs.sent(k, flying)
    return out


STATE = np.zeros(13)


def test_an_agent_computes_a_tick_once_its_odometry_and_its_neighbours_samples_are_in():
    neighbours = _Neighbours('uav1', 'uav3')
    inputs = AgentInputs(neighbours, takes_leader_input=False, timeout=0.5)
    assert inputs.odometry(0, STATE, 0.0) and inputs.odometry(1, STATE, 0.0)
    assert _computed(inputs) == [(0, 0, None)]  # events of tick 0 are stamped with tick 0
    neighbours.deliver('uav3', 0)
    assert inputs.waiting() and _computed(inputs) == []  # tick 1 still awaits uav1's tick 0
    neighbours.deliver('uav1', 0)
    assert _computed(inputs) == [(1, 1, None)] and inputs.next_tick == 2
    assert not inputs.waiting() and not inputs.odometry(1, STATE, 0.0)  # tick 1 is computed
    free = AgentInputs(neighbours, takes_leader_input=False, timeout=0.0)  # free-running
    assert [(k, free.next_tick) for k in free.at_once(41)] == [(41, 41)] and free.next_tick == 42


def test_a_restarted_agent_joins_at_the_oldest_tick_replayed_and_skips_an_evicted_one():
    neighbours = _Neighbours()
    inputs = AgentInputs(neighbours, takes_leader_input=False, timeout=0.5)
    assert inputs.odometry(57, STATE, 0.0) and inputs.next_tick == 57
    assert _computed(inputs, known=False) == []  # first learn whether the vehicle is ours
    assert [k for k, _, _ in _computed(inputs)] == [57]
    inputs.odometry(60, STATE, 0.0)  # 58 and 59 were evicted before they reached us
    assert [k for k, _, _ in _computed(inputs)] == [60]


def test_the_leader_agent_waits_for_the_leader_nodes_input_of_k_minus_the_lag():
    inputs = AgentInputs(_Neighbours(), takes_leader_input=True, timeout=0.5)
    for k in range(LEADER_LAG + 1):
        inputs.odometry(k, STATE, 0.0)
    assert [k for k, _, _ in _computed(inputs)] == list(range(LEADER_LAG))  # before the lag: none
    assert inputs.leader_input(0, 'w0') is False
    assert _computed(inputs) == [(LEADER_LAG, LEADER_LAG, 'w0')]


def test_the_leader_agent_goes_without_a_leader_input_that_a_later_one_shows_is_gone():
    """Frozen while the others flew on, the leader agent's subscription kept the leader
    node's newest few messages: a later one heard means the one its next tick needs is gone
    (delivery is in order), so that tick goes without it instead of waiting for good (a
    frozen group of agents never got its leader agent back)."""
    inputs = AgentInputs(_Neighbours(), takes_leader_input=True, timeout=0.5)
    for k in range(LEADER_LAG + 3):
        inputs.odometry(k, STATE, 0.0)
    _computed(inputs)
    assert inputs.next_tick == LEADER_LAG  # waits for the leader node's message of tick 0
    inputs.leader_input(2, 'w2')  # 0 and 1 were evicted
    assert _computed(inputs) == [(LEADER_LAG, LEADER_LAG, None), (LEADER_LAG + 1, LEADER_LAG + 1, None),
                                 (LEADER_LAG + 2, LEADER_LAG + 2, 'w2')]


def test_the_leader_agent_waits_only_for_the_leader_input_of_a_tick_its_own_sample_flew():
    """The leader node answers a tick only if a member flew it, and the leader agent may be
    its only member: so the agent waits for the message of tick j only if its own sample of
    j said it flies the formation. Not if it was out of it (its vehicle lost, catching up),
    nor for ticks it skipped and never sent (evicted odometry): a frozen group of agents
    never got its leader agent back."""
    inputs = AgentInputs(_Neighbours(), takes_leader_input=True, timeout=0.5)
    for k in range(LEADER_LAG + 2):
        inputs.odometry(k, STATE, 0.0)
    assert [k for k, _, _ in _computed(inputs, flying=False)] == list(range(LEADER_LAG + 2))
    inputs.odometry(LEADER_LAG + 2, STATE, 0.0)
    assert [k for k, _, _ in _computed(inputs)] == [LEADER_LAG + 2]  # its tick 2 was out of it
    inputs.odometry(LEADER_LAG + 9, STATE, 0.0)  # the ticks between were evicted
    assert [k for k, _, _ in _computed(inputs)] == [LEADER_LAG + 9]  # tick 7 was never sent
    for k in (LEADER_LAG + 10, LEADER_LAG + 11):
        inputs.odometry(k, STATE, 0.0)
    # tick 9 + LAG flew: tick 11 + LAG waits for the leader node's message of 9 + LAG
    assert _computed(inputs) == [(LEADER_LAG + 10, LEADER_LAG + 10, None)]
    inputs.leader_input(LEADER_LAG + 9, 'w')
    assert _computed(inputs) == [(LEADER_LAG + 11, LEADER_LAG + 11, 'w')]


def test_the_agents_watchdog_silences_who_kept_a_tick_waiting_and_gives_newcomers_time():
    neighbours = _Neighbours('uav1', 'uav3')
    inputs = AgentInputs(neighbours, takes_leader_input=True, timeout=0.5)
    neighbours.deliver('uav1', 0)  # uav3 is never heard
    for k in range(LEADER_LAG):
        inputs.odometry(k, STATE, 10.0)
    inputs.leader_input(0, 'w0')
    _computed(inputs, now=10.0)
    assert inputs.next_tick == 1  # tick 1 awaits uav3
    assert inputs.check_silent(10.4, leader_ever_heard=True) is None
    assert inputs.check_silent(10.6, leader_ever_heard=True) is False and neighbours.silent == set()
    assert inputs.check_silent(10.0 + FIRST_CONTACT, leader_ever_heard=True) is False
    assert neighbours.silent == {'uav3'}
    assert [k for k, _, _ in _computed(inputs, now=50.0)] == [1]
    inputs.odometry(LEADER_LAG, STATE, 50.0)
    neighbours.deliver('uav1', 1)
    inputs.odometry(LEADER_LAG + 1, STATE, 50.0)  # the leader node's input of tick 1 never comes
    assert _computed(inputs, now=50.0) == [(LEADER_LAG, LEADER_LAG, 'w0')] and inputs.waiting()
    neighbours.deliver('uav1', LEADER_LAG)
    assert inputs.check_silent(50.6, leader_ever_heard=True) is True  # once
    assert inputs.check_silent(50.7, leader_ever_heard=True) is False
    assert _computed(inputs, now=50.7) == [(LEADER_LAG + 1, LEADER_LAG + 1, None)]  # without it
    assert inputs.leader_input(LEADER_LAG, 'w2') is True and not inputs.leader_silent  # heard again
    assert AgentInputs(neighbours, True, timeout=0.0).check_silent(1e9, True) is None  # 0: never


def test_an_agent_waits_for_a_slow_peer_that_is_alive_and_drops_a_dead_one():
    """A stall of a live neighbour or of the leader node (a busy host, a service request
    being answered) costs no tick: only a peer whose liveliness DDS lost is silenced."""
    neighbours = _Neighbours('uav1', 'uav3')
    inputs = AgentInputs(neighbours, takes_leader_input=True, timeout=0.5)
    for k in range(LEADER_LAG + 1):
        inputs.odometry(k, STATE, 10.0)
    neighbours.deliver('uav1', 0)
    neighbours.deliver('uav3', 0)
    inputs.leader_input(0, 'w0')
    _computed(inputs, now=10.0)
    assert inputs.next_tick == 2  # awaits both neighbours' tick 1
    alive = {'uav1': True, 'uav3': True}
    assert inputs.check_silent(15.0, True, alive.get, leader_alive=True) is False
    assert neighbours.silent == set()
    alive['uav3'] = False  # its process died: DDS lets its lease lapse
    assert inputs.check_silent(15.0, True, alive.get, leader_alive=True) is False
    assert neighbours.silent == {'uav3'}
    neighbours.deliver('uav1', 1)
    assert [k for k, _, _ in _computed(inputs, now=15.0)] == [2]
    inputs.odometry(LEADER_LAG + 1, STATE, 15.0)
    neighbours.deliver('uav1', 2)
    # the leader node's input of tick 1 is late but the node is alive: waited for
    assert inputs.check_silent(20.0, True, alive.get, leader_alive=True) is False
    assert not inputs.leader_silent and _computed(inputs, now=20.0) == []
    assert inputs.check_silent(20.0, True, alive.get, leader_alive=False) is True


class _Members(_Neighbours):
    """The centroid observer's side of LeaderGate: tick k awaits every member's sample of k."""

    def awaited(self, tick: int) -> list[str]:
        return [s for s, k in self.newest.items() if s not in self.silent and k < tick]

    def expected(self) -> int:
        return len(self.newest) - len(self.silent)


def test_the_leader_node_answers_a_tick_once_every_member_is_in_and_silences_only_the_dead():
    members = _Members('uav1', 'uav2', 'uav3')
    gate = LeaderGate(members, timeout=1.5)
    assert not gate.waiting()  # nothing heard: no watchdog needed
    for agent in ('uav3', 'uav1'):
        members.deliver(agent, 0)
        assert not gate.sample(0, 10.0) and gate.waiting()
    members.deliver('uav2', 0)
    assert gate.sample(0, 10.0) and list(gate.due(lambda: 10.0)) == [0] and gate.next_tick == 1
    assert not gate.waiting()  # tick 0 answered, nothing of tick 1 yet
    for agent in ('uav1', 'uav2'):
        members.deliver(agent, 1)
        gate.sample(1, 10.1)
    assert list(gate.due(lambda: 10.1)) == [] and gate.waiting()  # uav3's tick 1 is missing
    alive = {'uav1': True, 'uav2': True, 'uav3': True}
    assert not gate.check_silent(11.5, alive.get)  # not waited the timeout yet
    assert gate.check_silent(11.7, alive.get) and members.silent == set()  # slow, alive
    alive['uav3'] = False
    assert gate.check_silent(11.7, alive.get) and members.silent == {'uav3'}
    assert list(gate.due(lambda: 11.7)) == [1] and gate.next_tick == 2
    gate.answered(5)  # free-running answers each new tick at once
    assert gate.next_tick == 6
    assert not LeaderGate(members, timeout=0.0).check_silent(1e9)  # 0: never


def test_a_leader_node_that_fell_behind_catches_up_on_the_samples_it_still_gets():
    """Frozen while the others flew on without it (its liveliness lapsed), the leader node's
    subscriptions kept only the newest few samples: those of the next tick are gone. A
    member heard at a later tick is not awaited for the next one any more, so the node
    answers the ticks it missed at once, instead of waiting for them for good (a SIGSTOPped
    leader node never published again)."""
    members = _Members('uav1', 'uav2', 'uav3')
    gate = LeaderGate(members, timeout=1.5)
    for agent in members.newest:
        members.deliver(agent, 0)
        gate.sample(0, 10.0)
    assert list(gate.due(lambda: 10.0)) == [0] and gate.next_tick == 1
    # ticks 1-9 evicted; tick 10 arrives, member by member
    members.deliver('uav1', 10)
    assert not gate.sample(10, 12.0) and gate.waiting()  # uav2 and uav3 may still send tick 1
    members.deliver('uav2', 10)
    assert not gate.sample(10, 12.0)
    members.deliver('uav3', 10)
    assert gate.sample(10, 12.0) and list(gate.due(lambda: 12.0)) == list(range(1, 11))
    assert not gate.waiting()
    # a replay of an answered tick changes nothing
    assert not gate.sample(4, 12.1) and not gate.waiting()
    # one member behind (slow, or its samples of tick 11 gone too): the silence watchdog
    # times the wait from the first sample of any tick not answered yet
    members.deliver('uav1', 12)
    assert not gate.sample(12, 13.0) and gate.waiting()
    alive = {'uav1': True, 'uav2': False, 'uav3': True}
    assert not gate.check_silent(14.4, alive.get)
    assert gate.check_silent(14.6, alive.get) and members.silent == {'uav2'}


def test_pacing_banks_at_most_a_few_periods_and_an_unpaced_run_never_waits():
    pacer = Pacer(paced=True)
    assert not pacer.allows()
    for _ in range(20):
        pacer.period_elapsed()
    assert pacer.credit == MAX_CATCH_UP
    for _ in range(MAX_CATCH_UP):
        assert pacer.allows()
        pacer.spend()
    assert not pacer.allows()
    free = Pacer(paced=False)
    for _ in range(10):
        free.spend()
    assert free.allows()


def test_the_free_running_ledger_counts_deadline_misses_and_finds_silent_vehicles():
    ledger = CommandLedger(2)
    flying = np.array([True, True])
    ledger.heard(0, 0)
    ledger.advance(0, flying)                  # vehicle 1's command of tick 0 is not in
    assert ledger.misses.tolist() == [0, 1]
    ledger.heard(1, 0)
    ledger.heard(0, 1)
    ledger.advance(1, flying)
    assert ledger.misses.tolist() == [0, 2]
    assert list(ledger.silent(300, flying, 0.01, 2.0)) == [0, 1]
    ledger.heard(0, 200)
    assert list(ledger.silent(300, flying, 0.01, 2.0)) == [1]
    assert list(ledger.silent(300, np.array([True, False]), 0.01, 2.0)) == []


def test_config_errors_name_their_key():
    from formation_core.errors import ConfigError
    with pytest.raises(ConfigError, match='on_crash: must be one of continue, abort'):
        replace(SafetyConfig(), on_crash='explode')
    with pytest.raises(ConfigError, match='max_altitude: must be > min_altitude'):
        SafetyConfig(min_altitude=5.0, max_altitude=1.0)


def test_the_plant_has_the_ground_plane_and_refuses_a_start_below_it():
    from formation_core.conventions import GROUND_ALTITUDE
    from formation_core.errors import ConfigError
    from formation_core.fleet import InitialState, initial_states
    fleet = Fleet(PlantConfig(timing=Timing(10.0)),
                  initial_states([InitialState((0.0, 0.0, 0.0), velocity=(0.2, 0.3, -0.5))]))
    for _ in range(100):
        fleet.command(0, HOVER, np.zeros(3))
        fleet.step()
        assert fleet.states[0, 2] >= GROUND_ALTITUDE
    assert fleet.states[0, 2] == GROUND_ALTITUDE and fleet.status[0] == Status.FLYING
    with pytest.raises(ConfigError, match='below the ground'):
        InitialState((0.0, 0.0, -0.1))


def test_vehicle_limits_must_be_finite():
    # the plant's command check relies on finite bounds (an infinite one would fly ±inf)
    from formation_core.errors import ConfigError
    for bad, key in (({'max_thrust': math.inf}, 'max_thrust'),
                     ({'max_torque': (1e-2, math.inf, 3e-3)}, 'max_torque[1]')):
        with pytest.raises(ConfigError, match=key.replace('[', r'\[')):
            VehicleParams(**bad)


@pytest.mark.parametrize('preset', ['paper', 'crazyflie'])
@pytest.mark.parametrize('height, crashes', [(2.0, True), (0.1, False)])
def test_meeting_the_ground_faster_than_the_impact_speed_is_a_crash(preset, height, crashes):
    """A vehicle dropped with its rotors idle meets the ground at sqrt(2 g h): 6.26 m/s from
    2 m (a crash, beyond max_impact_speed 2 m/s), 1.40 m/s from 0.1 m (a landing: it stays
    flying on the ground). Both vehicle models, whose integration loops clamp at the ground."""
    from formation_core.fleet import InitialState, initial_states
    from formation_core.vehicles import PRESETS
    vehicle = PRESETS[preset]
    fleet = Fleet(PlantConfig(timing=Timing(10.0), vehicle=vehicle),
                  initial_states([InitialState((0.0, 0.0, height))]))
    expected = math.sqrt(2 * vehicle.gravity * height)
    found = []
    while fleet.states[0, 2] > 0.0 and fleet.tick < 200:
        fleet.command(0, 0.0, np.zeros(3))
        found += fleet.step()
    if crashes:
        assert [c.index for c in found] == [0], found
        speed = float(found[0].reason.split('hit the ground at ')[1].split()[0])
        # at most one control period of the fall before it is met (the check is per tick)
        assert speed == pytest.approx(expected, abs=vehicle.gravity * 0.01)
        assert 'max_impact_speed 2 m/s' in found[0].reason
        assert fleet.status[0] == Status.CRASHED
    else:
        assert found == [] and fleet.status[0] == Status.FLYING and fleet.states[0, 2] == 0.0


def test_the_ground_impact_is_measured_alike_by_the_compiled_and_the_numpy_loops():
    state = hover_state(np.array([[0.0, 0.0, 0.01], [1.0, 0.0, 3.0]]))
    state[0, 5] = -3.0  # falling at 3 m/s, 1 cm up: it meets the ground within the period
    impacts = []
    for compiled in (True, False):
        body = Multirotor(VehicleParams(), 1e-3, compiled=compiled, ground=0.0)
        body.step(state.copy(), Wrench(np.zeros(2), np.zeros((2, 3))), 0.01)
        impacts.append(body.impact.copy())
    assert impacts[0][1] == impacts[1][1] == 0.0  # far above: no contact
    assert impacts[0][0] == impacts[1][0] and 3.0 < impacts[0][0] < 3.0 + 9.81 * 0.02


def test_min_altitude_below_the_ground_is_refused_naming_the_key():
    from formation_core.errors import ConfigError
    with pytest.raises(ConfigError, match='min_altitude: must be at or above the ground'):
        SafetyConfig(min_altitude=-0.5)
    assert SafetyConfig().min_altitude == 0.0 and SafetyConfig(min_altitude=0.3).min_altitude == 0.3


def test_the_envelope_names_each_way_out_of_it():
    """Each rule of the envelope on its own: altitude above max and below min, a non-finite
    state, tilt, and a hard ground contact; a state inside it, and a soft landing, are not
    crashes."""
    config = SafetyConfig(min_altitude=0.2, max_altitude=5.0, max_tilt=0.5, max_impact_speed=2.0)
    states = hover_state(np.array([[0.0, 0.0, 1.0]] * 7))
    states[1, 2] = 5.01
    states[2, 2] = 0.19
    states[3, 4] = math.nan
    states[4, 6:10] = euler_to_quat(np.array([[0.6, 0.0, 0.0]]))[0]  # roll 0.6 rad
    impact = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.5, 1.5])
    why = envelope_violations(states, config, impact)
    assert why[0] == '' and why[6] == ''  # inside; a landing at 1.5 m/s
    assert why[1] == 'altitude 5.010 m outside [0.2, 5] m' and why[2] == 'altitude 0.190 m outside [0.2, 5] m'
    assert why[3] == 'state is not finite'
    assert why[4].startswith('tilt 34.4° beyond 28.6°'), why[4]
    assert why[5].startswith('hit the ground at 2.50 m/s'), why[5]


def test_an_agent_knows_from_which_tick_its_vehicle_flies_the_formation_or_not():
    """The simulator announces changes only; a restarted agent learns the latched one. Its
    samples must say what its vehicle did at each tick it computes, also ticks before the
    newest change (catching up after a restart)."""
    seen = StatusSeen()
    assert seen.flying(0) and not seen.known
    seen.heard(Status.FLYING, 0)
    assert seen.flying(0) and seen.flying(500)
    seen.heard(Status.FAILSAFE, 895)                  # lost: failsafe from tick 895
    assert seen.flying(894) and not seen.flying(895) and not seen.flying(1100)
    seen.heard(Status.FLYING, 1103)                   # taken back from tick 1103
    assert not seen.flying(1101) and not seen.flying(1102) and seen.flying(1103)
    seen.heard(Status.FAILSAFE, 1500)
    seen.heard(Status.CRASHED, 1600)                  # still not flying: from the failsafe's tick
    assert seen.since == 1500 and seen.flying(1499) and not seen.flying(1550)
    restarted = StatusSeen()
    restarted.heard(Status.FAILSAFE, 895)              # the latched status, first heard
    assert restarted.known and not restarted.flying(1000) and restarted.flying(894)
