"""The simulator's decisions (formation_core.simulator), without processes."""

import numpy as np
import yaml

from formation_core.dynamics import VehicleParams, hover_state
from formation_core.engine import Engine
from formation_core.fleet import PlantConfig, Status, initial_states
from formation_core.safety import FIRST_CONTACT, SafetyConfig
from formation_core.scenario import parse_scenario, plant_config
from formation_core.simulator import ABORTED, COMPLETE, Simulator
from formation_core.timing import Timing

HOVER = VehicleParams().hover_thrust
AGENTS = ('a', 'b')


def _sim(duration=1.0, **kw) -> Simulator:
    safety = kw.pop('safety', SafetyConfig())
    sim = Simulator(PlantConfig(timing=Timing(duration), safety=safety),
                    hover_state(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])), AGENTS, **kw)
    sim.start(0.0)
    return sim


def test_lockstep_advances_once_both_commands_of_the_tick_are_in():
    sim = _sim()
    sim.command(0, 0, HOVER, np.zeros(3))
    assert not sim.ready()
    sim.command(1, 0, HOVER, np.zeros(3))
    assert sim.ready()
    assert sim.advance().events == [] and sim.tick == 1


def test_an_agent_that_keeps_the_tick_waiting_is_declared_lost_and_lockstep_goes_on():
    sim = _sim()
    for tick in range(3):
        sim.command(0, tick, HOVER, np.zeros(3))
        sim.command(1, tick, HOVER, np.zeros(3))
        sim.advance()
        sim.published(float(tick))
    sim.command(0, 3, HOVER, np.zeros(3))
    assert sim.watchdog(3.5) == []                   # not yet: 2 s timeout
    lost = sim.watchdog(5.1)
    assert [(e.kind, e.agent, e.tick) for e in lost] == [('agent_lost', 'b', 3)]
    assert sim.fleet.status[1] == Status.FAILSAFE and sim.ready()
    sim.advance()
    sim.published(5.1)
    # heard again: readmitted from the next tick, awaited again
    sim.command(1, 4, HOVER, np.zeros(3))
    sim.command(0, 4, HOVER, np.zeros(3))
    step = sim.advance()
    assert [(e.kind, e.agent) for e in step.events] == [('agent_rejoined', 'b')]
    assert sim.fleet.status[1] == Status.FLYING and not sim.ready()


def test_the_wait_for_a_tick_starts_when_its_data_is_out_not_before_a_long_step():
    """A step that takes longer than the timeout (the first one compiles the plant's kernels
    on a fresh checkout) does not count against the agents: their time starts at
    ``published``. Timed from before the step, every agent was declared lost at tick 1."""
    sim = _sim()
    sim.command(0, 0, HOVER, np.zeros(3))
    sim.command(1, 0, HOVER, np.zeros(3))
    sim.advance()                                     # began at t = 0 s, and took 3 s
    sim.published(3.0)
    assert sim.watchdog(4.9) == []
    assert [e.agent for e in sim.watchdog(5.1)] == ['a', 'b']


def test_a_lost_agent_catching_up_rejoins_only_once_it_answers_the_tick_under_way():
    """A restarted agent first answers the old ticks replayed to it. Readmitted on the first
    of those, it was awaited at once and declared lost again while it caught up (the
    respawn fault test with a 0.3 s timeout, now and then)."""
    sim = _sim()
    sim.command(0, 0, HOVER, np.zeros(3))
    sim.command(1, 0, HOVER, np.zeros(3))
    sim.advance()
    sim.published(0.0)
    sim.command(0, 1, HOVER, np.zeros(3))             # b dies before answering tick 1
    assert [e.agent for e in sim.watchdog(2.1)] == ['b']
    for tick in range(1, 6):                          # a flies on alone, to tick 6
        if tick > 1:
            sim.command(0, tick, HOVER, np.zeros(3))
        assert not [e for e in sim.advance().events if e.kind == 'agent_rejoined']
        sim.published(2.1 + tick)
    for old in range(0, 6):                           # b's replay: ticks 0..5, behind
        sim.command(1, old, HOVER, np.zeros(3))
    sim.command(0, 6, HOVER, np.zeros(3))
    assert [e.kind for e in sim.advance().events] == [] and sim.fleet.status[1] == Status.FAILSAFE
    sim.published(9.0)
    sim.command(1, 7, HOVER, np.zeros(3))             # caught up: the tick under way
    sim.command(0, 7, HOVER, np.zeros(3))
    assert [(e.kind, e.agent) for e in sim.advance().events] == [('agent_rejoined', 'b')]
    assert sim.fleet.status[1] == Status.FLYING


def test_without_rejoin_a_lost_agents_commands_are_ignored_and_reported_once():
    sim = _sim(rejoin=False)
    sim.fleet.declare_lost(1)
    first = sim.command(1, 0, HOVER, np.zeros(3))
    assert [e.kind for e in first] == ['command_ignored'] and sim.command(1, 1, HOVER, np.zeros(3)) == []


