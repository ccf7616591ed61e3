"""Information-exchange graphs and their Laplacians.

An edge ``(sender, receiver, weight)`` means the receiver hears the sender: the
receiver's control sums ``weight · (w_receiver - w_sender)``. The adjacency matrix
is ``A[receiver, sender] = weight`` and the Laplacian ``L = diag(A 1) - A``, so the
consensus dynamics read ``ẇ = -L w`` (eq. (1), (40)). An undirected edge is the
pair of directed edges with the same weight.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Edge:
    """Directed information link: ``receiver`` uses ``sender``'s data with ``weight``."""

    sender: str
    receiver: str
    weight: float = 1.0


@dataclass(frozen=True)
class GraphProperties:
    """What a user needs to know about a graph before flying on it."""

    strongly_connected: bool
    has_spanning_tree: bool
    balanced: bool
    eigenvalues: tuple[complex, ...]
    algebraic_connectivity: float
    """Smallest real part of the non-zero Laplacian eigenvalues (Fiedler value if undirected);
    NaN above SPECTRUM_LIMIT agents."""
    imbalance: dict[str, float]
    """Per agent: weighted in-degree minus out-degree (all zero when balanced)."""


@dataclass(frozen=True)
class Graph:
    """A weighted digraph over ``agents`` (ordered; index i is agent ``agents[i]``)."""

    agents: tuple[str, ...]
    edges: tuple[Edge, ...]

    @cached_property
    def _positions(self) -> dict[str, int]:
        return {a: i for i, a in enumerate(self.agents)}

    def index(self, agent: str) -> int:
        """Row of ``agent`` in the graph's matrices."""
        return self._positions[agent]

    @property
    def adjacency(self) -> np.ndarray:
        """``A (N, N)``, ``A[receiver, sender] = weight``."""
        n = len(self.agents)
        adj = np.zeros((n, n))
        for edge in self.edges:
            adj[self.index(edge.receiver), self.index(edge.sender)] += edge.weight
        return adj

    @property
    def laplacian(self) -> np.ndarray:
        """``L = diag(A 1) - A`` (N, N)."""
        adj = self.adjacency
        return np.diag(adj.sum(axis=1)) - adj

    def in_neighbours(self, agent: str) -> tuple[tuple[str, float], ...]:
        """The agents whose data ``agent`` uses, with weights, in edge order."""
        return self._in_neighbours.get(agent, ())

    @cached_property
    def _in_neighbours(self) -> dict[str, tuple[tuple[str, float], ...]]:
        table: dict[str, list[tuple[str, float]]] = {}
        for e in self.edges:
            table.setdefault(e.receiver, []).append((e.sender, e.weight))
        return {a: tuple(v) for a, v in table.items()}

    def edge_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(sender_index, receiver_index, weight)`` arrays, for vectorised sums."""
        senders = np.array([self.index(e.sender) for e in self.edges], dtype=np.intp)
        receivers = np.array([self.index(e.receiver) for e in self.edges], dtype=np.intp)
        weights = np.array([e.weight for e in self.edges], dtype=float)
        return senders, receivers, weights

    def without(self, lost: set[str]) -> Graph:
        """The graph with every edge touching an agent in ``lost`` removed."""
        return Graph(self.agents, tuple(e for e in self.edges
                                        if e.sender not in lost and e.receiver not in lost))

    def reaches_all_from(self, root: str) -> list[str]:
        """The agents that ``root``'s data does not reach along directed edges (empty: all)."""
        senders, receivers, _ = self.edge_arrays()
        reached = _reached(_out_lists(len(self.agents), senders, receivers), [self.index(root)])
        return [a for i, a in enumerate(self.agents) if not reached[i]]

    def properties(self) -> GraphProperties:
        """Connectivity and balance in O(N + E); the Laplacian spectrum up to
        :data:`SPECTRUM_LIMIT` agents (dense eigenvalues cost O(N³))."""
        n = len(self.agents)
        senders, receivers, weights = self.edge_arrays()
        in_deg = np.bincount(receivers, weights, n) if n else np.zeros(0)
        out_deg = np.bincount(senders, weights, n) if n else np.zeros(0)
        imbalance = {a: float(in_deg[i] - out_deg[i]) for i, a in enumerate(self.agents)}
        balanced = bool(np.allclose(in_deg, out_deg, atol=1e-12))
        strongly, spanning = _connectivity(n, senders, receivers)
        eigenvalues: tuple[complex, ...] = ()
        connectivity = float('nan') if spanning else 0.0
        if n <= SPECTRUM_LIMIT:
            eig = np.linalg.eigvals(self.laplacian) if n else np.array([])
            eig = eig[np.lexsort((eig.imag, eig.real))]
            eigenvalues = tuple(complex(round(e.real, 12), round(e.imag, 12)) for e in eig)
            nonzero = [e.real for e in eig if abs(e) > 1e-9]
            connectivity = float(min(nonzero)) if nonzero and spanning else 0.0
        return GraphProperties(strongly_connected=strongly, has_spanning_tree=spanning,
                               balanced=balanced, eigenvalues=eigenvalues,
                               algebraic_connectivity=connectivity, imbalance=imbalance)


