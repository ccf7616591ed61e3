"""``ros2 param list|get|set|dump``: through the graph's service calls (the daemon's
node when it runs), with ros2param's texts."""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

import yaml

from formation_tools.ros2 import api, views
from formation_tools.ros2.api import Ros2Error
from formation_tools.ros2.verbs import add_daemon_option

LABELS = {1: 'Boolean value is:', 2: 'Integer value is:', 3: 'Double value is:',
          4: 'String value is:', 5: 'Byte values are:', 6: 'Boolean values are:',
          7: 'Integer values are:', 8: 'Double values are:', 9: 'String values are:'}
"""rcl_interfaces ParameterType -> ros2param get's label"""


def _has_parameter_services(view: api.Graph, node: str) -> bool:
    return any(name == f'{node}/list_parameters' for name, _ in view.services())


def _sort_key(full: str) -> tuple[str, str]:
    """ros2param sorts nodes as NodeName tuples: by name, then namespace."""
    name, namespace = api.split_full_name(full)
    return name, namespace


def param_list(args: argparse.Namespace) -> int:
    """``ros2 param list [NODE]``: parameter names of one node, or of every node."""
    pattern = re.compile(args.filter) if args.filter else None
    with views.graph(args.no_daemon) as view:
        nodes = api.node_names(view, include_hidden=args.include_hidden_nodes)
        if args.node_name:
            wanted = api.absolute(args.node_name)
            if wanted not in nodes:
                raise Ros2Error('Node not found')
            nodes = [wanted]
        for node in sorted(nodes, key=_sort_key):
            if not _has_parameter_services(view, node):
                print(f'Wait for service timed out waiting for parameter services for node {node}')
                continue
            try:
                names = api.list_parameters(view, node, args.param_prefixes)
            except Ros2Error as exc:
                print(f"Exception while calling service of node '{node}': {exc}", file=sys.stderr)
                continue
            if pattern is not None:
                names = [n for n in names if pattern.match(n)]
            if not args.node_name and names:
                print(f'{node}:')
            for name in names:
                print(f'  {name}')
    return 0


def param_get(args: argparse.Namespace) -> int:
    """``ros2 param get NODE NAME``: one parameter's type and value."""
    with views.graph(args.no_daemon) as view:
        node = api.require_node(view, args.node_name)
        values = api.get_parameters(view, node, [args.parameter_name])
    if not values:
        raise Ros2Error('Parameter not set')
    value = values[0]
    if value['type'] == 0:
        print('Parameter not set.')
        return 0
    if value['type'] not in LABELS:
        raise Ros2Error(f"Unknown parameter type '{value['type']}'")
    shown = api.parameter_value(value)
    print(shown if args.hide_type else f'{LABELS[value["type"]]} {shown}')
    return 0


def parameter_message(text: str) -> dict[str, Any]:
    """A plain rcl_interfaces/ParameterValue from the command line's text, as ros2param
    reads it: YAML scalars and homogeneous lists keep their type, anything else is a string."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    scalar = {bool: 1, int: 2, float: 3, str: 4}
    array = {bool: 6, int: 7, float: 8, str: 9}
    if type(value) in scalar:
        kind = scalar[type(value)]
    elif isinstance(value, list) and value and len({type(v) for v in value}) == 1 \
            and type(value[0]) in array:
        kind = array[type(value[0])]
    else:
        value, kind = text, 4
    return {'type': kind, api.PARAMETER_FIELDS[kind]: value}


def param_set(args: argparse.Namespace) -> int:
    """``ros2 param set NODE NAME VALUE``: the node's answer (set, or refused with its reason)."""
    with views.graph(args.no_daemon) as view:
        node = api.require_node(view, args.node_name)
        response = view.call(f'{node}/set_parameters', 'rcl_interfaces/srv/SetParameters',
                             {'parameters': [{'name': args.parameter_name,
                                              'value': parameter_message(args.value)}]})
    result = response['plain']['results'][0]
    suffix = f': {result["reason"]}' if result['reason'] else ''
    if not result['successful']:
        print(f'Setting parameter failed{suffix}', file=sys.stderr)
        return 1
    print(f'Set parameter successful{suffix}')
    return 0


def nested(names: list[str], values: list[Any]) -> dict[str, Any]:
    """``{'a.b': 1}`` -> ``{'a': {'b': 1}}`` (split at the first dot, as ros2param dump)."""
    out: dict[str, Any] = {}
    for name, value in zip(names, values, strict=True):
        place, key = out, name
        while '.' in key:
            head, key = key.split('.', 1)
            place = place.setdefault(head, {})
        place[key] = value
    return out


def param_dump(args: argparse.Namespace) -> int:
    """``ros2 param dump NODE``: its parameters as a params file."""
    with views.graph(args.no_daemon) as view:
        node = api.require_node(view, args.node_name)
        names = api.list_parameters(view, node)
        values = [api.parameter_value(v) for v in api.get_parameters(view, node, names)]
    print(yaml.dump({node: {'ros__parameters': nested(names, values)}}, default_flow_style=False))
    return 0


def _node_argument(parser: argparse.ArgumentParser, optional: bool = False) -> None:
    parser.add_argument('node_name', nargs='?' if optional else None, help='Name of the ROS node')
    parser.add_argument('--include-hidden-nodes', action='store_true',
                        help='Consider hidden nodes as well')
    add_daemon_option(parser)


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    group = sub.add_parser('param', help='Various param related sub-commands')
    verbs = group.add_subparsers(dest='verb', metavar='Commands', required=True)
    lst = verbs.add_parser('list', help='Output a list of available parameters')
    _node_argument(lst, optional=True)
    lst.add_argument('--filter', help='Only parameters matching the regex expression will be showed')
    lst.add_argument('--param-prefixes', nargs='+', default=[],
                     help='Only list parameters with the provided prefixes')
    lst.set_defaults(func=param_list)
    get = verbs.add_parser('get', help='Get parameter')
    _node_argument(get)
    get.add_argument('parameter_name', help='Name of the parameter')
    get.add_argument('--hide-type', action='store_true', help='Hide the type information')
    get.set_defaults(func=param_get)
    put = verbs.add_parser('set', help='Set parameter')
    _node_argument(put)
    put.add_argument('parameter_name', help='Name of the parameter')
    put.add_argument('value', help='Value of the parameter')
    put.set_defaults(func=param_set)
    dump = verbs.add_parser('dump', help='Show all of the parameters of a node in a YAML file format')
    _node_argument(dump)
    dump.set_defaults(func=param_dump)
