"""The subset of ros2cli that formation's users need, for pip-only installs without ros2cli.

``ros2 run PKG EXE [args]``, ``ros2 topic list [-t]``, ``ros2 topic echo TOPIC [--once]
[--field F]``, ``ros2 topic hz TOPIC``, ``ros2 topic info TOPIC [-v]``, ``ros2 node list``,
``ros2 param list|get|set NODE ...``, ``ros2 service call SERVICE TYPE [VALUES]``. Output and error messages follow ros2cli's. It is
installed as ``ros2`` only where no real ros2cli exists (scripts/install_ros2_shim.py).
There is no daemon: each call discovers the graph itself, waiting until it has not
changed for GRAPH_SETTLE seconds (bounded by GRAPH_LIMIT). With localhost-only
discovery a new participant reaches some peers only at their next announcement,
up to 3 s apart, so listing verbs take 3-4 s; verbs on one topic return as
soon as that topic is seen. rclpy is imported only by the verbs that need it, so that
``ros2 run`` execs its node without paying for it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from formation_log.definitions import message_class

GRAPH_SETTLE = 3.0
"""[s] the graph must stay unchanged this long to count as discovered: Fast DDS's
participant announcement period, so every live participant has announced once"""
GRAPH_LIMIT = 10.0
"""[s] longest discovery wait"""
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""rmw's node name of an endpoint whose node is not discovered yet"""


