"""What the verbs of the ``ros2`` subset share: names, a direct ROS session, message
text, and the graph as this process discovers it.

The verbs only parse arguments and print; everything that talks to ROS is here or in
:mod:`formation_tools.ros2.daemon`, which builds on this module
(:mod:`formation_tools.ros2.views` picks one of the two for a verb). rclpy is imported only
inside the functions that need it, so that ``ros2 run`` and the daemon's clients start fast.
"""

from __future__ import annotations

import math
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import yaml

from formation_ros import topics
from formation_tools import transport

GRAPH_SETTLE = 3.0
"""[s] a new participant has heard every live peer once it has been up this long and its
view stopped changing: Fast DDS's participant announcement period"""
GRAPH_LIMIT = 10.0
"""[s] longest discovery wait"""
CALL_LIMIT = 5.0
"""[s] longest wait for a service to appear, and then for its response"""
RESEND_PERIOD = 1.0
"""[s] how long a request of RESENT_TYPES waits for its response before it is sent again"""
RESENT_TYPES = frozenset([f'rcl_interfaces/srv/{name}' for name in (
    'DescribeParameters', 'GetParameterTypes', 'GetParameters', 'ListParameters',
    'SetParameters', 'SetParametersAtomically')] + [f'formation_interfaces/srv/{name}' for name in (
        'SetFormation', 'SetGains', 'SetReference')])
"""Services whose requests may be sent twice: reads, sets to a value (which our nodes take as
no change the second time), and the leader's mid-flight changes (a repeat of the request it
answered last is answered the same and changes nothing: formation_core.requests.REPEAT_WINDOW).
A response can be lost: when a new client's first request is served before the service's
response writer has matched that client's response reader, rmw_fastrtps waits 100 ms and
drops it ("client will not receive response", ros2/rmw_fastrtps#842). Other services get one
request, as in ros2cli."""
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
"""rmw's node name of an endpoint whose node is not discovered yet"""
SIGINT_STATUS = 2
"""what every verb returns when Ctrl-C stops it: ros2cli's main returns signal.SIGINT"""


class Ros2Error(RuntimeError):
    """A verb that cannot do what was asked; the text is what ros2cli would print."""


def absolute(node: str) -> str:
    """``name`` -> ``/name`` (ros2cli's get_absolute_node_name)."""
    return node if node.startswith('/') else '/' + node


def full_name(name: str, namespace: str) -> str:
    """A node's fully qualified name."""
    return topics.node_name(namespace, name)


def visible(name: str) -> bool:
    """False for hidden names (a part starting with ``_``)."""
    return not any(part.startswith('_') for part in name.split('/') if part)


def print_names_and_types(items: list[tuple[str, list[str]]], show_types: bool, count_only: bool,
                          include_hidden: bool) -> None:
    """``ros2 topic list`` / ``service list``: sorted names (``name [types]``), or their count."""
    shown = sorted((n, t) for n, t in items if include_hidden or visible(n))
    if count_only:
        print(len(shown))
        return
    for name, types in shown:
        print(f'{name} [{", ".join(types)}]' if show_types else name)


def split_full_name(full: str) -> tuple[str, str]:
    """``/ns/name`` -> (name, ``/ns``)."""
    namespace, _, name = full.rpartition('/')
    return name, namespace or '/'


