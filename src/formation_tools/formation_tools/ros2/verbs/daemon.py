"""``ros2 daemon start|stop|status``: this environment's discovery cache."""

from __future__ import annotations

import argparse

from formation_tools.ros2 import daemon


def daemon_start(_args: argparse.Namespace) -> int:
    """``ros2 daemon start``."""
    print('The daemon has been started' if daemon.start() else 'The daemon is already running')
    return 0


def daemon_stop(_args: argparse.Namespace) -> int:
    """``ros2 daemon stop``."""
    print('The daemon has been stopped' if daemon.stop() else 'The daemon is not running')
    return 0


def daemon_status(_args: argparse.Namespace) -> int:
    """``ros2 daemon status``."""
    print('The daemon is running' if daemon.running() else 'The daemon is not running')
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    group = sub.add_parser('daemon', help='Various daemon related sub-commands')
    verbs = group.add_subparsers(dest='verb', metavar='Commands', required=True)
    for name, func, text in (('start', daemon_start, 'Start the daemon if it isn\'t running'),
                             ('stop', daemon_stop, 'Stop the daemon if it is running'),
                             ('status', daemon_status, 'Output the status of the daemon')):
        verbs.add_parser(name, help=text).set_defaults(func=func)
