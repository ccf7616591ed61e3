"""The floor of a lockstep tick over rclpy on this machine: the two data flows with no control.

Every process is a bare rclpy node in the nodes' own process shell (formation_ros.spin.run:
EventsExecutor, SCHED_BATCH as in a lockstep flight, gc.freeze), with raw CDR bytes both
ways and the system's stream QoS (reliable, transient local). Its only work is lockstep's
bookkeeping: no dynamics, no control law, no log file. Both flows have a simulator, N
agents, a leader and a recorder (which subscribes to every topic and counts), 100 Hz ticks:

* ``broadcast``: the simulator publishes one message with every vehicle's state; each agent
  answers it with its command; the leader reads the broadcast.
* ``neighbour``: the simulator publishes each vehicle's state on its own topic; each agent
  waits for it and for the samples of tick k - 1 of its two ring neighbours, then publishes
  its command and its sample of tick k; the leader reads every agent's sample (the
  system's flow, docs/timing.md).
* ``composed``: the neighbour flow with the agents composed, one process of agent nodes per
  core (``formation fly --agents-per-process auto``): each agent still its own node.

The simulator steps once it holds every command of the tick. Figures, per flow and N: ticks
per second / 100 (the real-time factor this floor would give at 100 Hz control) and the CPU
per tick of each kind of process. What the real system adds on top of the floor is its own
cost; what the floor costs, no design with these processes and topics can avoid.

    python bench/bench_floor.py [--agents 3,16,32] [--ticks 1000] [--flows broadcast,neighbour,composed]
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit, process_cpu_seconds  # noqa: E402

WARM_UP = 200
"""ticks flown before the measurement starts (discovery's last matches, caches)"""
READY_LIMIT = 120.0
"""[s] the simulator's bound on waiting for every endpoint to match"""
STATE_DOUBLES = 13


def _message(doubles: int) -> tuple[bytearray, int]:
    """A serialized std_msgs/Float64MultiArray of ``doubles`` values and the offset of the first."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    sentinel = 123456.789
    data = serialize_message(Float64MultiArray(data=[sentinel] + [0.0] * (doubles - 1)))
    return bytearray(data), data.index(struct.pack('<d', sentinel))


def _ring_neighbours(index: int, n: int) -> list[int]:
    """The agents next to agent ``index`` on an undirected ring of ``n``."""
    return sorted({(index + 1) % n, (index - 1) % n} - {index})


def _node_process(role: str, index: int, n: int, flow: str, ticks: int, count: int = 1) -> None:
    """One process of the floor (``role`` = sim, agent, leader or recorder; ``count`` agents
    from ``index`` on, composed), in the system's own process shell (formation_ros.spin.run:
    its executor, scheduling and gc.freeze)."""
    from formation_ros.spin import run
    run(lambda: [_make_node(role, i, n, 'neighbour' if flow == 'composed' else flow, ticks)
                 for i in range(index, index + count)], None)


@dataclass
class _Floor:
    """What every floor node shares: its node, the message type and QoS, the agents, and
    the two message buffers (a state, a small sample) with the offset of their tick."""

    node: Any
    msg: type
    pub_qos: Any
    sub_qos: Any
    agents: list[str]
    flow: str
    state: bytearray
    state_at: int
    small: bytearray
    small_at: int

    def stamped(self, buffer: bytearray, at: int, tick: int) -> bytes:
        TICK.pack_into(buffer, at, float(tick))
        return bytes(buffer)

    def tick(self, data: bytes, at: int) -> int:
        return int(TICK.unpack_from(data, at)[0])

    def publisher(self, topic: str) -> Any:
        return self.node.create_publisher(self.msg, topic, self.pub_qos)

    def subscribe(self, topic: str, callback: Callable[[bytes], None], profile: Any = None) -> None:
        self.node.create_subscription(self.msg, topic, callback, profile or self.sub_qos, raw=True)


TICK = struct.Struct('<d')


def _make_node(role: str, index: int, n: int, flow: str, ticks: int):
    """The node of one floor process, its publishers and subscriptions."""
    import rclpy
    from std_msgs.msg import Float64MultiArray as Msg

    from formation_ros import qos

    node = rclpy.create_node(f'floor_{role}{index if role == "agent" else ""}')
    state, state_at = _message(STATE_DOUBLES * (n if flow == 'broadcast' else 1))
    small, small_at = _message(8)
    floor = _Floor(node, Msg, qos.STREAM, qos.STREAM_IN, [f'uav{i + 1}' for i in range(n)], flow,
                   state, state_at, small, small_at)
    if role == 'sim':
        _floor_sim(floor, ticks)
    elif role == 'agent':
        _floor_agent(floor, index)
    elif role == 'leader':
        _floor_leader(floor)
    else:
        _floor_recorder(floor)
    return node


def _floor_sim(floor: _Floor, ticks: int) -> None:
    """Publishes each tick's state once every agent's command of the tick is in; starts once
    every reader is matched; prints the ticks per second over ``ticks``."""
    agents, n = floor.agents, len(floor.agents)
    pubs = ([floor.publisher('/floor/states')] if floor.flow == 'broadcast'
            else [floor.publisher(f'/floor/{a}/odom') for a in agents])
    held = {'tick': 0, 'commands': 0, 'started': 0.0}

    def on_command(data: bytes) -> None:
        if floor.tick(data, floor.small_at) != held['tick']:
            return
        held['commands'] += 1
        if held['commands'] < n:
            return
        held['tick'] += 1
        held['commands'] = 0
        if held['tick'] == WARM_UP:
            held['started'] = time.monotonic()
            print('measuring', flush=True)
        if held['tick'] == WARM_UP + ticks:
            print(f'ticks_per_second {ticks / (time.monotonic() - held["started"]):.3f}', flush=True)
            return
        for pub in pubs:
            pub.publish(floor.stamped(floor.state, floor.state_at, held['tick']))

    for a in agents:
        floor.subscribe(f'/floor/{a}/cmd', on_command)
    expected = {pub.topic_name: (n + 2 if floor.flow == 'broadcast' else 2) for pub in pubs}
    # a sample's readers: the agent's ring neighbours, the leader, the recorder
    if floor.flow == 'neighbour':
        expected.update({f'/floor/{a}/consensus': len(_ring_neighbours(i, n)) + 2
                         for i, a in enumerate(agents)})
    deadline = time.monotonic() + READY_LIMIT
    node = floor.node

    def start() -> None:
        if any(node.count_subscribers(t) < k for t, k in expected.items()) or \
                any(node.count_publishers(f'/floor/{a}/cmd') < 1 for a in agents):
            if time.monotonic() > deadline:
                print('not ready', flush=True)
                timer.cancel()
            return
        timer.cancel()
        for pub in pubs:
            pub.publish(floor.stamped(floor.state, floor.state_at, 0))

    timer = node.create_timer(0.05, start)


def _floor_agent(floor: _Floor, index: int) -> None:
    """Answers each state with a command; in the neighbour flow, once its ring neighbours'
    samples of the tick before are in, and sends its own sample too."""
    me = floor.agents[index]
    cmd = floor.publisher(f'/floor/{me}/cmd')
    if floor.flow == 'broadcast':
        floor.subscribe('/floor/states', lambda data: cmd.publish(
            floor.stamped(floor.small, floor.small_at, floor.tick(data, floor.state_at))))
        return
    sample = floor.publisher(f'/floor/{me}/consensus')
    neighbours = [floor.agents[j] for j in _ring_neighbours(index, len(floor.agents))]
    heard = {j: -1 for j in neighbours}
    odometry: list[int] = []

    def due() -> None:
        while odometry and all(t >= odometry[0] - 1 for t in heard.values()):
            k = odometry.pop(0)
            cmd.publish(floor.stamped(floor.small, floor.small_at, k))
            sample.publish(floor.stamped(floor.small, floor.small_at, k))

    def on_odometry(data: bytes) -> None:
        odometry.append(floor.tick(data, floor.state_at))
        due()

    def on_sample(j: str, data: bytes) -> None:
        heard[j] = floor.tick(data, floor.small_at)
        if odometry:
            due()

    floor.subscribe(f'/floor/{me}/odom', on_odometry)
    for j in neighbours:
        floor.subscribe(f'/floor/{j}/consensus', lambda data, j=j: on_sample(j, data))


def _floor_leader(floor: _Floor) -> None:
    """Answers each tick once: on the state (broadcast) or on every agent's sample."""
    out = floor.publisher('/floor/centroid_input')
    if floor.flow == 'broadcast':
        floor.subscribe('/floor/states', lambda data: out.publish(
            floor.stamped(floor.small, floor.small_at, floor.tick(data, floor.state_at))))
        return
    count: dict[int, int] = {}

    def on_sample(data: bytes) -> None:
        k = floor.tick(data, floor.small_at)
        count[k] = count.get(k, 0) + 1
        if count[k] == len(floor.agents):
            del count[k]
            out.publish(floor.stamped(floor.small, floor.small_at, k))

    for a in floor.agents:
        floor.subscribe(f'/floor/{a}/consensus', on_sample)


