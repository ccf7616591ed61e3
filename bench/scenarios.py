"""Scenarios of any size for the benchmarks: N agents on an undirected ring."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml


def ring_scenario(n: int, duration: float, seed: int = 0, radius: float | None = None) -> dict:
    """N agents (uav1..uavN) on an undirected ring, a regular N-gon of side 1 m, hovering."""
    rng = np.random.default_rng(seed)
    radius = radius if radius is not None else (0.5 / math.sin(math.pi / n) if n > 1 else 0.0)
    agents = [f'uav{i + 1}' for i in range(n)]
    offsets = {a: [radius * math.cos(2 * math.pi * i / n), radius * math.sin(2 * math.pi * i / n)]
               for i, a in enumerate(agents)}
    initial = {a: {'position': [float(offsets[a][0] + rng.uniform(-0.5, 0.5)),
                                float(offsets[a][1] + rng.uniform(-0.5, 0.5)), 0.5]}
               for a in agents}
    edges = [[agents[i], agents[(i + 1) % n]] for i in range(n if n > 2 else n - 1)]
    return {
        'name': f'ring{n}', 'description': f'{n} agents on an undirected ring (benchmark)',
        'seed': seed, 'agents': agents, 'leader': agents[0],
        'graph': {'directed': False, 'edges': edges},
        'formation': {'offsets': offsets},
        'gains': {'lambda': 1.0, 'altitude': {'a1': 0.12, 'a2': 0.12},
                  'centroid': {'k': 0.5, 'saturation': 1.0}},
        'initial': initial,
        'reference': {'type': 'hover', 'position': [0.0, 0.0], 'altitude': 1.0},
        'timing': {'duration': float(duration), 'control_rate': 100.0, 'physics_rate': 1000.0},
    }


def write_ring(path: Path, n: int, duration: float, seed: int = 0) -> Path:
    path.write_text(yaml.safe_dump(ring_scenario(n, duration, seed), sort_keys=False))
    return path
