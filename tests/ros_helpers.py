"""Helpers for tests with real node processes: own ROS domain, bounded waits, cleanup."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from conftest import scenario_text, shipped

TEST_DOMAINS = range(150, 230)
"""the tests' ROS domains (formation fly's own picks are 1-101)"""


def _worker_domains() -> range:
    """This pytest process's share of TEST_DOMAINS: with pytest-xdist each worker (gw0,
    gw1, ...) has its own slice, so flights running side by side never share a domain."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
    index = int(worker[2:]) if worker.startswith('gw') else 0
    size = len(TEST_DOMAINS) // count
    return TEST_DOMAINS[index * size:(index + 1) * size]


_DOMAINS = _worker_domains()
_NEXT_DOMAIN = [os.getpid() % len(_DOMAINS)]


def fresh_domain() -> int:
    """A ROS domain for one test, the next of this worker's slice of TEST_DOMAINS."""
    _NEXT_DOMAIN[0] = (_NEXT_DOMAIN[0] + 1) % len(_DOMAINS)
    return _DOMAINS[_NEXT_DOMAIN[0]]


def ros_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'PYTHONUNBUFFERED': '1'})
    return env


def short_scenario(tmp_path: Path, duration: float, name: str = 'paper_cyclic') -> Path:
    path = tmp_path / f'{name}_{duration:g}s.yaml'
    path.write_text(scenario_text(shipped(name, {'timing.duration': duration})))
    return path


def processes_mentioning(text: str) -> list[str]:
    """Command lines of live processes that contain ``text`` (zombies excluded)."""
    return [cmd for _, cmd in _live_processes(text)]


def pids_mentioning(*texts: str) -> list[int]:
    """Pids of live processes whose command line contains every one of ``texts``."""
    return [pid for pid, cmd in _live_processes(texts[0]) if all(t in cmd for t in texts)]


def _live_processes(text: str) -> list[tuple[int, str]]:
    out = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            stat = (entry / 'stat').read_text()
            if stat.rsplit(')', 1)[1].split()[0] == 'Z':
                continue
            cmd = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if text in cmd:
            out.append((int(entry.name), cmd))
    return out


def wait_for(predicate, limit: float, what: str, step: float = 0.1):
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError(f'timed out after {limit:g} s waiting for {what}')


def wait_for_run_start(run_dir: Path, limit: float = 90.0) -> None:
    """Until the simulator of a `formation fly` into ``run_dir`` has started the run."""
    sim_log = run_dir / 'logs' / 'sim.log'
    wait_for(lambda: sim_log.is_file() and 'run_started' in sim_log.read_text(), limit,
             'the run to start')


FLY_LIMIT = 240.0
"""Longest a test's flight may take to its end [s] (the longest shipped one takes ~60 s)"""
STOP_LIMIT = 60.0
"""Longest a flight may take to stop after Ctrl-C [s] (it takes about 2 s)"""


def fly_command(scenario: Path | str, run_dir: Path, *options: str, domain: int) -> list[str]:
    """``formation fly SCENARIO --out RUN_DIR --domain DOMAIN OPTIONS...``"""
    return ['formation', 'fly', str(scenario), '--out', str(run_dir), '--domain', str(domain), *options]


def fly(scenario: Path | str, run_dir: Path, *options: str, domain: int | None = None,
        limit: float = FLY_LIMIT) -> subprocess.CompletedProcess:
    """``formation fly`` to its end (a fresh domain unless ``domain``), output captured."""
    domain = fresh_domain() if domain is None else domain
    return subprocess.run(fly_command(scenario, run_dir, *options, domain=domain), capture_output=True,
                          text=True, timeout=limit)


@dataclass
class Flight:
    """A ``formation fly`` running in its own session (see :func:`flying`)."""

    process: subprocess.Popen
    run_dir: Path
    domain: int

    @property
    def env(self) -> dict[str, str]:
        """The environment of a process that joins the flight's domain."""
        return ros_env(self.domain)

    def finish(self, limit: float = FLY_LIMIT) -> tuple[str, str]:
        """Until the flight ends by itself; its stdout and stderr."""
        return self.process.communicate(timeout=limit)

    def interrupt(self, limit: float = STOP_LIMIT) -> tuple[str, str]:
        """Ctrl-C (SIGINT to its group), then until it ends; its stdout and stderr."""
        os.killpg(self.process.pid, signal.SIGINT)
        return self.finish(limit)


@contextmanager
def flying(scenario: Path | str, run_dir: Path, *options: str, domain: int | None = None,
           until_started: bool = True) -> Iterator[Flight]:
    """``formation fly`` started in its own session (a fresh domain unless ``domain``),
    stdout and stderr piped; with ``until_started``, entered once its simulator has started
    the run. Leaving stops it like Ctrl-C if it still runs, and SIGKILLs it and its nodes
    past ``STOP_LIMIT`` (``Flight.finish`` or ``Flight.interrupt`` end it first when the
    test wants its output)."""
    domain = fresh_domain() if domain is None else domain
    process = subprocess.Popen(fly_command(scenario, run_dir, *options, domain=domain),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        if until_started:
            wait_for_run_start(run_dir)
        yield Flight(process, run_dir, domain)
    finally:
        try:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGINT)
                process.wait(timeout=STOP_LIMIT)
        finally:
            terminate(process)


