"""Information-exchange graphs and their Laplacians.

An edge ``(sender, receiver, weight)`` means the receiver hears the sender: the
receiver's control sums ``weight · (w_receiver - w_sender)``. The adjacency matrix
is ``A[receiver, sender] = weight`` and the Laplacian ``L = diag(A 1) - A``, so the
consensus dynamics read ``ẇ = -L w`` (eq. (1), (40)). An undirected edge is the
pair of directed edges with the same weight.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    """Smallest real part of the non-zero Laplacian eigenvalues (Fiedler value if undirected)."""
    imbalance: dict[str, float]
    """Per agent: weighted in-degree minus out-degree (all zero when balanced)."""


@dataclass(frozen=True)
class Graph:
    """A weighted digraph over ``agents`` (ordered; index i is agent ``agents[i]``)."""

    agents: tuple[str, ...]
    edges: tuple[Edge, ...]

    def index(self, agent: str) -> int:
        return self.agents.index(agent)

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
        return tuple((e.sender, e.weight) for e in self.edges if e.receiver == agent)

    def edge_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(sender_index, receiver_index, weight)`` arrays, for vectorised sums."""
        senders = np.array([self.index(e.sender) for e in self.edges], dtype=np.intp)
        receivers = np.array([self.index(e.receiver) for e in self.edges], dtype=np.intp)
        weights = np.array([e.weight for e in self.edges], dtype=float)
        return senders, receivers, weights

    def without(self, lost: set[str]) -> 'Graph':
        """The graph with every edge touching an agent in ``lost`` removed."""
        return Graph(self.agents, tuple(e for e in self.edges
                                        if e.sender not in lost and e.receiver not in lost))

    def properties(self) -> GraphProperties:
        adj = self.adjacency
        lap = self.laplacian
        n = len(self.agents)
        reach = _reachability(adj > 0)
        strongly = bool(reach.all())
        # A spanning tree exists iff some agent's data reaches every agent.
        spanning = bool(reach.all(axis=0).any()) if n else False
        in_deg = adj.sum(axis=1)
        out_deg = adj.sum(axis=0)
        imbalance = {a: float(in_deg[i] - out_deg[i]) for i, a in enumerate(self.agents)}
        balanced = bool(np.allclose(in_deg, out_deg, atol=1e-12))
        eig = np.linalg.eigvals(lap) if n else np.array([])
        eig = eig[np.lexsort((eig.imag, eig.real))]
        nonzero = [e.real for e in eig if abs(e) > 1e-9]
        return GraphProperties(
            strongly_connected=strongly,
            has_spanning_tree=spanning,
            balanced=balanced,
            eigenvalues=tuple(complex(round(e.real, 12), round(e.imag, 12)) for e in eig),
            algebraic_connectivity=float(min(nonzero)) if nonzero and spanning else 0.0,
            imbalance=imbalance,
        )


def _reachability(links: np.ndarray) -> np.ndarray:
    """``R[i, j]``: data of agent j reaches agent i along edges (reflexive)."""
    n = links.shape[0]
    reach = links | np.eye(n, dtype=bool)
    for _ in range(max(1, int(np.ceil(np.log2(max(n, 2)))) + 1)):
        reach = reach | ((reach.astype(np.int64) @ reach.astype(np.int64)) > 0)
    return reach
