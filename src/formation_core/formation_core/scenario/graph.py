"""The agents, the leader and the graph schedule of a scenario.

The graph is checked for what the tracking law needs of it: a spanning tree always, the
leader's data reaching every agent for consensus tracking, a balanced graph for the
paper's centroid term (77).
"""

from __future__ import annotations

import re
from typing import Any

from formation_core.graph import Edge, Graph, Topology
from formation_core.scenario.checker import Checker, show
from formation_core.tracking import TrackingMode

AGENT_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
"""usable as a ROS namespace"""
EDGE_KEYS = ('from', 'to')


def read_agents(check: Checker, node: Any) -> tuple[str, ...]:
    """The agent names, in order; problems for bad or repeated names."""
    if not isinstance(node, list) or not node:
        check.fail('agents', f'must be a non-empty list of agent names (got {show(node)})')
        return ()
    names: list[str] = []
    seen: set[str] = set()
    for i, item in enumerate(node):
        if not isinstance(item, str) or not AGENT_NAME.match(item):
            check.fail(f'agents[{i}]', 'must be a name of letters, digits and _ starting with a '
                                       f'letter, usable as a ROS namespace (got {show(item)})')
        elif item in seen:
            check.fail(f'agents[{i}]', f'duplicate agent {item!r}')
        else:
            names.append(item)
            seen.add(item)
    return tuple(names)


def read_leader(check: Checker, top: dict, agents: tuple[str, ...]) -> str | None:
    """The leader agent: as given (null: none), else the first agent when there is a
    reference to track (the paper's leader is agent 1)."""
    if 'leader' in top:
        if top['leader'] is None:
            return None
        return check.agent(top['leader'], 'leader', agents)
    return agents[0] if agents and 'reference' in top else None


def read_topology(check: Checker, node: Any, agents: tuple[str, ...], leader: str | None,
                  mode: str) -> Topology:
    """The graph at t = 0 and its switches; each phase is checked on its own."""
    empty = Topology.fixed(Graph(agents, ()))
    graph_node = check.mapping(node, 'graph', ('edges',), ('directed', 'switches'))
    if graph_node is None:
        return empty
    directed = graph_node.get('directed', True)
    if not isinstance(directed, bool):
        check.fail('graph.directed', f'must be true or false (got {show(directed)})')
        directed = True
    phase = _Phase(check, agents, directed, leader, mode)
    if 'edges' not in graph_node:
        return empty
    first = phase.read(graph_node['edges'], 'graph.edges')
    if first is None:
        return empty
    starts, graphs = [0.0], [first]
    switches = graph_node.get('switches', [])
    if not isinstance(switches, list):
        check.fail('graph.switches', f'must be a list of {{at, edges}} (got {show(switches)})')
        switches = []
    for i, item in enumerate(switches):
        path = f'graph.switches[{i}]'
        switch = check.mapping(item, path, ('at', 'edges'))
        if switch is None or 'at' not in switch or 'edges' not in switch:
            continue
        before = check.count
        at = check.number(switch['at'], f'{path}.at', gt=starts[-1])
        graph = phase.read(switch['edges'], f'{path}.edges')
        if graph is not None and check.count == before:
            starts.append(at)
            graphs.append(graph)
    return Topology(tuple(starts), tuple(graphs))


class _Phase:
    """Reads one phase's edge list."""

    def __init__(self, check: Checker, agents: tuple[str, ...], directed: bool,
                 leader: str | None, mode: str) -> None:
        self.check, self.agents, self.directed = check, agents, directed
        self.leader, self.mode = leader, mode

    def read(self, node: Any, path: str) -> Graph | None:
        check = self.check
        if not isinstance(node, list) or (not node and len(self.agents) > 1):
            # one vehicle alone has no edges to list
            check.fail(path, f'must be a non-empty list of edges (got {show(node)})')
            return None
        before = check.count
        edges: list[Edge] = []
        seen: set[tuple[str, str]] = set()
        for i, item in enumerate(node):
            parsed = self.edge(item, f'{path}[{i}]')
            if parsed is None:
                continue
            sender, receiver, weight = parsed
            pairs = [(sender, receiver)] + ([] if self.directed else [(receiver, sender)])
            for pair in pairs:
                if pair in seen:
                    check.fail(f'{path}[{i}]', f'duplicate edge {pair[0]} -> {pair[1]}')
                seen.add(pair)
                edges.append(Edge(pair[0], pair[1], weight))
        graph = Graph(self.agents, tuple(edges))
        agents_ok = not any(p.startswith('agents') for p in check.problems)
        if self.agents and agents_ok and check.count == before:
            self.check_structure(graph, path)
        return graph

    def edge(self, item: Any, path: str) -> tuple[str, str, float] | None:
        """(sender, receiver, weight) of one edge, in list or mapping form."""
        check = self.check
        if isinstance(item, dict):
            node = check.mapping(item, path, EDGE_KEYS, ('weight',))
            if node is None or any(k not in node for k in EDGE_KEYS):
                return None
            raw = [node['from'], node['to'], node.get('weight', 1.0)]
            names = (f'{path}.from', f'{path}.to', f'{path}.weight')
        elif isinstance(item, list) and len(item) in (2, 3):
            raw = list(item) + ([1.0] if len(item) == 2 else [])
            names = (f'{path}[0]', f'{path}[1]', f'{path}[2]')
        else:
            check.fail(path, 'must be [sender, receiver], [sender, receiver, weight] or '
                             f'{{from: sender, to: receiver, weight: w}} (got {show(item)})')
            return None
        before = check.count
        sender = check.agent(raw[0], names[0], self.agents)
        receiver = check.agent(raw[1], names[1], self.agents)
        weight = check.number(raw[2], names[2], gt=0.0)
        if sender is None or receiver is None or check.count > before:
            return None
        if sender == receiver:
            check.fail(path, f'self-loop on {sender}: an agent is not its own neighbour')
            return None
        return sender, receiver, weight

    def check_structure(self, graph: Graph, path: str) -> None:
        """What the control law needs of the graph (module docstring)."""
        props = graph.properties()
        leader = self.leader
        if not props.has_spanning_tree:
            self.check.fail(path, 'the graph has no spanning tree: no agent\'s data reaches '
                                  'every other agent, so the agents cannot agree on a formation')
        elif leader is not None and self.mode == TrackingMode.CONSENSUS:
            missed = graph.reaches_all_from(leader)
            if missed:
                self.check.fail(path, f'consensus tracking needs the leader {leader}\'s data to '
                                      f'reach every agent along directed edges (so that L + B is '
                                      f'non-singular); it does not reach {", ".join(missed)}')
        elif leader is not None and not props.balanced:
            culprits = ', '.join(f'{a} in-out={d:+g}' for a, d in props.imbalance.items()
                                 if abs(d) > 1e-12)
            self.check.fail(path, 'the centroid term (77) needs a balanced graph (weighted '
                                  'in-degree = out-degree at every agent, so that 1ᵀL = 0 and the '
                                  'centroid of w moves only with u_CM); unbalanced at: '
                                  f'{culprits}. Make the graph balanced, set tracking.mode: '
                                  'consensus, or set leader: null')
