"""Child processes of a run: each in its own process group, stopped with escalation.

Stopping sends SIGINT to the child's whole group (what Ctrl-C does in a shell), then
SIGTERM, then SIGKILL, each after a bounded wait, and reaps the child, so no process
of a run outlives it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO


@dataclass
class Child:
    """One node process of a run."""

    name: str
    """fully qualified node name, e.g. /uav1/agent"""
    argv: list[str]
    log_path: Path
    process: subprocess.Popen | None = None
    log: IO[bytes] | None = field(default=None, repr=False)
    stop_signal: str = ''
    """the signal that finally stopped it, empty if it exited on its own"""

    @property
    def pid(self) -> int:
        return self.process.pid if self.process else -1

    def poll(self) -> int | None:
        return self.process.poll() if self.process else None


def start(child: Child, env: dict[str, str]) -> Child:
    """Start ``child`` in a new session (own process group), output to its log."""
    child.log_path.parent.mkdir(parents=True, exist_ok=True)
    child.log = open(child.log_path, 'wb')
    child.process = subprocess.Popen(child.argv, env=env, stdin=subprocess.DEVNULL,
                                     stdout=child.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
    return child


def _signal_group(child: Child, sig: int) -> None:
    try:
        os.killpg(child.process.pid, sig)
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
    live = [c for c in children if c.process is not None]
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, term_grace), (signal.SIGKILL, 5.0)):
        pending = [c for c in live if c.process.poll() is None or _group_alive(c.process.pid)]
        if not pending:
            break
        for child in pending:
            if child.process.poll() is None:
                child.stop_signal = signal.Signals(sig).name
            _signal_group(child, sig)
        deadline = time.monotonic() + wait
        for child in pending:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                child.process.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                pass
    for child in live:
        if child.log is not None and not child.log.closed:
            child.log.close()


def describe_exit(child: Child) -> str:
    code = child.poll()
    if code is None:
        return f'{child.name}: still running'
    if code < 0:
        return f'{child.name}: killed by {signal.Signals(-code).name}'
    how = f' (after {child.stop_signal})' if child.stop_signal else ''
    return f'{child.name}: exited with code {code}{how}'
