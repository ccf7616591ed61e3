"""An agent's control uses only its own state and its in-neighbours' data."""

from dataclasses import replace

import numpy as np
import pytest

from formation_core.agent import AgentController, LeaderInput, agent_config
from formation_core.engine import Engine
from formation_core.scenario import load_scenario
from formation_core.tracking import centroid_reference

from conftest import CONFIG


def _controller(scenario, agent):
    return AgentController(agent_config(scenario, agent))


def _leader_input(scenario, prev, now):
    """What the leader node sent at tick k-1 for tick k (both tracking families)."""
    w_ref, rate = centroid_reference(now.reference, scenario.gains.lam, scenario.tracking.mode)
    return LeaderInput(prev.centroid_input, w_ref, rate)


@pytest.mark.parametrize('name', ['paper_cyclic.yaml', 'circle_tracking.yaml', 'figure8_ring6.yaml'])
def test_agent_controller_reproduces_the_engine_bit_for_bit_and_refuses_strangers(name):
    """Every agent, fed tick by tick with only its neighbours' rows, computes exactly the
    engine's commands: paper law, consensus tracking (neighbour rates from the previous
    tick) and across a topology switch (figure8_ring6 switches at 40 s; run to 40.5 s)."""
    scenario = load_scenario(CONFIG / name)
    ticks = 50 if name == 'paper_cyclic.yaml' else 4050
    controllers = {a: _controller(scenario, a) for a in scenario.agents}
    prev = None
    for now in Engine(scenario).run(ticks=ticks):
        for agent, ctrl in controllers.items():
            i = scenario.index(agent)
            data = {n: now.states[scenario.index(n)] for n in ctrl.config.neighbours}
            u = (_leader_input(scenario, prev, now)
                 if agent == scenario.leader and prev is not None else None)
            thrust, torque = ctrl.command(now.tick, now.states[i], data, u)
            assert thrust == now.thrust[i] and np.array_equal(torque, now.torque[i]), (agent, now.tick)
        prev = now
    for agent, ctrl in controllers.items():
        i = scenario.index(agent)
        data = {n: now.states[scenario.index(n)] for n in ctrl.config.neighbours}
        stranger = next(a for a in scenario.agents if a != agent and a not in data)
        with pytest.raises(ValueError, match='not its neighbours'):
            ctrl.command(now.tick + 1, now.states[i], {**data, stranger: now.states[scenario.index(stranger)]})


def test_a_non_neighbours_state_cannot_change_an_agents_command():
    """On the cycle uav2 hears only uav1: moving uav3 leaves uav2's command alone, while
    uav1, which hears uav3, responds."""
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    base = list(Engine(scenario).run(ticks=1))
    perturbed = list(scenario.initial)
    i1, i2, i3 = (scenario.index(a) for a in ('uav1', 'uav2', 'uav3'))
    perturbed[i3] = replace(perturbed[i3], position=(5.0, 5.0, 0.0))
    changed = list(Engine(replace(scenario, initial=tuple(perturbed))).run(ticks=1))
    assert base[0].thrust[i2] == changed[0].thrust[i2]
    assert np.array_equal(base[0].torque[i2], changed[0].torque[i2])
    assert not np.array_equal(base[0].torque[i1], changed[0].torque[i1])
