"""``--set KEY.PATH=VALUE``, ``--duration`` and ``--seed``: a scenario changed for one run is
validated like its file, names the culprit when wrong, and is stored as it ran."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import CONFIG

from formation_core.scenario import ScenarioError, load_scenario, parse_scenario
from formation_core.scenario.overrides import KeyPathError, command_line, parse_override
from formation_tools.cli import main
from formation_tools.sweep import StudyError, load_study

PAPER = CONFIG / 'paper_cyclic.yaml'


@pytest.mark.parametrize(('text', 'path', 'value'), [
    ('gains.lambda=2', 'gains.lambda', 2),
    ('gains.lambda = 0.5', 'gains.lambda', 0.5),
    ('initial.uav1.position[0]=1.5', 'initial.uav1.position[0]', 1.5),
    ('reference.center=[1, -2]', 'reference.center', [1, -2]),
    ('links={delay: 0.01}', 'links', {'delay': 0.01}),
    ('name=a=b', 'name', 'a=b'),
])
def test_an_override_is_a_key_path_and_a_yaml_value(text, path, value):
    override = parse_override(text)
    assert (override.path, override.value, override.text) == (path, value, f'--set {text}')


@pytest.mark.parametrize(('text', 'says'), [
    ('gains.lambda', 'must be KEY.PATH=VALUE'),
    ('=2', 'must be KEY.PATH=VALUE'),
    ('gains..lambda=2', 'not a key path'),
    ('gains.lambda[x]=2', 'not a key path'),
    ('gains.lambda=', 'no value after ='),
    ('gains.lambda=[1, 2', 'the value is not YAML'),
])
def test_a_malformed_override_is_refused_naming_it(text, says):
    with pytest.raises(KeyPathError) as err:
        parse_override(text)
    assert text in str(err.value) and says in str(err.value)


def test_the_changed_scenario_is_the_file_with_those_keys_changed():
    changed = load_scenario(PAPER, command_line(
        ['gains.lambda=2', 'initial.uav2.position[1]=0.25', 'timing.duration=3'], duration=5.0, seed=9))
    data = yaml.safe_load(PAPER.read_text())
    data['gains']['lambda'] = 2
    data['initial']['uav2']['position'][1] = 0.25
    data['timing']['duration'] = 5.0  # --duration comes after --set, so it wins
    data['seed'] = 9
    by_hand = parse_scenario(yaml.safe_dump(data), default_name='paper_cyclic')
    assert changed.gains == by_hand.gains and changed.timing == by_hand.timing
    assert changed.seed == by_hand.seed == 9 and changed.timing.duration == 5.0
    assert changed.initial == by_hand.initial
    assert changed.name == 'paper_cyclic'
    # the file itself is left as it was
    assert load_scenario(PAPER).gains != changed.gains


def test_the_stored_scenario_is_the_one_that_ran_and_says_how_it_was_made():
    changed = load_scenario(PAPER, command_line(['gains.centroid.k=0.75'], duration=4.0))
    text = changed.source_text
    assert text.startswith(f'# {PAPER}, changed on the command line:')
    assert '#   --set gains.centroid.k=0.75' in text and '#   --duration 4' in text
    again = parse_scenario(text)
    assert again.gains == changed.gains and again.timing == changed.timing
    np.testing.assert_array_equal(again.offsets, changed.offsets)
    # no override: the file's own text, comments and all
    assert load_scenario(PAPER).source_text == PAPER.read_text()


@pytest.mark.parametrize(('sets', 'culprit'), [
    (['gains.lamda=2'], 'gains.lamda: unknown key'),
    (['gains.lambda=-1'], 'gains.lambda: must be > 0 (got -1)'),
    (['timing.duration=soon'], 'timing.duration: must be a number'),
    (['agents[7]=uav9'], '--set agents[7]=uav9: agents[7]: agents has no item [7] (it is a list of 3)'),
    (['gains.lambda.x=1'], '--set gains.lambda.x=1: gains.lambda.x: gains.lambda is 1.0, not a mapping with a key x'),
])
def test_a_bad_override_is_the_checkers_error_naming_its_key(sets, culprit):
    with pytest.raises(ScenarioError) as err:
        load_scenario(PAPER, command_line(sets))
    assert any(culprit in problem for problem in err.value.problems), err.value.problems


def test_duration_and_seed_are_validated_like_the_file():
    with pytest.raises(ScenarioError) as err:
        load_scenario(PAPER, command_line(duration=-3.0, seed=-1))
    assert 'timing.duration: must be > 0 (got -3)' in err.value.problems
    assert any(p.startswith('seed: must be >= 0') for p in err.value.problems), err.value.problems
    assert '--duration -3 --seed -1' in err.value.source


def _study(tmp_path) -> str:
    path = tmp_path / 'tiny.yaml'
    path.write_text(yaml.safe_dump({'name': 'tiny', 'scenario': str(PAPER),
                                    'set': {'timing.duration': 2.0, 'gains.centroid.k': 0.25},
                                    'grid': {'gains.lambda': [1.0, 2.0]}, 'seeds': [0, 3]}))
    return str(path)


def test_a_study_takes_overrides_over_its_own_set_and_refuses_one_of_a_key_it_varies(tmp_path):
    study = load_study(_study(tmp_path), command_line(['gains.centroid.k=0.75'], duration=1.5))
    for case in study.cases:
        scenario = parse_scenario(case.text)
        assert scenario.timing.duration == 1.5 and scenario.gains.centroid_k == 0.75
    with pytest.raises(StudyError) as err:
        load_study(_study(tmp_path), command_line(['gains.lambda=3'], seed=4))
    assert err.value.problems == [
        '--set gains.lambda=3: the study varies gains.lambda (its grid): a case cannot have one value of it',
        '--seed 4: the study varies seed (its seeds): a case cannot have one value of it']


def _formation(capsys, *args: str) -> tuple[int, str, str]:
    """``formation ARGS`` in this process (exit code, stdout, stderr): these are the verbs'
    argument handling, not flights."""
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_check_print_shows_the_merged_scenario_and_check_takes_it_back(capsys):
    code, out, err = _formation(capsys, 'check', str(PAPER), '--set', 'gains.lambda=1.5', '--seed', '2',
                                '--print')
    assert code == 0, err
    data = yaml.safe_load(out)
    assert data['gains']['lambda'] == 1.5 and data['seed'] == 2
    assert parse_scenario(out).gains == load_scenario(
        PAPER, command_line(['gains.lambda=1.5'])).gains


@pytest.mark.parametrize('verb', ['check', 'simulate', 'fly', 'sweep', 'params'])
def test_every_verb_that_takes_a_scenario_refuses_a_bad_override_naming_it(capsys, tmp_path, verb):
    target = _study(tmp_path) if verb == 'sweep' else str(PAPER)
    extra = ['--out', str(tmp_path / 'run')] if verb in ('simulate', 'fly') else []
    code, out, err = _formation(capsys, verb, target, *extra, '--set', 'gains.lamda=2')
    assert code == 2, out + err
    assert 'gains.lamda: unknown key' in err
    assert not (tmp_path / 'run').exists()  # nothing was started or claimed


def test_simulate_stores_the_scenario_as_changed(capsys, tmp_path):
    code, _, err = _formation(capsys, 'simulate', str(PAPER), '--out', str(tmp_path / 'sim'),
                              '--no-analysis', '--duration', '1', '--set', 'gains.lambda=2')
    assert code == 0, err
    from mcap.reader import make_reader
    with open(tmp_path / 'sim' / 'run.mcap', 'rb') as f:
        record, = (m.metadata for m in make_reader(f).iter_metadata() if m.name == 'formation')
    stored = parse_scenario(record['scenario_yaml'])
    assert stored.timing.duration == 1.0 and stored.gains.lam == 2.0
    assert '#   --set gains.lambda=2' in record['scenario_yaml']
