"""The ``ros2`` command of the subset: the parser (one group per verb module) and main.

As ros2cli's main: a verb's error is printed on stderr and the exit status is 1; Ctrl-C
ends any verb quietly with status 2 (the number of SIGINT).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from formation_tools.ros2.api import SIGINT_STATUS, Ros2Error
from formation_tools.ros2.verbs import bag, daemon, interface, node, param, run, service, topic

BROKEN_PIPE_STATUS = 128 + signal.SIGPIPE
"""what a shell reports for a command ended by SIGPIPE"""
VERB_GROUPS = (bag, daemon, interface, node, param, run, service, topic)


def build_parser() -> argparse.ArgumentParser:
    """The ``ros2`` argument parser with every verb group of the subset."""
    parser = argparse.ArgumentParser(
        prog='ros2', description="ros2 is an extensible command-line tool for ROS 2 "
        "(formation's subset: docs/ros2-cli.md).")
    sub = parser.add_subparsers(dest='command', metavar='Commands', required=True)
    for group in VERB_GROUPS:
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one verb; its exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return SIGINT_STATUS
    except Ros2Error as exc:
        print(exc, file=sys.stderr)
        return 1


def entry() -> None:
    """Console entry: exit with main's status (without DDS teardown once rclpy is loaded,
    which Fast DDS can hang in: formation_ros.spin)."""
    try:
        code = main()
    except KeyboardInterrupt:  # between verbs' own handling, e.g. while importing rclpy
        code = SIGINT_STATUS
    except BrokenPipeError:  # the reader went away (``ros2 topic list | head``): as a shell
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = BROKEN_PIPE_STATUS
    if 'rclpy' in sys.modules:
        from formation_ros.spin import exit_now
        exit_now(code)
    sys.exit(code)
