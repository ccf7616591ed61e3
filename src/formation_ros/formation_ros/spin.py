"""How every formation node process runs: its node (or, composed, several agent nodes),
one events executor, an exit that always completes.

Shaped like Jazzy's demo_nodes_py talker (build the node, spin, clean up), with one
difference that matters: the process ends with ``os._exit`` after flushing instead of
destroying its DDS entities. Destroying them at the end of a flight deadlocks Fast DDS
2.14 now and then (measured: 2 of 6 back-to-back 32-agent flights, before this change):
a receive thread that processes a peer's endpoint removal holds the PDP mutex and waits
in ``ResourceEvent::unregister_timer`` for the event thread, which waits for that mutex
in ``PDP::check_remote_participant_liveliness`` (eProsima/Fast-DDS#6502, open; stacks in
docs/faults.md). The main thread then blocks in ``destroy_node`` forever and ignores
SIGINT and SIGTERM. A process that exits without tearing down sends no endpoint
removals, so its peers never enter that path either; they see it go by lease expiry,
which the event thread handles alone. What the teardown would have done is done
explicitly: the node's ``close()`` (the recorder finalizes its file), the publishers'
last samples acknowledged (bounded), the output flushed. The shared-memory segments the
process leaves are removed by :mod:`formation_tools.transport.fastdds_shm` (``formation fly`` does it).

Stop signals (SIGINT, SIGTERM, SIGHUP) are handled here, not by rclpy, so the context
stays valid until the flush is over; a second stop signal exits at once, and a C-level
watchdog (``faulthandler``) ends the process with its stacks printed if the flush ever
hangs.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import NoReturn

import rclpy
import rclpy.logging
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from formation_ros.exit_codes import BAD_PARAMETERS, OK

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
SPIN_SLICE = 0.2
"""[s] longest wait of one spin_once: the stop flag is looked at this often when idle"""
ACK_TIMEOUT = 10.0
"""[s] longest wait, at a normal end, for subscribers (the recorder) to acknowledge the
last samples of every publisher (one deadline for all)"""
ACK_TIMEOUT_STOPPED = 1.0
"""[s] the same wait after a stop signal: with the drain, well inside the orchestrator's
SIGINT grace (formation_tools.processes.stop, 3 s)"""
DRAIN_LIMIT = 2.0
"""[s] longest time spent handling what is still queued after a stop signal"""
WATCHDOG = 20.0
"""[s] from the end of spinning to a forced exit (stacks dumped, exit code FAILED)"""


class _Stop:
    """The stop signals received so far; a second one exits at once."""

    def __init__(self) -> None:
        self.signals: list[int] = []

    def __call__(self, signum: int, _frame: object) -> None:
        self.signals.append(signum)
        if len(self.signals) > 1:
            exit_now(OK)

    def install(self) -> None:
        for sig in STOP_SIGNALS:
            signal.signal(sig, self)


def exit_now(code: int) -> NoReturn:
    """End the process at once with ``code``, output flushed, no DDS teardown (see above)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def run(make_node: Callable[[], Node | Sequence[Node]], args: list[str] | None = None) -> NoReturn:
    """Create the node (or the nodes of a composed process), spin them on one events
    executor until done or stopped, flush, and end the process.

    A node with a ``done`` future (see :class:`rclpy.task.Future`) spins until it
    completes; its result, if an int, is the exit code (only a single node has one). A node
    may have ``close()``, called before the flush (the recorder finalizes its file there);
    an int it returns is the exit code of a run that did not fail otherwise. A node whose
    parameters cannot work raises ValueError (or OSError, for its files) when made:
    logged, exit code BAD_PARAMETERS. Never returns.
    """
    stop = _Stop()
    stop.install()
    _follow_parent()
    _scheduling()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        made = make_node()
    except (ValueError, OSError) as exc:
        rclpy.logging.get_logger('formation').error(f'cannot start: {exc}')
        exit_now(BAD_PARAMETERS)
    nodes = [made] if isinstance(made, Node) else list(made)
    executor = EventsExecutor()
    for node in nodes:
        executor.add_node(node)
    # Everything made so far (modules, the nodes) lives for the whole run: keep it out of
    # the cyclic collector, whose full passes over it cost milliseconds at random ticks.
    gc.freeze()
    done = getattr(nodes[0], 'done', None) if len(nodes) == 1 else None
    until = done if done is not None else Future()  # a group of nodes: until stopped
    code = OK
    try:
        # One call handles every event of a slice in C++ (not one spin_once per message).
        # EventsExecutor.spin() and spin_until_future_complete() without a timeout (rclpy
        # 7.1.6 wheels) never return; with one they do, at the latest after the slice.
        while not stop.signals and not until.done():
            executor.spin_until_future_complete(until, timeout_sec=SPIN_SLICE)
        if done is not None and done.done() and isinstance(done.result(), int):
            code = done.result()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    faulthandler.dump_traceback_later(WATCHDOG, exit=True)
    if stop.signals:
        _drain(executor, nodes)
    for node in nodes:
        close = getattr(node, 'close', None)
        closed = close() if close is not None else None
        if isinstance(closed, int) and code == OK:
            code = closed
    # One deadline for all publishers: a subscriber whose process already ended (the
    # simulator, a neighbour, stopped at the same time) never acknowledges, and its
    # endpoint lingers until its lease expires; a wait per publisher added up past the
    # orchestrator's SIGINT grace (1 flight in 7 ended with SIGTERM, bench/soak.py).
    deadline = time.monotonic() + (ACK_TIMEOUT_STOPPED if stop.signals else ACK_TIMEOUT)
    for publisher in (pub for node in nodes for pub in node.publishers):
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            break
        publisher.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))
    exit_now(code)


PARENT_ENV = 'FORMATION_PARENT_PID'
"""Set by the orchestrator (formation_tools.processes) for every node it starts."""
_PR_SET_PDEATHSIG = 1


def _follow_parent() -> None:
    """Under ``formation fly``: SIGTERM from the kernel when the orchestrator dies, so that
    no node outlives its run (also when the orchestrator is SIGKILLed)."""
    parent = os.environ.get(PARENT_ENV)
    if not parent:
        return
    import ctypes
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != int(parent):  # it died before the request took effect
        exit_now(OK)


SCHEDULING_ENV = 'FORMATION_SCHEDULING'
"""``batch``: run the node as a batch task (formation fly sets it in lockstep)."""


def _scheduling() -> None:
    """SCHED_BATCH when asked: no wake-up preemption, so a node woken by a message does not
    preempt the one that sent it. In lockstep nobody waits on wall-clock deadlines and
    every node is woken several times a tick; measured +40 % real-time factor at 16 agents
    (docs/performance.md). Free-running keeps the normal policy: there latency counts."""
    if os.environ.get(SCHEDULING_ENV) == 'batch':
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))


def _drain(executor: Executor, nodes: list[Node]) -> None:
    """Handle what is still queued (the recorder's last messages), bounded: until a
    slice passes without the nodes' ``activity`` counts changing."""
    counters = [c for c in (getattr(node, 'activity', None) for node in nodes) if c is not None]
    if not counters:
        return

    def activity() -> int:
        return sum(count() for count in counters)

    deadline = time.monotonic() + DRAIN_LIMIT
    before = -1
    while time.monotonic() < deadline and activity() != before:
        before = activity()
        executor.spin_once(timeout_sec=0.05)

