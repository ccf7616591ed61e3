"""Paper-style figures of a run (PNG, headless matplotlib)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after selecting the headless backend)
import numpy as np  # noqa: E402

from formation_core.rotation import quat_to_euler  # noqa: E402
from formation_core.rotors import hover_speed  # noqa: E402
from formation_tools.run_data import flying_centroid, formation_error_series  # noqa: E402

DPI = 150
LEGEND_AGENTS = 10
"""up to this many vehicles each has its own legend entry; beyond, one entry says how many
(colour runs with the vehicle's index) and the lines are drawn as one collection"""
MAX_POINTS = 2000
"""samples drawn per line at most (plots of long runs are decimated to this)"""


def _every(count: int) -> np.ndarray:
    """Indices of at most MAX_POINTS samples of ``count``, evenly spread, the last one kept."""
    if count <= MAX_POINTS:
        return np.arange(count)
    return np.unique(np.r_[np.linspace(0, count - 1, MAX_POINTS).astype(int), count - 1])


def _binned_max(values: np.ndarray) -> np.ndarray:
    """``values (T,)`` at the samples of :func:`_every`, each the largest of its bin (a
    decimated error curve keeps its peaks)."""
    keep = _every(len(values))
    if len(keep) == len(values):
        return values
    return np.array([np.nanmax(values[a:b + 1]) if np.isfinite(values[a:b + 1]).any() else np.nan
                     for a, b in zip(np.r_[0, keep[:-1] + 1], keep, strict=True)])


def _vehicle_lines(ax, x: np.ndarray, y: np.ndarray, agents: tuple[str, ...], colours, lw: float,
                   z: np.ndarray | None = None) -> None:
    """One line per vehicle of ``x, y (, z) (T, N)``: plotted and labelled each when few,
    one (3D) line collection and one legend entry when many."""
    keep = _every(len(x))
    x, y = x[keep], y[keep]
    if len(agents) <= LEGEND_AGENTS:
        for i, agent in enumerate(agents):
            ax.plot(x[:, i], y[:, i], *(() if z is None else (z[keep, i],)), color=colours[i], lw=lw,
                    label=agent)
        return
    columns = [x.T, y.T] + ([] if z is None else [z[keep].T])
    segments = np.stack(columns, axis=-1)
    if z is None:
        from matplotlib.collections import LineCollection
        ax.add_collection(LineCollection(list(segments), colors=colours, linewidths=0.5 * lw))
        ax.autoscale_view()
    else:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection  # type: ignore[import-untyped]
        ax.add_collection3d(Line3DCollection(segments, colors=colours, linewidths=0.5 * lw))
        for axis, data in zip('xyz', columns, strict=True):
            getattr(ax, f'set_{axis}lim')(np.nanmin(data), np.nanmax(data))
    ax.plot([], [], color=colours[len(agents) // 2], lw=lw,
            label=f'{len(agents)} vehicles (colour: {agents[0]} … {agents[-1]})')


def _edge_segments(run, k: int, dims: int) -> np.ndarray:
    """(E, 2, dims) segments of the graph's edges at sample ``k``."""
    pairs = np.array(_edges(run), dtype=int).reshape(-1, 2)
    pos = run.positions[k, :, :dims]
    return np.stack([pos[pairs[:, 0]], pos[pairs[:, 1]]], axis=1)


def _snapshot_times(times: np.ndarray, count: int = 4) -> list[int]:
    """Indices of formation snapshots: start, a few early instants, end."""
    marks = [0.0, 0.1, 0.25, 1.0]
    span = times[-1] - times[0]
    return sorted({int(np.searchsorted(times, times[0] + f * span)) for f in marks[:count]}
                  | {len(times) - 1})


def _edges(run) -> list[tuple[int, int]]:
    sc = run.scenario
    pairs = {tuple(sorted((sc.index(e.sender), sc.index(e.receiver)))) for e in sc.graph.edges}
    return sorted(pairs)


def _colours(n: int):
    cmap = plt.get_cmap('tab10' if n <= 10 else 'viridis')
    return [cmap(i if n <= 10 else i / max(1, n - 1)) for i in range(n)]


def trajectories_3d(run, out: Path) -> Path:
    """trajectories_3d.png: the paths in 3D [m]; its path."""
    sc, pos = run.scenario, run.positions
    colours = _colours(sc.n_agents)
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection='3d')
    _vehicle_lines(ax, pos[..., 0], pos[..., 1], sc.agents, colours, 1.4, z=pos[..., 2])
    ax.scatter(*pos[0].T, c=colours, marker='o', s=30 if sc.n_agents <= LEGEND_AGENTS else 6)
    ax.scatter(*pos[-1].T, c=colours, marker='^', s=45 if sc.n_agents <= LEGEND_AGENTS else 8)
    snapshots = _snapshot_times(run.times)
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    for k in snapshots:
        ax.add_collection3d(Line3DCollection(_edge_segments(run, k, 3), colors='0.35', linewidths=0.9,
                                             linestyles='--'))
    for k in (snapshots[0], snapshots[-1]):
        ax.text(*pos[k].mean(axis=0), f' t = {run.times[k]:.0f} s', fontsize=8, color='0.2')
    ax.scatter([], [], color='0.3', marker='o', label='start')
    ax.scatter([], [], color='0.3', marker='^', label='end')
    ax.plot([], [], color='0.35', ls='--', lw=0.9, label='graph edges (snapshots)')
    ax.set_xlabel('x (east) [m]')
    ax.set_ylabel('y (north) [m]')
    ax.set_zlabel('z (up) [m]')
    ax.set_title(f'{sc.name}: trajectories and formation snapshots')
    ax.legend(loc='upper left', fontsize=8)
    path = out / 'trajectories_3d.png'
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _links(run) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """The graph's links as (two-way pairs i < j, one-way (sender, receiver) pairs)."""
    sc = run.scenario
    directed = {(sc.index(e.sender), sc.index(e.receiver)) for e in sc.graph.edges}
    both = sorted({(min(a, b), max(a, b)) for a, b in directed if (b, a) in directed})
    return both, sorted(e for e in directed if (e[1], e[0]) not in directed)


def _arrows(ax, pos: np.ndarray, one_way: list[tuple[int, int]], width: float) -> None:
    """Arrows sender -> receiver at positions ``pos (N, 2)``, stopped short of both vehicles."""
    pairs = np.array(one_way, dtype=int).reshape(-1, 2)
    start, end = pos[pairs[:, 0]], pos[pairs[:, 1]]
    span = end - start
    tail = start + 0.15 * span
    ax.quiver(tail[:, 0], tail[:, 1], 0.7 * span[:, 0], 0.7 * span[:, 1], angles='xy',
              scale_units='xy', scale=1, color='0.25', width=width, headwidth=4.5, headlength=6,
              headaxislength=5, zorder=3)


def _snapshot_labels(ax, pos: np.ndarray, times: np.ndarray, snapshots: list[int]) -> None:
    """``t = ... s`` beside each snapshot (above its topmost vehicle); snapshots drawn at
    nearly the same place (a settled formation) share one label."""
    span = float(np.ptp(pos[..., :2].reshape(-1, 2), axis=0).max()) or 1.0
    anchors: list[tuple[np.ndarray, list[float]]] = []
    for k in snapshots:
        top = pos[k, int(np.argmax(pos[k, :, 1])), :2]
        for anchor, labels in anchors:
            if np.hypot(*(anchor - top)) < 0.04 * span:
                labels.append(float(times[k]))
                break
        else:
            anchors.append((top, [float(times[k])]))
    for anchor, labels in anchors:
        ax.annotate('t = ' + ', '.join(f'{t:.1f}'.removesuffix('.0') for t in labels) + ' s', anchor,
                    xytext=(0, 6), textcoords='offset points', ha='center', fontsize=7,
                    color='0.15', bbox={'boxstyle': 'round,pad=0.15', 'fc': 'white', 'ec': 'none',
                                        'alpha': 0.75}, zorder=4)


def top_view(run, out: Path) -> Path:
    """top_view.png: the paths seen from above, the formation at a few instants (labelled
    with their times) with the graph's links, one-way links as arrows sender -> receiver
    on the last one; its path."""
    sc, pos = run.scenario, run.positions
    colours = _colours(sc.n_agents)
    few = sc.n_agents <= LEGEND_AGENTS
    fig, ax = plt.subplots(figsize=(6.5, 6.0) if few else (8.6, 6.0))
    _vehicle_lines(ax, pos[..., 0], pos[..., 1], sc.agents, colours, 1.4)
    ax.scatter(pos[0, :, 0], pos[0, :, 1], c=colours, marker='o', s=36 if few else 6)
    ax.scatter(pos[-1, :, 0], pos[-1, :, 1], c=colours, marker='^', s=49 if few else 8)
    from matplotlib.collections import LineCollection
    two_way, one_way = _links(run)
    snapshots = _snapshot_times(run.times)
    line_width = 0.9 if few else 0.35
    for k in snapshots:
        pairs = two_way + one_way if k != snapshots[-1] else two_way
        segments = [pos[k, [a, b], :2] for a, b in pairs]
        ax.add_collection(LineCollection(segments, colors='0.35', linewidths=line_width,
                                         linestyles='--', alpha=1.0 if few else 0.6))
    if one_way:
        _arrows(ax, pos[snapshots[-1], :, :2], one_way, 0.004 if few else 0.0015)
    _snapshot_labels(ax, pos, run.times, snapshots)
    keep = _every(len(run.times))
    centroid = flying_centroid(run)[keep]
    ax.plot(centroid[:, 0], centroid[:, 1], color='k', lw=1.0, label='centroid')
    if run.reference is not None:
        ax.plot(run.reference[keep, 0], run.reference[keep, 1], color='r', lw=1.0, ls=':',
                label='centroid reference')
    ax.plot([], [], 'o', color='0.3', label='start')
    ax.plot([], [], '^', color='0.3', label='end')
    ax.plot([], [], color='0.35', ls='--', lw=0.9, label='graph links (snapshots)')
    if one_way:
        ax.plot([], [], marker=r'$\rightarrow$', ls='', color='0.25', markersize=10,
                label='one-way link: sender → receiver')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x (east) [m]')
    ax.set_ylabel('y (north) [m]')
    ax.set_title(f'{sc.name}: top view')
    ax.grid(alpha=0.3)
    if few:
        ax.legend(fontsize=8, loc='best')
    else:  # a swarm fills the axes: the legend goes beside them
        ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    path = out / 'top_view.png'
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def formation_error(run, metrics: dict, out: Path) -> Path:
    """formation_error.png: max and RMS formation error over pairs [m], log scale; its path."""
    err_max, err_rms = formation_error_series(run)
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    floor = 1e-12
    times = run.times[_every(len(run.times))]
    ax.semilogy(times, np.maximum(_binned_max(err_max), floor), lw=1.5, label='max over pairs')
    ax.semilogy(times, np.maximum(_binned_max(err_rms), floor), lw=1.2, label='RMS over pairs')
    for level, style in ((0.05, ':'), (0.01, '--')):
        ax.axhline(level, color='0.4', ls=style, lw=0.9, label=f'{level * 100:g} cm')
    settle = metrics.get('settling_time_1cm_s')
    if settle is not None:
        ax.axvline(settle, color='g', lw=0.9, label=f'settled to 1 cm at {settle:.2f} s')
    for agent, at in metrics.get('crashed_agents', {}).items():
        ax.axvline(at, color='r', lw=1.2, label=f'{agent} crashed at {at:.2f} s')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('formation error |(p_i - p_j) - (d_i - d_j)| [m]')
    crashed = metrics.get('crashed_agents', {})
    ax.set_title(f'{run.scenario.name}: formation error'
                 + (f' (CRASHED: {len(crashed)} of {run.scenario.n_agents} vehicles)' if crashed else ''),
                 color='r' if crashed else 'k')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    path = out / 'formation_error.png'
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def states(run, out: Path) -> Path:
    """states.png: every vehicle's position [m] and Euler angles [deg] over time; its path."""
    sc = run.scenario
    colours = _colours(sc.n_agents)
    euler = np.degrees(quat_to_euler(run.quaternions))
    fig, axes = plt.subplots(3, 2, figsize=(10, 7.5), sharex=True)
    labels = (('x [m]', 'y [m]', 'z [m]'), ('roll φ [deg]', 'pitch θ [deg]', 'yaw ψ [deg]'))
    times = np.broadcast_to(run.times[:, None], run.positions.shape[:2])
    for row in range(3):
        _vehicle_lines(axes[row, 0], times, run.positions[..., row], sc.agents, colours, 1.2)
        _vehicle_lines(axes[row, 1], times, euler[..., row], sc.agents, colours, 1.2)
        axes[row, 0].set_ylabel(labels[0][row])
        axes[row, 1].set_ylabel(labels[1][row])
        for col in range(2):
            axes[row, col].grid(alpha=0.3)
    axes[2, 0].axhline(sc.altitude, color='k', ls='--', lw=0.8, label='z^d')
    axes[0, 0].legend(fontsize=8)
    axes[2, 0].set_xlabel('time [s]')
    axes[2, 1].set_xlabel('time [s]')
    fig.suptitle(f'{sc.name}: position (world ENU) and attitude (ZYX Euler)')
    path = out / 'states.png'
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def centroid(run, out: Path) -> Path:
    """centroid.png: the flying vehicles' centroid [m] against the reference, per axis; its path."""
    keep = _every(len(run.times))
    c, times = flying_centroid(run)[keep], run.times[keep]
    reference = None if run.reference is None else run.reference[keep]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for axis, name in ((0, 'x'), (1, 'y')):
        ax1.plot(times, c[:, axis], lw=1.3, label=f'centroid {name}')
        if reference is not None:
            ax1.plot(times, reference[:, axis], ls='--', lw=1.0, label=f'reference {name}')
    ax1.set_ylabel('position [m]')
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    if reference is not None:
        ax2.semilogy(times, np.maximum(np.linalg.norm(c - reference[:, :2], axis=1), 1e-12),
                     color='C3', lw=1.2)
        ax2.set_ylabel('centroid error [m]')
    else:
        ax2.text(0.5, 0.5, 'no reference in this run', ha='center', transform=ax2.transAxes)
    ax2.set_xlabel('time [s]')
    ax2.grid(alpha=0.3, which='both')
    fig.suptitle(f'{run.scenario.name}: centroid vs reference')
    path = out / 'centroid.png'
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def make_figures(run, metrics: dict, out: Path) -> list[Path]:
    """Every figure of a run, written to ``out``."""
    made = [trajectories_3d(run, out), top_view(run, out), formation_error(run, metrics, out),
            states(run, out), centroid(run, out)]
    if run.rotor_speeds is not None:
        made.append(rotor_speeds(run, out))
    return made


def rotor_speeds(run, out: Path) -> Path:
    """rotor_speeds.png: every vehicle's four rotor speeds [rad/s] over time, the rotors'
    range and the hover speed; its path."""
    sc, v = run.scenario, run.scenario.vehicle
    speeds = run.rotor_speeds
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True, sharey=True)
    colours = _colours(sc.n_agents)
    times = np.broadcast_to(run.times[:, None], speeds.shape[:2])
    for rotor, ax in enumerate(axes.flat):
        _vehicle_lines(ax, times, speeds[..., rotor], sc.agents, colours, 1.0)
        for level, style in ((v.rotor_speed_min, ':'), (v.rotor_speed_max, ':'),
                             (hover_speed(v), '--')):
            ax.axhline(level, color='k', ls=style, lw=0.8)
        ax.set_title(f'rotor {rotor + 1}', fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel('time [s]')
    for ax in axes[:, 0]:
        ax.set_ylabel('rotor speed [rad/s]')
    fig.suptitle(f'{sc.name}: rotor speeds (dotted: range, dashed: hover {hover_speed(v):.0f} rad/s)')
    path = out / 'rotor_speeds.png'
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
