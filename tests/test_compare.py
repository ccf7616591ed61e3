"""``formation compare`` judges two runs comparable by the scenario stored in each log,
not by its name: any setting beyond the seed, the output and the labels that differs is
named, and the runs are refused."""

from __future__ import annotations

import pytest
import yaml
from conftest import shipped

from formation_log.reader import RUN_LOG
from formation_log.recover import recover
from formation_ros import exit_codes as X
from formation_tools.cli import main


def _run(tmp_path, label, base='paper_cyclic', duration=0.5, **changes):
    data = shipped(base)
    data['timing']['duration'] = duration
    for path, value in changes.items():
        node = data
        *parents, leaf = path.split('__')
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    scenario = tmp_path / f'{label}.yaml'
    scenario.write_text(yaml.safe_dump(data, sort_keys=False))
    assert main(['simulate', str(scenario), '--out', str(tmp_path / label), '--no-analysis']) == 0
    return tmp_path / label


def _compare(capsys, a, b, *extra):
    capsys.readouterr()
    code = main(['compare', str(a), str(b), *extra])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_same_name_with_other_gains_is_refused_naming_the_key(tmp_path, capsys):
    a = _run(tmp_path, 'a')
    b = _run(tmp_path, 'b', gains__lambda=2.0)
    code, out, err = _compare(capsys, a, b)
    assert code == X.FAILED
    assert 'not comparable: the scenarios differ (paper_cyclic and paper_cyclic): gains.lambda: 1.0 and 2.0' in err


def test_different_scenarios_are_refused_with_what_differs(tmp_path, capsys):
    a = _run(tmp_path, 'a')
    b = _run(tmp_path, 'b', base='paper_chain')
    code, _, err = _compare(capsys, a, b)
    assert code == X.FAILED and 'the scenarios differ (paper_cyclic and paper_chain): formation.' in err


@pytest.mark.parametrize('changes', [{'seed': 7}, {'name': 'renamed', 'description': 'the same run'},
                                     {'logging': {'compression': 'lz4', 'chunk_size': 8192}}])
def test_seed_labels_and_output_settings_may_differ(tmp_path, capsys, changes):
    a = _run(tmp_path, 'a')
    b = _run(tmp_path, 'b', **changes)
    code, out, err = _compare(capsys, a, b, '--tolerance', '0')
    assert code == X.OK, out + err
    assert 'max position difference: 0.000e+00 m' in out  # no noise in paper_cyclic: the same flight


def test_a_run_cut_short_has_unmatched_samples_and_fails_a_tolerance(tmp_path, capsys):
    a = _run(tmp_path, 'a')
    b = _run(tmp_path, 'b', logging={'compression': 'zstd', 'chunk_size': 4096})  # chunks to cut
    data = (b / RUN_LOG).read_bytes()
    (b / RUN_LOG).write_bytes(data[:len(data) // 2])
    recover(b)
    code, out, err = _compare(capsys, a, b)
    assert code == X.OK and 'samples with no counterpart: ' in out  # told, not refused
    unmatched = int(out.split('samples with no counterpart: ')[1].split()[0])
    assert 0 < unmatched < 3 * 51
    code, out, _ = _compare(capsys, a, b, '--tolerance', '1')
    assert code == X.FAILED and 'not the same samples' in out
