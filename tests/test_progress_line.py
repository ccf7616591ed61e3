"""``formation fly``'s progress line shows the formation error of the vehicles flying it,
from the simulator's health report at full precision (no processes)."""

from __future__ import annotations

import numpy as np
import pytest
from ros_helpers import short_scenario

from formation_core.dynamics import hover_state
from formation_core.fleet import PlantConfig, Status
from formation_core.formation import formation_error_stats
from formation_core.scenario import load_scenario
from formation_core.simulator import Simulator
from formation_core.timing import Timing
from formation_ros.reporting import sim_health
from formation_tools import fly


class _Health:
    def __init__(self, statuses):
        self.status = statuses


def _shown(capsys, scenario, sim) -> str:
    progress = fly._Progress(scenario)
    progress.tty = False
    progress.show(_Health(sim_health(sim, list(scenario.agents), 1.0, None)), final=True)
    return capsys.readouterr().out


@pytest.mark.parametrize('error', [2.3e-7, 1.9e-8])
def test_the_progress_line_shows_errors_far_below_a_micrometre(tmp_path, capsys, error):
    scenario = load_scenario(short_scenario(tmp_path, 1.0))
    positions = np.column_stack([scenario.offsets, np.ones(3)]) + [0.3, -0.2, 0.0]
    positions[1, 0] += error  # one vehicle off its place by ``error``
    sim = Simulator(PlantConfig(timing=Timing(1.0)), hover_state(positions), scenario.agents)
    line = _shown(capsys, scenario, sim)
    expected = float(formation_error_stats(positions[None], scenario.offsets)[0][0])
    assert expected == pytest.approx(error, rel=1e-6)
    assert f'formation error {expected:.3e} m' in line, line


def test_the_progress_line_leaves_out_vehicles_not_flying_the_formation(tmp_path, capsys):
    scenario = load_scenario(short_scenario(tmp_path, 1.0))
    positions = np.column_stack([scenario.offsets, np.ones(3)])
    positions[2, :2] += 5.0  # far off, and in failsafe
    sim = Simulator(PlantConfig(timing=Timing(1.0)), hover_state(positions), scenario.agents)
    sim.fleet.status[2] = Status.FAILSAFE
    assert 'formation error 0.000e+00 m' in _shown(capsys, scenario, sim)
    sim.fleet.status[1] = Status.CRASHED
    assert 'no formation' in _shown(capsys, scenario, sim)
