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


@njit(cache=True, _nrt=False)
def _flood_tagged(cost, sr, sc, stamp, tag, queue):
    """_flood on the unpadded grid (outside = impassable): stamp[r, c] = tag for every
    cell reachable from (sr, sc). Cells stamped with an older tag count as unseen, so
    the buffers are allocated once per grid and never cleared."""
    h, w = cost.shape
    stamp[sr, sc] = tag
    queue[0] = sr * w + sc
    head = 0
    tail = 1
    while head < tail:
        u = queue[head]
        head += 1
        r = u // w
        c = u - r * w
        for k in range(8):
            if k == 0:
                dr, dc = -1, 0
            elif k == 1:
                dr, dc = 1, 0
            elif k == 2:
                dr, dc = 0, -1
            elif k == 3:
                dr, dc = 0, 1
            elif k == 4:
                dr, dc = -1, -1
            elif k == 5:
                dr, dc = -1, 1
            elif k == 6:
                dr, dc = 1, -1
            else:
                dr, dc = 1, 1
            nr = r + dr
            nc = c + dc
            if nr < 0 or nr >= h or nc < 0 or nc >= w:
                continue
            if stamp[nr, nc] == tag or cost[nr, nc] == np.inf:
                continue
            # corner rule: both orthogonal cells passed between must be passable
            if k >= 4 and (cost[nr, c] == np.inf or cost[r, nc] == np.inf):
                continue
            stamp[nr, nc] = tag
            queue[tail] = nr * w + nc
            tail += 1
    return tail


def flood_tagged(cost: np.ndarray, sr: int, sc: int, stamp: np.ndarray, tag: int,
                 queue: np.ndarray) -> int:
    """Stamp `tag` on the cells reachable from (sr, sc), as reachable_mask would mark
    them; stamp (int32) and queue (int64, cost.size) are the caller's reusable buffers.
    Returns the number of cells reached. Cost is read as is (no copy, no padding)."""
    return int(_flood_tagged(cost, int(sr), int(sc), stamp, int(tag), queue))


def reachable_mask(cost: np.ndarray, start: Tuple[int, int]) -> np.ndarray:
    """bool (H, W): cells reachable from `start` on the planners' graph (start included)."""
    h, w = cost.shape
    cp = padded(np.asarray(cost, dtype=np.float64))
    seen = np.zeros(cp.size, np.uint8)
    queue = np.empty(cp.size, np.int64)
    wp = w + 2
    _flood(cp.ravel(), offsets(wp), (start[0] + 1) * wp + start[1] + 1, seen, queue)
    return seen.reshape(h + 2, wp)[1:-1, 1:-1].astype(bool)


def disc_window(shape: Tuple[int, int], center_rc: Tuple[float, float],
                radius_cells: float) -> Optional[Tuple[int, int, int, int]]:
    """Rows r0:r1, cols c0:c1 of the grid that can hold cells within radius_cells of the
    continuous (row, col) point center_rc; None when that is empty."""
    h, w = shape
    cr, cc = center_rc
    r0 = max(0, int(np.floor(cr - radius_cells)))
    r1 = min(h, int(np.ceil(cr + radius_cells)) + 1)
    c0 = max(0, int(np.floor(cc - radius_cells)))
    c1 = min(w, int(np.ceil(cc + radius_cells)) + 1)
    if r0 >= r1 or c0 >= c1:
        return None
    return r0, r1, c0, c1


def nearest_in_window(sub: np.ndarray, r0: int, c0: int, center_rc: Tuple[float, float],
                      radius_cells: float) -> Optional[Tuple[int, int]]:
    """nearest_in_disc given the mask's disc_window `sub` whose corner is cell (r0, c0)."""
    cr, cc = center_rc
    rr, cc_ = np.nonzero(sub)
    if rr.size == 0:
        return None
    d2 = (rr + r0 + 0.5 - cr) ** 2 + (cc_ + c0 + 0.5 - cc) ** 2
    ok = d2 <= radius_cells * radius_cells
    if not ok.any():
        return None
    i = int(np.argmin(np.where(ok, d2, np.inf)))
    return int(rr[i] + r0), int(cc_[i] + c0)


def nearest_in_disc(mask: np.ndarray, center_rc: Tuple[float, float],
                    radius_cells: float) -> Optional[Tuple[int, int]]:
    """The True cell of `mask` whose centre is nearest the continuous (row, col) point
    center_rc, among those within radius_cells of it; None if there is none."""
    win = disc_window(mask.shape, center_rc, radius_cells)
    if win is None:
        return None
    r0, r1, c0, c1 = win
    return nearest_in_window(mask[r0:r1, c0:c1], r0, c0, center_rc, radius_cells)
