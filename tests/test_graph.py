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
