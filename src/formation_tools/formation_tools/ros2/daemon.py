"""The discovery cache of the ``ros2`` subset, in the spirit of ros2cli's daemon.

A DDS participant needs a few seconds to hear every peer; a CLI call that discovers
the graph itself pays them every time. The daemon is one long-lived process per ROS
environment (domain, RMW, discovery settings, workspace) holding one hidden node that
stays discovered; verbs ask it over a Unix socket (one JSON request and one JSON answer
per connection) and answer at once. It is started on first use (``ros2 daemon start``
does it explicitly), answers once it has been up GRAPH_SETTLE, stops on ``ros2 daemon
stop``, SIGTERM or SIGINT, and exits by itself after IDLE_LIMIT without a request.

Run as ``python -m formation_tools.ros2.daemon SOCKET``: it prints ``ready`` on stdout
once it listens, which is how the client that started it knows (no polling).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from formation_tools import transport
from formation_tools.ros2.api import (
    CALL_LIMIT,
    GRAPH_LIMIT,
    Endpoint,
    NodeInterfaces,
    Ros2Error,
    Session,
    interfaces_of,
)

DIR_ENV = 'FORMATION_ROS2_DAEMON_DIR'
"""where the daemons' sockets and logs live (default $XDG_RUNTIME_DIR or /tmp, per user)"""
IDLE_ENV = 'FORMATION_ROS2_DAEMON_IDLE'
IDLE_LIMIT = 7200.0
"""[s] a daemon without a request this long exits"""
START_LIMIT = 20.0
"""[s] longest wait for a new daemon to listen"""
ANSWER_LIMIT = GRAPH_LIMIT + 2 * CALL_LIMIT + 5.0
"""[s] longest wait for an answer (discovery, then a service call)"""
ENVIRONMENT = ('ROS_DOMAIN_ID', transport.RMW_ENV, 'ROS_LOCALHOST_ONLY', transport.DISCOVERY_RANGE_ENV,
               'ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER', *transport.CONFIGURATION_ENVS, 'AMENT_PREFIX_PATH')
"""what a daemon's view depends on: one daemon per combination"""


def daemon_dir() -> Path:
    """The directory of this user's daemon sockets (made private if new)."""
    base = os.environ.get(DIR_ENV) or os.environ.get('XDG_RUNTIME_DIR') or '/tmp'
    path = Path(base) / f'formation-ros2-{os.getuid()}'
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    return path


def socket_path() -> Path:
    """The socket of this environment's daemon."""
    key = '\0'.join(f'{k}={os.environ.get(k, "")}' for k in ENVIRONMENT)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return daemon_dir() / f'daemon-{os.environ.get("ROS_DOMAIN_ID", "0")}-{digest}.sock'


SUN_PATH_MAX = 108
"""bytes of an AF_UNIX socket address on Linux, its terminating NUL included"""


@contextlib.contextmanager
def unix_address(path: Path) -> Iterator[str]:
    """The address to bind or connect the socket file ``path`` by: the path itself, or,
    when it is longer than an AF_UNIX address may be (a deep temporary directory), the same
    file reached through an open descriptor of its directory."""
    text = str(path)
    if len(os.fsencode(text)) < SUN_PATH_MAX:
        yield text
        return
    directory = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        yield f'/proc/self/fd/{directory}/{path.name}'
    finally:
        os.close(directory)


# -- client ----------------------------------------------------------------------------------
def _ask(path: Path, request: dict, limit: float = ANSWER_LIMIT) -> Any:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn, unix_address(path) as address:
        conn.settimeout(limit)
        conn.connect(address)
        conn.sendall(json.dumps(request).encode() + b'\n')
        data = b''
        while not data.endswith(b'\n'):
            chunk = conn.recv(1 << 16)
            if not chunk:
                raise ConnectionError('the daemon closed the connection without an answer')
            data += chunk
    answer = json.loads(data)
    if 'error' in answer:
        raise Ros2Error(answer['error'])
    return answer['result']


def running(path: Path | None = None) -> bool:
    """Whether this environment's daemon answers."""
    path = path or socket_path()
    try:
        _ask(path, {'method': 'ping'}, limit=5.0)
        return True
    except (OSError, ConnectionError, ValueError):
        return False


