"""``ros2 node list|info``."""

from __future__ import annotations

import argparse

from formation_tools.ros2 import api, views
from formation_tools.ros2.api import Ros2Error
from formation_tools.ros2.verbs import add_daemon_option


def node_list(args: argparse.Namespace) -> int:
    """``ros2 node list``: every node's full name, sorted."""
    with views.graph(args.no_daemon) as view:
        names = api.node_names(view, include_hidden=args.all)
    if args.count_nodes:
        print(len(names))
    else:
        for name in names:
            print(name)
    return 0


def _print_names_and_types(items: list[tuple[str, list[str]]], include_hidden: bool) -> None:
    shown = [f'    {name}: {", ".join(types)}' for name, types in items
             if include_hidden or api.visible(name)]
    print(*shown, sep='\n')


def node_info(args: argparse.Namespace) -> int:
    """``ros2 node info NODE``: its subscribers, publishers, services and actions."""
    with views.graph(args.no_daemon) as view:
        names = api.node_names(view, include_hidden=args.include_hidden)
        if args.node_name not in names:
            raise Ros2Error(f"Unable to find node '{args.node_name}'")
        found = view.node_interfaces(args.node_name)
    print(args.node_name)
    for label, items in (('Subscribers', found.subscribers), ('Publishers', found.publishers),
                         ('Service Servers', found.service_servers),
                         ('Service Clients', found.service_clients),
                         ('Action Servers', []), ('Action Clients', [])):
        print(f'  {label}:')
        _print_names_and_types(items, args.include_hidden)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    group = sub.add_parser('node', help='Various node related sub-commands')
    verbs = group.add_subparsers(dest='verb', metavar='Commands', required=True)
    lst = verbs.add_parser('list', help='Output a list of available nodes')
    lst.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    lst.add_argument('-c', '--count-nodes', action='store_true',
                     help='Only display the number of nodes discovered')
    add_daemon_option(lst)
    lst.set_defaults(func=node_list)
    info = verbs.add_parser('info', help='Output information about a node')
    info.add_argument('node_name', help='Node name to request information')
    info.add_argument('--include-hidden', action='store_true',
                      help='Display hidden topics, services, and actions as well')
    add_daemon_option(info)
    info.set_defaults(func=node_info)
