"""Which peers DDS holds alive: the observation the lockstep watchdogs go by.

Every stream publisher offers AUTOMATIC liveliness with :data:`formation_ros.qos.LIVELINESS_LEASE`,
asserted by its process's DDS threads, not by the Python thread that may be busy; the
subscriptions the watchdogs wait on request the same lease. DDS then tells each such
subscription when a publisher's lease lapses (its process died or was stopped, its link
was cut) and when one comes back. A peer that kept a tick waiting is silent only once DDS
no longer holds it alive (formation_core.safety.silent), so lockstep never drops a live
peer that is merely slow.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.timer import Timer


class Liveliness:
    """Per peer, whether a publisher of its watched topic is alive (by DDS's liveliness)."""

    def __init__(self) -> None:
        self._alive: dict[str, int] = {}
        """peer -> publishers DDS holds alive on its watched topic"""

    def watch(self, peer: str) -> SubscriptionEventCallbacks:
        """The ``event_callbacks`` for the subscription that hears ``peer``."""
        self._alive.setdefault(peer, 0)
        return SubscriptionEventCallbacks(liveliness=partial(self._changed, peer))

    def _changed(self, peer: str, info: QoSLivelinessChangedInfo) -> None:
        self._alive[peer] = info.alive_count

    def __call__(self, peer: str) -> bool:
        """Whether a publisher of ``peer``'s watched topic is alive."""
        return self._alive.get(peer, 0) > 0


class WaitWatchdog:
    """A lockstep node's silence watchdog: a wall-clock timer that runs only while a tick
    waits (a timer that always ran woke every node 20 times a second for nothing,
    docs/performance.md); the wait itself is timed by the core's gate, not by the timer."""

    def __init__(self, node: Node, timeout: float, check: Callable[[], None]) -> None:
        """``timeout`` [s]: the silence timeout (0: no watchdog); ``check``: the node's
        silence check, called four times per timeout (at most every 50 ms) while armed."""
        self.timer: Timer | None = None if timeout <= 0.0 else node.create_timer(
            min(0.05, timeout / 4), check, clock=Clock(clock_type=ClockType.STEADY_TIME), autostart=False)
        self.armed = False

    def follow(self, waiting: bool) -> None:
        """Arm the timer while ``waiting`` (a tick waits), stop it otherwise."""
        if self.timer is not None and waiting != self.armed:
            self.timer.reset() if waiting else self.timer.cancel()
            self.armed = waiting
