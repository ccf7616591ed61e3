"""What the top view draws: every snapshot labelled with its time (settled ones sharing a
label), one-way links as arrows sender -> receiver, two-way links as lines."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from conftest import CONFIG  # noqa: E402

from formation_core.scenario import load_scenario  # noqa: E402
from formation_tools.figures import _arrows, _links, _snapshot_labels  # noqa: E402


def test_one_way_links_are_told_from_two_way_ones():
    cycle = SimpleNamespace(scenario=load_scenario(CONFIG / 'paper_cyclic.yaml'))
    assert _links(cycle) == ([], [(0, 1), (1, 2), (2, 0)])  # uav1 -> uav2 -> uav3 -> uav1
    ring = SimpleNamespace(scenario=load_scenario(CONFIG / 'figure8_ring6.yaml'))
    two_way, one_way = _links(ring)
    assert one_way == [] and two_way == [(0, 1), (0, 5), (1, 2), (2, 3), (3, 4), (4, 5)]


def test_an_arrow_points_from_the_sender_to_the_receiver():
    fig, ax = plt.subplots()
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    _arrows(ax, pos, [(0, 1), (2, 0)], 0.004)
    quiver, = ax.collections
    assert np.allclose(quiver.U, [0.7, 0.0]) and np.allclose(quiver.V, [0.0, -1.4])
    assert np.allclose(quiver.X, [0.15, 0.0]) and np.allclose(quiver.Y, [0.0, 1.7])
    plt.close(fig)


def test_every_snapshot_is_labelled_with_its_time_and_settled_ones_share_a_label():
    fig, ax = plt.subplots()
    times = np.array([0.0, 1.0, 3.0, 7.5, 30.0])
    moving = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.5, 1.0, 1.0]])
    pos = np.stack([moving + [2.0 * k, 0.0, 0.0] for k in (0, 1, 2, 3, 3)])  # settled from 7.5 s
    _snapshot_labels(ax, pos, times, [0, 2, 3, 4])
    labels = sorted(t.get_text() for t in ax.texts)
    assert labels == ['t = 0 s', 't = 3 s', 't = 7.5, 30 s']
    assert all(np.allclose(t.xy, pos[k, 2, :2]) for t, k in zip(ax.texts, (0, 2, 3), strict=True))
    plt.close(fig)