@dataclass(frozen=True)
class Topology:
    """A graph that switches over time: ``graphs[p]`` is in force from ``starts[p]`` [s].

    ``starts[0] == 0`` and starts increase. A phase begins at the first control tick at
    or after its start (:meth:`phase`), the same tick in every node.
    """

    starts: tuple[float, ...]
    graphs: tuple[Graph, ...]

    @staticmethod
    def fixed(graph: Graph) -> Topology:
        """A topology of one graph for the whole run."""
        return Topology((0.0,), (graph,))

    @property
    def switching(self) -> bool:
        """Whether the graph changes during the run (more than one phase)."""
        return len(self.graphs) > 1

    def phase(self, t: float) -> int:
        """Index of the phase in force at time t [s]."""
        return phase_index(self.starts, t)

    def graph_at(self, t: float) -> Graph:
        """The graph in force at time ``t`` [s]."""
        return self.graphs[self.phase(t)]

    def in_neighbours(self, agent: str) -> tuple[str, ...]:
        """Every agent whose data ``agent`` uses in some phase, first-appearance order."""
        seen: dict[str, None] = {}
        for graph in self.graphs:
            for name, _ in graph.in_neighbours(agent):
                seen.setdefault(name, None)
        return tuple(seen)

    def weights(self, agent: str) -> tuple[tuple[float, ...], ...]:
        """Per phase, the weight of each of :meth:`in_neighbours` (0 where there is no edge)."""
        union = self.in_neighbours(agent)
        table = []
        for graph in self.graphs:
            mine = dict(graph.in_neighbours(agent))
            table.append(tuple(mine.get(n, 0.0) for n in union))
        return tuple(table)


def phase_index(starts: tuple[float, ...], t: float) -> int:
    """Index of the last of the increasing ``starts`` [s] at or before t (1 ns of slack
    for tick round-off)."""
    p = 0
    while p + 1 < len(starts) and starts[p + 1] <= t + 1e-9:
        p += 1
    return p


SPECTRUM_LIMIT = 400
"""Largest graph whose Laplacian eigenvalues are computed (beyond it they are not reported)."""


def _connectivity(n: int, senders: np.ndarray, receivers: np.ndarray) -> tuple[bool, bool]:
    """(strongly connected, has a spanning tree) of the digraph sender -> receiver.

    A spanning tree exists iff exactly one strongly connected component receives no edge
    from another component (the root component of the condensation).
    """
    if n == 0:
        return False, False
    count, label = _strong_components(n, senders, receivers)
    if count == 1:
        return True, True
    entered = np.zeros(count, dtype=bool)
    crossing = label[senders] != label[receivers]
    entered[label[receivers[crossing]]] = True
    return False, int((~entered).sum()) == 1


def _out_lists(n: int, senders: np.ndarray, receivers: np.ndarray) -> list[list[int]]:
    """Each vertex's successors along the edges sender -> receiver."""
    out: list[list[int]] = [[] for _ in range(n)]
    for s, r in zip(senders.tolist(), receivers.tolist(), strict=True):
        out[s].append(r)
    return out


def _reached(out: list[list[int]], order: list[int], reached: list[bool] | None = None,
             visit: list[int] | None = None) -> list[bool]:
    """Which vertices a walk along ``out`` reaches from the vertices of ``order``, each
    in turn; ``visit`` (if given) gets every vertex in the order its walk finishes it."""
    reached = [False] * len(out) if reached is None else reached
    for start in order:
        if reached[start]:
            continue
        reached[start] = True
        stack = [(start, iter(out[start]))]
        while stack:
            vertex, successors = stack[-1]
            following = next((s for s in successors if not reached[s]), None)
            if following is None:
                stack.pop()
                if visit is not None:
                    visit.append(vertex)
            else:
                reached[following] = True
                stack.append((following, iter(out[following])))
    return reached


def _strong_components(n: int, senders: np.ndarray, receivers: np.ndarray) -> tuple[int, np.ndarray]:
    """(how many strongly connected components, each vertex's component label), by
    Kosaraju's two walks in O(N + E): pure Python, so that a node process that checks its
    graph does not import scipy.sparse (0.4 s of start-up per process)."""
    finished: list[int] = []
    _reached(_out_lists(n, senders, receivers), list(range(n)), visit=finished)
    back = _out_lists(n, receivers, senders)
    label = np.full(n, -1, dtype=np.intp)
    assigned = [False] * n
    count = 0
    for root in reversed(finished):
        if assigned[root]:
            continue
        members: list[int] = []
        _reached(back, [root], reached=assigned, visit=members)
        label[members] = count
        count += 1
    return count, label
