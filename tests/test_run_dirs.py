"""Nothing lost: a run directory is never overwritten by accident nor mixed with another
run, a recovered log is where the readers look, and a log being written is told apart
from one whose writer was killed. In process (the ``formation`` CLI's ``main``)."""

from __future__ import annotations

import hashlib

import pytest
import yaml
from ros_helpers import short_scenario

from formation_log.reader import RUN_LOG, LogError, summarize
from formation_log.recover import recover
from formation_log.writer import RunLogWriter
from formation_tools.cli import main
from formation_tools.ros2.verbs.bag import info_text
from formation_tools.run_dirs import RunDirError, claim, default_run_dir


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_run_directory_is_refused_unless_overwrite_and_then_replaced_whole(tmp_path, capsys):
    scenario = short_scenario(tmp_path, 0.3)
    run = tmp_path / 'run'
    assert main(['simulate', str(scenario), '--out', str(run), '--no-analysis']) == 0
    first = _digest(run / RUN_LOG)
    (run / 'notes-of-the-first-run.png').write_text('a figure of the first run')
    capsys.readouterr()
    assert main(['simulate', str(scenario), '--out', str(run), '--no-analysis']) == 2
    err = capsys.readouterr().err
    assert str(run) in err and 'already holds a run' in err and '--overwrite' in err
    assert _digest(run / RUN_LOG) == first and (run / 'notes-of-the-first-run.png').exists()
    # fly refuses the same directory before starting anything
    assert main(['fly', str(scenario), '--out', str(run)]) == 2
    assert _digest(run / RUN_LOG) == first
    assert main(['simulate', str(scenario), '--out', str(run), '--no-analysis', '--overwrite']) == 0
    assert not (run / 'notes-of-the-first-run.png').exists()  # the old run went whole
    assert summarize(run / RUN_LOG).messages > 0


def test_overwrite_never_removes_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / RUN_LOG).write_bytes(b'a run')
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunDirError, match='working directory'):
        claim(tmp_path, overwrite=True)
    (tmp_path / 'sub').mkdir()
    monkeypatch.chdir(tmp_path / 'sub')
    with pytest.raises(RunDirError, match='one of its parents'):
        claim(tmp_path, overwrite=True)
    assert (tmp_path / RUN_LOG).read_bytes() == b'a run'
    (tmp_path / 'file').write_text('x')
    with pytest.raises(RunDirError, match='not a directory'):
        claim(tmp_path / 'file', overwrite=True)


def test_default_run_directories_of_the_same_second_differ(tmp_path):
    first = claim(default_run_dir(tmp_path), False)
    first.mkdir(parents=True)
    (first / RUN_LOG).write_bytes(b'x')
    second = default_run_dir(tmp_path)
    assert second != first and not second.exists()
    assert second.name == f'{first.name}-2' or second.name[:15] != first.name[:15]


def test_analyze_out_refuses_a_directory_of_another_run(tmp_path, capsys):
    scenario = short_scenario(tmp_path, 0.3)
    for name in ('a', 'b'):
        assert main(['simulate', str(scenario), '--out', str(tmp_path / name), '--no-analysis']) == 0
    capsys.readouterr()
    assert main(['analyze', str(tmp_path / 'a'), '--out', str(tmp_path / 'b')]) == 2
    assert 'holds another run' in capsys.readouterr().err
    assert not (tmp_path / 'b' / 'metrics.json').exists()


def _unfinished_run(tmp_path):
    scenario = short_scenario(tmp_path, 0.5)
    run = tmp_path / 'run'
    assert main(['simulate', str(scenario), '--out', str(run), '--no-analysis']) == 0
    data = (run / RUN_LOG).read_bytes()
    (run / RUN_LOG).write_bytes(data[:len(data) * 3 // 4])  # as a killed recorder leaves it
    (run / 'metadata.yaml').unlink()  # which never wrote rosbag2's metadata.yaml
    return run, data[:len(data) * 3 // 4]


def test_recover_puts_the_recovered_log_where_analyze_and_bag_info_look(tmp_path, capsys):
    run, cut = _unfinished_run(tmp_path)
    with pytest.raises(LogError, match='its writer was killed'):
        summarize(run / RUN_LOG)
    assert main(['recover', str(run)]) == 0
    assert 'kept as' in capsys.readouterr().out
    assert (run / (RUN_LOG + '.unfinished')).read_bytes() == cut  # the original, untouched
    assert summarize(run / RUN_LOG).messages > 0
    assert 'Messages:' in info_text(run)
    bag = yaml.safe_load((run / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert bag['relative_file_paths'] == [RUN_LOG]
    assert main(['analyze', str(run)]) in (0, 6, 7)
    assert (run / 'metrics.json').exists()
    # done once: a second recover finds the log complete and changes nothing
    assert main(['recover', str(run)]) == 0
    assert 'is complete' in capsys.readouterr().out
    assert (run / (RUN_LOG + '.unfinished')).read_bytes() == cut


def test_a_log_being_written_is_told_from_a_killed_writers(tmp_path):
    from std_msgs.msg import String
    path = tmp_path / RUN_LOG
    writer = RunLogWriter(path, chunk_size=1024)
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    for k in range(200):
        writer.write_message('/chatter', String(data=f'hello {k}'), k)
    with pytest.raises(LogError, match='still being written'):
        summarize(path)
    with pytest.raises(ValueError, match='still being written'):
        recover(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [RUN_LOG]
    writer._file.close()  # the writer is gone without finishing (as SIGKILL leaves it)
    with pytest.raises(LogError, match='its writer was killed'):
        summarize(path)
    assert recover(path).messages > 0
