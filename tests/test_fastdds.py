"""The flight's Fast DDS profile: discovery of more processes than rmw_fastrtps' LOCALHOST
range (32) on one host, and a user's own profile kept."""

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
    assert fastdds.configure(5, 'LOCALHOST', tmp_path, env) == (None, '')   # asks for nothing
    profile, warning = fastdds.configure(5, 'LOCALHOST', tmp_path, env, heartbeat=0.02)
    assert profile is None and env == {} and '20 ms heartbeat' in warning and 'maxInitial' not in warning


def test_the_profile_holds_what_the_flight_asks_for_and_nothing_else(tmp_path, monkeypatch):
    """A heartbeat period where --heartbeat asks (Fast DDS parses it from this XML), the
    many-peers participant only where LOCALHOST discovery needs it, no file for neither."""
    for name in fastdds.USER_PROFILE_ENVS:
        monkeypatch.delenv(name, raising=False)
    assert fastdds.configure(5, 'LOCALHOST', tmp_path, {}) == (None, '')
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    for participants, heartbeat in ((5, 0.02), (PEERS, None), (PEERS, 1.5)):
        env: dict[str, str] = {}
        profile, _ = fastdds.configure(participants, 'LOCALHOST', tmp_path, env, heartbeat)
        assert env[fastdds.PROFILE_ENV] == str(profile)
        root = ElementTree.parse(profile).getroot()
        period = root.find('p:data_writer/p:times/p:heartbeatPeriod', ns)
        if heartbeat is None:
            assert period is None
        else:
            assert int(period.find('p:sec', ns).text) + int(period.find('p:nanosec', ns).text) * 1e-9 \
                == pytest.approx(heartbeat)
        ranges = [int(e.text) for e in root.iter(f'{{{ns["p"]}}}maxInitialPeersRange')]
        assert ranges == ([fastdds.peers_range(PEERS)] if participants == PEERS else [])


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