# -- messages as text ------------------------------------------------------------------------
def to_plain(value: Any) -> Any:
    """A message as nested dicts and lists (field order kept), as ros2cli's echo shows it."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: to_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (list, tuple)) or type(value).__name__ in ('array', 'ndarray'):
        return [to_plain(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    if hasattr(value, 'item') and not isinstance(value, str):
        return value.item()
    return value


def echo_text(msg: Any, field: str | None) -> str:
    """One message as ``ros2 topic echo`` prints it (YAML, or one field)."""
    plain = to_plain(msg)
    if field:
        for part in field.split('.'):
            plain = plain[part]
    if not isinstance(plain, (dict, list)):
        return f'{plain}\n'
    return yaml.dump(plain, sort_keys=False, default_flow_style=False, width=math.inf,
                     allow_unicode=True)


def fill(msg: Any, values: Any, path: str = '', now: Any = None) -> None:
    """Set the fields of ``msg`` from a YAML mapping (nested messages by sub-mappings).

    As ros2cli's ``topic pub``: ``now`` for a builtin_interfaces/Time field and ``auto``
    for a std_msgs/Header set the current time (``now``, a Time message)."""
    if values is None:
        return
    if not isinstance(values, dict):
        raise ValueError(f'{path or "values"}: expected a mapping of field names (got {values!r})')
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f'{path}{key}: no such field (fields: {", ".join(fields)})')
        current = getattr(msg, key)
        kind = fields[key]
        if kind == 'builtin_interfaces/Time' and value == 'now' and now is not None:
            setattr(msg, key, now)
        elif kind == 'std_msgs/Header' and value == 'auto' and now is not None:
            current.stamp = now
        elif hasattr(current, 'get_fields_and_field_types'):
            fill(current, value, f'{path}{key}.', now)
        elif isinstance(value, list) and kind.startswith('sequence<') and '/' in kind:
            setattr(msg, key, [_filled(_element_class(kind), item, f'{path}{key}[{i}].', now)
                               for i, item in enumerate(value)])
        else:
            setattr(msg, key, float(value) if isinstance(current, float) and isinstance(value, int)
                    else value)


def _element_class(kind: str) -> Any:
    """The message class of a ``sequence<pkg/Type>`` (or bounded) field's elements."""
    from formation_log.definitions import message_class
    inner = kind[kind.index('<') + 1:].split(',')[0].rstrip('>')
    package, name = inner.split('/')
    return message_class(f'{package}/msg/{name}')


def _filled(cls: Any, values: Any, path: str, now: Any) -> Any:
    msg = cls()
    fill(msg, values, path, now)
    return msg


# -- endpoints -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Endpoint:
    """One publisher or subscription of a topic, as rmw reports it."""

    node_name: str
    node_namespace: str
    topic_type: str
    topic_type_hash: str
    endpoint_type: str
    """PUBLISHER or SUBSCRIPTION"""
    gid: str
    reliability: str
    history: str
    depth: int
    durability: str
    lifespan: str
    deadline: str
    liveliness: str
    liveliness_lease_duration: str

    @classmethod
    def of(cls, info: Any) -> Endpoint:
        """From rclpy's TopicEndpointInfo."""
        qos = info.qos_profile
        return cls(info.node_name, info.node_namespace, info.topic_type, str(info.topic_type_hash),
                   info.endpoint_type.name, '.'.join(format(x, '02x') for x in info.endpoint_gid),
                   qos.reliability.name, qos.history.name, int(qos.depth), qos.durability.name,
                   str(qos.lifespan), str(qos.deadline), qos.liveliness.name,
                   str(qos.liveliness_lease_duration))

    @property
    def kind(self) -> str:
        """``publisher`` or ``subscription``, as in the ``qos_overrides`` parameters."""
        return 'publisher' if self.endpoint_type == 'PUBLISHER' else 'subscription'

    def text(self, history: str | None = None, depth: int | None = None) -> str:
        """As rclpy prints a TopicEndpointInfo (``ros2 topic info -v``); ``history`` and
        ``depth`` replace what rmw could not report (UNKNOWN) when the node declares them."""
        history = history or self.history
        depth = self.depth if depth is None else depth
        shown = f'{history} ({depth})' if history == 'KEEP_LAST' else history
        return '\n'.join([
            f'Node name: {self.node_name}', f'Node namespace: {self.node_namespace}',
            f'Topic type: {self.topic_type}', f'Topic type hash: {self.topic_type_hash}',
            f'Endpoint type: {self.endpoint_type}', f'GID: {self.gid}', 'QoS profile:',
            f'  Reliability: {self.reliability}', f'  History (Depth): {shown}',
            f'  Durability: {self.durability}', f'  Lifespan: {self.lifespan}',
            f'  Deadline: {self.deadline}', f'  Liveliness: {self.liveliness}',
            f'  Liveliness lease duration: {self.liveliness_lease_duration}'])


