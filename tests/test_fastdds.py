"""The flight's Fast DDS profile: quick acknowledgement of the low-rate writers, discovery of
more processes than rmw_fastrtps' LOCALHOST range (32) on one host, and a user's own
profile kept."""

from __future__ import annotations

import os
import subprocess
import sys
from xml.etree import ElementTree

import pytest
from ros_helpers import fresh_domain, ros_env, terminate

from formation_tools.transport import fastdds
from formation_tools.transport import fastdds_shm as shm

PEERS = 40
"""processes on one domain: 8 of them get participant ids beyond the LOCALHOST range"""

MEMBER = '''
import os, sys, time, rclpy
n = int(sys.argv[2])
rclpy.init()
node = rclpy.create_node(f'peer{sys.argv[1]}')
deadline = time.monotonic() + 90.0
def everyone():
    return len(node.get_node_names()) >= n
while time.monotonic() < deadline and not everyone():
    rclpy.spin_once(node, timeout_sec=0.1)
nodes = len(node.get_node_names())
if nodes < n:  # which layer fell short: participants' endpoints, or their node names
    writers = node.get_publishers_info_by_topic('/parameter_events')
    unnamed = sum(1 for w in writers if w.node_name == '_NODE_NAME_UNKNOWN_')
    print(f'{nodes} nodes; /parameter_events writers {len(writers)}, {unnamed} of unknown node',
          file=sys.stderr, flush=True)
print(nodes, flush=True)
sys.stdin.read()  # stay discoverable until every member has answered
os._exit(0)  # no DDS teardown: 40 at once can deadlock Fast DDS 2.14 (formation_ros/spin.py)
'''


