"""A node offers what others wait on only once its own inputs are matched.

The simulator starts the run when it sees every agent's command publisher, and an agent
waits up to FIRST_CONTACT for a neighbour it never heard while the simulator gives its
command only ``command_timeout``. So an agent creates its command publisher (the leader
node its centroid-input publisher) only once each of its input subscriptions has a
matched publisher, or the run is seen to have begun (a restarted node must not wait for a
dead peer). Across hosts this is what makes the simulator's start wait for the slowest
link's discovery instead of declaring the first agent behind it lost.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.subscription import Subscription

POLL = 0.02
"""[s] wall period of the check (stops once done)"""
REPORT_AFTER = 5.0
"""[s] waiting this long, the node logs which inputs have no publisher yet"""


class WhenMatched:
    """Calls ``then()`` once, when every subscription of ``inputs`` is matched or
    :meth:`begun` is called (whichever comes first)."""

    def __init__(self, node: Node, inputs: Sequence[Subscription], then: Callable[[], None]) -> None:
        self.node, self.inputs, self.then = node, list(inputs), then
        self.done = False
        self.since = time.monotonic()
        self.reported = False
        self.timer = node.create_timer(POLL, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def missing(self) -> list[str]:
        """The input topics with no publisher yet."""
        return [s.topic_name for s in self.inputs if s.get_publisher_count() == 0]

    def poll(self) -> None:
        """Timer: go once every input is matched; say once which are missing if that takes long."""
        missing = self.missing()
        if not missing:
            self.begun()
        elif not self.reported and time.monotonic() - self.since > REPORT_AFTER:
            self.reported = True
            self.node.get_logger().info('waiting for a publisher of: ' + ', '.join(missing))

    def begun(self) -> None:
        """The inputs are matched, or the run is under way: offer the outputs now."""
        if self.done:
            return
        self.done = True
        self.timer.cancel()
        self.node.destroy_timer(self.timer)
        self.then()