def terminate(process: subprocess.Popen) -> None:
    """SIGKILL ``process`` and its group (a child started in its own session), or the
    process alone when it leads no group, and reap it."""
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            try:
                process.kill()
            except ProcessLookupError:
                pass
        process.wait(timeout=10)


def interrupt_all(procs: list[subprocess.Popen], limit: float = 30.0) -> None:
    """SIGINT to the process group of each still running, then wait (SIGKILL past ``limit``)."""
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=limit)
        except subprocess.TimeoutExpired:
            terminate(p)


LEADER_SERVICES = {'formation': 'SetFormation', 'reference': 'SetReference', 'gains': 'SetGains'}


def leader_service(env: dict[str, str], name: str, values: str) -> str:
    """``ros2 service call /leader/set_<name>`` with ``values`` (YAML); the leader's response
    (the part after what ros2 echoes of the request)."""
    out = subprocess.run(['ros2', 'service', 'call', f'/leader/set_{name}',
                          f'formation_interfaces/srv/{LEADER_SERVICES[name]}', values],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.split('response:')[1]


def reply_start(reply: str) -> float:
    """The start [s] a leader's response reports: the one asked for, or its next tick when
    the request came later than that."""
    return float(reply.split('start=')[1].split(')')[0].split(',')[0])


_PTRACE_DETACH, _PTRACE_SEIZE, _PTRACE_INTERRUPT = 17, 0x4206, 0x4207
_WALL = 0x40000000
"""waitpid's __WALL: wait for any thread of another process traced by us"""
_MIDDLEWARE = re.compile(r'lib(fastrtps|fastdds|fastcdr|rmw|rcl(?!py))|typesupport')
"""the libraries of the ROS middleware below rclpy (rcl, rmw, Fast DDS, type support),
by file name"""
_STOP_ATTEMPTS = 1000
_STACK_READ = 1 << 20
"""[bytes] of the stopped thread's stack searched for return addresses"""


def stop_python_thread(pid: int, seconds: float) -> None:
    """Hold the main thread of process ``pid`` (its Python thread: every callback of its
    node) stopped for ``seconds`` while its other threads (Fast DDS's: they assert its
    liveliness, receive and acknowledge) run on: a node that is slow, not dead. A stop by
    ptrace, which stops the one thread it traces (SIGSTOP would stop them all).

    The thread is held only where a slow node's Python thread would be, in Python or in its
    executor's wait, never inside the middleware: stopped within a Fast DDS write it holds
    the writer's lock, the participant's one event thread blocks on it at that writer's
    next heartbeat, and with it stop the liveliness assertions of the whole process. The
    process is then not asserting, and its peers rightly find its lease lapsed (seen: a
    stop whose thread was in libfastrtps, ``leader_silent`` 0.52 s into it). So a stop that
    lands inside the middleware is let go at once and taken again a moment later."""
    import ctypes
    libc = ctypes.CDLL(None, use_errno=True)
    libc.ptrace.argtypes = [ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p]

    def ptrace(request: int) -> None:
        if libc.ptrace(request, pid, None, None) != 0:
            raise OSError(ctypes.get_errno(), f'ptrace({request:#x}, {pid})')

    code = _code_mappings(pid)
    for _ in range(_STOP_ATTEMPTS):
        ptrace(_PTRACE_SEIZE)
        try:
            ptrace(_PTRACE_INTERRUPT)
            os.waitpid(pid, _WALL)  # stopped
            inside = _in_middleware(pid, code)
            if not inside:
                time.sleep(seconds)  # the stall itself: the stimulus, not a wait for anything
        finally:
            ptrace(_PTRACE_DETACH)
        if not inside:
            return
        time.sleep(0.001)  # let it leave the middleware call (a write takes µs to ms)
    raise RuntimeError(f'process {pid}: its main thread was inside the ROS middleware at each of '
                       f'{_STOP_ATTEMPTS} stops')


def _code_mappings(pid: int) -> list[tuple[int, int, str]]:
    """(start, end, file name) of each executable mapping of process ``pid``."""
    mappings = []
    for line in Path(f'/proc/{pid}/maps').read_text().splitlines():
        fields = line.split()
        if len(fields) >= 6 and 'x' in fields[1]:
            start, end = (int(a, 16) for a in fields[0].split('-'))
            mappings.append((start, end, os.path.basename(fields[5])))
    return mappings


def _in_middleware(pid: int, code: list[tuple[int, int, str]]) -> bool:
    """Whether the stopped main thread of ``pid`` is within a call into the middleware: its
    instruction pointer, or a return address on its stack, is in one of its libraries (a
    stale word on the stack may say so too: then the stop is merely taken again)."""
    import numpy as np
    registers = Path(f'/proc/{pid}/task/{pid}/syscall').read_text().split()
    sp, pc = int(registers[-2], 16), int(registers[-1], 16)
    with open(f'/proc/{pid}/mem', 'rb') as memory:
        stack = b''
        while len(stack) < _STACK_READ:  # page by page: the stack ends at an unmapped page
            try:
                memory.seek(sp + len(stack))
                page = memory.read(4096 - (sp + len(stack)) % 4096)
            except OSError:
                break
            if not page:
                break
            stack += page
    words = np.append(np.frombuffer(stack[:len(stack) // 8 * 8], dtype='<u8'), np.uint64(pc))
    return any(bool(np.any((words >= start) & (words < end)))
               for start, end, name in code if _MIDDLEWARE.search(name))


class ProgressReader:
    """Reads a ``formation fly`` child's stdout in a thread (all of it, kept)."""

    PATTERN = re.compile(r'^t =\s+([0-9.]+) /')

    def __init__(self, process: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self.latest = -1.0
        self.changed = threading.Condition()
        self.thread = threading.Thread(target=self._read, args=(process,), daemon=True)
        self.thread.start()

    def _read(self, process: subprocess.Popen) -> None:
        assert process.stdout is not None
        for line in process.stdout:
            with self.changed:
                self.lines.append(line)
                match = self.PATTERN.match(line.strip())
                if match:
                    self.latest = float(match.group(1))
                self.changed.notify_all()
        with self.changed:
            self.latest = float('inf')  # the output ended
            self.changed.notify_all()

    def text(self) -> str:
        self.thread.join(timeout=30)
        return ''.join(self.lines)


def wait_for_progress(process: subprocess.Popen, seconds: float, limit: float = 240.0) -> ProgressReader:
    """Until ``formation fly``'s progress line (``t = ... / ... s``) shows simulation time
    ``seconds`` or more; the reader keeps everything the process prints."""
    reader = ProgressReader(process)
    deadline = time.monotonic() + limit
    with reader.changed:
        while reader.latest < seconds:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f'the flight never showed simulation time {seconds:g} s')
            reader.changed.wait(remaining)
    return reader


_FORGETFUL = '''
import sys
import rclpy
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters
from std_srvs.srv import Trigger
from formation_interfaces.srv import SetGains
from formation_ros.readiness import ALREADY_RUNNING


class Forgotten(Exception):
    """the response that rmw_fastrtps drops when it has not matched the client's reader yet"""


served = {}


def forgetful(name, answer, forget=True):
    def callback(request, response):
        served[name] = served.get(name, 0) + 1
        print(f'{name} {served[name]}', flush=True)
        if served[name] == 1 and forget:
            raise Forgotten  # before send_response: this request is never answered
        return answer(response)
    return callback


def parameter(response):
    response.values = [ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.5)]
    return response


def accepted(response):
    response.accepted, response.start = True, 5.0
    return response


def running(response):
    response.success, response.message = False, ALREADY_RUNNING
    return response


rclpy.init()
node = rclpy.create_node('forgetful', start_parameter_services=False)
node.create_service(GetParameters, '/forgetful/get_parameters', forgetful('get_parameters', parameter))
node.create_service(Trigger, '/forgetful/trigger', forgetful('trigger', lambda response: response))
node.create_service(SetGains, '/forgetful/set_gains', forgetful('set_gains', accepted))
node.create_service(Trigger, '/sim/start', forgetful('start', running, forget=sys.argv[1] == 'forget-start'))
while True:
    try:
        rclpy.spin_once(node, timeout_sec=1.0)
    except Forgotten:
        pass
'''


def forgetful_server(env: dict[str, str], forget_start: bool = True) -> subprocess.Popen:
    """A node ``/forgetful`` whose services drop their first answer, as rmw_fastrtps does when
    a new client's first request is served too early (docs/ros2-cli.md): a GetParameters
    (answers 1.5), a Trigger, a SetGains (accepts, start 5 s), and a ``/sim/start`` that
    answers "already running" (its first
    request unanswered unless not ``forget_start``). It prints ``<service> <n>`` for each
    request; stop it with SIGKILL and read them with :func:`served`."""
    return subprocess.Popen([sys.executable, '-c', _FORGETFUL, 'forget-start' if forget_start else 'answer-start'],
                            env=env, stdout=subprocess.PIPE, text=True, start_new_session=True)


def served(server: subprocess.Popen) -> list[str]:
    """The requests a :func:`forgetful_server` was sent, in order (it is killed first)."""
    server.send_signal(signal.SIGKILL)
    return [line for line in server.communicate(timeout=10)[0].split('\n') if line]
