"""``ros2 bag info RUN``: a log's summary shaped like rosbag2's (run directory or file)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import yaml

from formation_tools.ros2.api import Ros2Error

INDENT = 19
"""rosbag2's column: the longest label ("Topic information:") and a space"""


def file_size(size: float) -> str:
    """rosbag2's size text: B without decimals, then KiB, MiB, ... with one."""
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    index = 0
    while size >= 1024 and index < len(units) - 1:
        size /= 1024
        index += 1
    return f'{size:.{0 if index == 0 else 1}f} {units[index]}'


def seconds_text(ns: int) -> str:
    """``<s>.<9-digit ns>`` as rosbag2 prints durations and epoch times."""
    return f'{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}'


def time_point(ns: int) -> str:
    """``Mon dd YYYY HH:MM:SS.<ns> (<s>.<ns>)`` in local time, as rosbag2."""
    local = time.localtime(ns // 1_000_000_000)
    return (f'{time.strftime("%b %e %Y %H:%M:%S", local)}.{ns % 1_000_000_000:09d} '
            f'({seconds_text(ns)})')


def ros_distro(metadata: dict[str, dict[str, str]]) -> str:
    """The distro rosbag2's metadata record names ('unknown' without one)."""
    try:
        info = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
        info = info.get('rosbag2_bagfile_information', info)  # metadata.yaml's wrapping
        return str(info['ros_distro']) or 'unknown'
    except (KeyError, TypeError, AttributeError, yaml.YAMLError):
        return 'unknown'


def info_text(path: Path) -> str:
    """What ``ros2 bag info`` prints for the log at ``path`` (run directory or file)."""
    from formation_log.reader import log_path, summarize
    log = log_path(path)
    summary = summarize(log)
    pad = ' ' * INDENT
    lines = ['', f'{"Files:":<{INDENT}}{log.name}',
             f'{"Bag size:":<{INDENT}}{file_size(log.stat().st_size)}',
             f'{"Storage id:":<{INDENT}}mcap',
             f'{"ROS Distro:":<{INDENT}}{ros_distro(summary.metadata)}',
             f'{"Duration:":<{INDENT}}{seconds_text(summary.end - summary.start)}s',
             f'{"Start:":<{INDENT}}{time_point(summary.start)}',
             f'{"End:":<{INDENT}}{time_point(summary.end)}',
             f'{"Messages:":<{INDENT}}{summary.messages}']
    topics = [f'Topic: {topic} | Type: {kind} | Count: {count} | Serialization Format: '
              f'{summary.encodings.get(topic, "cdr")}'
              for topic, (kind, count) in sorted(summary.topics.items())]
    lines.append('Topic information: ' + ('\n' + pad).join(topics))
    lines += [f'{"Service:":<{INDENT}}0', 'Service information: ']
    return '\n'.join(lines)


def bag_info(args: argparse.Namespace) -> int:
    """``ros2 bag info RUN``: a log's summary shaped like rosbag2's."""
    from formation_log.reader import LogError
    try:
        print(info_text(Path(args.bag_path)))
    except LogError as exc:
        raise Ros2Error(str(exc)) from None
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    group = sub.add_parser('bag', help='Various rosbag related sub-commands')
    verbs = group.add_subparsers(dest='verb', metavar='Commands', required=True)
    info = verbs.add_parser('info', help='Print information about a bag to the screen')
    info.add_argument('bag_path', help='Bag to open (a run directory or its .mcap file)')
    info.set_defaults(func=bag_info)
