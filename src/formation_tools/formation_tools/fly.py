"""``formation fly``: run a scenario as a multi-process ROS 2 system.

Validates the scenario, writes the run's ``params.yaml`` (every node's parameters, so
each node can be started by hand the same way), starts the recorder, the simulator,
the leader and one agent per vehicle with ``ros2 run`` (each in its own process group;
with ``agents_per_process``, several agent nodes share one process),
waits until the graph shows everything connected, starts the simulator, shows progress,
and stops everything at the end, on Ctrl-C or SIGTERM, or when a node fails.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from formation_core.events import LEADER, SIM, agent_node, base_name
from formation_core.fleet import Status
from formation_core.formation import formation_error_stats
from formation_core.scenario import Scenario
from formation_interfaces.msg import Event
from formation_log.recorder_node import disk_reserve
from formation_log.run_files import RUN_LOG
from formation_ros import exit_codes as X
from formation_ros import params as P
from formation_ros import qos, topics
from formation_ros.readiness import ALREADY_RUNNING, NOT_READY, unsubscribed
from formation_ros.spin import SCHEDULING_ENV
from formation_tools import process_layout as layout
from formation_tools import processes, transport
from formation_tools.foxglove import write_layout
from formation_tools.graph import DOMAIN_FILE
from formation_tools.options import ABORT_ON_EXIT, ON_NODE_EXIT
from formation_tools.ros2.api import call_resending
from formation_tools.run_metadata import FLY_FREE_RUNNING, FLY_LOCKSTEP, run_metadata

DOMAIN_LOCKS = Path('/tmp/formation-domains')
DOMAIN_RANGE = range(1, 102)
"""ROS_DOMAIN_ID values formation picks from (0, the default, is left to other software)."""
GHOST_TIME = 30.0
"""[s] a domain used this recently is taken only if no other is free: Fast DDS keeps a
participant that vanished without teardown for its lease (20 s) before dropping it"""


def _say(*args, **kwargs) -> None:
    """print, which goes quiet once the terminal is gone (SIGHUP): the stop must go on."""
    try:
        print(*args, **kwargs)
    except OSError:
        pass


class FlyError(RuntimeError):
    """A run that could not be flown; the message names the culprit."""


@dataclass(frozen=True)
class FlyOptions:
    out_dir: Path
    rate: float = 0.0
    """real-time factor for lockstep pacing; 0 = as fast as possible"""
    realtime: bool = False
    domain: int | None = None
    ready_timeout: float = 60.0
    """[s] longest wait for the graph to come up"""
    stall_timeout: float = 30.0
    """[s] longest time without simulation progress before the run is declared stalled"""
    discovery_range: str = 'LOCALHOST'
    on_node_exit: str = ON_NODE_EXIT[0]
    """an agent or leader process that exits mid-flight (ON_NODE_EXIT): 'continue' (the
    simulator flies its vehicle's failsafe, the rest go on) or 'abort' (stop the run)"""
    respawn: bool = False
    """with 'continue': start an agent that exited again; it rejoins when it is heard"""
    live_port: int | None = None
    """serve the flight to the Foxglove app on this port (the live node); None: no live view"""
    heartbeat: float | None = None
    """[s] reliable writers' heartbeat period (quick re-sends on a lossy wire,
    formation_tools.transport.fastdds); None: Fast DDS's own 3 s"""
    agents_per_process: int = 1
    """agent nodes composed into one process (formation_agent.agent_group); 0: as many
    agent processes as cores (``auto``); 1: one process per agent, ``ros2 run ... agent``"""


class DomainLock:
    """Holds an advisory lock on one ROS domain id for the life of a run.

    The lock file stays open in every child (``fd`` is passed down), so a domain whose
    orchestrator died stays taken while any of its nodes lives: a later run picks
    another one, and ``--domain`` of a held domain is refused naming the holders. The
    lowest free domain not used for GHOST_TIME is taken (else the least recently used),
    so that the participants of a run that just ended (gone without teardown, they
    linger in discovery until their lease expires) are never taken for the next run's.
    """

    def __init__(self, requested: int | None) -> None:
        DOMAIN_LOCKS.mkdir(parents=True, exist_ok=True)
        now = time.time()

        def recently_used(domain: int) -> tuple[bool, float]:
            used = _mtime(DOMAIN_LOCKS / f'{domain}.lock')
            return now - used < GHOST_TIME, used if now - used < GHOST_TIME else domain

        candidates = [requested] if requested is not None else sorted(DOMAIN_RANGE,
                                                                      key=recently_used)
        for domain in candidates:
            path = DOMAIN_LOCKS / f'{domain}.lock'
            handle = open(path, 'a')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            os.utime(path)
            os.set_inheritable(handle.fileno(), True)
            self.domain, self._handle, self.path = domain, handle, path
            return
        if requested is not None:
            holders = lock_holders(DOMAIN_LOCKS / f'{requested}.lock')
            raise FlyError(f'--domain {requested}: another formation run on this machine uses it'
                           + (': ' + '; '.join(holders) if holders else ''))
        raise FlyError('every ROS domain formation uses (1-101) is taken by a running flight')

    @property
    def fd(self) -> int:
        """The lock file descriptor (kept open by the children so the domain stays locked while they live)."""
        return self._handle.fileno()

    def release(self) -> None:
        """Close this process's hold on the lock (the children's copies hold it until they exit)."""
        self._handle.close()


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return float('-inf')


def lock_holders(path: Path) -> list[str]:
    """The live processes that hold ``path`` open: "pid <n> (<node or command>)"."""
    target = str(path.resolve())
    out = []
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if not any(os.readlink(fd) == target for fd in (proc / 'fd').iterdir()):
                continue
            argv = (proc / 'cmdline').read_bytes().decode(errors='replace').split('\0')
        except OSError:
            continue
        out.append(f'pid {proc.name} ({processes.node_of(argv)})')
    return out


def node_names(scenario: Scenario) -> list[str]:
    """Full names of the nodes a flight of ``scenario`` starts (the recorder and live view aside from
    agents)."""
    names = [topics.RECORDER, SIM] + [agent_node(a) for a in scenario.agents]
    if scenario.has_leader_node:
        names.insert(2, LEADER)
    return names


def expected_subscriptions(scenario: Scenario) -> list[tuple[str, str]]:
    """(node, topic) of every subscription the data flow needs: each agent its own
    odometry and its in-neighbours' samples, the leader every agent's samples."""
    out = [(agent_node(agent), topics.vehicle_topic(agent, topics.ODOM)) for agent in scenario.agents]
    for node, senders in topics.consensus_subscriptions(scenario).items():
        out += [(node, topics.vehicle_topic(sender, topics.CONSENSUS)) for sender in senders]
    return out


class _Observer:
    """The orchestrator's own hidden node: it watches the graph and the run's health."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO,
                   args=['--ros-args', '--disable-rosout-logs'])
        self.node = rclpy.create_node('_formation_orchestrator', context=self.context,
                                      start_parameter_services=False)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.health: DiagnosticArray | None = None
        self.events: list = []
        self.node.create_subscription(DiagnosticArray, topics.HEALTH,
                                      lambda m: setattr(self, 'health', m), qos.EVENTS)
        self.node.create_subscription(Event, topics.EVENTS, self.events.append, qos.EVENTS)

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def missing(self, scenario: Scenario) -> list[str]:
        """What the graph does not show yet, in words."""
        present = {topics.node_name(ns, n) for n, ns in self.node.get_node_names_and_namespaces()}
        gaps = [f'node {n}' for n in node_names(scenario) if n not in present]
        if gaps:
            return gaps
        gaps += unsubscribed(self.node, topics.recorded_topics(scenario), topics.RECORDER)
        for agent in scenario.agents:
            for topic in (topics.CMD, topics.CONSENSUS):
                pubs = self.node.get_publishers_info_by_topic(topics.vehicle_topic(agent, topic))
                if not any(p.node_namespace == f'/{agent}' for p in pubs):
                    gaps.append(f'the {topic} publisher of {agent}')
        reference = self.node.get_publishers_info_by_topic(topics.REFERENCE)
        if scenario.has_leader_node and not any(p.node_name == base_name(LEADER) for p in reference):
            # offered once the leader agent is matched to its centroid input (readiness)
            gaps.append(f'the {topics.REFERENCE} publisher of the leader node')
        for node, topic in expected_subscriptions(scenario):
            subs = self.node.get_subscriptions_info_by_topic(topic)
            if not any(topics.node_name(s.node_namespace, s.node_name) == node for s in subs):
                gaps.append(f'{node} subscribed to {topic}')
        return gaps

    def start_simulator(self, limit: float) -> bool:
        """Ask the simulator's ~/start until it starts the run, within ``limit`` [s]. It refuses
        while an agent does not hear it yet: ask again. A request unanswered for RESEND_PERIOD
        is sent again (a new client's response can be lost, docs/ros2-cli.md); "already
        running" then answers a request of ours that did start the run."""
        client = self.node.create_client(Trigger, '/sim/start')
        deadline = time.monotonic() + limit
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return False
            self.spin(0.05)
        while True:
            answer = call_resending(client, Trigger.Request(), self.spin, deadline)
            if answer is None:
                return False
            result, resent = answer
            if result.success or (resent and result.message == ALREADY_RUNNING):
                return True
            if not result.message.startswith(NOT_READY):
                return False
            if time.monotonic() > deadline:
                return False
            self.spin(0.05)

def _health_values(health) -> tuple[dict[str, str], dict[str, dict[str, str]]]:
    statuses = {s.name: {kv.key: kv.value for kv in s.values} for s in health.status}
    return statuses.pop(base_name(SIM), {}), statuses


def _vehicle_flying(health, agent: str) -> bool:
    """Whether the simulator's health report says ``agent``'s vehicle flies the formation."""
    return any(s.name == agent and s.message == Status.FLYING.name.lower() for s in health.status)


class _Progress:
    """One status line: simulation time, real-time factor, live formation error."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.tty = sys.stdout.isatty()
        self.last_print = 0.0

    def show(self, health, final: bool = False) -> None:
        sim, vehicles = _health_values(health)
        try:
            pos = np.array([[float(v) for v in vehicles[a]['position'].split()]
                            for a in self.scenario.agents])
        except (KeyError, ValueError):
            return
        flying = np.array([_vehicle_flying(health, a) for a in self.scenario.agents])
        err = float(formation_error_stats(pos[None], self.scenario.offsets, flying[None])[0][0])
        line = (f't = {float(sim.get("sim_time", 0)):7.2f} / {self.scenario.timing.duration:g} s   '
                f'real-time factor {float(sim.get("real_time_factor", 0)):5.2f}x   '
                + (f'formation error {err:.3e} m' if np.isfinite(err) else 'no formation'))
        now = time.monotonic()
        if self.tty:
            _say('\r' + line, end='\n' if final else '', flush=True)
        elif final or now - self.last_print >= 5.0:
            _say(line, flush=True)
            self.last_print = now


def fly(scenario: Scenario, options: FlyOptions) -> int:
    """Fly ``scenario``; returns the exit code (0 success, 1 a node failed or the run stalled)."""
    run_dir = options.out_dir
    _check_output(run_dir, scenario)
    lockstep = not options.realtime
    rate = options.rate if options.rate > 0 else (1.0 if options.realtime else 0.0)
    children = layout.node_processes(scenario, run_dir, options.agents_per_process,
                                     live_port=options.live_port)
    refusal = layout.memory_refusal(children)
    if refusal:
        raise FlyError(refusal)
    _write_run_files(scenario, options, lockstep, rate)

    lock = DomainLock(options.domain)
    domain_file = run_dir / DOMAIN_FILE
    domain_file.write_text(f'{lock.domain}\n')
    env, dds, configured = _flight_environment(options, len(children), lock.domain, lockstep)
    # this process's own observer joins the flight's domain with its profile (until the end)
    outer = _set_environ(env, ('ROS_DOMAIN_ID', transport.DISCOVERY_RANGE_ENV) + configured)
    _announce(scenario, lockstep, rate, lock.domain, options.discovery_range,
              ''.join(f' {k}={env[k]}' for k in configured))

    stop_request: list[str] = []

    def on_signal(signum, _frame):
        stop_request.append(signal.Signals(signum).name)

    # SIGHUP too: a closed terminal or a dropped SSH session stops the flight like Ctrl-C
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    dds.clean_stale()
    failure = ''
    held_before = dds.held()  # of this process's other participants, if any
    try:
        failure = _launch_and_watch(scenario, options, children, env, lock.fd, stop_request)
    finally:
        _stop_all(children)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        lock.release()
        domain_file.unlink(missing_ok=True)
        _set_environ(outer, tuple(outer))
        dds.clean_stale()
        # the observer's own: it is not destroyed (formation_ros/spin.py) nor used again
        dds.release(held_before)

    return _outcome(children, stop_request, failure, run_dir)


def _flight_environment(options: FlyOptions, processes_count: int, domain: int,
                        lockstep: bool) -> tuple[dict[str, str], transport.Transport, tuple[str, ...]]:
    """The nodes' environment on ``domain``, the transport that configured it, and the
    names of the variables its configuration set (empty when it needed none). Each node
    process is one DDS participant, whatever number of nodes it holds."""
    env = dict(os.environ)
    if lockstep:
        env[SCHEDULING_ENV] = 'batch'
    env.update({'ROS_DOMAIN_ID': str(domain), 'PYTHONUNBUFFERED': '1',
                'RCUTILS_COLORIZED_OUTPUT': '0',
                transport.DISCOVERY_RANGE_ENV: options.discovery_range})
    # every node process (the live view's too), this process's own observer and a visitor
    dds = transport.current(env)
    profile, warning = dds.configure(processes_count + 2, options.discovery_range,
                                     options.out_dir, env, options.heartbeat)
    if warning:
        _say(f'formation fly: warning: {warning}')
    return env, dds, tuple(k for k in dds.configuration_envs if profile and k in env)


def _set_environ(values: Mapping[str, str | None], names: tuple[str, ...]) -> dict[str, str | None]:
    """Set this process's ``names`` to ``values`` (None: unset); returns what they were."""
    before = {k: os.environ.get(k) for k in names}
    for key in names:
        value = values.get(key)
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    return before


def _launch_and_watch(scenario: Scenario, options: FlyOptions, children: list[processes.Child],
                      env: dict[str, str], lock_fd: int, stop_request: list[str]) -> str:
    """Start every node, wait until all are ready, start the simulator and watch the flight
    to its end; returns why it failed ('' when it did not)."""
    for child in children:
        processes.start(child, env, keep_fds=(lock_fd,))
    observer = _Observer()
    launched = time.monotonic()
    failure = _wait_ready(observer, scenario, children, options, stop_request)
    if failure or stop_request:
        return failure
    nodes = len(node_names(scenario)) + (options.live_port is not None)
    _say(f'all {nodes} nodes ready after {time.monotonic() - launched:.2f} s'
         + (f' ({len(children)} processes)' if len(children) != nodes else ''), flush=True)
    if not observer.start_simulator(options.ready_timeout):
        return 'the simulator did not accept ~/start'
    _say(f'run started {time.monotonic() - launched:.2f} s after launch', flush=True)
    if stop_request:
        return ''
    return _watch_flight(observer, scenario, children, options, stop_request, env, (lock_fd,))


def _announce(scenario: Scenario, lockstep: bool, rate: float, domain: int, discovery_range: str,
              configuration: str) -> None:
    """What is flown, on which domain, and how to join it from another shell."""
    _say(f'formation fly: {scenario.name}, {scenario.n_agents} agents, '
         f'{"lockstep" if lockstep else "free-running"}, '
         f'{"as fast as possible" if rate == 0 else f"{rate:g}x real time"}')
    _say(f'ROS_DOMAIN_ID={domain}')
    _say(f'join from another shell:  export ROS_DOMAIN_ID={domain} '
         f'ROS_AUTOMATIC_DISCOVERY_RANGE={discovery_range}'
         + configuration + '; '
         f'source {Path(os.environ.get("FORMATION_WS", "ros2_ws")) / "install" / "setup.bash"}')


def _stop_all(children: list[processes.Child]) -> None:
    """Stop the simulator first (no more ticks), then the other nodes, the recorder last
    (with a longer grace: it finalizes the log)."""
    sim = next(c for c in children if c.name == SIM)
    others = [c for c in children if c.name not in (SIM, topics.RECORDER)]
    processes.stop([sim] + others)
    processes.stop([c for c in children if c.name == topics.RECORDER], grace=10.0)


def _check_output(run_dir: Path, scenario: Scenario) -> None:
    """The run directory exists, is writable and has room for the recorder to start (FlyError)."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / '.write-test'
        probe.write_text('ok')
        probe.unlink()
    except OSError as exc:
        raise FlyError(f'output directory {run_dir}: not writable ({exc.strerror or exc})') from None
    free, needed = shutil.disk_usage(run_dir).free, disk_reserve(scenario.logging.chunk_size) + (1 << 20)
    if free < needed:
        raise FlyError(f'output directory {run_dir}: only {free / 2 ** 20:.2f} MiB free, the log needs '
                       f'at least {needed / 2 ** 20:.2f} MiB to start')


def _write_run_files(scenario: Scenario, options: FlyOptions, lockstep: bool, rate: float) -> None:
    """The run directory's params.yaml (layout.PARAMS_FILE), metadata.json, scenario.yaml
    and Foxglove layout."""
    run_dir = options.out_dir
    params_path = run_dir / layout.PARAMS_FILE
    meta_path = run_dir / 'metadata.json'
    meta_path.write_text(json.dumps(run_metadata(scenario, FLY_LOCKSTEP if lockstep
                                                 else FLY_FREE_RUNNING, rate), indent=1))
    params_path.write_text(P.params_file_text(P.scenario_params(
        scenario, lockstep=lockstep, rate=rate, autostart=False, log=str(run_dir / RUN_LOG),
        metadata=str(meta_path), live=options.live_port is not None)))
    (run_dir / 'scenario.yaml').write_text(scenario.source_text)
    write_layout(scenario, run_dir)


def _outcome(children: list[processes.Child], stop_request: list[str], failure: str, run_dir: Path) -> int:
    """Say how every node ended, and why the flight failed if it did; its exit code."""
    _say('nodes:')
    for child in children:
        _say(f'  {processes.describe_exit(child)}')
    bad = [c for c in children if (c.poll() or X.OK) != X.OK]
    if stop_request:
        _say(f'formation fly: stopped by {stop_request[0]}; everything was shut down', file=sys.stderr)
        return X.INTERRUPTED
    if failure:
        _say(f'formation fly: {failure}', file=sys.stderr)
        return X.FAILED
    if bad:
        _say('formation fly: failed nodes: ' + ', '.join(c.name for c in bad)
              + f' (logs in {run_dir / "logs"})', file=sys.stderr)
        for child in bad:
            for line in processes.last_errors(child.log_path):
                _say(f'  {child.name}: {line}', file=sys.stderr)
        return X.FAILED
    return X.OK


def _wait_ready(observer: _Observer, scenario: Scenario, children: list[processes.Child],
                options: FlyOptions, stop_request: list[str]) -> str:
    deadline = time.monotonic() + options.ready_timeout
    gaps = ['everything']
    while not stop_request:
        gaps = observer.missing(scenario)
        if not gaps:
            return ''
        dead = [c for c in children if c.poll() is not None]
        if dead:
            return 'a node exited before the run started: ' + '; '.join(
                processes.describe_exit(c) + f' (log: {c.log_path})' for c in dead)
        if time.monotonic() > deadline:
            return (f'not ready after {options.ready_timeout:g} s; never appeared: '
                    + ', '.join(gaps[:8]) + (' ...' if len(gaps) > 8 else ''))
        observer.spin(0.1)
    return ''


def _watch_flight(observer: _Observer, scenario: Scenario, children: list[processes.Child],
                  options: FlyOptions, stop_request: list[str], env: dict[str, str],
                  keep_fds: tuple[int, ...]) -> str:
    sim = next(c for c in children if c.name == SIM)
    progress = _Progress(scenario)
    last_tick, last_change = -1, time.monotonic()
    reported: list[processes.Child] = []
    while not stop_request:
        observer.spin(0.2)
        code = sim.poll()
        if observer.health is not None:
            progress.show(observer.health, final=code is not None)
            tick = int(_health_values(observer.health)[0].get('tick', -1))
            if tick != last_tick:
                last_tick, last_change = tick, time.monotonic()
        if code is not None:
            return '' if code == X.OK else f'the simulator failed: {processes.describe_exit(sim)}'
        dead = [c for c in children if c is not sim and c.poll() is not None and c not in reported]
        for child in dead:
            reported.append(child)
            what = processes.describe_exit(child) + f' (log: {child.log_path})'
            if options.on_node_exit == ABORT_ON_EXIT or child.name == topics.RECORDER:
                return 'node died during the flight: ' + what
            _say(f'\nformation fly: node exited during the flight: {what}; going on '
                  '(--on-node-exit continue)', file=sys.stderr, flush=True)
            if options.respawn and child.agents:
                lives = sum(1 for c in children if c.name == child.name)
                again = processes.Child(child.name, child.argv,
                                        child.log_path.with_name(f'{child.log_path.stem}.{lives}.log'),
                                        agents=child.agents)
                children.append(processes.start(again, env, keep_fds=keep_fds))
                _say(f'formation fly: respawned {child.name} (log: {again.log_path})',
                      file=sys.stderr, flush=True)
        if time.monotonic() - last_change > options.stall_timeout:
            waiting = ''
            if observer.health is not None:
                _, vehicles = _health_values(observer.health)
                late = [a for a in scenario.agents
                        if int(vehicles.get(a, {}).get('last_command_tick', -1)) < last_tick]
                waiting = f'; no command for tick {last_tick} from ' + ', '.join(late) if late else ''
            return f'no simulation progress for {options.stall_timeout:g} s at tick {last_tick}{waiting}'
    return ''
