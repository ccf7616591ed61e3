"""``ros2 topic list|info|echo|hz|pub``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import yaml

from formation_tools.ros2 import api, views
from formation_tools.ros2.api import Ros2Error
from formation_tools.ros2.verbs import add_daemon_option


def topic_list(args: argparse.Namespace) -> int:
    """``ros2 topic list``: every topic (with ``-t``, its types)."""
    with views.graph(args.no_daemon) as view:
        topics = view.topics()
    api.print_names_and_types(topics, args.show_types, args.count_topics, args.include_hidden_topics)
    return 0


def topic_info(args: argparse.Namespace) -> int:
    """``ros2 topic info TOPIC [-v]``: its type, publishers and subscriptions (with QoS when verbose)."""
    with views.graph(args.no_daemon) as view:
        types = dict(view.topics()).get(args.topic_name)
        if not types:
            raise Ros2Error(f"Unknown topic '{args.topic_name}'")
        pubs, subs = view.endpoints(args.topic_name)
        line_end = '\n\n' if args.verbose else '\n'
        print(f'Type: {types[0] if len(types) == 1 else types}', end=line_end)
        for label, endpoints in (('Publisher', pubs), ('Subscription', subs)):
            print(f'{label} count: {len(endpoints)}', end=line_end)
            if not args.verbose:
                continue
            for endpoint in endpoints:
                history, depth = (None, None)
                if endpoint.history == 'UNKNOWN':
                    history, depth = api.declared_qos(view, endpoint, args.topic_name)
                print(endpoint.text(history, depth), end=line_end)
    return 0


def _subscription_qos(pubs: list[api.Endpoint]) -> Any:
    """ros2cli's choice: reliable / transient local when every publisher offers it
    (formation_ros.qos.adapted), 10 deep."""
    from formation_ros import qos
    return qos.adapted([p.reliability == 'RELIABLE' for p in pubs],
                       [p.durability == 'TRANSIENT_LOCAL' for p in pubs], depth=10)


def topic_echo(args: argparse.Namespace) -> int:
    """``ros2 topic echo TOPIC``: each message (or ``--field``) as YAML, until Ctrl-C,
    ``--once`` or ``--timeout``."""
    from formation_log.definitions import message_class
    # --timeout counts from the start: joining the graph and finding the topic spend it too
    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    with api.Session() as session:
        # a given type subscribes at once, before any publisher exists (as ros2cli)
        topic_type = args.message_type or session.wait_for_topic(
            args.topic_name, api.GRAPH_LIMIT if deadline is None
            else min(api.GRAPH_LIMIT, max(0.0, deadline - time.monotonic())))
        if topic_type is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise Ros2Error(f'No message received on {args.topic_name} within {args.timeout:g} s '
                                '(the topic was not found)')
            raise Ros2Error(f'Could not determine the type for the passed topic {args.topic_name!r}')
        cls = message_class(topic_type)
        if args.field:
            probe = api.to_plain(cls())
            for part in args.field.split('.'):
                if not isinstance(probe, dict) or part not in probe:
                    raise Ros2Error(f"Invalid field '{args.field}': '{topic_type}' has no field '{part}'")
                probe = probe[part]
        pubs = [api.Endpoint.of(i) for i in session.node.get_publishers_info_by_topic(args.topic_name)]
        received: list[Any] = []

        def on_message(msg: Any) -> None:
            if args.once and received:
                return
            received.append(msg)
            try:
                sys.stdout.write(api.echo_text(msg, args.field) + '---\n')
                sys.stdout.flush()
            except BrokenPipeError as exc:  # raised in the verb's loop, not in rclpy's
                session.fail(exc)

        session.node.create_subscription(cls, args.topic_name, on_message, _subscription_qos(pubs))
        while not (args.once and received):
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0.0:
                if received:
                    break  # the time given is up: what arrived was printed
                raise Ros2Error(f'No message received on {args.topic_name} within {args.timeout:g} s')
            session.spin(0.1 if left is None else min(0.1, left))
    return 0


def topic_hz(args: argparse.Namespace) -> int:
    """``ros2 topic hz TOPIC``: the average rate and the spread of intervals, until Ctrl-C
    or ``--count`` reports."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from formation_log.definitions import message_class
    with api.Session() as session:
        topic_type = session.wait_for_topic(args.topic_name)
        if topic_type is None:
            raise Ros2Error(f"Unknown topic '{args.topic_name}'")
        arrivals: list[float] = []
        session.node.create_subscription(
            message_class(topic_type), args.topic_name, lambda _msg: arrivals.append(time.monotonic()),
            QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        next_report = time.monotonic() + 1.0
        reports = 0
        while args.count is None or reports < args.count:
            session.spin(0.05)
            if time.monotonic() < next_report:
                continue
            next_report += 1.0
            window = arrivals[-args.window:]
            if len(window) < 2:
                continue
            gaps = [b - a for a, b in zip(window, window[1:], strict=False)]
            mean = sum(gaps) / len(gaps)
            std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
            print(f'average rate: {1.0 / mean:.3f}\n\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s '
                  f'std dev: {std:.5f}s window: {len(window)}', flush=True)
            reports += 1
    return 0


LIVELINESS = ('system_default', 'automatic', 'manual_by_topic', 'best_available')
"""``--qos-liveliness`` choices (rclpy's QoSLivelinessPolicy short keys, as ros2cli offers)"""


def _publisher_qos(args: argparse.Namespace) -> Any:
    """The publisher's QoS of ``ros2 topic pub``'s options. The liveliness ones matter here:
    formation's stream subscriptions request AUTOMATIC with a 0.5 s lease (formation_ros.qos),
    which a publisher of the default (infinite) lease never matches."""
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
    extra: dict[str, Any] = {}
    if args.qos_liveliness is not None:
        extra['liveliness'] = LivelinessPolicy[args.qos_liveliness.upper()]
    if args.qos_liveliness_lease_duration_seconds is not None:
        extra['liveliness_lease_duration'] = _duration(args.qos_liveliness_lease_duration_seconds)
    return QoSProfile(depth=args.qos_depth,
                      reliability=ReliabilityPolicy[args.qos_reliability.upper()],
                      durability=DurabilityPolicy[args.qos_durability.upper()], **extra)


def topic_pub(args: argparse.Namespace) -> int:
    """``ros2 topic pub TOPIC TYPE VALUES``: publish at ``--rate`` (or ``--once``)."""
    from formation_log.definitions import message_class
    try:
        cls = message_class(args.message_type)
    except (ImportError, AttributeError, ValueError):
        raise Ros2Error('The passed message type is invalid') from None
    values = yaml.safe_load(args.values) if args.values else {}
    if not isinstance(values, dict):
        raise Ros2Error('The passed value needs to be a dictionary in YAML format')
    times = 1 if args.once else args.times
    wait = args.wait_matching_subscriptions
    if wait is None:
        wait = 1 if times else 0
    with api.Session() as session:
        publisher = session.node.create_publisher(cls, args.topic_name, _publisher_qos(args))
        deadline = time.monotonic() + args.max_wait_time_secs
        if publisher.get_subscription_count() < wait:
            print(f'Waiting for at least {wait} matching subscription(s)...', flush=True)
        while publisher.get_subscription_count() < wait:
            if time.monotonic() > deadline:
                raise Ros2Error(f'Timed out waiting for subscribers: Expected {wait} subcribers but '
                                f'only got {publisher.get_subscription_count()} subscribers')
            session.spin(0.1)
        print('publisher: beginning loop', flush=True)
        count = 0
        period = 1.0 / args.rate
        next_at = time.monotonic()
        while not times or count < times:
            msg = cls()
            try:
                api.fill(msg, values, now=session.node.get_clock().now().to_msg())
            except (ValueError, TypeError, AssertionError) as exc:
                raise Ros2Error(f'Failed to populate field: {exc}') from None
            count += 1
            if args.print and count % args.print == 0:
                print(f'publishing #{count}: {msg!r}\n', flush=True)
            publisher.publish(msg)
            next_at += period
            while not times or count < times:
                remaining = next_at - time.monotonic()
                if remaining <= 0:
                    break
                session.spin(min(remaining, 0.1))
        # let the last message reach the wire (its readers acknowledge it)
        publisher.wait_for_all_acked(_duration(args.keep_alive))
    return 0


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    topic = sub.add_parser('topic', help='Various topic related sub-commands')
    verbs = topic.add_subparsers(dest='verb', metavar='Commands', required=True)

    lst = verbs.add_parser('list', help='Output a list of available topics')
    lst.add_argument('-t', '--show-types', action='store_true', help='Additionally show the topic type')
    lst.add_argument('-c', '--count-topics', action='store_true',
                     help='Only display the number of topics discovered')
    lst.add_argument('--include-hidden-topics', action='store_true', help='Consider hidden topics as well')
    add_daemon_option(lst)
    lst.set_defaults(func=topic_list)

    info = verbs.add_parser('info', help='Print information about a topic')
    info.add_argument('topic_name', help="Name of the ROS topic to get info (e.g. '/chatter')")
    info.add_argument('-v', '--verbose', action='store_true',
                      help='Prints detailed information like the node name, node namespace, topic '
                           'type, GUID and QoS Profile of the publishers and subscribers')
    add_daemon_option(info)
    info.set_defaults(func=topic_info)

    echo = verbs.add_parser('echo', help='Output messages from a topic')
    echo.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    echo.add_argument('message_type', nargs='?',
                      help='Type of the ROS message (default: discovered from the publishers)')
    echo.add_argument('--once', action='store_true', help='Print the first message received and then exit')
    echo.add_argument('--field', help='Echo a selected field of a message (e.g. pose.pose.position)')
    echo.add_argument('--timeout', type=float, help='Give up after this many seconds [s]')
    echo.set_defaults(func=topic_echo)

    hz = verbs.add_parser('hz', help='Print the average receiving rate to screen')
    hz.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    hz.add_argument('--window', '-w', type=int, default=10000, help='window size, in # of messages')
    hz.add_argument('--count', type=int, help='stop after this many reports')
    hz.set_defaults(func=topic_hz)

    _add_pub(verbs.add_parser('pub', help='Publish a message to a topic'))


def _add_pub(pub: argparse.ArgumentParser) -> None:
    """``ros2 topic pub``'s options, as Jazzy's."""
    pub.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    pub.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    pub.add_argument('values', nargs='?', default='{}',
                     help='Values to fill the message with in YAML format (e.g. "data: Hello World")')
    pub.add_argument('-r', '--rate', metavar='N', type=float, default=1.0,
                     help='Publishing rate in Hz (default: 1)')
    pub.add_argument('-p', '--print', metavar='N', type=int, default=1,
                     help='Only print every N-th published message (default: 1)')
    once = pub.add_mutually_exclusive_group()
    once.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    once.add_argument('-t', '--times', type=int, default=0,
                      help='Publish this number of times and then exit')
    pub.add_argument('-w', '--wait-matching-subscriptions', type=int, default=None,
                     help='Wait until finding the specified number of matching subscriptions '
                          '(default: 1 with --once or --times, else 0)')
    pub.add_argument('--max-wait-time-secs', type=float, default=api.GRAPH_LIMIT,
                     help=f'Longest wait for those subscriptions [s] (default {api.GRAPH_LIMIT:g})')
    pub.add_argument('--keep-alive', metavar='N', type=float, default=0.1,
                     help='Keep publishing node alive for N seconds after the last msg (default: 0.1)')
    pub.add_argument('--qos-depth', type=int, default=1, help='Queue size (default: 1)')
    pub.add_argument('--qos-reliability', choices=('reliable', 'best_effort'), default='reliable',
                     help='Reliability (default: reliable)')
    pub.add_argument('--qos-durability', choices=('volatile', 'transient_local'), default='volatile',
                     help='Durability (default: volatile)')
    pub.add_argument('--qos-liveliness', choices=LIVELINESS,
                     help='Liveliness kind (default: the RMW\'s; formation\'s streams: automatic)')
    pub.add_argument('--qos-liveliness-lease-duration-seconds', type=float, metavar='S',
                     help='Liveliness lease [s] (default: infinite; formation\'s streams request 0.5 '
                          'at most)')
    pub.set_defaults(func=topic_pub)
