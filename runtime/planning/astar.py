"""One-shot A* on the 8-connected grid graph (see graph_rules for the cost model).

The search is a numba kernel over preallocated arrays; AStar keeps them between queries
on grids of the same shape, so repeated one-shot plans do not allocate.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np
from numba import njit

from runtime.planning import heap as hq
from runtime.planning.graph_rules import (diag_ok, octile, offsets, orth_mask, row_of,
                                          validate_cell, validate_cost_grid)
from runtime.planning.result import Cell, PlanResult


@njit(cache=True, _nrt=False)
def _astar_kernel(cp, wp, s, goal, offs, g, parent, closed, heap, pos, k1, k2, size):
    """A* on the flat padded grid; returns the number of expansions (g[goal] finite iff a
    path was found). g must be all inf and closed all 0 on entry."""
    hq.clear(heap, pos, size)
    inv_wp = 1.0 / wp
    gr = goal // wp
    gc = goal - gr * wp
    g[s] = 0.0
    parent[s] = -1
    h0 = octile(s // wp, s - (s // wp) * wp, gr, gc)
    hq.push(heap, pos, k1, k2, size, s, h0, h0)
    expansions = 0
    while size[0] > 0:
        u = hq.pop(heap, pos, k1, k2, size)
        if u == goal:
            break
        closed[u] = 1
        expansions += 1
        gu = g[u]
        mask = orth_mask(cp, u, offs)
        for k in range(8):
            v = u + offs[k]
            if closed[v]:
                continue
            ec = cp[v]
            if ec == np.inf:
                continue
            if k >= 4:
                if not diag_ok(mask, k):
                    continue
                ec *= 1.4142135623730951
            nv = gu + ec
            if nv < g[v]:
                g[v] = nv
                parent[v] = u
                vr = row_of(v, wp, inv_wp)
                hv = octile(vr, v - vr * wp, gr, gc)
                # ties on f go to the vertex nearer the goal (fewer expansions)
                hq.push(heap, pos, k1, k2, size, v, nv + hv, hv)
    hq.clear(heap, pos, size)
    return expansions


@njit(cache=True, _nrt=False)
def _trace(parent, goal, wp, out):
    """Padded parent chain -> unpadded (row, col) rows, goal first; returns the count."""
    n = 0
    v = goal
    while v >= 0:
        r = v // wp
        out[n, 0] = r - 1
        out[n, 1] = v - r * wp - 1
        n += 1
        v = parent[v]
    return n


class AStar:
    """Reusable A* workspace for grids of one shape (reallocates if the shape changes)."""

    def __init__(self) -> None:
        self._shape: Optional[Tuple[int, int]] = None

    def _ensure(self, shape: Tuple[int, int]) -> None:
        if self._shape == shape:
            return
        self._cp = np.full((shape[0] + 2, shape[1] + 2), np.inf)
        self._offs = offsets(shape[1] + 2)
        n = self._cp.size
        self._g = np.full(n, np.inf)
        self._parent = np.full(n, -1, np.int32)
        self._closed = np.zeros(n, np.uint8)
        self._heap, self._pos, self._k1, self._k2, self._size = hq.allocate(n)
        self._trace = np.empty((shape[0] * shape[1], 2), np.int32)
        self._shape = shape

    def plan(self, cost_grid: np.ndarray, start: Cell, goal: Cell) -> PlanResult:
        cost = validate_cost_grid(cost_grid)
        s = validate_cell(start, cost.shape, "start cell")
        t = validate_cell(goal, cost.shape, "goal cell")
        if s == t:
            return PlanResult([s], 0.0, True, "start is the goal", 0)
        if not math.isfinite(cost[t]):
            return PlanResult([], math.inf, False, "goal cell %r is impassable" % (t,), 0)
        self._ensure(cost.shape)
        self._cp[1:-1, 1:-1] = cost
        wp = cost.shape[1] + 2
        si = (s[0] + 1) * wp + s[1] + 1
        gi = (t[0] + 1) * wp + t[1] + 1
        self._g.fill(np.inf)
        self._closed.fill(0)
        exp = _astar_kernel(self._cp.ravel(), wp, si, gi, self._offs, self._g, self._parent,
                            self._closed, self._heap, self._pos, self._k1, self._k2,
                            self._size)
        total = float(self._g[gi])
        if not math.isfinite(total):
            return PlanResult([], math.inf, False,
                              "goal %r is not connected to start %r through passable cells"
                              % (t, s), int(exp))
        n = _trace(self._parent, gi, wp, self._trace)
        out = self._trace[n - 1::-1]
        path = list(zip(out[:, 0].tolist(), out[:, 1].tolist()))
        return PlanResult(path, total, True, "ok", int(exp))


def astar(cost_grid: np.ndarray, start: Cell, goal: Cell) -> PlanResult:
    """Optimal path from start to goal on cost_grid, or reachable=False with the reason."""
    return AStar().plan(cost_grid, start, goal)
