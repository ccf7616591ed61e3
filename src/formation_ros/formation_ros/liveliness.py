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

from functools import partial

from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks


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