def _floor_recorder(floor: _Floor) -> None:
    """Every topic, counted, subscribed as the recorder subscribes to a stream."""
    from formation_log.recorder_node import adapted_qos
    from formation_ros import qos

    received = [0]

    def on_any(data: bytes) -> None:
        received[0] += 1

    names = ['/floor/centroid_input'] + (['/floor/states'] if floor.flow == 'broadcast' else [])
    for a in floor.agents:
        names += [f'/floor/{a}/cmd'] + ([f'/floor/{a}/odom', f'/floor/{a}/consensus']
                                        if floor.flow == 'neighbour' else [])
    for topic in names:
        floor.subscribe(topic, on_any, adapted_qos([qos.STREAM]))


def measure(n: int, flow: str, ticks: int, workdir: Path) -> dict:
    """Fly the floor once: ticks per second and CPU per tick by process kind [µs]."""
    from formation_ros.spin import SCHEDULING_ENV
    from formation_tools import transport
    from formation_tools.fly import DomainLock
    from formation_tools.process_layout import agent_groups
    lock = DomainLock(None)
    env = dict(os.environ, ROS_DOMAIN_ID=str(lock.domain))
    env[SCHEDULING_ENV] = 'batch'  # as formation fly runs every node in lockstep
    env.setdefault(transport.DISCOVERY_RANGE_ENV, 'LOCALHOST')
    groups = agent_groups(list(range(n)), 0 if flow == 'composed' else 1)
    roles = [('sim', 0, 1), ('leader', 0, 1), ('recorder', 0, 1)] + [('agent', g[0], len(g)) for g in groups]
    transport.current(env).configure(len(roles), env[transport.DISCOVERY_RANGE_ENV], workdir, env)
    procs = {}
    try:
        for role, i, count in roles:
            command = [sys.executable, __file__, '--role', role, '--index', str(i), '--agents', str(n),
                       '--flows', flow, '--ticks', str(ticks), '--count', str(count)]
            procs[(role, i)] = subprocess.Popen(
                command, env=env, stdout=subprocess.PIPE if role == 'sim' else subprocess.DEVNULL,
                start_new_session=True, pass_fds=(lock.fd,))
        sim = procs[('sim', 0)]
        cpu0 = {}
        for line in _lines(sim, time.monotonic() + READY_LIMIT + ticks / 10.0 + 60.0):
            if line.startswith('measuring'):
                cpu0 = {k: process_cpu_seconds(p.pid) for k, p in procs.items()}
            elif line.startswith('ticks_per_second'):
                cpu1 = {k: process_cpu_seconds(p.pid) for k, p in procs.items()}
                rate = float(line.split()[1])
                break
            elif line.startswith('not ready'):
                raise RuntimeError(f'{flow} N={n}: not every endpoint matched in {READY_LIMIT:g} s')
        else:
            raise RuntimeError(f'{flow} N={n}: the simulator ended with {sim.wait()}')
        cpu: dict[str, float] = {}
        for key in procs:
            kind = 'agents' if key[0] == 'agent' else key[0]
            cpu[kind] = cpu.get(kind, 0.0) + (cpu1[key] - cpu0[key]) / ticks * 1e6
        return {'rate': rate, 'cpu': cpu}
    finally:
        for p in procs.values():
            _stop(p)
        lock.release()