# -- ros2 run ------------------------------------------------------------------------------
def package_prefix(package: str) -> Path | None:
    """Prefix holding ``package`` in the ament index (first on AMENT_PREFIX_PATH)."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
                       / package).is_file():
            return Path(prefix)
    return None


def executable_path(package: str, executable: str) -> Path | str:
    """The executable's path, or ros2cli's error text."""
    prefix = package_prefix(package)
    if prefix is None:
        return f"Package '{package}' not found"
    base = prefix / 'lib' / package
    matches = sorted(p for p in base.rglob(executable)
                     if p.is_file() and os.access(p, os.X_OK) and not
                     any(part.startswith('.') for part in p.relative_to(base).parts[:-1]))
    if not matches:
        return 'No executable found'
    if len(matches) > 1:
        return 'Multiple executables found:' + ''.join(f'\n- {m}' for m in matches)
    return matches[0]


def cmd_run(args: argparse.Namespace) -> int | str:
    found = executable_path(args.package_name, args.executable_name)
    if isinstance(found, str):
        return found
    argv = [str(found)] + args.argv
    # exec: the node takes this process (and its process group and signals) over
    os.execv(str(found), argv)
    return 1  # not reached


# -- graph helpers -------------------------------------------------------------------------
class _Session:
    """An rclpy context and a hidden node for one CLI call."""

    def __enter__(self):
        import rclpy
        from rclpy.experimental import EventsExecutor
        self.rclpy = rclpy
        rclpy.init(args=['--ros-args', '--disable-rosout-logs', '--log-level', 'warn'])
        self.node = rclpy.create_node(f'_ros2cli_{os.getpid()}', start_parameter_services=False)
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        return self

    def __exit__(self, *exc):
        self.node.destroy_node()
        self.rclpy.try_shutdown()

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def settle(self) -> None:
        """Spin until the topic and node lists stop changing (bounded)."""
        start = last_change = time.monotonic()
        seen = None
        while True:
            now = time.monotonic()
            others = [(n, ns) for n, ns in self.node.get_node_names_and_namespaces()
                      if n != self.node.get_name()]
            topics = sorted(self.node.get_topic_names_and_types())
            graph = (topics, sorted(others))
            if graph != seen:
                seen, last_change = graph, now
            # endpoints are discovered before their node's name: wait until every
            # endpoint has a known node
            named = all(info.node_name != UNKNOWN_NODE
                        for name, _ in topics
                        for info in (self.node.get_publishers_info_by_topic(name)
                                     + self.node.get_subscriptions_info_by_topic(name)))
            if (now - last_change >= GRAPH_SETTLE and others and named) or now - start >= GRAPH_LIMIT:
                return
            self.spin(0.05)

    def wait_for_topic(self, topic: str, limit: float = GRAPH_LIMIT) -> str | None:
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            for name, types in self.node.get_topic_names_and_types():
                if name == topic and types:
                    return types[0]
            self.spin(0.05)
        return None


def _visible(name: str) -> bool:
    return not any(part.startswith('_') for part in name.split('/') if part)


def cmd_topic_list(args: argparse.Namespace) -> int | str:
    with _Session() as s:
        s.settle()
        topics = sorted(s.node.get_topic_names_and_types())
    for name, types in topics:
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def cmd_node_list(args: argparse.Namespace) -> int | str:
    with _Session() as s:
        s.settle()
        names = s.node.get_node_names_and_namespaces()
    full = sorted({(ns.rstrip('/') + '/' + n) for n, ns in names})
    for name in full:
        if args.all or _visible(name):
            print(name)
    return 0


def cmd_topic_info(args: argparse.Namespace) -> int | str:
    with _Session() as s:
        topic_type = s.wait_for_topic(args.topic_name)
        if topic_type is None:
            return f"Unknown topic '{args.topic_name}'"
        s.settle()
        pubs = s.node.get_publishers_info_by_topic(args.topic_name)
        subs = [i for i in s.node.get_subscriptions_info_by_topic(args.topic_name)
                if i.node_name != s.node.get_name()]
    print(f'Type: {topic_type}')
    if args.verbose:
        print()
    print(f'Publisher count: {len(pubs)}')
    if args.verbose:
        print()
        for info in pubs:
            print(info, end='\n\n')
    print(f'Subscription count: {len(subs)}')
    if args.verbose:
        print()
        for info in subs:
            print(info, end='\n\n')
    return 0


def to_plain(value: Any) -> Any:
    """A message as nested dicts and lists (field order kept), as ros2cli's echo shows it."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {field: to_plain(getattr(value, field)) for field in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)) or type(value).__name__ in ('array', 'ndarray'):
        return [to_plain(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    if hasattr(value, 'item') and not isinstance(value, (str, bytes)):
        return value.item()
    return value


def echo_text(msg: Any, field: str | None) -> str:
    plain = to_plain(msg)
    if field:
        for part in field.split('.'):
            plain = plain[part]
    if not isinstance(plain, (dict, list)):
        return f'{plain}\n'
    return yaml.dump(plain, sort_keys=False, default_flow_style=False, width=math.inf,
                     allow_unicode=True)


def cmd_topic_echo(args: argparse.Namespace) -> int | str:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    with _Session() as s:
        topic_type = s.wait_for_topic(args.topic_name)
        if topic_type is None:
            return f'Could not determine the type for the passed topic {args.topic_name!r}'
        cls = message_class(topic_type)
        if args.field:
            probe = to_plain(cls())
            for part in args.field.split('.'):
                if not isinstance(probe, dict) or part not in probe:
                    return f"Invalid field '{args.field}': '{topic_type}' has no field '{part}'"
                probe = probe[part]
        pubs = s.node.get_publishers_info_by_topic(args.topic_name)
        durable = pubs and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                               for p in pubs)
        reliable = pubs and all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
        profile = QoSProfile(depth=10,
                             reliability=ReliabilityPolicy.RELIABLE if reliable
                             else ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if durable
                             else DurabilityPolicy.VOLATILE)
        received: list[Any] = []

        def on_message(msg: Any) -> None:
            if args.once and received:
                return
            received.append(msg)
            sys.stdout.write(echo_text(msg, args.field) + '---\n')
            sys.stdout.flush()

        s.node.create_subscription(cls, args.topic_name, on_message, profile)
        deadline = None if args.timeout is None else time.monotonic() + args.timeout
        while not (args.once and received):
            if deadline is not None and time.monotonic() > deadline:
                return f'No message received on {args.topic_name} within {args.timeout:g} s'
            s.spin(0.1)
    return 0


def cmd_topic_hz(args: argparse.Namespace) -> int | str:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    with _Session() as s:
        topic_type = s.wait_for_topic(args.topic_name)
        if topic_type is None:
            return f"Unknown topic '{args.topic_name}'"
        arrivals: list[float] = []
        s.node.create_subscription(message_class(topic_type), args.topic_name,
                                   lambda _msg: arrivals.append(time.monotonic()),
                                   QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        next_report = time.monotonic() + 1.0
        reports = 0
        while args.count is None or reports < args.count:
            s.spin(0.05)
            if time.monotonic() < next_report:
                continue
            next_report += 1.0
            window = arrivals[-args.window:]
            if len(window) < 2:
                continue
            gaps = [b - a for a, b in zip(window, window[1:])]
            mean = sum(gaps) / len(gaps)
            std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
            print(f'average rate: {1.0 / mean:.3f}\n\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s '
                  f'std dev: {std:.5f}s window: {len(window)}', flush=True)
            reports += 1
    return 0


# -- ros2 param ----------------------------------------------------------------------------
def _call(s: _Session, srv_type, service: str, request, limit: float = 5.0):
    client = s.node.create_client(srv_type, service)
    if not client.wait_for_service(timeout_sec=limit):
        return None
    future = client.call_async(request)
    deadline = time.monotonic() + limit
    while not future.done() and time.monotonic() < deadline:
        s.spin(0.05)
    return future.result() if future.done() else None


def _absolute(node: str) -> str:
    return node if node.startswith('/') else '/' + node


def _node_exists(s: _Session, node: str) -> bool:
    s.settle()
    return node in {ns.rstrip('/') + '/' + n for n, ns in s.node.get_node_names_and_namespaces()}


def cmd_param_list(args: argparse.Namespace) -> int | str:
    from rcl_interfaces.srv import ListParameters
    node = _absolute(args.node_name)
    with _Session() as s:
        if not _node_exists(s, node):
            return 'Node not found'
        response = _call(s, ListParameters, f'{node}/list_parameters', ListParameters.Request())
    if response is None:
        return f'Exception while calling service of node {node!r}: timed out'
    print(f'{node}:')
    for name in sorted(response.result.names):
        print(f'  {name}')
    return 0


_LABELS = {1: ('Boolean value is:', 'bool_value'), 2: ('Integer value is:', 'integer_value'),
           3: ('Double value is:', 'double_value'), 4: ('String value is:', 'string_value'),
           5: ('Byte values are:', 'byte_array_value'), 6: ('Boolean values are:', 'bool_array_value'),
           7: ('Integer values are:', 'integer_array_value'),
           8: ('Double values are:', 'double_array_value'),
           9: ('String values are:', 'string_array_value')}


def cmd_param_get(args: argparse.Namespace) -> int | str:
    from rcl_interfaces.srv import GetParameters
    node = _absolute(args.node_name)
    with _Session() as s:
        if not _node_exists(s, node):
            return 'Node not found'
        response = _call(s, GetParameters, f'{node}/get_parameters',
                         GetParameters.Request(names=[args.parameter_name]))
    if response is None:
        return f'Exception while calling service of node {node!r}: timed out'
    if not response.values:
        return 'Parameter not set'
    value = response.values[0]
    if value.type == 0:
        print('Parameter not set.')
        return 0
    label, field = _LABELS[value.type]
    shown = getattr(value, field)
    if not isinstance(shown, (bool, int, float, str)):
        shown = list(shown)
    print(shown if args.hide_type else f'{label} {shown}')
    return 0


def cmd_param_set(args: argparse.Namespace) -> int | str:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    node = _absolute(args.node_name)
    value = yaml.safe_load(args.value)
    with _Session() as s:
        if not _node_exists(s, node):
            return 'Node not found'
        param = Parameter(args.parameter_name, value=value).to_parameter_msg()
        response = _call(s, SetParameters, f'{node}/set_parameters',
                         SetParameters.Request(parameters=[param]))
    if response is None:
        return f'Exception while calling service of node {node!r}: timed out'
    result = response.results[0]
    if result.successful:
        print('Set parameter successful')
        return 0
    message = 'Setting parameter failed'
    return f'{message}: {result.reason}' if result.reason else message


# -- ros2 service --------------------------------------------------------------------------
def _fill(msg: Any, values: Any, path: str = '') -> None:
    """Set the fields of ``msg`` from a YAML mapping (nested messages by sub-mappings)."""
    if values is None:
        return
    if not isinstance(values, dict):
        raise ValueError(f'{path or "values"}: expected a mapping of field names (got {values!r})')
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f'{path}{key}: no such field (fields: {", ".join(fields)})')
        current = getattr(msg, key)
        if hasattr(current, 'get_fields_and_field_types'):
            _fill(current, value, f'{path}{key}.')
        else:
            setattr(msg, key, float(value) if isinstance(current, float) and isinstance(value, int)
                    else value)


def cmd_service_call(args: argparse.Namespace) -> int | str:
    try:
        srv_type = message_class(args.service_type)
    except (ImportError, AttributeError, ValueError):
        return f'The passed service type is invalid: {args.service_type}'
    request = srv_type.Request()
    try:
        _fill(request, yaml.safe_load(args.values) if args.values else None)
    except (ValueError, TypeError, AssertionError, yaml.YAMLError) as exc:
        return f'Failed to populate field: {exc}'
    with _Session() as s:
        client = s.node.create_client(srv_type, args.service_name)
        if not client.wait_for_service(timeout_sec=0.2):
            print('waiting for service to become available...', flush=True)
            if not client.wait_for_service(timeout_sec=GRAPH_LIMIT):
                return f'Service {args.service_name} not available within {GRAPH_LIMIT:g} s'
        print(f'requester: making request: {request}\n', flush=True)
        future = client.call_async(request)
        while not future.done():
            s.spin(0.05)
        print(f'response:\n{future.result()}\n')
    return 0


# -- parser --------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ros2', description='ros2 is an extensible command-line '
                                     'tool for ROS 2 (formation\'s subset).')
    sub = parser.add_subparsers(dest='command', metavar='Commands', required=True)

    run = sub.add_parser('run', help='Run a package specific executable')
    run.add_argument('package_name', help='Name of the ROS package')
    run.add_argument('executable_name', help='Name of the executable')
    run.add_argument('argv', nargs=argparse.REMAINDER, help='Pass arbitrary arguments to the executable')
    run.set_defaults(func=cmd_run)

    topic = sub.add_parser('topic', help='Various topic related sub-commands')
    verbs = topic.add_subparsers(dest='verb', metavar='Commands', required=True)
    lst = verbs.add_parser('list', help='Output a list of available topics')
    lst.add_argument('-t', '--show-types', action='store_true', help='Additionally show the topic type')
    lst.set_defaults(func=cmd_topic_list)
    echo = verbs.add_parser('echo', help='Output messages from a topic')
    echo.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    echo.add_argument('message_type', nargs='?', help='Type of the ROS message (ignored: discovered)')
    echo.add_argument('--once', action='store_true', help='Print the first message received and then exit')
    echo.add_argument('--field', help='Echo a selected field of a message (e.g. pose.pose.position)')
    echo.add_argument('--timeout', type=float, help='Give up after this many seconds [s]')
    echo.set_defaults(func=cmd_topic_echo)
    hz = verbs.add_parser('hz', help='Print the average receiving rate to screen')
    hz.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    hz.add_argument('--window', '-w', type=int, default=10000, help='window size, in # of messages')
    hz.add_argument('--count', type=int, help='stop after this many reports')
    hz.set_defaults(func=cmd_topic_hz)
    info = verbs.add_parser('info', help='Print information about a topic')
    info.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    info.add_argument('-v', '--verbose', action='store_true',
                      help='Prints detailed information like the node name, node namespace, topic '
                           'type, GUID and QoS Profile of the publishers and subscribers')
    info.set_defaults(func=cmd_topic_info)

    node = sub.add_parser('node', help='Various node related sub-commands')
    nverbs = node.add_subparsers(dest='verb', metavar='Commands', required=True)
    nlist = nverbs.add_parser('list', help='Output a list of available nodes')
    nlist.add_argument('-a', '--all', action='store_true', help='Display all nodes even hidden ones')
    nlist.set_defaults(func=cmd_node_list)

    param = sub.add_parser('param', help='Various param related sub-commands')
    pverbs = param.add_subparsers(dest='verb', metavar='Commands', required=True)
    plist = pverbs.add_parser('list', help='Output a list of available parameters')
    plist.add_argument('node_name', help='Name of the ROS node')
    plist.set_defaults(func=cmd_param_list)
    pget = pverbs.add_parser('get', help='Get parameter')
    pget.add_argument('node_name', help='Name of the ROS node')
    pget.add_argument('parameter_name', help='Name of the parameter')
    pget.add_argument('--hide-type', action='store_true', help='Hide the type information')
    pget.set_defaults(func=cmd_param_get)
    pset = pverbs.add_parser('set', help='Set parameter')
    pset.add_argument('node_name', help='Name of the ROS node')
    pset.add_argument('parameter_name', help='Name of the parameter')
    pset.add_argument('value', help='Value of the parameter')
    pset.set_defaults(func=cmd_param_set)

    service = sub.add_parser('service', help='Various service related sub-commands')
    sverbs = service.add_subparsers(dest='verb', metavar='Commands', required=True)
    call = sverbs.add_parser('call', help='Call a service')
    call.add_argument('service_name', help="Name of the ROS service to call to (e.g. '/add_two_ints')")
    call.add_argument('service_type', help="Type of the ROS service (e.g. 'std_srvs/srv/Empty')")
    call.add_argument('values', nargs='?', default='{}',
                      help='Values to fill the service request with in YAML format')
    call.set_defaults(func=cmd_service_call)
    return parser


def main(argv: list[str] | None = None) -> int | str:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 0


if __name__ == '__main__':
    sys.exit(main())
