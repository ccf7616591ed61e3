"""MCAP logs: rosbag2 layout, read back by an independent reader, finalized on every exit."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIG, FIXTURES, shipped
from mcap.reader import make_reader
from ros_helpers import fly, fresh_domain, processes_mentioning, ros_env, short_scenario, terminate, wait_for
from rosbags.highlevel import AnyReader

from formation_core.scenario import load_scenario
from formation_log.definitions import full_definition, msg_text, prefixes
from formation_log.reader import read_odometry, read_states, summarize
from formation_tools.foxglove import layout as layout_of


@pytest.fixture(scope='module')
def flown(tmp_path_factory):
    root = tmp_path_factory.mktemp('logged')
    scenario = short_scenario(root, 5.0)
    run = fly(scenario, root / 'run')
    assert run.returncode == 0, run.stdout + run.stderr
    return root / 'run'


@pytest.mark.flight
def test_rosbags_reads_every_message_of_a_real_run(flown):
    expected = {'/uav1/odom', '/uav2/cmd', '/formation/states', '/uav1/centroid_input',
                '/formation/reference', '/formation/markers', '/formation/health',
                '/formation/events', '/clock'}
    with AnyReader([flown / 'run.mcap']) as reader:
        total = reader.message_count
        topics = {c.topic for c in reader.connections}
        decoded = sum(1 for conn, _, raw in reader.messages()
                      if reader.deserialize(raw, conn.msgtype) is not None)
    assert expected <= topics
    assert decoded == total > 500 * 9


@pytest.mark.flight
def test_every_tick_of_every_stream_was_recorded(flown):
    info = summarize(flown / 'run.mcap')
    for agent in ('uav1', 'uav2', 'uav3'):
        for stream in ('odom', 'cmd'):
            assert info.topics[f'/{agent}/{stream}'][1] == 501, (agent, stream)
    assert info.topics['/formation/states'][1] == 501
    assert info.topics['/uav1/centroid_input'][1] == 501
    assert info.topics['/clock'][1] == 51      # lockstep: every 10th tick


@pytest.mark.flight
def test_rosbag2_layout_schemas_channels_and_metadata(flown):
    with open(flown / 'run.mcap', 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        assert all(ci.compression == 'zstd' for ci in summary.chunk_indexes)
        assert len(summary.chunk_indexes) > 1
    for schema in summary.schemas.values():
        assert schema.encoding == 'ros2msg'
        assert schema.data.decode() == full_definition(schema.name)
        root_text = schema.data.decode().split('=' * 80)[0]
        assert root_text.rstrip('\n') == msg_text(schema.name).rstrip('\n')
    odom = next(s for s in summary.schemas.values() if s.name == 'nav_msgs/msg/Odometry')
    deps = [line[5:] for line in odom.data.decode().splitlines() if line.startswith('MSG: ')]
    assert deps == ['std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/PoseWithCovariance',
                    'geometry_msgs/Pose', 'geometry_msgs/Point', 'geometry_msgs/Quaternion',
                    'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist', 'geometry_msgs/Vector3']
    installed = next(p for p in prefixes() if (p / 'share' / 'nav_msgs' / 'msg' / 'Odometry.msg').is_file())
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert isinstance(qos, list) and {'reliability', 'durability', 'depth'} <= set(qos[0])
    odom_channel = next(c for c in summary.channels.values() if c.topic == '/uav1/odom')
    hash_file = json.loads((installed / 'share' / 'nav_msgs' / 'msg' / 'Odometry.json').read_text())
    assert odom_channel.metadata['topic_type_hash'] == hash_file['type_hashes'][0]['hash_string']
    bag = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert bag['version'] == 8 and bag['storage_identifier'] == 'mcap'
    counted = {t['topic_metadata']['name']: t['message_count'] for t in bag['topics_with_message_count']}
    assert counted['/uav1/odom'] == 501 and bag['message_count'] == sum(counted.values())
    run = metadata['formation']
    assert yaml.safe_load(run['scenario_yaml'])['agents'] == ['uav1', 'uav2', 'uav3']
    assert json.loads(run['edges'])[0] == ['uav1', 'uav2', 1.0]
    assert run['seed'] == '1' and run['software_version']
    assert (flown / 'metadata.yaml').is_file()


def _recorder(tmp_path: Path, domain: int) -> subprocess.Popen:
    return subprocess.Popen(['ros2', 'run', 'formation_log', 'recorder', '--ros-args', '-p',
                             f'output:={tmp_path / "rec.mcap"}', '-p', 'chunk_size:=4096',
                             '-p', 'discovery_period:=0.1'],
                            env=ros_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _talker(domain: int) -> subprocess.Popen:
    code = ('import rclpy, time\n'
            'from rclpy.executors import ExternalShutdownException\n'
            'from std_msgs.msg import String\n'
            'rclpy.init(); n = rclpy.create_node("talker"); p = n.create_publisher(String, "chatter", 10)\n'
            'i = 0\n'
            'try:\n'
            '    while True:\n'
            '        p.publish(String(data=f"hello {i}" * 20)); i += 1; time.sleep(0.002)\n'
            'except (KeyboardInterrupt, ExternalShutdownException):\n'
            '    pass\n')
    return subprocess.Popen(['python', '-c', code], env=ros_env(domain), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.mark.flight
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_recorder_leaves_a_readable_file_on_every_exit(tmp_path, sig):
    domain = fresh_domain()
    talker, recorder = _talker(domain), _recorder(tmp_path, domain)
    try:
        wait_for(lambda: (tmp_path / 'rec.mcap').is_file() and (tmp_path / 'rec.mcap').stat().st_size > 40_000,
                 60, 'the recorder to write data')
        os.kill(recorder.pid, sig)
        recorder.wait(timeout=20)
    finally:
        terminate(talker)
        terminate(recorder)
    path = tmp_path / 'rec.mcap'
    if sig != signal.SIGKILL:
        with AnyReader([path]) as reader:
            assert reader.message_count > 50
            assert all(reader.deserialize(raw, c.msgtype).data.startswith('hello')
                       for c, _, raw in reader.messages() if c.topic == '/chatter')
        return
    # a SIGKILLed recorder leaves an unfinished file: standard readers refuse it, recover gets it back
    out = subprocess.run(['formation', 'analyze', str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and 'formation recover' in out.stderr and 'Traceback' not in out.stderr
    rec = subprocess.run(['formation', 'recover', str(path)], capture_output=True, text=True, timeout=60)
    assert rec.returncode == 0, rec.stderr
    assert 'lost the last' in rec.stdout
    assert (tmp_path / 'rec.mcap.unfinished').is_file()  # the original, kept beside it
    with AnyReader([path]) as reader:
        recovered = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()
                     if c.topic == '/chatter']
    assert len(recovered) > 50
    lost = int(rec.stdout.split('lost the last ')[1].split()[0])
    assert lost < 4096 * 4  # at most about one (small) chunk


@pytest.mark.flight
def test_recover_refuses_what_it_cannot_recover_and_writes_nothing(tmp_path, flown):
    text = tmp_path / 'notes.mcap'
    text.write_text('not a log at all\n')
    out = subprocess.run(['formation', 'recover', str(text)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and 'not an MCAP file' in out.stderr and 'Traceback' not in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['notes.mcap']
    # a finalized log, named by its run directory: complete, nothing written beside it
    before = sorted(p.name for p in flown.iterdir())
    out = subprocess.run(['formation', 'recover', str(flown)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and 'is complete' in out.stdout and 'nothing to recover' in out.stdout
    assert sorted(p.name for p in flown.iterdir()) == before
    # only the file's head survived: nothing complete in it
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes((flown / 'run.mcap').read_bytes()[:200])
    out = subprocess.run(['formation', 'recover', str(cut)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and 'nothing written' in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['cut.mcap', 'notes.mcap']


ROSBAG2_FILES = ('cdr_test_0.mcap', 'only_topics.mcap', 'talker.mcap')


def test_the_rosbag2_files_are_in_the_checkout():
    assert sorted(p.name for p in FIXTURES.glob('*.mcap')) == list(ROSBAG2_FILES)


@pytest.mark.flight
@pytest.mark.parametrize('fixture', ROSBAG2_FILES)
def test_analysis_of_foreign_rosbag2_files_fails_cleanly(fixture):
    out = subprocess.run(['formation', 'analyze', str(FIXTURES / fixture), '--out', '/tmp/unused'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert 'nothing formation-related' in out.stderr and 'found:' in out.stderr
    assert 'Traceback' not in out.stderr


@pytest.mark.flight
def test_odometry_reader_matches_rosbags_on_a_real_rosbag2_style_log(flown):
    ours = read_odometry(flown / 'run.mcap')['/uav2/odom']
    with AnyReader([flown / 'run.mcap']) as reader:
        conns = [c for c in reader.connections if c.topic == '/uav2/odom']
        theirs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    assert len(theirs) == len(ours.stamps)
    xs = np.array([m.pose.pose.position.x for m in theirs])
    ws = np.array([m.twist.twist.angular.z for m in theirs])
    assert np.array_equal(xs, ours.positions[:, 0]) and np.array_equal(ws, ours.angular_velocity[:, 2])
    assert processes_mentioning(str(flown)) == []


JAZZY_TFMESSAGE_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
"""tf2_msgs/msg/TFMessage's type hash as ROS 2 Jazzy's own tf2_msgs generates it"""


@pytest.mark.flight
def test_tf_of_every_vehicle_is_recorded_with_jazzys_type_and_reads_back_independently(flown):
    """The simulator's /tf (world -> <agent>/base_link, every 10th tick), decoded by rosbags
    from the file's own schema, holds every vehicle where /formation/states has it."""
    states = read_states(flown / 'run.mcap')
    assert states is not None
    by_stamp = {int(ns): states.states[k] for k, ns in enumerate(states.stamps)}
    with AnyReader([flown / 'run.mcap']) as reader:
        conns = [c for c in reader.connections if c.topic == '/tf']
        assert [c.msgtype for c in conns] == ['tf2_msgs/msg/TFMessage']
        messages = [reader.deserialize(raw, conns[0].msgtype) for _, _, raw in reader.messages(conns)]
    assert len(messages) == 51
    for msg in messages:
        assert [t.child_frame_id for t in msg.transforms] == ['uav1/base_link', 'uav2/base_link',
                                                               'uav3/base_link']
        for i, t in enumerate(msg.transforms):
            ns = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            assert t.header.frame_id == 'world'
            x, y, z = by_stamp[ns][i, :3]
            assert (t.transform.translation.x, t.transform.translation.y,
                    t.transform.translation.z) == (x, y, z)
            q = t.transform.rotation
            assert (q.x, q.y, q.z, q.w) == tuple(by_stamp[ns][i, 6:10])
    with open(flown / 'run.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    tf = next(c for c in summary.channels.values() if c.topic == '/tf')
    assert tf.metadata['topic_type_hash'] == JAZZY_TFMESSAGE_HASH
    built = json.loads(next(Path(p) for p in os.environ['AMENT_PREFIX_PATH'].split(':')
                            if (Path(p) / 'share/tf2_msgs/msg/TFMessage.json').is_file())
                       .joinpath('share/tf2_msgs/msg/TFMessage.json').read_text())
    assert built['type_hashes'][0]['hash_string'] == JAZZY_TFMESSAGE_HASH


@pytest.mark.flight
def test_every_run_carries_a_foxglove_layout_naming_its_vehicles(tmp_path, flown):
    data = shipped('paper_cyclic')
    data['agents'] = [f'uav{i}' for i in range(1, 6)]
    data['graph']['edges'] = [[f'uav{i}', f'uav{i % 5 + 1}'] for i in range(1, 6)]
    data['formation'] = {'offsets': {f'uav{i}': [float(i), 0.0] for i in range(1, 6)}}
    data['initial'] = {f'uav{i}': {'position': [float(i), 1.0, 0.0]} for i in range(1, 6)}
    data['leader'] = 'uav1'
    data['timing']['duration'] = 0.5
    path = tmp_path / 'pentagon.yaml'
    path.write_text(yaml.safe_dump(data))
    out = subprocess.run(['formation', 'simulate', str(path), '--out', str(tmp_path / 'sim'), '--no-analysis'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for run_dir, agents in ((tmp_path / 'sim', data['agents']), (flown, ['uav1', 'uav2', 'uav3'])):
        layout = json.loads((run_dir / 'foxglove_layout.json').read_text())
        panels = layout['configById']
        assert panels['3D!formation']['followTf'] == 'world'
        for plot in ('Plot!x', 'Plot!y', 'Plot!thrust'):
            assert [p['label'] for p in panels[plot]['paths']] == agents
        assert panels['Plot!x']['paths'][-1]['value'] == f'/{agents[-1]}/odom.pose.pose.position.x'
    # the shipped layout is the paper scenario's, as the generator writes it
    paper = load_scenario(CONFIG / 'paper_cyclic.yaml')
    assert json.loads((CONFIG / 'foxglove' / 'formation.json').read_text()) == layout_of(paper)
    # the in-process run logs /tf like the flight
    assert summarize(tmp_path / 'sim' / 'run.mcap').topics['/tf'] == ('tf2_msgs/msg/TFMessage', 6)


@pytest.mark.flight
def test_recover_and_analyze_report_their_progress(tmp_path, flown):
    """What their progress bars show (on a terminal): recover the bytes read, up to what
    it recovered; analyze its four steps."""
    from formation_log.recover import recover
    from formation_tools.analysis import ANALYSIS_STEPS, analyze
    data = (flown / 'run.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 3 // 4])
    seen: list[tuple[int, int]] = []
    result = recover(cut, progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (result.bytes_read, len(data) * 3 // 4)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    steps: list[int] = []
    analyze(flown / 'run.mcap', tmp_path / 'an', figures=False, progress=lambda done, _t: steps.append(done))
    assert steps == list(range(1, ANALYSIS_STEPS + 1))


@pytest.mark.flight
@pytest.mark.parametrize('chunk_size', [4096, 1 << 20])
def test_the_one_pass_reader_equals_rosbags_on_every_topic(tmp_path, chunk_size):
    """formation_log.reader (one walk over the chunks, arrays filled in place) against
    rosbags on a six-vehicle simulated run logged in ~4 KB chunks (hundreds, each holding
    at most a message per topic) and in 1 MB chunks (many messages per topic each): every
    fixed-layout topic's stamps and values, the ground truth, the decoded events; and the
    compiled record walk equals the Python one on every chunk."""
    from formation_log import reader as R
    from formation_log.scan import message_offsets
    from formation_ros import layouts
    data = shipped('figure8_ring6')
    data['timing']['duration'] = 2.0
    data['logging'] = {'compression': 'zstd', 'chunk_size': chunk_size}
    path = tmp_path / 'ring6.yaml'
    path.write_text(yaml.safe_dump(data))
    out = subprocess.run(['formation', 'simulate', str(path), '--out', str(tmp_path / 'sim'), '--no-analysis'],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    log = tmp_path / 'sim' / 'run.mcap'
    ours = R.read_log(log, series_types=R.LAYOUTS, states=True, raw_topics=['/formation/events'])
    with AnyReader([log]) as reader:
        theirs: dict[str, list] = {}
        for conn, _, raw in reader.messages():
            theirs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))

    def stamp(m):
        return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    assert len(ours.series) >= 13  # 6 odometry, 6 commands, the reference
    for topic, series in ours.series.items():
        msgs = theirs[topic]
        assert np.array_equal(series.stamps, [stamp(m) for m in msgs]), topic
        if series.type_name == R.ODOMETRY_TYPE:
            expected = [(m.pose.pose.position.x, m.pose.pose.orientation.w, m.twist.twist.angular.z) for m in msgs]
            got = series.values[:, [layouts.ODOMETRY_POSITION.start, layouts.ODOMETRY_ORIENTATION.start + 3,
                                    layouts.ODOMETRY_ANGULAR.start + 2]]
        elif series.type_name == R.WRENCH_TYPE:
            expected = [(m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.z) for m in msgs]
            got = series.values[:, [2, 3, 5]]
        elif series.type_name == R.POSE_TYPE:
            expected = [(m.pose.position.x, m.pose.position.y, m.pose.position.z) for m in msgs]
            got = series.values[:, 0:3]
        elif series.type_name == 'formation_interfaces/msg/CentroidInput':
            expected = [(m.u_x, m.u_y, m.w_reference_rate_y) for m in msgs]
            got = series.values[:, [0, 1, 7]]
        else:
            assert series.type_name == 'formation_interfaces/msg/ConsensusState', topic
            expected = [(m.w_x, m.rate_change_y, m.y) for m in msgs]
            got = series.values[:, [0, 5, 9]]
        assert np.array_equal(got, np.array(expected)), topic
    truth = theirs['/formation/states']
    assert ours.states.agents == tuple(truth[0].agents)
    assert np.array_equal(ours.states.stamps, [stamp(m) for m in truth])
    assert np.array_equal(ours.states.states[:, :, 0:3], np.array([np.reshape(m.position, (-1, 3)) for m in truth]))
    assert np.array_equal(ours.states.status, np.array([m.status for m in truth]))
    events = R.decode(ours, ['/formation/events'])['/formation/events']
    assert [m.kind for _, m in events] == [m.kind for m in theirs['/formation/events']]
    with open(log, 'rb') as stream:
        index = R._read_index(log, stream)
        assert len(index.chunks) > 300 if chunk_size == 4096 else len(index.chunks) < 5
        every = np.zeros(max(index.channels) + 1, dtype=np.int64)
        for records in R._chunks(stream, index):
            buffer = np.frombuffer(records, dtype=np.uint8)
            assert np.array_equal(message_offsets(buffer, every, compiled=True),
                                  message_offsets(buffer, every, compiled=False))
