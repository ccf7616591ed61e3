"""Discovery of more processes than rmw_fastrtps' LOCALHOST range (32) on one host."""

from __future__ import annotations

import subprocess
import sys

from ros_helpers import fresh_domain, ros_env, terminate

from formation_tools import discovery

PEERS = 40
"""processes on one domain: 8 of them get participant ids beyond the LOCALHOST range"""

MEMBER = '''
import sys, time, rclpy
n = int(sys.argv[2])
rclpy.init()
node = rclpy.create_node(f'peer{sys.argv[1]}')
deadline = time.monotonic() + 90.0
def everyone():
    return len(node.get_node_names()) >= n
while time.monotonic() < deadline and not everyone():
    rclpy.spin_once(node, timeout_sec=0.1)
print(len(node.get_node_names()), flush=True)
sys.stdin.read()  # stay discoverable until every member has answered
'''


def test_40_processes_on_one_host_discover_each_other_under_localhost_with_the_flight_profile(tmp_path):
    """Every one of 40 processes sees all 40 nodes within its bounded wait. With rmw's own
    range of 32 the processes that got participant ids 32-39 never see each other (the
    32-agent flights of bench/soak.py that were never ready: 3 of 4)."""
    env = ros_env(fresh_domain())
    assert discovery.needs_profile(PEERS, 'LOCALHOST') and not discovery.needs_profile(10, 'LOCALHOST')
    assert not discovery.needs_profile(PEERS, 'SUBNET')
    profile, warning = discovery.configure(PEERS, 'LOCALHOST', tmp_path, env)
    assert profile is not None and warning == '' and env[discovery.PROFILE_ENV] == str(profile)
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
    monkeypatch.setenv(discovery.PROFILE_ENV, '/etc/my_profile.xml')
    env: dict[str, str] = {}
    profile, warning = discovery.configure(PEERS, 'LOCALHOST', tmp_path, env)
    assert profile is None and env == {} and not (tmp_path / discovery.PROFILE_FILE).exists()
    assert 'stays in force' in warning and f'above {PEERS}' in warning
