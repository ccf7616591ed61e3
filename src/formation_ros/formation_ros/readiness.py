"""A node offers what others wait on only once its own inputs and outputs are matched.

The simulator starts the run when it sees every agent's command publisher, and an agent
waits up to FIRST_CONTACT for a neighbour it never heard while the simulator gives its
command only ``command_timeout``. So an agent creates its command publisher (the leader
node its centroid-input publisher) only once each of its input subscriptions has a
matched publisher *and* its own consensus publisher is matched by every node that reads
it, or the run is seen to have begun (a restarted node must not wait for a dead peer).
The leader node offers /formation/reference once the leader agent is matched to its
centroid input, and the simulator's ``~/start`` waits until every agent is matched to its
odometry and status; the orchestrator starts the run when it sees all of that.

Both sides count: DDS matches a pair once on each side, each from the other side's
endpoint announcement, and on a loaded host those can arrive apart. A sample written
before its writer knows a reader reaches that reader only later, from the transient-local
history, so the start waits for the writer side too. A publisher counts as heard by its
listeners once the local graph shows a subscription of each listener node on its topic and
the publisher is matched by at least that many subscriptions. Across hosts this is what
makes the simulator's start wait for the slowest link's discovery instead of declaring
the first agent behind it lost.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

from formation_ros import topics

POLL = 0.02
"""[s] wall period of the check (stops once done)"""
REPORT_AFTER = 5.0
"""[s] waiting this long, the node logs which inputs have no publisher yet"""

NOT_READY = 'not ready: '
"""how the simulator's ~/start begins its refusal while an agent does not hear it yet"""
ALREADY_RUNNING = 'already running'
"""the simulator's ~/start answer once the run has started"""

Output = tuple[Publisher, Sequence[str]]
"""a publisher and the full names of the nodes that must be matched to it"""


def unheard(node: Node, publisher: Publisher, listeners: Sequence[str]) -> list[str]:
    """The ``listeners`` (full node names) ``publisher`` is not matched to yet, in words."""
    topic = publisher.topic_name
    subscribers = _subscribers(node, topic)
    out = [f'{listener} on {topic}' for listener in listeners if listener not in subscribers]
    if not out and publisher.get_subscription_count() < len(listeners):
        out.append(f'the subscriptions of {topic} this writer has not matched yet')
    return out


def unsubscribed(node: Node, names: Sequence[str], subscriber: str) -> list[str]:
    """The topics of ``names`` that the node ``subscriber`` (full name) has no subscription
    on yet, as the graph shows it, in words; nothing while ``subscriber`` is not in the graph
    (an optional node, such as a recorder a hand start leaves out, is not waited for)."""
    present = {topics.node_name(ns, n) for n, ns in node.get_node_names_and_namespaces()}
    if subscriber not in present:
        return []
    return [f'{subscriber} on {topic}' for topic in names if subscriber not in _subscribers(node, topic)]


def _subscribers(node: Node, topic: str) -> set[str]:
    """Full names of the nodes the graph shows subscribed to ``topic``."""
    return {topics.node_name(s.node_namespace, s.node_name)
            for s in node.get_subscriptions_info_by_topic(topic)}


class WhenMatched:
    """Calls ``then()`` once, when every subscription of ``inputs`` is matched and every
    publisher of ``outputs`` is matched by its listeners, or :meth:`begun` is called
    (whichever comes first)."""

    def __init__(self, node: Node, inputs: Sequence[Subscription], then: Callable[[], None],
                 outputs: Sequence[Output] = ()) -> None:
        self.node, self.inputs, self.outputs, self.then = node, list(inputs), list(outputs), then
        self.done = False
        self.since = time.monotonic()
        self.reported = False
        self.timer = node.create_timer(POLL, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def missing(self) -> list[str]:
        """What is not matched yet, in words: input topics with no publisher, and listeners
        an output is not matched to."""
        out = [f'a publisher of {s.topic_name}' for s in self.inputs if s.get_publisher_count() == 0]
        for publisher, listeners in self.outputs:
            out += unheard(self.node, publisher, listeners)
        return out

    def poll(self) -> None:
        """Timer: go once everything is matched; say once what is missing if that takes long."""
        missing = self.missing()
        if not missing:
            self.begun()
        elif not self.reported and time.monotonic() - self.since > REPORT_AFTER:
            self.reported = True
            self.node.get_logger().info('waiting for ' + ', '.join(missing))

    def begun(self) -> None:
        """Everything is matched, or the run is under way: offer the outputs now."""
        if self.done:
            return
        self.done = True
        self.timer.cancel()
        self.node.destroy_timer(self.timer)
        self.then()
