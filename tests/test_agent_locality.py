"""An agent's control uses only its own state and its in-neighbours' samples."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIG, scenario_text, shipped

from formation_core.controller import FormationController, LeaderInput, controller_config
from formation_core.engine import Engine
from formation_core.scenario import load_scenario, parse_scenario
from formation_core.timing import LEADER_LAG


def _leader_input(record):
    """The leader node's message of ``record``'s tick, for the tick it is applied at."""
    c = record.centroid
    return None if c is None else LeaderInput(c.u_cm, c.w_reference, c.w_reference_rate,
                                              record.tick + LEADER_LAG)


SWITCH_AT = 2.0
"""[s] figure8_ring6's topology switch, moved here from 40 s (the switch is the point, not the lap)"""


def _scenario(name: str):
    if name != 'figure8_ring6.yaml':
        return load_scenario(CONFIG / name)
    return parse_scenario(scenario_text(shipped('figure8_ring6', {'graph.switches.0.at': SWITCH_AT})))


@pytest.mark.parametrize(('name', 'ticks'), [('paper_cyclic.yaml', 50), ('circle_tracking.yaml', 600),
                                             ('figure8_ring6.yaml', 250)])
def test_one_agent_fed_only_its_neighbours_samples_computes_the_engines_commands_bit_for_bit(name, ticks):
    """Each agent's controller alone (as its node runs it), fed tick by tick with its own
    measured state, only its in-neighbours' samples of the previous tick and (the leader)
    the leader node's message of two ticks before, gives exactly
    the engine's commands: paper law, consensus tracking on the moving circle and across a
    topology switch (figure8_ring6 with its switch at 2 s, run to 2.5 s)."""
    scenario = _scenario(name)
    if name == 'figure8_ring6.yaml':  # the run crosses the switch
        assert scenario.phases.starts == (0.0, SWITCH_AT) and ticks * scenario.timing.control_dt > SWITCH_AT
    alone = {a: FormationController(controller_config(scenario, (a,))) for a in scenario.agents}
    records = []
    for now in Engine(scenario).run(ticks=ticks):
        previous = records[-1] if records else None
        for agent, controller in alone.items():
            i = scenario.index(agent)
            if previous is not None:
                for sender in dict.fromkeys(controller.senders):
                    controller.deliver(sender, previous.sample(scenario.index(sender)))
            leader = _leader_input(records[now.tick - LEADER_LAG]) \
                if now.tick >= LEADER_LAG and agent == scenario.leader else None
            out = controller.command(now.tick, now.measured[i:i + 1], leader)
            assert out.thrust[0] == now.thrust[i] and np.array_equal(out.torque[0], now.torque[i]), \
                (agent, now.tick)
        records.append(now)


def test_samples_of_an_agent_that_is_not_an_in_neighbour_are_refused():
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    uav2 = FormationController(controller_config(scenario, ('uav2',)))  # hears uav1 only
    record = next(Engine(scenario).run(ticks=0))
    uav2.deliver('uav1', record.sample(scenario.index('uav1')))
    with pytest.raises(ValueError, match='not an in-neighbour'):
        uav2.deliver('uav3', record.sample(scenario.index('uav3')))


def test_a_non_neighbours_state_cannot_change_an_agents_command():
    """On the cycle uav2 hears only uav1: moving uav3 leaves uav2's commands alone, while
    uav1, which hears uav3, responds (from tick 1, when uav3's first sample is used)."""
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    base = list(Engine(scenario).run(ticks=2))
    perturbed = list(scenario.initial)
    i1, i2, i3 = (scenario.index(a) for a in ('uav1', 'uav2', 'uav3'))
    perturbed[i3] = replace(perturbed[i3], position=(5.0, 5.0, 0.0))
    changed = list(Engine(replace(scenario, initial=tuple(perturbed))).run(ticks=2))
    assert base[1].thrust[i2] == changed[1].thrust[i2]
    assert np.array_equal(base[1].torque[i2], changed[1].torque[i2])
    assert not np.array_equal(base[1].torque[i1], changed[1].torque[i1])