@dataclass(frozen=True)
class NodeInterfaces:
    """What one node offers, each as (name, types)."""

    subscribers: list[tuple[str, list[str]]]
    publishers: list[tuple[str, list[str]]]
    service_servers: list[tuple[str, list[str]]]
    service_clients: list[tuple[str, list[str]]]


class Graph(Protocol):
    """A view of the ROS graph and a way to call services in it."""

    def nodes(self) -> list[tuple[str, str]]:
        """(name, namespace) of every node."""
        ...

    def topics(self) -> list[tuple[str, list[str]]]:
        """(name, types) of every topic."""
        ...

    def services(self) -> list[tuple[str, list[str]]]:
        """(name, types) of every service."""
        ...

    def endpoints(self, topic: str) -> tuple[list[Endpoint], list[Endpoint]]:
        """(publishers, subscriptions) of ``topic``."""
        ...

    def node_interfaces(self, node: str) -> NodeInterfaces:
        """The publishers, subscriptions, services and actions of the node ``node`` (full name)."""
        ...

    def call(self, service: str, service_type: str, request: dict) -> dict:
        """The response of a service call as plain data, with its text under ``repr``;
        Ros2Error when the service does not appear or answer within CALL_LIMIT."""
        ...


# -- a direct session ------------------------------------------------------------------------
class Session:
    """An rclpy context and a hidden node for one CLI call.

    Ctrl-C only sets a flag (``catch_sigint``): a KeyboardInterrupt raised inside a
    callback that rclpy's executor runs would be caught and logged there. :meth:`spin`,
    called from the verb's own loop, raises it instead, and whatever a callback could
    not do (see :meth:`fail`)."""

    def __init__(self, name: str = '', catch_sigint: bool = True) -> None:
        self.name = name or f'_ros2cli_{os.getpid()}'
        self.catch_sigint = catch_sigint
        self.failure: BaseException | None = None
        self.clients: dict[tuple[str, str], Any] = {}

    def __enter__(self) -> Session:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        if self.catch_sigint:
            signal.signal(signal.SIGINT, lambda _sig, _frame: self.fail(KeyboardInterrupt()))
        with transport.current().as_visitor():  # its data over UDP: it leaves no stale shared-memory port
            rclpy.init(args=['--ros-args', '--disable-rosout-logs', '--log-level', 'warn'],
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node(self.name, start_parameter_services=False)
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        self.started = time.monotonic()
        return self

    def __exit__(self, *exc: object) -> None:
        # no DDS teardown: the process ends with formation_ros.spin.exit_now (ros2 main)
        pass

    def fail(self, exc: BaseException) -> None:
        """Have the next :meth:`spin` raise ``exc`` (from a callback or a signal handler)."""
        if self.failure is None:
            self.failure = exc

    def spin(self, seconds: float) -> None:
        """Run callbacks for up to ``seconds`` [s]; raises what :meth:`fail` was given."""
        if self.failure is None:
            self.executor.spin_once(timeout_sec=seconds)
        if self.failure is not None:
            raise self.failure

    def others(self) -> list[tuple[str, str]]:
        """(name, namespace) of every node but this session's own."""
        return [(n, ns) for n, ns in self.node.get_node_names_and_namespaces()
                if n != self.node.get_name()]

    def settled(self, last_change: float) -> bool:
        """Every peer heard (up GRAPH_SETTLE, unchanged since, every endpoint's node
        known), or GRAPH_LIMIT reached."""
        now = time.monotonic()
        if now - self.started >= GRAPH_LIMIT:
            return True
        if now - last_change < GRAPH_SETTLE:
            return False
        node = self.node
        return all(info.node_name != UNKNOWN_NODE
                   for name, _ in node.get_topic_names_and_types()
                   for info in node.get_publishers_info_by_topic(name)
                   + node.get_subscriptions_info_by_topic(name))

    def signature(self) -> tuple:
        """What the graph looks like now (topics and nodes), to see when discovery stops changing it."""
        return (sorted(self.node.get_topic_names_and_types()), sorted(self.others()))

    def settle(self) -> None:
        """Spin until the graph is discovered (:meth:`settled`)."""
        seen, last_change = None, time.monotonic()
        while True:
            current = self.signature()
            if current != seen:
                seen, last_change = current, time.monotonic()
            if self.settled(last_change):
                return
            self.spin(0.05)

    def wait_for_topic(self, topic: str, limit: float = GRAPH_LIMIT) -> str | None:
        """The type of ``topic`` once it is discovered, None after ``limit`` [s]."""
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            for name, types in self.node.get_topic_names_and_types():
                if name == topic and types:
                    return types[0]
            self.spin(0.05)
        return None

    def call(self, service: str, service_type: str, request: dict) -> dict:
        """Call ``service`` with ``request`` (plain data); the response as plain data and text. Every wait
        bounded by CALL_LIMIT."""
        from formation_log.definitions import message_class
        srv = message_class(service_type)
        message = srv.Request()
        fill(message, request)
        # one client per service and type for the session (the daemon's lives for hours)
        client = self.clients.get((service, service_type))
        if client is None:
            client = self.clients[(service, service_type)] = self.node.create_client(srv, service)
        deadline = time.monotonic() + CALL_LIMIT
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise Ros2Error(f'Service {service} not available within {CALL_LIMIT:g} s')
            self.spin(0.05)
        answer = call_resending(client, message, self.spin, time.monotonic() + CALL_LIMIT,
                                RESEND_PERIOD if service_type in RESENT_TYPES else math.inf)
        if answer is None:
            raise Ros2Error(f'Service {service} did not answer within {CALL_LIMIT:g} s')
        response = answer[0]
        return {'repr': str(response), 'plain': to_plain(response)}


def call_resending(client: Any, request: Any, spin: Callable[[float], None], deadline: float,
                   resend: float = RESEND_PERIOD) -> tuple[Any, bool] | None:
    """Send ``request`` on an rclpy ``client`` and wait, ``spin(seconds)`` at a time, until
    ``deadline`` (time.monotonic() [s]) for the first response, sending the request again each
    time it has gone ``resend`` [s] unanswered (a new client's response can be lost: see
    RESENT_TYPES; math.inf: once). The response and whether the request went out more than
    once; None at the deadline. No request stays pending on the client (it may outlive the
    call, as the daemon's do): no late answers."""
    futures = [client.call_async(request)]
    resend_at = time.monotonic() + resend
    try:
        while not any(f.done() for f in futures):
            now = time.monotonic()
            if now > deadline:
                return None
            if now >= resend_at:
                futures.append(client.call_async(request))
                resend_at = now + resend
            spin(0.05)
    finally:
        for future in futures:
            client.remove_pending_request(future)
    return next(f for f in futures if f.done()).result(), len(futures) > 1


class DirectGraph:
    """The graph as this process discovers it (``--no-daemon``): slow, GRAPH_SETTLE at least."""

    def __init__(self, session: Session) -> None:
        self.session = session
        session.settle()

    def nodes(self) -> list[tuple[str, str]]:
        """:meth:`Graph.nodes` (this process's node included, as ros2cli lists its own)."""
        return self.session.node.get_node_names_and_namespaces()  # itself too, as ros2cli

    def topics(self) -> list[tuple[str, list[str]]]:
        """:meth:`Graph.topics`."""
        return [(n, list(t)) for n, t in self.session.node.get_topic_names_and_types()]

    def services(self) -> list[tuple[str, list[str]]]:
        """:meth:`Graph.services`."""
        return [(n, list(t)) for n, t in self.session.node.get_service_names_and_types()]

    def endpoints(self, topic: str) -> tuple[list[Endpoint], list[Endpoint]]:
        """:meth:`Graph.endpoints` (this process's own subscription left out)."""
        node = self.session.node
        own = node.get_name()
        return ([Endpoint.of(i) for i in node.get_publishers_info_by_topic(topic)],
                [Endpoint.of(i) for i in node.get_subscriptions_info_by_topic(topic)
                 if i.node_name != own])

    def node_interfaces(self, node: str) -> NodeInterfaces:
        """:meth:`Graph.node_interfaces`."""
        return interfaces_of(self.session.node, node)

    def call(self, service: str, service_type: str, request: dict) -> dict:
        """:meth:`Graph.call`."""
        return self.session.call(service, service_type, request)


def interfaces_of(node: Any, full: str) -> NodeInterfaces:
    """What the node ``full`` offers, asked through the rclpy node ``node``."""
    name, namespace = split_full_name(full)

    def listed(items: list) -> list[tuple[str, list[str]]]:
        return sorted((n, list(t)) for n, t in items)
    return NodeInterfaces(
        listed(node.get_subscriber_names_and_types_by_node(name, namespace)),
        listed(node.get_publisher_names_and_types_by_node(name, namespace)),
        listed(node.get_service_names_and_types_by_node(name, namespace)),
        listed(node.get_client_names_and_types_by_node(name, namespace)))


def node_names(view: Graph, include_hidden: bool = False) -> list[str]:
    """Sorted full names of the graph's nodes."""
    names = sorted({full_name(n, ns) for n, ns in view.nodes()})
    return [n for n in names if include_hidden or visible(n)]


def require_node(view: Graph, node: str) -> str:
    """The absolute name of ``node``; Ros2Error('Node not found') if it is not in the graph."""
    node = absolute(node)
    if node not in node_names(view, include_hidden=True):
        raise Ros2Error('Node not found')
    return node


PARAMETER_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                    5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                    8: 'double_array_value', 9: 'string_array_value'}
"""rcl_interfaces ParameterType -> the ParameterValue field holding it"""


