"""Every QoS profile of the system, one per kind of stream, chosen here and nowhere else.

=================  ===========  ===============  ======  ====================================
stream             reliability  durability       depth   why
=================  ===========  ===============  ======  ====================================
odometry, cmd,     reliable     transient local  1000 /  lockstep waits for each tick's data:
consensus,                                       10      a lost sample would stall or change
centroid input,                                          the run; transient local hands a late
state broadcast                                          subscriber (discovery is per pair of
                                                         processes) what it missed
cmd (simulator)    as above                      1000    every command is checked, none skipped
reference          as the streams above (one sample a tick; the analysis reads each)
clock, tf,         reliable     volatile         1000    readers want the newest; the recorder
markers                                                  keeps every one, also after a stall
status             reliable     transient local  10      on change: a late joiner gets them
events, health     reliable     transient local  100     a late recorder still gets the history
=================  ===========  ===============  =====  =====================================

The streams (odometry, cmd, consensus, centroid input, the state broadcast, reference,
motors) also carry AUTOMATIC liveliness with LIVELINESS_LEASE: offered by their
publishers, requested by the nodes' subscriptions, so DDS tells a waiting node when a peer
died (formation_ros.liveliness). The recorder and ``ros2 topic echo`` ask for none, which
every publisher satisfies.

Best effort was measured at most 10-15 % faster (see docs/performance.md) and would
break lockstep's guarantee, so every stream is reliable. Every publisher of the system
keeps enough history that a recorder stalled for seconds loses nothing (the recorder
counts and reports any sample DDS says it will never get).
"""

from collections.abc import Callable
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.subscription import Subscription

STREAM_HISTORY = 1000
"""Samples a stream's publisher keeps. A reader whose process stalls (scheduling, a slow
disk) longer than its shared-memory port holds (512 messages of all its topics) gets the
rest re-sent from this history, or never: with 10 a 2 s stall of the recorder lost 1996 of
2500 samples, with 3000 none (measured; docs/faults.md). 1000 ticks are 2-10 s of a flight."""
STREAM_READ = 10
"""Samples a node's stream subscription keeps: the nodes take every sample as it comes,
and an agent (re)started mid-flight replays at most this many old ticks."""

LIVELINESS_LEASE = 0.5
"""[s] a stream publisher whose process asserts nothing this long counts as not alive to
the nodes that wait on it (measured: a SIGKILLed writer's loss is reported this long after
its last sample; a writer whose Python thread blocks for 1.5 s at a time stays alive, since
its DDS threads assert for it). As long as an agent's neighbour timeout by default, so a
death is noticed when it was before liveliness was watched."""

_ALIVE = {'liveliness': LivelinessPolicy.AUTOMATIC,
          'liveliness_lease_duration': Duration(nanoseconds=int(LIVELINESS_LEASE * 1e9))}

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_HISTORY,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL, **_ALIVE)
"""Publishers of odometry, commands, consensus samples, centroid input, the state broadcast."""

STREAM_IN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_READ,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL, **_ALIVE)
"""The nodes' subscriptions to those streams (depth is not part of QoS matching; the
requested lease is: a publisher must offer one at most as long)."""

COMMAND_IN = STREAM
"""The simulator's subscriptions to the vehicles' commands: it checks every command sent
to a vehicle and reports each one it refuses, also after a stall. With STREAM_IN's 10, a
free-running simulator at 2x real time stalled 0.18 s on a loaded host, and 16 of the 26
/uav2/cmd samples that had queued up were dropped from its reader's history unread, two
invalid ones among them, never reported (test_faults, 2026-12-17)."""

CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_HISTORY,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/clock: a reader needs only the newest time, but the recorder keeps every one (deep
history, so a stalled recorder gets them re-sent)."""

STATUS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Each vehicle's status, published on change: a late joiner gets the changes, the last
one is in force."""

EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Events and health."""

DISPLAY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_HISTORY,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/tf and markers: what a viewer shows now (deep history for the recorder, as /clock)."""

VIEW_IN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_HISTORY,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""The live view's subscription to the state stream: what flies from its match on (a view
that joins late shows now, not a replay of the past), every sample of it (as deep as the
writer: with STREAM_IN's 10, transient local, a view in a test showed 0.4 s and then
0.81 s: ticks 41-80 had overflowed its history, in a replayed burst or a stall)."""


DECLARED = QoSOverridingOptions.with_default_policies()
"""Every endpoint of the system declares its history, depth and reliability as read-only
``qos_overrides.<topic>.<publisher|subscription>.<policy>`` parameters (rclpy's QoS
overrides): rmw cannot report a remote endpoint's history, so ``ros2 topic info -v``
reads them there, and a launch may override them with ``-p``."""


def publisher(node: Node, msg_type: Any, topic: str, profile: QoSProfile) -> Publisher:
    """``node.create_publisher`` with its QoS declared as parameters (DECLARED)."""
    return node.create_publisher(msg_type, topic, profile, qos_overriding_options=DECLARED)


def subscription(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                 profile: QoSProfile, raw: bool = False, **options: Any) -> Subscription:
    """``node.create_subscription`` with its QoS declared as parameters (DECLARED);
    ``options`` go to rclpy (``event_callbacks``)."""
    return node.create_subscription(msg_type, topic, callback, profile, raw=raw,
                                    qos_overriding_options=DECLARED, **options)


def adapted(reliable: list[bool], durable: list[bool], depth: int | None = None) -> QoSProfile:
    """The strongest subscription QoS that every offering publisher is compatible with
    (ros2cli's rule, also the recorder's): reliable when every publisher offers reliable,
    transient local when every one offers it (per publisher: ``reliable``, ``durable``; none:
    best effort, volatile). ``depth``: keep that many samples; None: keep all (the recorder
    never drops one of its own)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if depth is None else HistoryPolicy.KEEP_LAST,
                      depth=depth or 0,
                      reliability=ReliabilityPolicy.RELIABLE if reliable and all(reliable)
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if durable and all(durable)
                      else DurabilityPolicy.VOLATILE)
