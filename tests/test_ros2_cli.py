"""The ros2 subset against the shapes of real ros2cli and rosbag2 output: offline verbs on
installed interfaces and real rosbag2 files, live verbs on a real flight."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from conftest import FIXTURES
from mcap.reader import make_reader
from ros_helpers import (
    flying,
    forgetful_server,
    fresh_domain,
    ros_env,
    served,
    short_scenario,
    terminate,
    wait_for,
)

from formation_tools.ros2.verbs.bag import seconds_text
from formation_tools.transport.fastdds_shm import _unlocked


def ros2(*args: str, env: dict | None = None, limit: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(['ros2', *args], env=env, capture_output=True, text=True, timeout=limit)


# -- offline ---------------------------------------------------------------------------------
POSE_STAMPED = """\
# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
\tbuiltin_interfaces/Time stamp
\t\tint32 sec
\t\tuint32 nanosec
\tstring frame_id
Pose pose
\tPoint position
\t\tfloat64 x
\t\tfloat64 y
\t\tfloat64 z
\tQuaternion orientation
\t\tfloat64 x 0
\t\tfloat64 y 0
\t\tfloat64 z 0
\t\tfloat64 w 1
"""


@pytest.mark.flight
def test_interface_show_expands_nested_types_as_ros2interface():
    out = ros2('interface', 'show', 'geometry_msgs/msg/PoseStamped')
    assert out.returncode == 0 and out.stdout == POSE_STAMPED, out.stdout + out.stderr
    bare = ros2('interface', 'show', 'geometry_msgs/msg/PoseStamped', '--no-comments').stdout
    assert bare == '\n'.join(POSE_STAMPED.splitlines()[2:]) + '\n'
    everything = ros2('interface', 'show', 'geometry_msgs/msg/PoseStamped', '--all-comments').stdout
    assert '\t# Two-integer timestamp that is expressed as seconds and nanoseconds.' in everything
    srv = ros2('interface', 'show', 'std_srvs/srv/SetBool', '--no-comments').stdout
    assert srv == 'bool data\n---\nbool success\nstring message\n'
    missing = ros2('interface', 'show', 'std_msgs/msg/Nope')
    assert missing.returncode == 1 and 'Traceback' not in missing.stderr and 'Nope' in missing.stderr


def _rosbag2_metadata(path) -> dict:
    """The last rosbag2 metadata record (rosbag2 writes one more at each split and close)."""
    with open(path, 'rb') as stream:
        found = [yaml.safe_load(record.metadata['serialized_metadata'])
                 for record in make_reader(stream).iter_metadata() if record.name == 'rosbag2']
    assert found, f'{path} has no rosbag2 metadata'
    return found[-1]


@pytest.mark.flight
def test_bag_info_of_a_real_rosbag2_file_agrees_with_rosbag2s_own_metadata():
    path = FIXTURES / 'only_topics.mcap'
    truth = _rosbag2_metadata(path)  # written by real rosbag2 when it closed the file
    out = ros2('bag', 'info', str(path))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split('\n')
    assert lines[0] == ''
    labels = [line[:19] for line in lines[1:10]]
    assert labels == [f'{x:<19}' for x in ('Files:', 'Bag size:', 'Storage id:', 'ROS Distro:',
                                            'Duration:', 'Start:', 'End:', 'Messages:',
                                            'Topic information:')]
    fields = {line[:19].strip().rstrip(':'): line[19:] for line in lines[1:10]}
    assert fields['Files'] == 'only_topics.mcap' and fields['Storage id'] == 'mcap'
    assert fields['ROS Distro'] == truth['ros_distro']
    assert fields['Messages'] == str(truth['message_count'])
    assert fields['Duration'] == seconds_text(truth['duration']['nanoseconds']) + 's'
    start = truth['starting_time']['nanoseconds_since_epoch']
    assert fields['Start'].endswith(f'({seconds_text(start)})')
    assert re.fullmatch(r'[A-Z][a-z]{2} [ \d]\d \d{4} \d\d:\d\d:\d\d\.\d{9} \(\d+\.\d{9}\)', fields['Start'])
    counts = {t['topic_metadata']['name']: t['message_count'] for t in truth['topics_with_message_count']}
    topic_lines = [lines[9][19:]] + [line[19:] for line in lines[10:] if line.startswith(' ' * 19)]
    shown = {}
    for line in topic_lines:
        match = re.fullmatch(r'Topic: (\S+) \| Type: (\S+) \| Count: (\d+) \| Serialization Format: cdr',
                             line)
        assert match, line
        shown[match.group(1)] = int(match.group(3))
    assert shown == counts
    assert 'Service:           0' in lines


@pytest.mark.flight
def test_bag_info_takes_a_run_directory_and_refuses_a_non_log(tmp_path):
    run = tmp_path / 'run'
    run.mkdir()
    (run / 'run.mcap').write_bytes((FIXTURES / 'talker.mcap').read_bytes())
    by_dir, by_file = ros2('bag', 'info', str(run)), ros2('bag', 'info', str(run / 'run.mcap'))
    assert by_dir.returncode == 0 and by_dir.stdout == by_file.stdout
    (tmp_path / 'notes.mcap').write_text('nothing\n')
    bad = ros2('bag', 'info', str(tmp_path / 'notes.mcap'))
    assert bad.returncode == 1 and 'not a readable MCAP file' in bad.stderr and 'Traceback' not in bad.stderr


# -- live ------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def live(tmp_path_factory):
    """A free-running flight (real time), long enough for every live test; the ros2 env."""
    tmp = tmp_path_factory.mktemp('ros2cli')
    run_dir = tmp / 'fly'
    with flying(short_scenario(tmp, 600.0), run_dir, '--realtime', '--no-analysis') as flight:
        yield {**flight.env, 'FORMATION_TEST_RUN_DIR': str(run_dir)}


NODES = ['/leader', '/recorder', '/sim', '/uav1/agent', '/uav2/agent', '/uav3/agent']


@pytest.mark.flight
def test_node_list_and_info_are_shaped_like_ros2node(live):
    listed = ros2('node', 'list', env=live)
    assert listed.returncode == 0 and listed.stdout.splitlines() == NODES, listed.stdout + listed.stderr
    assert ros2('node', 'list', '-c', env=live).stdout == f'{len(NODES)}\n'
    assert ros2('daemon', 'status', env=live).stdout == 'The daemon is running\n'
    hidden = ros2('node', 'list', '-a', env=live).stdout.splitlines()
    assert any(n.startswith('/_ros2cli_daemon_') for n in hidden)
    info = ros2('node', 'info', '/uav2/agent', env=live)
    assert info.returncode == 0, info.stderr
    lines = info.stdout.split('\n')
    assert lines[0] == '/uav2/agent'
    sections = [line for line in lines if line.startswith('  ') and not line.startswith('    ')]
    assert sections == ['  Subscribers:', '  Publishers:', '  Service Servers:', '  Service Clients:',
                        '  Action Servers:', '  Action Clients:']
    subscribers = lines[lines.index('  Subscribers:') + 1:lines.index('  Publishers:')]
    # paper_cyclic: uav2 hears uav1 only
    assert '    /uav1/consensus: formation_interfaces/msg/ConsensusState' in subscribers
    assert not any('/uav3/consensus' in line for line in subscribers)
    assert all(re.fullmatch(r'    /\S+: \S+/\S+/\S+', line) for line in subscribers)
    missing = ros2('node', 'info', '/nobody', env=live)
    assert missing.returncode == 1 and missing.stderr == "Unable to find node '/nobody'\n"


ENDPOINT_LINES = ['Node name:', 'Node namespace:', 'Topic type:', 'Topic type hash:', 'Endpoint type:',
                  'GID:', 'QoS profile:', '  Reliability:', '  History (Depth):', '  Durability:',
                  '  Lifespan:', '  Deadline:', '  Liveliness:', '  Liveliness lease duration:']


@pytest.mark.flight
def test_topic_info_verbose_is_shaped_like_ros2topic_and_shows_every_depth(live):
    out = ros2('topic', 'info', '/uav2/consensus', '-v', env=live)
    assert out.returncode == 0, out.stderr
    blocks = out.stdout.split('\n\n')
    assert blocks[0] == 'Type: formation_interfaces/msg/ConsensusState'
    assert blocks[1] == 'Publisher count: 1'
    publisher = blocks[2].split('\n')
    assert [line.split(' ')[0] if not line.startswith('  ') else line.split(':')[0] + ':'
            for line in publisher] == [x.split(' ')[0] if not x.startswith('  ') else x
                                       for x in ENDPOINT_LINES]
    assert 'Node name: agent' in publisher and 'Node namespace: /uav2' in publisher
    assert '  History (Depth): KEEP_LAST (1000)' in publisher
    assert blocks[3] == 'Subscription count: 3'  # uav3's agent, the leader, the recorder
    subscribers = blocks[4:7]
    names = sorted(next(line for line in b.split('\n') if line.startswith('Node name:')) for b in subscribers)
    assert names == ['Node name: agent', 'Node name: leader', 'Node name: recorder']
    depths = sorted(next(line for line in b.split('\n') if 'History' in line) for b in subscribers)
    assert depths == ['  History (Depth): KEEP_ALL', '  History (Depth): KEEP_LAST (10)',
                      '  History (Depth): KEEP_LAST (10)']
    assert blocks[7:] == ['']
    short = ros2('topic', 'info', '/uav2/consensus', env=live).stdout
    assert short == 'Type: formation_interfaces/msg/ConsensusState\nPublisher count: 1\nSubscription count: 3\n'


@pytest.mark.flight
def test_param_verbs_are_shaped_like_ros2param(live):
    every = ros2('param', 'list', env=live)
    assert every.returncode == 0, every.stderr
    headers = [line for line in every.stdout.splitlines() if not line.startswith('  ')]
    # ros2param sorts nodes by name, then namespace
    assert headers == ['/uav1/agent:', '/uav2/agent:', '/uav3/agent:', '/leader:', '/recorder:', '/sim:']
    one = ros2('param', 'list', '/uav2/agent', env=live).stdout.splitlines()
    assert '  neighbours' in one and all(line.startswith('  ') for line in one)
    assert '  qos_overrides./uav2/cmd.publisher.depth' in one
    got = ros2('param', 'get', '/uav2/agent', 'neighbours', env=live).stdout
    assert got == "String values are: ['uav1']\n"
    assert ros2('param', 'get', '/uav2/agent', 'neighbours', '--hide-type', env=live).stdout == "['uav1']\n"
    dump = ros2('param', 'dump', '/uav2/agent', env=live)
    tree = yaml.safe_load(dump.stdout)['/uav2/agent']['ros__parameters']
    assert tree['neighbours'] == ['uav1'] and isinstance(tree['gains'], dict) and 'lambda' in tree['gains']
    assert tree['qos_overrides']['/uav2/cmd']['publisher'] == {'depth': 1000, 'history': 'keep_last',
                                                               'reliability': 'reliable'}
    assert ros2('param', 'get', '/nobody', 'x', env=live).stderr == 'Node not found\n'


@pytest.mark.flight
def test_service_verbs_are_shaped_like_ros2service(live):
    listed = ros2('service', 'list', '-t', env=live).stdout.splitlines()
    assert listed == sorted(listed)
    assert '/leader/set_reference [formation_interfaces/srv/SetReference]' in listed
    assert all(re.fullmatch(r'/\S+ \[\S+/srv/\S+\]', line) for line in listed)
    assert ros2('service', 'list', '-c', env=live).stdout == f'{len(listed)}\n'
    call = ros2('service', 'call', '/uav1/agent/get_parameters', 'rcl_interfaces/srv/GetParameters',
                '{names: [agent]}', env=live)
    assert call.returncode == 0, call.stderr
    request, response = call.stdout.split('\n\n')[:2]
    assert request == "requester: making request: rcl_interfaces.srv.GetParameters_Request(names=['agent'])"
    assert response.startswith('response:\nrcl_interfaces.srv.GetParameters_Response(values=[')
    assert "string_value='uav1'" in response


@pytest.mark.flight
def test_topic_pub_reaches_topic_echo(live):
    """echo subscribes first (its type given); pub waits for two subscriptions, echo's and
    the recorder's (which subscribes once the publisher exists), so neither misses it."""
    echo = subprocess.Popen(['ros2', 'topic', 'echo', '/scratch', 'std_msgs/msg/String', '--once'], env=live,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for _ in range(100):  # bounded: until the graph shows echo's subscription
            if 'Subscription count: 1' in ros2('topic', 'info', '/scratch', env=live).stdout:
                break
        pub = ros2('topic', 'pub', '/scratch', 'std_msgs/msg/String', '{data: hello}', '--times', '1',
                   '-w', '2', env=live)
        out, err = echo.communicate(timeout=60)
    finally:
        terminate(echo)
    assert pub.returncode == 0, pub.stderr
    printed = pub.stdout.removeprefix('Waiting for at least 2 matching subscription(s)...\n')
    assert printed == "publisher: beginning loop\npublishing #1: std_msgs.msg.String(data='hello')\n\n"
    assert echo.returncode == 0 and out == 'data: hello\n---\n', out + err


def test_topic_pub_offers_the_liveliness_it_is_given():
    from formation_ros import qos
    from formation_tools.ros2.cli import build_parser
    from formation_tools.ros2.verbs.topic import _publisher_qos
    base = ['topic', 'pub', '/uav1/consensus', 'formation_interfaces/msg/ConsensusState']
    plain = _publisher_qos(build_parser().parse_args(base))
    assert plain.liveliness_lease_duration != qos.STREAM.liveliness_lease_duration
    given = _publisher_qos(build_parser().parse_args(
        base + ['--qos-durability', 'transient_local', '--qos-liveliness', 'automatic',
                '--qos-liveliness-lease-duration-seconds', '0.5']))
    assert (given.liveliness, given.liveliness_lease_duration, given.durability, given.reliability) == (
        qos.STREAM.liveliness, qos.STREAM.liveliness_lease_duration, qos.STREAM.durability,
        qos.STREAM.reliability)


@pytest.mark.flight
def test_topic_pub_matches_the_agents_stream_subscriptions_only_with_their_lease(live):
    """/uav1/consensus has three readers: uav2's agent and the leader node (which request a
    0.5 s AUTOMATIC lease) and the recorder. A sample of tick 0 is a replay to them: ignored."""
    command = ['topic', 'pub', '/uav1/consensus', 'formation_interfaces/msg/ConsensusState',
               '{flying: true}', '--times', '1', '-w', '3', '--qos-durability', 'transient_local']
    short = ros2(*command, '--max-wait-time-secs', '5', env=live)
    assert short.returncode != 0 and 'Expected 3 subcribers but only got 1' in short.stderr, short.stderr
    matched = ros2(*command, '--qos-liveliness', 'automatic',
                   '--qos-liveliness-lease-duration-seconds', '0.5', env=live)
    assert matched.returncode == 0, matched.stderr


def _shm_ports(domain: int) -> set[tuple[str, int]]:
    """(name, inode) of the Fast DDS shared-memory ports of ``domain`` in /dev/shm (RTPS
    port numbers 7400 + 250 domain ... + 249): a port made anew, or remade over a dead
    process's, shows as a new pair."""
    first = 7400 + 250 * domain
    return {(entry.name, entry.inode()) for entry in os.scandir('/dev/shm')
            if (m := re.fullmatch(r'fastrtps_port(\d+)', entry.name)) and first <= int(m[1]) < first + 250}


@pytest.mark.flight
def test_a_cli_call_takes_the_flights_data_over_udp_and_leaves_no_shared_memory_port(live):
    """Every CLI process ends without DDS teardown and the next one takes its participant id;
    a shared-memory port it left could swallow a flight node's data to every later call
    (formation_tools/transport/fastdds.py). So a call has none, and still hears the flight."""
    domain = int(live['ROS_DOMAIN_ID'])
    before = _shm_ports(domain)
    assert before, 'the flight\'s own nodes use shared memory'
    echo = ros2('topic', 'echo', '/uav1/odom', '--once', env=live)
    assert echo.returncode == 0 and 'child_frame_id: uav1/base_link' in echo.stdout, echo.stderr
    # a port the call made or remade is left without a listener once the call has ended;
    # a new pair whose lock a live process holds is a flight node's own port, remade by its
    # process (seen once in CI, participant id 5 of the flight's 7, on a loaded host)
    left = {(name, inode) for name, inode in _shm_ports(domain) - before
            if _unlocked(Path('/dev/shm') / f'{name}_el')}
    assert left == set()


@pytest.mark.parametrize('verb', [['topic', 'echo', '/uav1/odom'], ['topic', 'hz', '/uav1/odom'],
                                  ['topic', 'pub', '/scratch', 'std_msgs/msg/String', '{data: x}']])
@pytest.mark.flight
def test_ctrl_c_ends_a_verb_quietly_with_status_2(live, verb):
    proc = subprocess.Popen(['ros2', *verb], env=live, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        # interrupt once the verb is doing its work: its first output line
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first, proc.stderr.read() if proc.stderr else ''
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        terminate(proc)
    assert proc.returncode == 2 and err == '', err


@pytest.mark.flight
def test_daemon_verbs_say_what_ros2cli_says(tmp_path):
    env = ros_env(fresh_domain())
    env['FORMATION_ROS2_DAEMON_DIR'] = str(tmp_path)
    assert ros2('daemon', 'status', env=env).stdout == 'The daemon is not running\n'
    assert ros2('daemon', 'start', env=env).stdout == 'The daemon has been started\n'
    assert ros2('daemon', 'start', env=env).stdout == 'The daemon is already running\n'
    assert ros2('node', 'list', env=env).stdout == ''  # an empty domain
    assert ros2('daemon', 'stop', env=env).stdout == 'The daemon has been stopped\n'
    deadline = time.monotonic() + 30
    while list(tmp_path.glob('*/daemon-*.sock')) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert ros2('daemon', 'status', env=env).stdout == 'The daemon is not running\n'
    assert ros2('daemon', 'stop', env=env).stdout == 'The daemon is not running\n'


@pytest.mark.flight
def test_a_lost_parameter_response_is_asked_again_and_a_service_call_is_sent_once(tmp_path):
    """Parameter requests and the leader's change requests are sent again when their answer
    is lost (RESENT_TYPES); any other service call once, as in ros2cli."""
    env = ros_env(fresh_domain())
    env['FORMATION_ROS2_DAEMON_DIR'] = str(tmp_path)
    server = forgetful_server(env)
    try:
        wait_for(lambda: '/forgetful' in ros2('node', 'list', env=env).stdout, 60, 'the server node')
        got = ros2('param', 'get', '/forgetful', 'anything', env=env)
        assert got.returncode == 0 and got.stdout == 'Double value is: 1.5\n', got.stderr
        called = ros2('service', 'call', '/forgetful/trigger', 'std_srvs/srv/Trigger', env=env)
        assert called.returncode == 1 and 'did not answer within' in called.stderr, called.stdout
        tuned = ros2('service', 'call', '/forgetful/set_gains', 'formation_interfaces/srv/SetGains',
                     '{gains: "{yaw_damping: 2.0}", start: 0.0}', env=env)
        assert tuned.returncode == 0 and "accepted=True, reason='', start=5.0" in tuned.stdout, tuned.stderr
    finally:
        ros2('daemon', 'stop', env=env)
        requests = served(server)
    assert requests == ['get_parameters 1', 'get_parameters 2', 'trigger 1', 'set_gains 1', 'set_gains 2']


@pytest.mark.flight
def test_the_leader_answers_a_change_request_sent_again_as_the_first_and_changes_nothing(live):
    """What a re-sent request (its first answer lost) meets: the same request twice, start 0
    (as soon as the agents can hear of it, computed at its arrival)."""
    request = '{gains: "{altitude: {a2: 0.12}}", start: 0.0}'
    replies = [ros2('service', 'call', '/leader/set_gains', 'formation_interfaces/srv/SetGains', request,
                    env=live) for _ in range(2)]
    assert all(r.returncode == 0 and 'accepted=True' in r.stdout for r in replies), replies
    first, again = (r.stdout.split('response:')[1] for r in replies)
    assert first == again  # the start the leader chose for the first, not a later one
    leader_log = Path(live['FORMATION_TEST_RUN_DIR']) / 'logs' / 'leader.log'
    wait_for(lambda: 'gains.altitude_a2 = 0.12 from' in leader_log.read_text(), 30, 'the gains_changed event')
    assert leader_log.read_text().count('gains.altitude_a2 = 0.12 from') == 1


@pytest.mark.flight
def test_an_agents_own_gains_are_tunable_in_flight_and_lambda_is_not(live):
    for value in ('2.5', '2.5', '3.0'):  # the same value again is no change (RESENT_TYPES)
        tuned = ros2('param', 'set', '/uav2/agent', 'gains.yaw_damping', value, env=live)
        assert tuned.returncode == 0 and tuned.stdout == 'Set parameter successful\n', tuned.stderr
    assert ros2('param', 'get', '/uav2/agent', 'gains.yaw_damping', env=live).stdout == \
        'Double value is: 3.0\n'
    agent_log = Path(live['FORMATION_TEST_RUN_DIR']) / 'logs' / 'uav2.log'
    wait_for(lambda: 'gains.yaw_damping = 3 from tick' in agent_log.read_text(), 30, 'the 3.0 change')
    assert agent_log.read_text().count('gains.yaw_damping = 2.5 from tick') == 1
    bad = ros2('param', 'set', '/uav2/agent', 'gains.yaw_damping', '-1.0', env=live)
    assert bad.returncode == 1 and bad.stderr.startswith('Setting parameter failed')
    shared = ros2('param', 'set', '/uav2/agent', 'gains.lambda', '2.0', env=live)
    assert shared.returncode == 1 and 'read-only' in shared.stderr, shared.stderr
    assert ros2('param', 'get', '/uav2/agent', 'gains.lambda', env=live).stdout == 'Double value is: 1.0\n'


@pytest.mark.flight
def test_the_leaders_centroid_term_is_tunable_in_a_free_running_flight(live):
    tuned = ros2('param', 'set', '/leader', 'gains.centroid_k', '0.8', env=live)
    assert tuned.returncode == 0 and tuned.stdout == 'Set parameter successful\n', tuned.stderr
    assert ros2('param', 'get', '/leader', 'gains.centroid_k', env=live).stdout == 'Double value is: 0.8\n'
    leader_log = Path(live['FORMATION_TEST_RUN_DIR']) / 'logs' / 'leader.log'
    wait_for(lambda: 'gains_changed: gains.centroid_k = 0.8 from tick' in leader_log.read_text(), 30,
             'the gains_changed event')
    bad = ros2('param', 'set', '/leader', 'gains.centroid_saturation', '-1.0', env=live)
    assert bad.returncode == 1 and bad.stderr.startswith('Setting parameter failed')


@pytest.mark.flight
def test_topic_echo_timeout_counts_from_the_start_not_after_the_topic_search():
    """--timeout 1 on a topic nobody publishes: the search for the topic spends the second
    too. Before, the search alone took its 10 s limit (api.GRAPH_LIMIT) and only then did
    the timeout begin, so the bound below cannot be met by that behaviour."""
    from formation_tools.ros2.api import GRAPH_LIMIT
    began = time.monotonic()
    out = ros2('topic', 'echo', '/nobody/publishes/this', '--timeout', '1', env=ros_env(fresh_domain()))
    took = time.monotonic() - began
    assert out.returncode == 1 and 'No message received on /nobody/publishes/this within 1 s' in out.stderr
    assert took < GRAPH_LIMIT, took