def _lines(proc: subprocess.Popen, deadline: float) -> Iterator[str]:
    """The lines ``proc`` prints, until it ends; RuntimeError at ``deadline`` (monotonic [s]):
    a stalled floor (a process that died) must not hang the benchmark. Read from the pipe
    itself: a buffered reader would take two lines in one read and hand out one, and
    select() would then wait, with the second line already read, until the deadline
    (the smoke run's 20 ticks print 'measuring' and the rate within milliseconds; on a
    loaded host 2 of 18 floors timed out so)."""
    assert proc.stdout is not None
    fd, pending = proc.stdout.fileno(), b''
    while True:
        while b'\n' in pending:
            line, pending = pending.split(b'\n', 1)
            yield line.decode() + '\n'
        ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            raise RuntimeError(f'the floor\'s simulator printed nothing more by its deadline: {proc.args}')
        chunk = os.read(fd, 65536)
        if not chunk:
            if pending:
                yield pending.decode()
            return
        pending += chunk


def _stop(proc: subprocess.Popen) -> None:
    """SIGINT the process group, SIGKILL it if it is still there after 5 s."""
    for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', default='3,16,32')
    parser.add_argument('--ticks', type=int, default=1000, help='ticks measured (after the warm-up)')
    parser.add_argument('--flows', default='broadcast,neighbour,composed')
    parser.add_argument('--role', help=argparse.SUPPRESS)
    parser.add_argument('--index', type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument('--count', type=int, default=1, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        _node_process(args.role, args.index, int(args.agents), args.flows, args.ticks, args.count)
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(v) for v in args.agents.split(',')):
            for flow in args.flows.split(','):
                r = measure(n, flow, args.ticks, Path(tmp))
                emit('floor_real_time_factor', round(r['rate'] / 100.0, 3), 'x', agents=n, flow=flow)
                for kind, micros in sorted(r['cpu'].items()):
                    emit(f'floor_cpu_per_tick_{kind}', round(micros, 1), 'us', agents=n, flow=flow)
    return 0


if __name__ == '__main__':
    sys.exit(main())
