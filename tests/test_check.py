"""Every warning of ``formation check`` appears where its theory says, and goes when its
cause goes; ``fly`` and ``simulate`` run the check and refuse a diverging sampled loop
unless ``--force`` (no processes: the refusal comes before any is started)."""

from __future__ import annotations

import pytest
import yaml
from conftest import shipped

from formation_core.scenario import parse_scenario
from formation_ros import exit_codes as X
from formation_tools.check import check
from formation_tools.cli import main


def _variant(**changes) -> dict:
    data = shipped('paper_cyclic')
    data['timing']['duration'] = 0.5
    for path, value in changes.items():
        node = data
        *parents, leaf = path.split('__')
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    return data


def _warnings(**changes) -> list[str]:
    return check(parse_scenario(yaml.safe_dump(_variant(**changes))))[1]


WARNINGS = {
    # λ = 30 at 20 Hz: λ T = 1.5 puts the sampled horizontal chain outside the unit circle
    'horizontal_divergence': ({'gains__lambda': 30.0, 'timing__control_rate': 20.0},
                              'gains.lambda: 30 cannot be flown at 20 Hz'),
    # z'' = -(a1/m) z' ...: a1/m = 400 /s, T = 0.01 s: the explicit pole 1 - 4 leaves the circle
    'altitude_divergence': ({'gains__altitude': {'a1': 12.0, 'a2': 0.12}},
                            'gains.altitude: a1, a2 cannot be flown at 100 Hz (|z| = 3.000)'),
    'yaw_divergence': ({'gains__yaw_damping': 250.0}, 'gains.yaw_damping: the sampled yaw consensus diverges'),
    'expected_crashes': ({'gains__lambda': 20.0}, 'expect crashes'),
    'beyond_small_angles': ({'gains__lambda': 12.0}, 'beyond the small-angle model'),
}


@pytest.mark.parametrize('case', sorted(WARNINGS))
def test_each_warning_appears_with_its_cause_and_only_then(case):
    changes, text = WARNINGS[case]
    assert any(text in w for w in _warnings(**changes)), _warnings(**changes)
    assert not _warnings()  # the paper's scenario as published: no warning at all


@pytest.mark.parametrize('command', ['simulate', 'fly'])
def test_a_diverging_loop_is_refused_before_running_unless_forced(tmp_path, capsys, command):
    path = tmp_path / 'diverges.yaml'
    path.write_text(yaml.safe_dump(_variant(gains__yaw_damping=250.0)))
    assert main([command, str(path), '--out', str(tmp_path / 'run')]) == X.BAD_PARAMETERS
    err = capsys.readouterr().err
    assert 'the sampled closed loop diverges at 100 Hz' in err and '--force' in err
    assert 'warning: gains.yaw_damping' in err
    assert not (tmp_path / 'run').exists()  # nothing was run, nothing written


def test_forced_the_diverging_run_goes_ahead_and_its_warnings_are_printed(tmp_path, capsys):
    path = tmp_path / 'diverges.yaml'
    path.write_text(yaml.safe_dump(_variant(gains__yaw_damping=250.0)))
    main(['simulate', str(path), '--out', str(tmp_path / 'run'), '--force', '--no-analysis'])
    assert (tmp_path / 'run' / 'run.mcap').is_file()
    assert 'warning: gains.yaw_damping' in capsys.readouterr().err


def test_warnings_that_do_not_refuse_are_printed_before_the_run(tmp_path, capsys):
    path = tmp_path / 'crashes.yaml'
    path.write_text(yaml.safe_dump(_variant(gains__lambda=20.0)))
    main(['simulate', str(path), '--out', str(tmp_path / 'run'), '--no-analysis'])
    assert (tmp_path / 'run' / 'run.mcap').is_file()
    assert 'warning: gains.lambda: from the initial states the loop asks for' in capsys.readouterr().err
