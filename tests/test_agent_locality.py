"""An agent's control uses only its own state and its in-neighbours' data."""

from dataclasses import replace

import numpy as np
import pytest

from formation_core.agent import AgentConfig, AgentController
from formation_core.engine import Engine
from formation_core.scenario import load_scenario

from conftest import CONFIG


def _controller(scenario, agent):
    neighbours = scenario.graph.in_neighbours(agent)
    return AgentController(AgentConfig(
        name=agent, neighbours=tuple(n for n, _ in neighbours), weights=tuple(w for _, w in neighbours),
        offset=tuple(scenario.offsets[scenario.index(agent)]),
        neighbour_offsets=tuple(tuple(scenario.offsets[scenario.index(n)]) for n, _ in neighbours),
        is_leader=agent == scenario.leader, altitude=scenario.altitude, gains=scenario.gains,
        vehicle=scenario.vehicle))


def test_agent_controller_reproduces_the_engine_bit_for_bit_and_refuses_strangers():
    scenario = load_scenario(CONFIG / 'paper_cyclic.yaml')
    records = list(Engine(scenario).run(ticks=50))
    prev, now = records[49], records[50]
    for agent in scenario.agents:
        i = scenario.index(agent)
        ctrl = _controller(scenario, agent)
        data = {n: now.states[scenario.index(n)] for n in ctrl.config.neighbours}
        u = prev.centroid_input if agent == scenario.leader else None
        thrust, torque = ctrl.command(now.states[i], data, u)
        assert thrust == now.thrust[i] and np.array_equal(torque, now.torque[i])
        stranger = next(a for a in scenario.agents if a != agent and a not in data)
        with pytest.raises(ValueError, match='not its neighbours'):
            ctrl.command(now.states[i], {**data, stranger: now.states[scenario.index(stranger)]}, u)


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
