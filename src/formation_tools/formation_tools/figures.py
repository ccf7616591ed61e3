"""Paper-style figures of a run (PNG, headless matplotlib)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after selecting the headless backend)
import numpy as np  # noqa: E402

from formation_core.rotation import quat_to_euler  # noqa: E402
from formation_tools.analysis import flying_centroid, formation_error_series  # noqa: E402

DPI = 150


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
    for i, agent in enumerate(sc.agents):
        ax.plot(pos[:, i, 0], pos[:, i, 1], pos[:, i, 2], color=colours[i], lw=1.4, label=agent)
        ax.scatter(*pos[0, i], color=colours[i], marker='o', s=30)
        ax.scatter(*pos[-1, i], color=colours[i], marker='^', s=45)
    snapshots = _snapshot_times(run.times)
    for k in snapshots:
        for a, b in _edges(run):
            ax.plot(*zip(pos[k, a], pos[k, b], strict=True), color='0.35', lw=0.9, ls='--')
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


def top_view(run, out: Path) -> Path:
    """top_view.png: the paths seen from above, start and end shapes; its path."""
    sc, pos = run.scenario, run.positions
    colours = _colours(sc.n_agents)
    fig, ax = plt.subplots(figsize=(6.5, 6.0))
    for i, agent in enumerate(sc.agents):
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=colours[i], lw=1.4, label=agent)
        ax.plot(*pos[0, i, :2], 'o', color=colours[i], ms=6)
        ax.plot(*pos[-1, i, :2], '^', color=colours[i], ms=7)
    for k in _snapshot_times(run.times):
        for a, b in _edges(run):
            ax.plot(*zip(pos[k, a, :2], pos[k, b, :2], strict=True), color='0.35', lw=0.9, ls='--')
    centroid = flying_centroid(run)
    ax.plot(centroid[:, 0], centroid[:, 1], color='k', lw=1.0, label='centroid')
    if run.reference is not None:
        ax.plot(run.reference[:, 0], run.reference[:, 1], color='r', lw=1.0, ls=':',
                label='centroid reference')
    ax.plot([], [], 'o', color='0.3', label='start')
    ax.plot([], [], '^', color='0.3', label='end')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x (east) [m]')
    ax.set_ylabel('y (north) [m]')
    ax.set_title(f'{sc.name}: top view')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc='best')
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
    ax.semilogy(run.times, np.maximum(err_max, floor), lw=1.5, label='max over pairs')
    ax.semilogy(run.times, np.maximum(err_rms, floor), lw=1.2, label='RMS over pairs')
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
    for row in range(3):
        for i, agent in enumerate(sc.agents):
            axes[row, 0].plot(run.times, run.positions[:, i, row], color=colours[i], lw=1.2,
                              label=agent)
            axes[row, 1].plot(run.times, euler[:, i, row], color=colours[i], lw=1.2, label=agent)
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
    c = flying_centroid(run)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for axis, name in ((0, 'x'), (1, 'y')):
        ax1.plot(run.times, c[:, axis], lw=1.3, label=f'centroid {name}')
        if run.reference is not None:
            ax1.plot(run.times, run.reference[:, axis], ls='--', lw=1.0, label=f'reference {name}')
    ax1.set_ylabel('position [m]')
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    if run.reference is not None:
        ax2.semilogy(run.times, np.maximum(np.linalg.norm(c - run.reference[:, :2], axis=1), 1e-12),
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
    return [trajectories_3d(run, out), top_view(run, out), formation_error(run, metrics, out),
            states(run, out), centroid(run, out)]