def start() -> bool:
    """Start this environment's daemon unless it runs; True if this call started it."""
    path = socket_path()
    with open(path.with_suffix('.lock'), 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one starter at a time
        if running(path):
            return False
        path.unlink(missing_ok=True)  # left by a daemon that was killed
        log = open(path.with_suffix('.log'), 'ab')
        child = subprocess.Popen([sys.executable, '-m', 'formation_tools.ros2.daemon', str(path)],
                                 stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=log,
                                 start_new_session=True, close_fds=True)
        log.close()
        assert child.stdout is not None
        ready, _, _ = select.select([child.stdout], [], [], START_LIMIT)
        line = child.stdout.readline() if ready else b''
        child.stdout.close()
        if line.strip() != b'ready':
            child.kill()
            raise Ros2Error(f'the ros2 daemon did not start within {START_LIMIT:g} s '
                            f'(its log: {path.with_suffix(".log")})')
        return True


def stop() -> bool:
    """Stop this environment's daemon; False if none was running."""
    path = socket_path()
    try:
        _ask(path, {'method': 'stop'}, limit=5.0)
    except (OSError, ConnectionError, ValueError):
        path.unlink(missing_ok=True)
        return False
    return True


def stop_all() -> int:
    """Stop every daemon of this user under daemon_dir() (any environment); how many."""
    stopped = 0
    for path in sorted(daemon_dir().glob('daemon-*.sock')):
        try:
            _ask(path, {'method': 'stop'}, limit=5.0)
            stopped += 1
        except (OSError, ConnectionError, ValueError):
            path.unlink(missing_ok=True)
    return stopped


class DaemonGraph:
    """The graph as the daemon sees it (:class:`formation_tools.ros2.api.Graph`)."""

    def __init__(self) -> None:
        self.path = socket_path()
        if not running(self.path):
            start()

    def _ask(self, method: str, **params: Any) -> Any:
        return _ask(self.path, {'method': method, **params})

    def nodes(self) -> list[tuple[str, str]]:
        """:meth:`Graph.nodes`, from the daemon."""
        return [(str(name), str(namespace)) for name, namespace in self._ask('nodes')]

    def topics(self) -> list[tuple[str, list[str]]]:
        """:meth:`Graph.topics`, from the daemon."""
        return [(n, t) for n, t in self._ask('topics')]

    def services(self) -> list[tuple[str, list[str]]]:
        """:meth:`Graph.services`, from the daemon."""
        return [(n, t) for n, t in self._ask('services')]

    def endpoints(self, topic: str) -> tuple[list[Endpoint], list[Endpoint]]:
        """:meth:`Graph.endpoints`, from the daemon."""
        pubs, subs = self._ask('endpoints', topic=topic)
        return [Endpoint(**e) for e in pubs], [Endpoint(**e) for e in subs]

    def node_interfaces(self, node: str) -> NodeInterfaces:
        """:meth:`Graph.node_interfaces`, from the daemon."""
        return NodeInterfaces(**{k: [(n, t) for n, t in v]
                                 for k, v in self._ask('node_interfaces', node=node).items()})

    def call(self, service: str, service_type: str, request: dict) -> dict:
        """:meth:`Graph.call`, made by the daemon."""
        return self._ask('call', service=service, service_type=service_type, request=request)


# -- server ----------------------------------------------------------------------------------
class _Server:
    def __init__(self, session: Session) -> None:
        self.session = session
        self.settled = False
        self.stopping = False

    def wait_settled(self) -> None:
        if not self.settled:
            self.session.settle()
            self.settled = True

    def handle(self, request: dict) -> Any:
        method = request.get('method')
        if method == 'ping':
            return {'pid': os.getpid()}
        if method == 'stop':
            self.stopping = True
            return {'pid': os.getpid()}
        self.wait_settled()
        session, node = self.session, self.session.node
        if method == 'nodes':
            return node.get_node_names_and_namespaces()  # the daemon's own too, as ros2cli's
        if method == 'topics':
            return [(n, list(t)) for n, t in node.get_topic_names_and_types()]
        if method == 'services':
            return [(n, list(t)) for n, t in node.get_service_names_and_types()]
        if method == 'endpoints':
            topic = request['topic']
            return ([Endpoint.of(i).__dict__ for i in node.get_publishers_info_by_topic(topic)],
                    [Endpoint.of(i).__dict__ for i in node.get_subscriptions_info_by_topic(topic)])
        if method == 'node_interfaces':
            return interfaces_of(node, request['node']).__dict__
        if method == 'call':
            return session.call(request['service'], request['service_type'], request['request'])
        raise Ros2Error(f'unknown daemon request {method!r}')


def serve(path: Path) -> None:
    """Listen on ``path`` until stopped or idle for IDLE_LIMIT."""
    idle_limit = float(os.environ.get(IDLE_ENV, IDLE_LIMIT))
    stop_signal: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda number, _frame: stop_signal.append(number))
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    with unix_address(path) as address:
        listener.bind(address)
    listener.listen(16)
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    with Session(f'_ros2cli_daemon_{domain}_{os.getpid()}', catch_sigint=False) as session:
        server = _Server(session)
        sys.stdout.write('ready\n')
        sys.stdout.flush()
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        last_request = time.monotonic()
        while not stop_signal and not server.stopping:
            if time.monotonic() - last_request > idle_limit:
                break
            session.spin(0.02)
            readable, _, _ = select.select([listener], [], [], 0)
            if not readable:
                continue
            conn, _ = listener.accept()
            last_request = time.monotonic()
            with conn:
                conn.settimeout(5.0)
                try:
                    data = b''
                    while not data.endswith(b'\n'):
                        chunk = conn.recv(1 << 16)
                        if not chunk:
                            break
                        data += chunk
                    try:
                        answer = {'result': server.handle(json.loads(data))}
                    except Ros2Error as exc:
                        answer = {'error': str(exc)}
                    conn.sendall(json.dumps(answer).encode() + b'\n')
                except (OSError, ValueError, KeyError) as exc:
                    print(f'ros2 daemon: bad request: {exc}', file=sys.stderr)
    listener.close()
    path.unlink(missing_ok=True)


def main() -> None:
    """The daemon process: serve the graph on the socket given as the one argument."""
    if len(sys.argv) != 2:
        sys.exit('usage: python -m formation_tools.ros2.daemon SOCKET')
    serve(Path(sys.argv[1]))
    # no DDS teardown (Fast DDS 2.14 can deadlock in it; formation_ros.spin)
    from formation_ros.spin import exit_now
    exit_now(0)


if __name__ == '__main__':
    main()