def test_a_crash_with_on_crash_abort_ends_the_run_and_the_last_tick_completes_it():
    sim = _sim(safety=SafetyConfig(max_tilt=0.1, on_crash='abort'))
    step = None
    for tick in range(100):
        sim.command(0, tick, HOVER, np.array([0.01, 0.0, 0.0]))
        sim.command(1, tick, HOVER, np.zeros(3))
        step = sim.advance()
        if step.finished:
            break
    assert step.finished == ABORTED and [e.kind for e in step.events] == ['vehicle_crashed', 'run_aborted']
    short = _sim(duration=0.02)
    for tick in range(3):
        short.command(0, tick, HOVER, np.zeros(3))
        short.command(1, tick, HOVER, np.zeros(3))
        step = short.advance()
    assert step.finished == COMPLETE and short.tick == 2


def test_free_running_counts_deadline_misses_and_finds_silent_agents():
    sim = _sim(duration=5.0, lockstep=False, paced=True)
    sim.command(0, 0, HOVER, np.zeros(3))
    sim.command(1, 0, HOVER, np.zeros(3))
    sim.pace(0.01)
    sim.command(0, 1, HOVER, np.zeros(3))
    sim.pace(0.02)
    assert sim.ledger.misses.tolist() == [0, 1]
    lost = []
    for k in range(250):
        sim.command(0, sim.tick, HOVER, np.zeros(3))
        lost += [e for e in sim.pace(0.03 + 0.01 * k).events if e.kind == 'agent_lost']
    assert [e.agent for e in lost] == ['b']


def test_free_running_starts_its_clock_once_every_agent_is_heard_or_first_contact_passed():
    """Tick 0 waits for each agent's first command (its way back to the simulator may be
    matched seconds after the simulator saw its writer), as lockstep waits for a peer never
    heard; past FIRST_CONTACT the clock starts all the same, and the silent agent is lost
    by the usual rule."""
    sim = _sim(duration=5.0, lockstep=False, paced=True)
    sim.command(0, 0, HOVER, np.zeros(3))
    assert sim.pace(0.01) is None and sim.pace(FIRST_CONTACT - 0.01) is None and sim.tick == 0
    assert sim.ledger.misses.tolist() == [0, 0]
    heard = _sim(duration=5.0, lockstep=False, paced=True)
    heard.command(0, 0, HOVER, np.zeros(3))
    assert heard.pace(0.01) is None
    heard.command(1, 0, HOVER, np.zeros(3))
    assert heard.pace(0.02) is not None and heard.tick == 1
    assert sim.pace(FIRST_CONTACT) is not None and sim.tick == 1
    lost = []
    for k in range(250):
        sim.command(0, sim.tick, HOVER, np.zeros(3))
        lost += [e for e in sim.pace(FIRST_CONTACT + 0.01 * k).events if e.kind == 'agent_lost']
    assert [e.agent for e in lost] == ['b'] and 'no command for 2 s' in lost[0].detail


def test_the_engine_and_the_simulator_word_a_double_crash_and_the_abort_alike(cyclic_data):
    """Two vehicles leave the envelope in one step of an on_crash: abort run: the engine
    and the simulator node's core raise the same events, with one run_aborted naming both
    (the engine raised one per crash before they shared formation_core.simulator's rule)."""
    data = dict(cyclic_data)
    data['safety'] = {'max_tilt': 0.05, 'on_crash': 'abort'}
    for agent in ('uav1', 'uav2'):
        data['initial'] = {**data['initial'], agent: {**data['initial'][agent], 'euler': [0.0, 0.06, 0.0]}}
    scenario = parse_scenario(yaml.safe_dump(data))
    records = list(Engine(scenario).run())
    engine = [(e.kind, e.agent, e.detail) for r in records for e in r.events
              if e.kind in ('vehicle_crashed', 'run_aborted')]
    assert [kind for kind, _, _ in engine] == ['vehicle_crashed', 'vehicle_crashed', 'run_aborted'], engine
    assert engine[-1][2] == 'safety.on_crash is abort: uav1, uav2 crashed'

    sim = Simulator(plant_config(scenario), initial_states(scenario.initial), scenario.agents)
    sim.start(0.0)
    step = sim.step()
    assert [(e.kind, e.agent, e.detail) for e in step.events
            if e.kind in ('vehicle_crashed', 'run_aborted')] == engine and step.finished == ABORTED


def test_every_status_is_announced_once_at_the_start_and_then_on_change():
    sim = _sim()
    assert sim.status_changes().tolist() == [0, 1] and sim.status_changes().tolist() == []
    sim.declare_lost(1, 'test')
    assert sim.status_changes().tolist() == [1] and sim.status_changes().tolist() == []
