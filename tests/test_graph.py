"""Graphs: Laplacians from edges and the properties the controller relies on."""

import numpy as np

from formation_core.graph import Edge, Graph

AGENTS = ('a', 'b', 'c')


def test_directed_cycle_laplacian_and_properties():
    g = Graph(AGENTS, (Edge('a', 'b'), Edge('b', 'c'), Edge('c', 'a')))
    # b hears a: row b has +1 on b and -1 on a
    assert np.array_equal(g.laplacian, np.array([[1, 0, -1], [-1, 1, 0], [0, -1, 1]], float))
    p = g.properties()
    assert p.strongly_connected and p.balanced and p.has_spanning_tree
    assert np.allclose(sorted(e.real for e in p.eigenvalues), [0.0, 1.5, 1.5])
    assert abs(p.algebraic_connectivity - 1.5) < 1e-12


def test_weighted_undirected_chain():
    edges = (Edge('a', 'b', 2.0), Edge('b', 'a', 2.0), Edge('b', 'c', 0.5), Edge('c', 'b', 0.5))
    p = Graph(AGENTS, edges).properties()
    lap = np.array([[2, -2, 0], [-2, 2.5, -0.5], [0, -0.5, 0.5]])
    assert np.allclose(sorted(e.real for e in p.eigenvalues), sorted(np.linalg.eigvalsh(lap)))
    assert p.balanced and p.strongly_connected


def test_directed_chain_has_spanning_tree_but_is_not_balanced():
    p = Graph(AGENTS, (Edge('a', 'b'), Edge('b', 'c'))).properties()
    assert p.has_spanning_tree and not p.strongly_connected and not p.balanced
    assert p.imbalance == {'a': -1.0, 'b': 0.0, 'c': 1.0}


def test_disconnected_graph_has_no_spanning_tree():
    p = Graph(AGENTS + ('d',), (Edge('a', 'b'), Edge('c', 'd'))).properties()
    assert not p.has_spanning_tree and p.algebraic_connectivity == 0.0


def test_connectivity_and_reach_agree_with_scipy_on_random_digraphs():
    """The pure-Python strong components and reach (no scipy in a node's start-up) against
    scipy.sparse.csgraph, the trusted peer, on 400 random digraphs from empty to dense."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    from formation_core.graph import _strong_components

    rng = np.random.default_rng(7)
    kinds = {'strong': 0, 'tree only': 0, 'neither': 0}
    for _ in range(400):
        n, density = int(rng.integers(1, 13)), rng.random() ** 2
        pairs = [(s, r) for s in range(n) for r in range(n) if s != r and rng.random() < density]
        senders = np.array([s for s, _ in pairs], dtype=np.intp)
        receivers = np.array([r for _, r in pairs], dtype=np.intp)
        links = csr_matrix((np.ones(len(pairs)), (senders, receivers)), shape=(n, n))
        count, label = connected_components(links, directed=True, connection='strong')
        ours_count, ours_label = _strong_components(n, senders, receivers)
        assert ours_count == count
        # the same partition, whatever the labels' numbering
        assert len({(a, b) for a, b in zip(label.tolist(), ours_label.tolist(), strict=True)}) == count
        names = tuple(f'uav{i + 1}' for i in range(n))
        graph = Graph(names, tuple(Edge(names[s], names[r]) for s, r in pairs))
        p = graph.properties()
        kinds['strong' if p.strongly_connected else 'tree only' if p.has_spanning_tree else 'neither'] += 1
        root = int(rng.integers(n))
        reached = set(breadth_first_order(links, root, directed=True, return_predecessors=False).tolist())
        assert graph.reaches_all_from(names[root]) == [a for i, a in enumerate(names) if i not in reached]
    assert min(kinds.values()) >= 40, kinds
