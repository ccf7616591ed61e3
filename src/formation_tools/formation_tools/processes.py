"""Child processes of a run: each in its own process group, stopped with escalation.

Stopping sends SIGINT to the child's whole group (what Ctrl-C does in a shell), then
SIGTERM, then SIGKILL, each after a bounded wait, and reaps the child, so no process
of a run outlives it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from formation_ros.exit_codes import NODE_CODES
from formation_ros.spin import PARENT_ENV


@dataclass
class Child:
    """One node process of a run."""

    name: str
    """fully qualified node name, e.g. /uav1/agent; for composed agents, group_name()"""
    argv: list[str]
    log_path: Path
    agents: tuple[str, ...] = ()
    """the agents whose nodes it runs (none: the simulator, the leader...)"""
    process: subprocess.Popen | None = None
    log: IO[bytes] | None = field(default=None, repr=False)
    stop_signal: str = ''
    """the signal that finally stopped it, empty if it exited on its own"""

    @property
    def pid(self) -> int:
        """The process id (-1 before it starts)."""
        return self.process.pid if self.process else -1

    def poll(self) -> int | None:
        """Its exit code, or None while it runs (or before it starts)."""
        return self.process.poll() if self.process else None


def last_errors(log_path: Path, count: int = 5) -> list[str]:
    """The last ``count`` ERROR or FATAL lines of a node's log (what a failure summary shows)."""
    try:
        lines = log_path.read_text(errors='replace').splitlines()
    except OSError:
        return []
    return [line for line in lines if line.startswith(('[ERROR]', '[FATAL]'))][-count:]


def start(child: Child, env: dict[str, str], keep_fds: tuple[int, ...] = ()) -> Child:
    """Start ``child`` in a new session (own process group), output to its log;
    ``keep_fds`` stay open in it (the run's domain lock). Its PARENT_ENV makes a node ask
    the kernel for SIGTERM when this process dies, so even a SIGKILLed orchestrator
    leaves no node behind."""
    child.log_path.parent.mkdir(parents=True, exist_ok=True)
    child.log = open(child.log_path, 'wb')
    child.process = subprocess.Popen(child.argv, env={**env, PARENT_ENV: str(os.getpid())},
                                     stdin=subprocess.DEVNULL, stdout=child.log,
                                     stderr=subprocess.STDOUT, start_new_session=True,
                                     pass_fds=keep_fds)
    return child


def group_name(agents: tuple[str, ...] | list[str]) -> str:
    """The name of a process of composed agents: "agents[uav1,uav2,uav3]"."""
    return f'agents[{",".join(agents)}]'


def node_of(argv: list[str]) -> str:
    """A readable name of a node process from its command line: "/uav2/agent", "/sim",
    "agents[uav1,uav2]"..."""
    text = ' '.join(argv)
    group = [i for i, a in enumerate(argv) if 'formation_agent' in text and a.rsplit('/', 1)[-1] == 'agents']
    if group:  # ros2 run formation_agent agents A B ..., or the script's path and A B ...
        names = argv[group[0] + 1:]
        return group_name(names[:names.index('--ros-args')] if '--ros-args' in names else names)
    for package, node in (('formation_agent', 'agent'), ('formation_sim', 'sim'),
                          ('formation_leader', 'leader'), ('formation_log', 'recorder'),
                          ('formation_live', 'live')):
        if package in text:
            ns = next((a.split(':=', 1)[1] for a in argv if a.startswith('__ns:=')), '')
            return f'{ns.rstrip("/")}/{node}'
    return text[:80] or '?'



def _signal_group(process: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(process.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False
    except PermissionError:
        return True


def stop(children: list[Child], grace: float = 3.0, term_grace: float = 1.5) -> None:
    """Stop every child: SIGINT, then SIGTERM after ``grace`` s, SIGKILL after ``term_grace`` s.

    Returns once every child is reaped and its process group is gone.
    """
    live = [(c, c.process) for c in children if c.process is not None]
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, term_grace), (signal.SIGKILL, 5.0)):
        pending = [(c, p) for c, p in live if p.poll() is None or _group_alive(p.pid)]
        if not pending:
            break
        for child, process in pending:
            if process.poll() is None:
                if sig == signal.SIGKILL:
                    dump_stacks(child)
                child.stop_signal = signal.Signals(sig).name
            _signal_group(process, sig)
        deadline = time.monotonic() + wait
        for _child, process in pending:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                process.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                pass
    for child in children:
        if child.log is not None and not child.log.closed:
            child.log.close()


def dump_stacks(child: Child) -> None:
    """Append the Python and native stacks of a child that ignored SIGINT and SIGTERM to
    its log (py-spy, bounded), so that a hang at shutdown names where it hangs."""
    spy = shutil.which('py-spy')
    if spy is None or child.log is None:
        return
    try:
        out = subprocess.run([spy, 'dump', '--native', '--pid', str(child.pid)],
                             capture_output=True, text=True, timeout=20)
        text = out.stdout + out.stderr
        if shutil.which('gdb'):
            g = subprocess.run(['gdb', '-p', str(child.pid), '-batch', '-ex', 'thread apply all bt'],
                               capture_output=True, text=True, timeout=60)
            text += g.stdout[-60000:]
    except (OSError, subprocess.TimeoutExpired) as exc:
        text = f'py-spy failed: {exc}'
    child.log.write(f'\n[formation] still running after SIGINT and SIGTERM; stacks:\n{text}\n'
                    .encode())
    child.log.flush()


def describe_exit(child: Child) -> str:
    """How a child ended, in words: exit code, or the signal that killed it."""
    code = child.poll()
    if code is None:
        return f'{child.name}: still running'
    if code < 0:
        return f'{child.name}: killed by {signal.Signals(-code).name}'
    how = f' (after {child.stop_signal})' if child.stop_signal else ''
    meaning = f' ({NODE_CODES[code]})' if code and code in NODE_CODES else ''
    return f'{child.name}: exited with code {code}{meaning}{how}'
