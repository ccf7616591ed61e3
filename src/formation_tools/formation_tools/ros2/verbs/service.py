"""``ros2 service list|call``."""

from __future__ import annotations

import argparse

import yaml

from formation_tools.ros2 import api, views
from formation_tools.ros2.api import Ros2Error
from formation_tools.ros2.verbs import add_daemon_option


def service_list(args: argparse.Namespace) -> int:
    """``ros2 service list``: every service (with ``-t``, its types)."""
    with views.graph(args.no_daemon) as view:
        services = view.services()
    api.print_names_and_types(services, args.show_types, args.count_services, args.include_hidden_services)
    return 0


def service_call(args: argparse.Namespace) -> int:
    """``ros2 service call SERVICE TYPE [VALUES]``: the request and the response."""
    from formation_log.definitions import message_class
    try:
        srv = message_class(args.service_type)
    except (ImportError, AttributeError, ValueError):
        raise Ros2Error('The passed service type is invalid') from None
    try:
        values = yaml.safe_load(args.values) if args.values else {}
    except yaml.YAMLError as exc:
        raise Ros2Error(f'The passed value is not YAML: {exc}') from None
    request = srv.Request()
    try:
        api.fill(request, values)
    except (ValueError, TypeError, AssertionError) as exc:
        raise Ros2Error(f'Failed to populate field: {exc}') from None
    with views.graph(args.no_daemon) as view:
        if not any(name == args.service_name for name, _ in view.services()):
            print('waiting for service to become available...', flush=True)
        print(f'requester: making request: {request!r}\n', flush=True)
        response = view.call(args.service_name, args.service_type, values or {})
    print(f'response:\n{response["repr"]}\n')
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    group = sub.add_parser('service', help='Various service related sub-commands')
    verbs = group.add_subparsers(dest='verb', metavar='Commands', required=True)
    lst = verbs.add_parser('list', help='Output a list of available services')
    lst.add_argument('-t', '--show-types', action='store_true',
                     help='Additionally show the service type')
    lst.add_argument('-c', '--count-services', action='store_true',
                     help='Only display the number of services discovered')
    lst.add_argument('--include-hidden-services', action='store_true',
                     help='Consider hidden services as well')
    add_daemon_option(lst)
    lst.set_defaults(func=service_list)
    call = verbs.add_parser('call', help='Call a service')
    call.add_argument('service_name', help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    call.add_argument('service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    call.add_argument('values', nargs='?', default='{}',
                      help='Values to fill the service request with in YAML format')
    add_daemon_option(call)
    call.set_defaults(func=service_call)
