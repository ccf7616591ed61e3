"""The graph one verb reads: the daemon's, or the one this process discovers itself.

Above both :mod:`formation_tools.ros2.api` (the direct view) and
:mod:`formation_tools.ros2.daemon` (which builds on api), so that neither imports the other
back.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from formation_tools.ros2.api import DirectGraph, Graph, Session


@contextmanager
def graph(no_daemon: bool = False) -> Iterator[Graph]:
    """The graph for one verb: the daemon's (started on first use), or a direct one
    (``--no-daemon``)."""
    if no_daemon:
        with Session() as session:
            yield DirectGraph(session)
        return
    from formation_tools.ros2.daemon import DaemonGraph  # starts fast: rclpy stays unloaded
    yield DaemonGraph()
