"""Path distance from the robot to every cell (Dijkstra on the planners' graph, numba).

Exploration and relay scoring rank goals by how far the robot must DRIVE to them, not by
straight-line distance: a frontier behind a wall is far even when it is 30 cm away. The
graph is exactly the planners' (runtime.planning.graph_rules: 8-connected, cost paid on
entering a cell, no corner cutting, the start cell may be left even if inflated), so a
finite distance means D* Lite finds a path of that cost.
"""
from __future__ import annotations

from typing import Tuple

import numpy as np
from numba import njit

from runtime.planning import heap
from runtime.planning.graph_rules import STEP, offsets, padded


@njit(cache=True, _nrt=False)
def _dijkstra(cp, offs, steps, start, dist, items, pos, k1, k2, size):
    for i in range(dist.shape[0]):
        dist[i] = np.inf
    dist[start] = 0.0
    heap.push(items, pos, k1, k2, size, start, 0.0, 0.0)
    while size[0] > 0:
        du = k1[0]
        u = heap.pop(items, pos, k1, k2, size)
        if du > dist[u]:
            continue
        for k in range(8):
            v = u + offs[k]
            cv = cp[v]
            if cv == np.inf:
                continue
            if k >= 4:
                if cp[u + offs[(k - 4) >> 1]] == np.inf or cp[u + offs[2 + (k & 1)]] == np.inf:
                    continue
            nd = du + steps[k] * cv
            if nd < dist[v]:
                dist[v] = nd
                heap.push(items, pos, k1, k2, size, v, nd, 0.0)


def path_distance(cost: np.ndarray, start: Tuple[int, int], resolution: float) -> np.ndarray:
    """Metres of weighted path from `start` (row, col) to every cell; inf: unreachable.

    cost: a planners' cost grid (multipliers >= 1, inf impassable). A start outside the
    grid gives all inf."""
    h, w = cost.shape
    if not (0 <= start[0] < h and 0 <= start[1] < w):
        return np.full((h, w), np.inf)
    cp = padded(np.asarray(cost, dtype=np.float64)).ravel()
    wp = w + 2
    n = cp.size
    dist = np.empty(n)
    items, pos, k1, k2, size = heap.allocate(n)
    _dijkstra(cp, offsets(wp), STEP, (start[0] + 1) * wp + start[1] + 1, dist, items, pos,
              k1, k2, size)
    return dist.reshape(h + 2, wp)[1:-1, 1:-1] * float(resolution)
