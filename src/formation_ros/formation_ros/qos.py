"""Every QoS profile of the system, one per kind of stream, chosen here and nowhere else.

=================  ===========  ===============  =====  =====================================
stream             reliability  durability       depth  why
=================  ===========  ===============  =====  =====================================
odometry, cmd,     reliable     transient local  STREAM lockstep waits for each tick's data:
consensus,                                       _DEPTH a lost sample would stall or change
centroid input,                                         the run; transient local hands a late
state broadcast                                         subscriber (discovery is per pair of
                                                        processes) what it missed
clock              reliable     volatile         1      only the newest time matters
reference, status  reliable     transient local  1      a late joiner gets the one in force
events, health     reliable     transient local  100    a late recorder still gets the history
tf, markers        reliable     volatile         10     display only
=================  ===========  ===============  =====  =====================================

Best effort was measured at most 10-15 % faster (see docs/performance.md) and would
break lockstep's guarantee, so every stream is reliable.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STREAM_DEPTH = 10
"""Samples each stream keeps for readers that fall behind and for late joiners."""

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Odometry, commands, consensus samples, centroid input, the state broadcast."""

CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The centroid reference, each vehicle's status."""

EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Events and health."""

DISPLAY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/tf and markers: what a viewer shows now."""
