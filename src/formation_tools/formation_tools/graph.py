"""``formation graph``: the communication graph a running flight really has, beside the
scenario's.

Joins the flight's ROS domain, waits until discovery has settled, and reads from the live
ROS graph which node subscribes to which agent's ``consensus`` topic and who publishes
it. For every agent the set of agents whose samples it subscribes to must equal its
in-neighbours over every topology phase of the scenario, and it must subscribe to no
other vehicle's data (no ``/formation/states``, no other vehicle's odometry); the leader
node must subscribe to the agents its law needs. Every difference is reported; the
command exits 1 if there is one.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from formation_core.events import LEADER
from formation_core.scenario import Scenario, load_scenario
from formation_ros import topics
from formation_ros.topics import consensus_subscriptions
from formation_tools import transport

DOMAIN_FILE = 'ros_domain_id'
"""written into a run directory by formation fly while the flight runs"""
SETTLE = 3.0
"""[s] the graph must stay unchanged this long (Fast DDS announces participants every 3 s)"""


@dataclass(frozen=True)
class NodeLinks:
    """What one node of the flight subscribes to and publishes, from the live graph."""

    node: str
    hears: tuple[str, ...]
    """agents whose consensus topic the node subscribes to"""
    expected: tuple[str, ...]
    """agents whose consensus topic it should subscribe to (the scenario)"""
    foreign: tuple[str, ...]
    """other topics it subscribes to that carry another vehicle's data"""
    publishes: bool
    """an agent: it publishes its own consensus topic (always True for the leader)"""

    @property
    def ok(self) -> bool:
        """Whether the agent hears exactly its in-neighbours, nothing foreign, and publishes its sample."""
        return set(self.hears) == set(self.expected) and not self.foreign and self.publishes


def target(path: str) -> tuple[Scenario, int | None]:
    """The scenario and (for a run directory) the domain of a ``formation graph`` target."""
    p = Path(path)
    if p.is_dir():
        domain = p / DOMAIN_FILE
        return (load_scenario(p / 'scenario.yaml'),
                int(domain.read_text().strip()) if domain.is_file() else None)
    return load_scenario(p), None


def expected_links(scenario: Scenario) -> dict[str, tuple[str, ...]]:
    """Node -> the agents whose consensus topic it must subscribe to
    (formation_ros.topics.consensus_subscriptions)."""
    return consensus_subscriptions(scenario)


def read_links(scenario: Scenario, domain: int, limit: float = 60.0) -> list[NodeLinks]:
    """Join ``domain``, wait for the flight's nodes and a settled graph, read the links."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.Context()
    with transport.current().as_visitor():  # its data over UDP: it leaves no stale shared-memory port
        rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO,
                   args=['--ros-args', '--disable-rosout-logs'])
        node = rclpy.create_node(f'_formation_graph_{os.getpid()}', context=context,
                                 start_parameter_services=False)
    expected = expected_links(scenario)
    deadline = time.monotonic() + limit
    seen, since = None, time.monotonic()
    while True:
        present = {topics.node_name(ns, n) for n, ns in node.get_node_names_and_namespaces()}
        snapshot = (sorted(present), sorted(node.get_topic_names_and_types()))
        if snapshot != seen:
            seen, since = snapshot, time.monotonic()
        if set(expected) <= present and time.monotonic() - since >= SETTLE:
            break
        if time.monotonic() > deadline:
            missing = sorted(set(expected) - present)
            raise RuntimeError(f'domain {domain}: after {limit:g} s the graph still lacks '
                               + (', '.join(missing) if missing else 'a settled state'))
        time.sleep(0.1)
    subscribed: dict[str, set[str]] = {name: set() for name in expected}
    foreign: dict[str, set[str]] = {name: set() for name in expected}
    publishers: dict[str, set[str]] = {}
    for topic, _ in node.get_topic_names_and_types():
        owner = _vehicle_of(topic, scenario)
        for info in node.get_subscriptions_info_by_topic(topic):
            who = topics.node_name(info.node_namespace, info.node_name)
            if who not in subscribed:
                continue
            if owner is not None and topic == topics.vehicle_topic(owner, topics.CONSENSUS):
                subscribed[who].add(owner)
            elif who != LEADER and _foreign(topic, who, owner):
                foreign[who].add(topic)
        if owner is not None and topic == topics.vehicle_topic(owner, topics.CONSENSUS):
            publishers[owner] = {topics.node_name(i.node_namespace, i.node_name)
                                 for i in node.get_publishers_info_by_topic(topic)}
    out = []
    for name, wanted in expected.items():
        agent = name.strip('/').split('/')[0] if name != LEADER else None
        out.append(NodeLinks(name, tuple(a for a in scenario.agents if a in subscribed[name]),
                             tuple(a for a in scenario.agents if a in wanted),
                             tuple(sorted(foreign[name])),
                             agent is None or name in publishers.get(agent, set())))
    return out


def _vehicle_of(topic: str, scenario: Scenario) -> str | None:
    head = topic.strip('/').split('/')[0]
    return head if head in scenario.agents else None


def _foreign(topic: str, node: str, owner: str | None) -> bool:
    """A subscription of agent ``node`` that carries another vehicle's data."""
    if topic == topics.STATES:
        return True
    return owner is not None and owner != node.strip('/').split('/')[0]


def report(links: list[NodeLinks]) -> str:
    """A table: each node's subscriptions beside the scenario's in-neighbours."""
    width = max(len(link.node) for link in links)
    rows = [f'{"node":<{width}}  {"subscribes to the samples of":<34}  {"scenario in-neighbours":<34}  check']
    for link in links:
        verdict = 'ok' if link.ok else 'DIFFERENT'
        if not link.publishes:
            verdict += ' (does not publish its own samples)'
        if link.foreign:
            verdict += f' (also hears {", ".join(link.foreign)})'
        rows.append(f'{link.node:<{width}}  {", ".join(link.hears) or "-":<34}  '
                    f'{", ".join(link.expected) or "-":<34}  {verdict}')
    return '\n'.join(rows)
