"""The grid graph every geometric planner and the reachability test search.

Cost model (shared by A*, D* Lite, Reachable(o) and the test references):

- ``cost[r, c]`` is a per-cell multiplier >= 1.0, or ``inf`` for an impassable cell.
- The graph is 8-connected. Moving from cell u to its neighbour v costs
  ``step(u, v) * cost[v]`` where step is 1 for an orthogonal and sqrt(2) for a diagonal
  move (octile metric): the cost is paid for *entering* a cell, so a robot standing in an
  impassable cell (inflation caught up with it) may still leave it, but nothing enters one.
- Corner rule: a diagonal move is allowed only when BOTH orthogonal cells it passes
  between are passable (finite). The robot never cuts the corner of an obstacle, so a
  diagonal path is also realisable with the axis-aligned primitives.
- Heuristic: octile distance (admissible and consistent because every multiplier >= 1).

Kernels search a padded copy: the grid with a one-cell border of inf, flattened, so a
neighbour is ``u + offsets[k]`` with no bounds check (the border is never entered).

Keeping these rules in one place is what lets the property tests compare the kernels with
an independently built scipy.sparse.csgraph graph.
"""
from __future__ import annotations

import math
from typing import Tuple

import numpy as np
from numba import njit

from runtime.planning import numba_compat  # noqa: F401 (fast IR inlining on numba < 0.59)

SQRT2 = math.sqrt(2.0)

# Neighbour offsets: 4 orthogonal first, then 4 diagonal (the kernels rely on this order).
# The planning kernels are compiled with _nrt=False: they only touch preallocated arrays,
# and without it every call of a small helper taking arrays pays atomic reference-count
# updates (measured 12x slower on a 400 x 400 flood fill). So they may not allocate,
# slice or ravel; callers fill and reshape in Python.
DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)
STEP = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2], dtype=np.float64)


@njit(cache=True, _nrt=False, inline="always")
def octile(r0: int, c0: int, r1: int, c1: int) -> float:
    dr = abs(r0 - r1)
    dc = abs(c0 - c1)
    if dr > dc:
        return (dr - dc) + 1.4142135623730951 * dc
    return (dc - dr) + 1.4142135623730951 * dr


@njit(cache=True, _nrt=False, inline="always")
def orth_mask(cp: np.ndarray, u: int, offs: np.ndarray) -> int:
    """Bit j set when u's orthogonal neighbour j (offs[0..3]) is passable: read once per
    vertex, it answers the corner rule for all four diagonal moves out of or into u."""
    m = 0
    for j in range(4):
        if cp[u + offs[j]] < np.inf:
            m |= 1 << j
    return m


@njit(cache=True, _nrt=False, inline="always")
def diag_ok(mask: int, k: int) -> bool:
    """Corner rule for diagonal move k (4..7) given orth_mask of its endpoint u."""
    need = (1 << ((k - 4) >> 1)) | (1 << (2 + (k & 1)))
    return (mask & need) == need


@njit(cache=True, _nrt=False, inline="always")
def row_of(u: int, wp: int, inv_wp: float) -> int:
    """u // wp for a flat index u >= 0, by multiplying with the precomputed 1 / wp: a
    64-bit integer division costs ~40 cycles and the kernels need one per queue update."""
    r = int(u * inv_wp)
    if r * wp > u:
        r -= 1
    elif (r + 1) * wp <= u:
        r += 1
    return r


def padded(cost: np.ndarray) -> np.ndarray:
    """(H+2, W+2) copy of a validated cost grid with an impassable border."""
    h, w = cost.shape
    out = np.full((h + 2, w + 2), np.inf)
    out[1:-1, 1:-1] = cost
    return out


def offsets(padded_width: int) -> np.ndarray:
    """Flat-index neighbour offsets in the DR/DC order for a padded row length."""
    return (DR * padded_width + DC).astype(np.int64)


def validate_cost_grid(cost: np.ndarray) -> np.ndarray:
    """The cost grid as a C-contiguous float64 array, or ValueError saying what is wrong."""
    if np.ma.isMaskedArray(cost):
        raise ValueError("cost grid is a masked array; its mask would be ignored: fill the "
                         "masked cells first, e.g. np.ma.filled(cost, np.inf) for impassable")
    a = np.asarray(cost)
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError("cost grid must be a non-empty 2-D array (rows, cols), got shape %s"
                         % (a.shape,))
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise ValueError("cost grid must be real numbers, got dtype %s" % a.dtype)
    a = np.ascontiguousarray(a, dtype=np.float64)
    bad = np.isnan(a) | (a < 1.0)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError("cost grid cell (%d, %d) is %r; expected a multiplier >= 1.0 or inf "
                         "for impassable (%d bad cells)" % (r, c, float(a[r, c]), int(bad.sum())))
    return a


def validate_cell(cell, shape: Tuple[int, int], what: str) -> Tuple[int, int]:
    """(row, col) as ints inside the grid, or ValueError naming `what`."""
    try:
        r, c = cell
    except (TypeError, ValueError):
        raise ValueError("%s must be a (row, col) pair of integers, got %r" % (what, cell))
    try:
        ri, ci = int(r), int(c)
    except (TypeError, ValueError, OverflowError):  # "a", nan, inf (OverflowError)
        ri = ci = None
    if ri is None or ri != r or ci != c:
        raise ValueError("%s must be integer cell indices, got %r" % (what, cell))
    if not (0 <= ri < shape[0] and 0 <= ci < shape[1]):
        raise ValueError("%s %r is outside the %d x %d grid" % (what, (ri, ci), shape[0],
                                                                shape[1]))
    return ri, ci
