"""Frontier extraction: known-free cells next to unknown ones, grouped into regions.

A frontier cell is free and has at least one 4-neighbour that is unknown (neither free nor
occupied). Frontier cells are grouped by 8-connectivity, so a diagonal frontier along a
wall seen at an angle stays one region. The grid turns cells into world coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List, Tuple

import numpy as np
from numba import njit

# cell states shared with grid.py
UNKNOWN = 0
FREE = 1
OCCUPIED = 2


@dataclass(frozen=True)
class FrontierRegion:
    """A connected group of frontier cells.

    cells: (n, 2) int array of (row, col); centroid: world (x, y) of their mean;
    centroid_cell: (row, col) of the member cell nearest that mean (always a frontier
    cell, so it is a valid navigation goal even for a curved frontier); size: cell count.
    """

    cells: np.ndarray
    centroid: Tuple[float, float]
    centroid_cell: Tuple[int, int]
    size: int

    def length_m(self, resolution: float) -> float:
        """Rough extent of the frontier in metres (cells times resolution)."""
        return self.size * resolution


@njit(cache=True, _nrt=False)
def _label_frontiers(state, labels, queue):
    """labels[r, c] = region id (1..) for frontier cells, 0 elsewhere. Returns the count."""
    h, w = state.shape
    for r in range(h):
        for c in range(w):
            labels[r, c] = 0
    n = 0
    for r in range(h):
        for c in range(w):
            if state[r, c] != FREE:
                continue
            if not ((r > 0 and state[r - 1, c] == UNKNOWN) or
                    (r < h - 1 and state[r + 1, c] == UNKNOWN) or
                    (c > 0 and state[r, c - 1] == UNKNOWN) or
                    (c < w - 1 and state[r, c + 1] == UNKNOWN)):
                continue
            labels[r, c] = -1  # frontier, not yet labelled
    for r in range(h):
        for c in range(w):
            if labels[r, c] != -1:
                continue
            n += 1
            labels[r, c] = n
            queue[0, 0] = r
            queue[0, 1] = c
            head = 0
            tail = 1
            while head < tail:
                qr = queue[head, 0]
                qc = queue[head, 1]
                head += 1
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        nr = qr + dr
                        nc = qc + dc
                        if 0 <= nr < h and 0 <= nc < w and labels[nr, nc] == -1:
                            labels[nr, nc] = n
                            queue[tail, 0] = nr
                            queue[tail, 1] = nc
                            tail += 1
    return n


def extract_frontiers(state: np.ndarray, min_cells: int = 1) -> List[Tuple[np.ndarray, int]]:
    """Frontier regions of a cell-state grid (UNKNOWN / FREE / OCCUPIED) as (cells, id),
    largest first; regions smaller than min_cells are dropped."""
    st = np.ascontiguousarray(state, dtype=np.uint8)
    labels = np.empty(st.shape, np.int32)
    queue = np.empty((st.size, 2), np.int64)
    n = _label_frontiers(st, labels, queue)
    if n == 0:
        return []
    idx = np.argwhere(labels > 0)
    lab = labels[idx[:, 0], idx[:, 1]]
    order = np.argsort(lab, kind="stable")
    idx, lab = idx[order], lab[order]
    bounds = np.concatenate(([0], np.flatnonzero(np.diff(lab)) + 1, [lab.size])).tolist()
    ids = lab[bounds[:-1]].tolist()
    # slices, not np.split (whose per-piece overhead dominated with hundreds of regions)
    groups = [(idx[a:b], i) for a, b, i in zip(bounds[:-1], bounds[1:], ids)
              if b - a >= min_cells]
    groups.sort(key=lambda gl: -len(gl[0]))
    return groups
