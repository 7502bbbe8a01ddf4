"""Path distance from the robot to every cell (Dijkstra on the planners' graph, numba).

Exploration and relay scoring rank goals by how far the robot must DRIVE to them, not by
straight-line distance: a frontier behind a wall is far even when it is 30 cm away. The
graph is exactly the planners' (runtime.planning.graph_rules: 8-connected, cost paid on
entering a cell, no corner cutting, the start cell may be left even if inflated), so a
finite distance means D* Lite finds a path of that cost.
"""
from __future__ import annotations

import math
from typing import Any, Optional, Tuple

import numpy as np
from numba import njit

from runtime.planning import heap
from runtime.planning.graph_rules import STEP, offsets, padded

CENTRE_WEIGHT = 1.0      # m of path worth one m closer to the goal's centre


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


def cell_near(grid: Any, dist: np.ndarray, xy: Tuple[float, float], radius: float,
              inner: float = 0.0) -> Optional[Tuple[int, int]]:
    """The free, reachable cell of `grid` within radius of xy (and at least `inner` from
    it) that is nearest the robot by path (`dist`, path_distance's field), or None."""
    r, c = grid.world_to_cell(*xy)
    k = int(math.ceil(radius / grid.resolution))
    h, w = grid.shape
    r0, r1, c0, c1 = max(0, r - k), min(h, r + k + 1), max(0, c - k), min(w, c + k + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    rr, cc = np.mgrid[r0:r1, c0:c1]
    cx = grid.origin[0] + (cc + 0.5) * grid.resolution
    cy = grid.origin[1] + (rr + 0.5) * grid.resolution
    d2 = (cx - xy[0]) ** 2 + (cy - xy[1]) ** 2
    inside = (d2 <= radius * radius) & (d2 >= inner * inner)
    # path cost plus the distance left to the centre: a cell deeper inside the radius
    # is worth a little more driving (the estimate and the pose are uncertain)
    d = np.where(inside & grid.free()[r0:r1, c0:c1],
                 dist[r0:r1, c0:c1] + CENTRE_WEIGHT * np.sqrt(d2), np.inf)
    if not np.isfinite(d).any():
        return None
    i = int(np.argmin(d))
    return (int(rr.flat[i]), int(cc.flat[i]))
