"""Every QoS profile of the system, one per stream, chosen here and nowhere else.

=================  ===========  ===============  =====  =====================================
stream             reliability  durability       depth  why
=================  ===========  ===============  =====  =====================================
odometry, cmd,     reliable     transient local  10     lockstep waits for each tick's data:
consensus,                                              a lost sample would stall or change
centroid input                                          the run; transient local hands a late
                                                        subscriber (discovery is slow, and per
                                                        pair of processes) what it missed
clock              reliable     volatile         1      only the newest time matters
reference          reliable     transient local  1      a late joiner gets the current reference
events, health     reliable     transient local  100    a late recorder still gets the history
=================  ===========  ===============  =====  =====================================

Best effort was measured at most 10-15 % faster (see docs/performance.md) and would
break lockstep's guarantee, so every stream is reliable.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Odometry, commands, consensus variables, centroid input."""

CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The centroid reference."""

EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Events and vehicle health."""