def parameter_value(value: dict) -> Any:
    """The Python value of a plain rcl_interfaces/ParameterValue (None: not set)."""
    field = PARAMETER_FIELDS.get(value['type'])
    return None if field is None else value[field]


def list_parameters(view: Graph, node: str, prefixes: list[str] | None = None) -> list[str]:
    """Sorted names of a node's parameters (under ``prefixes`` if given)."""
    response = view.call(f'{node}/list_parameters', 'rcl_interfaces/srv/ListParameters',
                         {'prefixes': prefixes or [], 'depth': 0})
    return sorted(response['plain']['result']['names'])


def get_parameters(view: Graph, node: str, names: list[str]) -> list[dict]:
    """Plain ParameterValues of ``names`` (type 0 for one not set)."""
    response = view.call(f'{node}/get_parameters', 'rcl_interfaces/srv/GetParameters',
                         {'names': names})
    return response['plain']['values']


def declared_qos(view: Graph, endpoint: Endpoint, topic: str) -> tuple[str | None, int | None]:
    """The history and depth a node declared for its endpoint on ``topic`` as its
    ``qos_overrides`` parameters (what rmw cannot report); (None, None) if it did not."""
    node = full_name(endpoint.node_name, endpoint.node_namespace)
    base = f'qos_overrides.{topic}.{endpoint.kind}.'
    try:
        values = get_parameters(view, node, [base + 'history', base + 'depth'])
    except Ros2Error:
        return None, None
    if len(values) != 2:
        return None, None
    history, depth = (parameter_value(v) for v in values)
    return (history.upper() if isinstance(history, str) else None,
            depth if isinstance(depth, int) else None)