@pytest.mark.flight
@pytest.mark.solo
def test_40_processes_on_one_host_discover_each_other_under_localhost_with_the_flight_profile(tmp_path):
    """Every one of 40 processes sees all 40 nodes within its bounded wait. With rmw's own
    range of 32 the processes that got participant ids 32-39 never see each other (the
    32-agent flights of bench/soak.py that were never ready: 3 of 4)."""
    env = ros_env(fresh_domain())
    shm.clean_dead()  # as formation fly does first: no port of an earlier run's process is reused
    assert fastdds.needs_peers(PEERS, 'LOCALHOST') and not fastdds.needs_peers(10, 'LOCALHOST')
    assert not fastdds.needs_peers(PEERS, 'SUBNET')
    profile, warning = fastdds.configure(PEERS, 'LOCALHOST', tmp_path, env)
    assert profile is not None and warning == '' and env[fastdds.PROFILE_ENV] == str(profile)
    members = [subprocess.Popen([sys.executable, '-c', MEMBER, str(i), str(PEERS)], env=env,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
               for i in range(PEERS)]
    try:
        answers = [m.stdout.readline().strip() for m in members]
    finally:
        for m in members:
            m.stdin.close()
        for m in members:
            terminate(m)
    assert answers == [str(PEERS)] * PEERS, answers


def test_a_users_own_fast_dds_profile_is_kept_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setenv(fastdds.PROFILE_ENV, '/etc/my_profile.xml')
    env: dict[str, str] = {}
    profile, warning = fastdds.configure(PEERS, 'LOCALHOST', tmp_path, env)
    assert profile is None and env == {} and not (tmp_path / fastdds.PROFILE_FILE).exists()
    assert 'stays in force' in warning and f'above {PEERS}' in warning and 'heartbeat' not in warning
    assert fastdds.configure(5, 'LOCALHOST', tmp_path, env) == (None, '')   # asks for nothing more
    profile, warning = fastdds.configure(5, 'LOCALHOST', tmp_path, env, heartbeat=0.02)
    assert profile is None and env == {} and '20 ms heartbeat' in warning and 'maxInitial' not in warning


def _seconds(duration: ElementTree.Element | None, ns: dict[str, str]) -> float:
    assert duration is not None
    return int(duration.find('p:sec', ns).text) + int(duration.find('p:nanosec', ns).text) * 1e-9


def test_the_profile_holds_what_the_flight_asks_for_and_nothing_else(tmp_path, monkeypatch):
    """The quick acknowledgement of the low-rate writers always; a heartbeat period for every
    writer where --heartbeat asks (Fast DDS parses it from this XML), the many-peers
    participant only where LOCALHOST discovery needs it."""
    for name in fastdds.USER_PROFILE_ENVS:
        monkeypatch.delenv(name, raising=False)
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    for participants, heartbeat in ((5, None), (5, 0.02), (PEERS, None), (PEERS, 1.5)):
        env: dict[str, str] = {}
        profile, _ = fastdds.configure(participants, 'LOCALHOST', tmp_path, env, heartbeat)
        assert env[fastdds.PROFILE_ENV] == str(profile)
        root = ElementTree.parse(profile).getroot()
        period = root.find("p:data_writer[@is_default_profile='true']/p:times/p:heartbeatPeriod", ns)
        if heartbeat is None:
            assert period is None
        else:
            assert _seconds(period, ns) == pytest.approx(heartbeat)
        named = {w.get('profile_name'): w for w in root.findall('p:data_writer', ns)
                 if w.get('is_default_profile') is None}
        assert set(named) == set(fastdds.QUICK_ACK_TOPICS)
        for writer in named.values():
            quick = _seconds(writer.find('p:times/p:heartbeatPeriod', ns), ns)
            assert quick == pytest.approx(min(fastdds.QUICK_ACK_HEARTBEAT, heartbeat or 1.0))
            # --heartbeat's zero NACK response delay holds for the named writers too
            assert (writer.find('p:times/p:nackResponseDelay', ns) is not None) == (heartbeat is not None)
        ranges = [int(e.text) for e in root.iter(f'{{{ns["p"]}}}maxInitialPeersRange')]
        assert ranges == ([fastdds.peers_range(PEERS)] if participants == PEERS else [])


ACK_READER = '''
import os, sys, rclpy
from formation_interfaces.msg import Event
from formation_ros import qos, topics
rclpy.init()
node = rclpy.create_node('reader')
node.create_subscription(Event, topics.EVENTS, lambda _m: None, qos.EVENTS)
print('subscribed', flush=True)
sys.stdin.read()  # DDS acknowledges from its own threads: no spinning needed
os._exit(0)
'''
ACK_WRITER = '''
import os, sys, time, rclpy
from rclpy.duration import Duration
from formation_interfaces.msg import Event
from formation_ros import qos, topics
rclpy.init()
publisher = rclpy.create_node('writer').create_publisher(Event, topics.EVENTS, qos.EVENTS)
deadline = time.monotonic() + 30.0
while publisher.get_subscription_count() < 1:  # DDS matches without any spinning
    assert time.monotonic() < deadline, 'the reader never matched'
    time.sleep(0.01)
# the first sample is acknowledged with the match's own exchange; the flight's last event
# comes long after every earlier one was acknowledged, as the second one here
publisher.publish(Event(kind='first'))
assert publisher.wait_for_all_acked(Duration(seconds=30.0))
publisher.publish(Event(kind='last'))
print(publisher.wait_for_all_acked(Duration(seconds=float(sys.argv[1]))), flush=True)
os._exit(0)
'''


@pytest.mark.flight
def test_an_event_is_acknowledged_within_the_quick_heartbeat_not_fast_ddss_3_s(tmp_path, monkeypatch):
    """The simulator's run_complete is the last sample of a flight and its process waits
    for it to be acknowledged. Under the flight's profile one event is acknowledged well
    within 2 s; under Fast DDS's own 3 s heartbeat it is not (both measured here, the
    second one shows the first is the profile's doing)."""
    for name in fastdds.USER_PROFILE_ENVS:
        monkeypatch.delenv(name, raising=False)
    env = ros_env(fresh_domain())
    fastdds.configure(5, 'LOCALHOST', tmp_path, env)
    plain = {k: v for k, v in env.items() if k != fastdds.PROFILE_ENV}
    acked = {}
    for name, probe_env in (('profile', env), ('default', plain)):
        # the reader in a process of its own: within one process Fast DDS delivers (and
        # acknowledges) in-process, whatever the heartbeat
        reader = subprocess.Popen([sys.executable, '-c', ACK_READER], env=probe_env, text=True,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, start_new_session=True)
        try:
            assert reader.stdout is not None and reader.stdout.readline().strip() == 'subscribed'
            out = subprocess.run([sys.executable, '-c', ACK_WRITER, '2.0'], env=probe_env,
                                 capture_output=True, text=True, timeout=60)
        finally:
            terminate(reader)
        assert out.returncode == 0, out.stderr
        acked[name] = out.stdout.strip()
    assert acked == {'profile': 'True', 'default': 'False'}, acked


def _unicast_addresses(xml: str) -> list[str]:
    root = ElementTree.fromstring(xml)
    return [a.text or '' for a in root.iter('{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}address')]


def test_a_visitor_takes_udp_unicast_only_on_the_range_it_discovers_in(monkeypatch, tmp_path):
    """The ros2 verbs' profile: one UDPv4 default unicast locator (loopback under LOCALHOST,
    any interface otherwise), so no shared-memory locator; the user's own profile wins."""
    monkeypatch.setattr(fastdds.tempfile, 'gettempdir', lambda: str(tmp_path))
    localhost = fastdds.visitor_profile({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    subnet = fastdds.visitor_profile({})
    assert localhost is not None and subnet is not None and localhost != subnet
    assert _unicast_addresses(localhost.read_text()) == ['127.0.0.1']
    locators = ElementTree.fromstring(subnet.read_text()).iter(
        '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}udpv4')
    assert len(list(locators)) == 1 and _unicast_addresses(subnet.read_text()) == []
    assert fastdds.visitor_profile({fastdds.PROFILE_ENV: '/mine.xml'}) is None
    monkeypatch.delenv(fastdds.PROFILE_ENV, raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with fastdds.as_visitor():
        assert os.environ[fastdds.PROFILE_ENV] == str(localhost)
    assert fastdds.PROFILE_ENV not in os.environ


def test_the_transport_is_the_environments_rmw_and_an_unknown_one_is_left_to_its_defaults(tmp_path):
    from formation_tools import transport
    from formation_tools.ros2.daemon import ENVIRONMENT
    assert isinstance(transport.current({}), fastdds.FastDDS)  # rclpy's default RMW
    assert isinstance(transport.current({'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}), fastdds.FastDDS)
    assert set(fastdds.FastDDS().configuration_envs) <= set(transport.CONFIGURATION_ENVS) <= set(ENVIRONMENT)
    cyclone = transport.current({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'})
    env: dict[str, str] = {}
    assert cyclone.configure(PEERS, 'LOCALHOST', tmp_path, env) == (None, '') and env == {}
    profile, warning = cyclone.configure(5, 'LOCALHOST', tmp_path, env, heartbeat=0.02)
    assert profile is None and env == {} and list(tmp_path.iterdir()) == []
    assert warning == '--heartbeat 0.02 is a Fast DDS setting: rmw_cyclonedds_cpp keeps its own re-send timing'
    before = dict(os.environ)
    with cyclone.as_visitor():
        assert dict(os.environ) == before
    assert cyclone.held() == frozenset()
