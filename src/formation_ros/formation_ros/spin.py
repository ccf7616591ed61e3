"""How every formation node process runs: one node, the events executor, clean shutdown.

Shaped like Jazzy's demo_nodes_py talker: build the node, spin, and whatever ends the
spin (Ctrl-C, SIGTERM, the node finishing its job) leads to the same ``finally``:
publishers get a bounded moment to have their last samples acknowledged, then the
node is destroyed and the context shut down.
"""

from __future__ import annotations

import gc
from typing import Callable

import rclpy
import rclpy.logging
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

ACK_TIMEOUT = Duration(seconds=10.0)
"""longest wait, at a normal end, for subscribers (the recorder) to acknowledge the last samples"""
SPIN_SLICE = 1.0
"""[s] longest wait of one spin_once; the loop wakes on every event anyway"""


def run(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node and spin it; returns the process exit code.

    A node with a ``done`` future (see :class:`rclpy.task.Future`) spins until it
    completes; its result, if an int, is the exit code. A node whose parameters
    cannot work raises ValueError (or OSError, for its files) when made: logged,
    exit code 2.
    """
    rclpy.init(args=args)
    node: Node | None = None
    code = 0
    try:
        try:
            node = make_node()
        except (ValueError, OSError) as exc:
            rclpy.logging.get_logger('formation').error(f'cannot start: {exc}')
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        # Everything made so far (modules, the node) lives for the whole run: keep it out
        # of the cyclic collector, whose full passes over it cost milliseconds at random
        # ticks (deadline misses in free-running mode).
        gc.freeze()
        done = getattr(node, 'done', None)
        # EventsExecutor.spin() and spin_until_future_complete() without a timeout
        # (rclpy 7.1.6 wheels) never return and ignore SIGINT/SIGTERM; spin_once with a
        # timeout works and raises ExternalShutdownException on a signal.
        while done is None or not done.done():
            executor.spin_once(timeout_sec=SPIN_SLICE)
        result = done.result()
        code = result if isinstance(result, int) else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            # After a signal rclpy has already shut the context down: nothing to flush.
            if node.context.ok():
                for publisher in node.publishers:
                    publisher.wait_for_all_acked(ACK_TIMEOUT)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
