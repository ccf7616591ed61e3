"""Two hosts of the test's own (network namespaces joined by a veth pair): the simulator,
the leader and uav1 on one, uav2 and uav3 on the other. The paper scenario flies across
them; then the link is cut mid-flight and the far agents are lost like killed ones. And
free-running flights across them hold the formation through real packet loss."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time

import pytest
from ros_helpers import fresh_domain, interrupt_all, short_scenario, terminate, wait_for

from formation_tools.analysis import compute_metrics, load_run
from formation_tools.transport import fastdds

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


class Flight:
    """The nodes of one flight across the two hosts: recorder (optional), simulator, leader
    and uav1 on the near host, uav2 and uav3 on the far one, each its own ``ros2 run``."""

    def __init__(self, tmp_path, hosts, scenario, *params_options: str,
                 profile: str | None = None) -> None:
        self.dir, (self.near, self.far, _) = tmp_path, hosts
        params = tmp_path / 'params.yaml'
        made = subprocess.run(['formation', 'params', str(scenario), '--out', str(params), *params_options],
                              capture_output=True, text=True, timeout=60)
        assert made.returncode == 0, made.stderr
        self.base = ['--ros-args', '--params-file', str(params)]
        # UDP only: shared memory would join the namespaces behind the veth's back
        self.env = {'ROS_DOMAIN_ID': str(fresh_domain()), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                    'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4', 'PYTHONUNBUFFERED': '1'}
        if profile is not None:
            (tmp_path / fastdds.PROFILE_FILE).write_text(profile)
            self.env[fastdds.PROFILE_ENV] = str(tmp_path / fastdds.PROFILE_FILE)

    def peer_env(self, ns: str) -> dict[str, str]:
        """The environment of a process in ``ns``: its static peer is the other host."""
        return dict(os.environ, **self.env, ROS_STATIC_PEERS=FAR if ns == self.near else NEAR)

    def start(self, recorder: bool = False) -> dict[str, subprocess.Popen]:
        """Every node's process, by log name (``sim``, ``leader``, ``uav1``, ..., ``recorder``)."""
        sim_time = ['-p', 'use_sim_time:=true']
        nodes = [(self.near, 'sim', ['formation_sim', 'sim']),
                 (self.near, 'leader', ['formation_leader', 'leader', *sim_time]),
                 (self.near, 'uav1', ['formation_agent', 'agent', '-r', '__ns:=/uav1', *sim_time])]
        nodes += [(self.far, a, ['formation_agent', 'agent', '-r', f'__ns:=/{a}', *sim_time])
                  for a in ('uav2', 'uav3')]
        if recorder:
            nodes.insert(0, (self.near, 'recorder', ['formation_log', 'recorder']))
        return {log: subprocess.Popen(['ip', 'netns', 'exec', ns, 'ros2', 'run', *node[:2], *self.base,
                                       *node[2:]],
                                      env=self.peer_env(ns), stdout=open(self.dir / f'{log}.log', 'w'),
                                      stderr=subprocess.STDOUT, start_new_session=True)
                for ns, log, node in nodes}


@pytest.mark.flight
@pytest.mark.solo
def test_a_flight_across_two_hosts_survives_a_cut_link_like_agent_loss(tmp_path, hosts):
    near, far, near_dev = hosts
    flight = Flight(tmp_path, hosts, short_scenario(tmp_path, 20.0), '--rate', '1.0')
    procs = flight.start()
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
                                  '--field', 'clock.sec', '--timeout', '10'], env=flight.peer_env(near),
                                 capture_output=True, text=True, timeout=60)
            if out.returncode == 0 and int(out.stdout.split()[0]) >= 6:
                break
        else:
            raise AssertionError(f'the flight across hosts never reached 6 s: {out}')
        _ip('-n', near, 'link', 'set', near_dev, 'down')
        procs['sim'].wait(timeout=120)
    finally:
        for p in procs.values():
            terminate(p)
    text = sim_log.read_text()
    assert procs['sim'].returncode == 0, text[-2000:]
    assert 'run_complete: 2000 ticks' in text
    lost = [line for line in text.splitlines() if 'agent_lost' in line]
    assert any('agent_lost uav2' in line for line in lost) and any('agent_lost uav3' in line
                                                                   for line in lost), text[-2000:]
    assert not any('agent_lost uav1' in line for line in lost)
    # lost after flying together for several seconds, not at the start
    tick = int(lost[0].split('tick ')[-1].split(':')[0].split()[0])
    assert tick > 500



