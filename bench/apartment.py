"""A deterministic "cluttered apartment" occupancy raster for the benchmarks.

Rooms separated by 10 cm walls with doorways, furniture blocks and small clutter, at
0.05 m per cell; `cost_grid` inflates it the way SemanticGrid does (lethal inside the
robot radius, a soft cost band beyond it).
"""
from __future__ import annotations

import numpy as np


def apartment(size: int = 400, seed: int = 7, res: float = 0.05) -> np.ndarray:
    """bool (size, size): True = occupied."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((size, size), bool)
    t = max(2, int(round(0.10 / res)))
    occ[:t, :] = occ[-t:, :] = occ[:, :t] = occ[:, -t:] = True
    door = int(round(0.9 / res))
    # a 3 x 3 layout of rooms with jittered walls, each wall with one or two doorways
    cuts = [0] + sorted(int(size * f + rng.integers(-size // 20, size // 20))
                        for f in (1 / 3, 2 / 3)) + [size]
    for x in cuts[1:-1]:
        occ[:, x:x + t] = True
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            d = int(rng.integers(lo + t + 2, max(lo + t + 3, hi - door - 2)))
            occ[d:d + door, x:x + t] = False
    for y in cuts[1:-1]:
        occ[y:y + t, :] = True
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            d = int(rng.integers(lo + t + 2, max(lo + t + 3, hi - door - 2)))
            occ[y:y + t, d:d + door] = False
    # furniture: sofas, tables, beds, shelves along walls and in the open
    for _ in range(int(size * size / 4000)):
        h = int(rng.integers(int(0.4 / res), int(1.8 / res)))
        w = int(rng.integers(int(0.4 / res), int(1.2 / res)))
        if rng.random() < 0.5:
            h, w = w, h
        r = int(rng.integers(t, size - t - h))
        c = int(rng.integers(t, size - t - w))
        occ[r:r + h, c:c + w] = True
    # clutter: chair legs, bags, plants (5-15 cm)
    for _ in range(int(size * size / 200)):
        s = int(rng.integers(1, 4))
        r = int(rng.integers(t, size - t - s))
        c = int(rng.integers(t, size - t - s))
        occ[r:r + s, c:c + s] = True
    return occ
