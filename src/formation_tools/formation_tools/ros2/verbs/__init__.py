"""One module per verb group; each has ``register(subparsers)``."""

import argparse


def add_daemon_option(parser: argparse.ArgumentParser) -> None:
    """``--no-daemon``, as every ros2cli verb that reads the graph has it."""
    parser.add_argument('--no-daemon', action='store_true',
                        help='Do not spawn nor use an already running daemon')