LOSS = 20
"""[%] packets into the far host dropped at random"""
DROP_MARGIN = 2.0
"""[percentage points] the measured drop rate may differ from LOSS by"""


def _counters(listing: str) -> list[int]:
    """The packet count of each rule's counter, in rule order, from ``nft -j list table``."""
    rules = [item['rule'] for item in json.loads(listing)['nftables'] if 'rule' in item]
    return [expr['counter']['packets'] for rule in rules for expr in rule['expr'] if 'counter' in expr]


@pytest.mark.flight
@pytest.mark.solo
@pytest.mark.skipif(shutil.which('nft') is None, reason='dropping packets needs nftables (nft)')
@pytest.mark.parametrize('name', ['paper_cyclic', 'circle_tracking'])
def test_free_running_across_hosts_holds_the_formation_through_real_packet_loss(tmp_path, hosts, name):
    """Real loss on the wire, not the emulated links: nftables drops 20 % of the packets
    entering the far host (both agents' odometry and neighbour samples, and the traffic
    between them). Free-running at real time, with the heartbeat the loss needs
    (``formation fly --heartbeat``, docs/faults.md), every agent predicting late samples
    over their age: no agent is lost, and the formation (and the consensus-mode centroid)
    hold to 1 cm after 30 s. nftables' counters show the drop rate. Where the kernel has
    netem, each end of the veth delays what it sends by 50 ms ± 20 ms too."""
    near, far, near_end = hosts
    nft = ['ip', 'netns', 'exec', far, 'nft']
    for command in (['add', 'table', 'inet', 'loss'],
                    ['add', 'chain', 'inet', 'loss', 'input', '{ type filter hook input priority 0 ; }'],
                    ['add', 'rule', 'inet', 'loss', 'input', 'counter'],  # every packet in
                    ['add', 'rule', 'inet', 'loss', 'input', 'numgen', 'random', 'mod', '100', '<', str(LOSS),
                     'counter', 'drop']):
        subprocess.run([*nft, *command], check=True, capture_output=True, timeout=30)
    # delay and jitter on the wire itself: each end of the veth delays what it sends
    for ns, dev in ((near, near_end), (far, 'vf' + near_end[2:])):
        netem = subprocess.run(['ip', 'netns', 'exec', ns, 'tc', 'qdisc', 'add', 'dev', dev, 'root', 'netem',
                                'delay', '50ms', '20ms'], capture_output=True, text=True, timeout=30)
        if netem.returncode != 0:
            print(f'delay and jitter on the wire not tested: netem unavailable ({netem.stderr.strip()})')
            break
    flight = Flight(tmp_path, hosts, short_scenario(tmp_path, 30.0, name), '--realtime',
                    profile=fastdds.profile_xml(None, fastdds.LOSSY_HEARTBEAT))
    procs = flight.start(recorder=True)
    try:
        procs['sim'].wait(timeout=240)
    finally:
        interrupt_all(list(procs.values()))
    sim_log = (tmp_path / 'sim.log').read_text()
    assert procs['sim'].returncode == 0 and 'run_complete: 3000 ticks' in sim_log, sim_log[-2000:]
    assert 'agent_lost' not in sim_log, sim_log[-2000:]
    # the loss happened: nftables' own counters, of every packet in and of those dropped
    listed = subprocess.run([*nft, '-j', 'list', 'table', 'inet', 'loss'], check=True, capture_output=True,
                            text=True, timeout=30)
    arrived, dropped = _counters(listed.stdout)
    # binomial: at 2000 packets or more, 2 points are over 4.4 standard deviations (0.45 points)
    assert arrived >= 2000 and abs(100 * dropped / arrived - LOSS) < DROP_MARGIN, (arrived, dropped)
    run = load_run(tmp_path / 'run.mcap')
    metrics = compute_metrics(run, settle_from=29.0)
    assert metrics['formation_error_max_steady_m'] < 0.01, metrics
    if name == 'circle_tracking':
        assert metrics['centroid_error_max_steady_m'] < 0.01, metrics
