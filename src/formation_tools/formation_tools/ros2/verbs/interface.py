"""``ros2 interface show TYPE``: the installed definition, nested types expanded."""

from __future__ import annotations

import argparse
import sys

from formation_tools.ros2.api import Ros2Error

SEPARATORS = ('---',)


def _code(line: str) -> str:
    """The line without its comment (a ``#`` inside a quoted constant is kept)."""
    quote = None
    for i, ch in enumerate(line):
        if ch in '"\'' and quote in (None, ch):
            quote = None if quote else ch
        elif ch == '#' and quote is None:
            return line[:i]
        continue
    return line


def interface_lines(identifier: str, comments: bool, nested_comments: bool,
                    level: int = 0) -> list[str]:
    """What ``ros2 interface show`` prints for ``pkg/kind/Name``, one entry per line."""
    from formation_log.definitions import field_type, interface_text
    package = identifier.split('/')[0]
    out: list[str] = []
    for raw in interface_text(identifier).splitlines():
        raw = raw.rstrip()
        code = _code(raw).strip()
        text = raw
        if not comments:
            if not code:
                continue  # a blank line or a whole-line comment
            if raw.strip() not in SEPARATORS:
                text = code
        out.append('\t' * level + text if text else '')
        nested = None if raw.strip() in SEPARATORS else field_type(raw, package)
        if nested is not None:
            pkg, name = nested.split('/')
            out += interface_lines(f'{pkg}/msg/{name}', nested_comments, nested_comments, level + 1)
    return out


def interface_show(args: argparse.Namespace) -> int:
    """``ros2 interface show TYPE``: a message or service definition, nested types expanded."""
    from formation_log.definitions import DefinitionError
    identifier = args.type
    if identifier == '-':
        identifier = sys.stdin.readline().strip()
    try:
        lines = interface_lines(identifier, not args.no_comments, args.all_comments)
    except DefinitionError as exc:
        raise Ros2Error(str(exc)) from None
    print('\n'.join(lines))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    group = sub.add_parser('interface', help='Show information about ROS interfaces')
    verbs = group.add_subparsers(dest='verb', metavar='Commands', required=True)
    show = verbs.add_parser('show', help='Output the interface definition')
    comments = show.add_mutually_exclusive_group()
    comments.add_argument('--all-comments', action='store_true',
                          help='Show all comments, including for nested interface definitions')
    comments.add_argument('--no-comments', action='store_true', help='Show no comments or whitespace')
    show.add_argument('type', help="Show an interface definition (e.g. 'std_msgs/msg/String'); "
                      "'-' reads it from stdin")
    show.set_defaults(func=interface_show)
