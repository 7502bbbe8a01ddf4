"""Reachable(o) of the paper: is there a free cell within epsilon of an anchor's projected
position that the robot can reach through traversable cells?

Connectivity uses exactly the planners' graph (runtime.planning.graph_rules: 8-connected,
no corner cutting, a cell is entered only if its cost is finite, the start cell may be
left even if inflation covers it), so a cell reported reachable is one A* and D* Lite
find a path to.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from numba import njit

from runtime.planning.graph_rules import offsets, padded


@njit(cache=True, _nrt=False)
def _flood(cp, offs, start, seen, queue):
    """Mark in `seen` (flat padded, 0 on entry) every vertex reachable from start."""
    seen[start] = 1
    queue[0] = start
    head = 0
    tail = 1
    while head < tail:
        u = queue[head]
        head += 1
        for k in range(8):
            v = u + offs[k]
            if seen[v] or cp[v] == np.inf:
                continue
            if k >= 4:
                if cp[u + offs[(k - 4) >> 1]] == np.inf or cp[u + offs[2 + (k & 1)]] == np.inf:
                    continue
            seen[v] = 1
            queue[tail] = v
            tail += 1
    return tail


def reachable_mask(cost: np.ndarray, start: Tuple[int, int]) -> np.ndarray:
    """bool (H, W): cells reachable from `start` on the planners' graph (start included)."""
    h, w = cost.shape
    cp = padded(np.asarray(cost, dtype=np.float64))
    seen = np.zeros(cp.size, np.uint8)
    queue = np.empty(cp.size, np.int64)
    wp = w + 2
    _flood(cp.ravel(), offsets(wp), (start[0] + 1) * wp + start[1] + 1, seen, queue)
    return seen.reshape(h + 2, wp)[1:-1, 1:-1].astype(bool)


def nearest_in_disc(mask: np.ndarray, center_rc: Tuple[float, float],
                    radius_cells: float) -> Optional[Tuple[int, int]]:
    """The True cell of `mask` whose centre is nearest the continuous (row, col) point
    center_rc, among those within radius_cells of it; None if there is none."""
    h, w = mask.shape
    cr, cc = center_rc
    r0 = max(0, int(np.floor(cr - radius_cells)))
    r1 = min(h, int(np.ceil(cr + radius_cells)) + 1)
    c0 = max(0, int(np.floor(cc - radius_cells)))
    c1 = min(w, int(np.ceil(cc + radius_cells)) + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    sub = mask[r0:r1, c0:c1]
    rr, cc_ = np.nonzero(sub)
    if rr.size == 0:
        return None
    d2 = (rr + r0 + 0.5 - cr) ** 2 + (cc_ + c0 + 0.5 - cc) ** 2
    ok = d2 <= radius_cells * radius_cells
    if not ok.any():
        return None
    i = int(np.argmin(np.where(ok, d2, np.inf)))
    return int(rr[i] + r0), int(cc_[i] + c0)
