"""Two hosts of the test's own (network namespaces joined by a veth pair): the simulator,
the leader and uav1 on one, uav2 and uav3 on the other. The paper scenario flies across
them; then the link is cut mid-flight and the far agents are lost like killed ones."""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import pytest
from ros_helpers import fresh_domain, short_scenario, terminate, wait_for

NEAR, FAR = ('10.77.0.1', '10.77.0.2')

pytestmark = pytest.mark.skipif(os.geteuid() != 0 or shutil.which('ip') is None,
                                reason='network namespaces need root and iproute2')


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=30)


@pytest.fixture
def hosts():
    """Namespaces near/far with 10.77.0.1/24 and .2 on the ends of one veth pair."""
    tag = str(os.getpid() % 100000)
    near, far = f'fnear{tag}', f'ffar{tag}'
    _ip('netns', 'add', near)
    _ip('netns', 'add', far)
    try:
        _ip('link', 'add', f'vn{tag}', 'type', 'veth', 'peer', 'name', f'vf{tag}')
        _ip('link', 'set', f'vn{tag}', 'netns', near)
        _ip('link', 'set', f'vf{tag}', 'netns', far)
        for ns, dev, addr in ((near, f'vn{tag}', NEAR), (far, f'vf{tag}', FAR)):
            _ip('-n', ns, 'addr', 'add', f'{addr}/24', 'dev', dev)
            _ip('-n', ns, 'link', 'set', dev, 'up')
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
        yield near, far, f'vn{tag}'
    finally:
        for ns in (near, far):
            subprocess.run(['ip', 'netns', 'delete', ns], capture_output=True, timeout=30)


def test_a_flight_across_two_hosts_survives_a_cut_link_like_agent_loss(tmp_path, hosts):
    near, far, near_dev = hosts
    scenario = short_scenario(tmp_path, 20.0)
    params = tmp_path / 'params.yaml'
    assert subprocess.run(['formation', 'params', str(scenario), '--out', str(params), '--rate', '1.0'],
                          capture_output=True, timeout=60).returncode == 0
    domain = str(fresh_domain())
    base = ['--ros-args', '--params-file', str(params)]
    sim_time = ['-p', 'use_sim_time:=true']

    def env(peer: str) -> dict[str, str]:
        out = dict(os.environ)
        # UDP only: shared memory would join the namespaces behind the veth's back
        out.update({'ROS_DOMAIN_ID': domain, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                    'ROS_STATIC_PEERS': peer, 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4',
                    'PYTHONUNBUFFERED': '1'})
        return out

    def start(ns: str, peer: str, *node: str, log: str) -> subprocess.Popen:
        return subprocess.Popen(['ip', 'netns', 'exec', ns, 'ros2', 'run', *node], env=env(peer),
                                stdout=open(tmp_path / log, 'w'), stderr=subprocess.STDOUT,
                                start_new_session=True)

    procs = [start(near, FAR, 'formation_sim', 'sim', *base, log='sim.log'),
             start(near, FAR, 'formation_leader', 'leader', *base, *sim_time, log='leader.log'),
             start(near, FAR, 'formation_agent', 'agent', *base, '-r', '__ns:=/uav1', *sim_time,
                   log='uav1.log')]
    procs += [start(far, NEAR, 'formation_agent', 'agent', *base, '-r', f'__ns:=/{a}', *sim_time,
                    log=f'{a}.log') for a in ('uav2', 'uav3')]
    sim_log = tmp_path / 'sim.log'
    try:
        # the simulator starts only once every agent's command publisher is seen: across
        # the veth for uav2 and uav3
        wait_for(lambda: 'run_started' in sim_log.read_text(), 120, 'the run to start across hosts')
        # fly across the hosts for a while: until simulation time 6 s, observed in the near host
        out = None
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            out = subprocess.run(['ip', 'netns', 'exec', near, 'ros2', 'topic', 'echo', '/clock', '--once',
                                  '--field', 'clock.sec', '--timeout', '10'], env=env(FAR),
                                 capture_output=True, text=True, timeout=60)
            if out.returncode == 0 and int(out.stdout.split()[0]) >= 6:
                break
        else:
            raise AssertionError(f'the flight across hosts never reached 6 s: {out}')
        _ip('-n', near, 'link', 'set', near_dev, 'down')
        procs[0].wait(timeout=120)
    finally:
        for p in procs:
            terminate(p)
    text = sim_log.read_text()
    assert procs[0].returncode == 0, text[-2000:]
    assert 'run_complete: 2000 ticks' in text
    lost = [line for line in text.splitlines() if 'agent_lost' in line]
    assert any('agent_lost uav2' in line for line in lost) and any('agent_lost uav3' in line
                                                                   for line in lost), text[-2000:]
    assert not any('agent_lost uav1' in line for line in lost)
    # lost after flying together for several seconds, not at the start
    tick = int(lost[0].split('tick ')[-1].split(':')[0].split()[0])
    assert tick > 500

