"""Exact Euclidean distance transform (Felzenszwalb and Huttenlocher 2012), numba.

Used for inflation (distance from every cell to the nearest occupied one) and for the
scan matcher's likelihood field. Linear in the number of cells whatever the radius, so
inflation costs the same for a 12 cm robot and a 1 m margin.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_BIG = 1e20


@njit(cache=True, _nrt=False)
def _dt1d(f, n, d, v, z):
    """1-D squared distance transform of f[0:n] into d[0:n] (lower envelope of parabolas)."""
    k = 0
    v[0] = 0
    z[0] = -_BIG
    z[1] = _BIG
    for q in range(1, n):
        while True:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k] and k > 0:
                k -= 1
            else:
                break
        if s <= z[k]:  # k == 0 and the new parabola dominates everywhere
            v[0] = q
            z[0] = -_BIG
            z[1] = _BIG
            continue
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = _BIG
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        p = v[k]
        d[q] = (q - p) * (q - p) + f[p]


@njit(cache=True, _nrt=False)
def _edt_kernel(occupied, out, f, d, v, z):
    h, w = occupied.shape
    # columns first: squared vertical distance to the nearest occupied cell
    for c in range(w):
        for r in range(h):
            f[r] = 0.0 if occupied[r, c] else _BIG
        _dt1d(f, h, d, v, z)
        for r in range(h):
            out[r, c] = d[r]
    for r in range(h):
        for c in range(w):
            f[c] = out[r, c]
        _dt1d(f, w, d, v, z)
        for c in range(w):
            out[r, c] = np.sqrt(d[c]) if d[c] < _BIG * 0.5 else np.inf


def distance_to_occupied(occupied: np.ndarray) -> np.ndarray:
    """Euclidean distance in cells from each cell to the nearest True cell (inf if none)."""
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.ndim != 2:
        raise ValueError("occupied must be a 2-D mask, got shape %s" % (occ.shape,))
    h, w = occ.shape
    n = max(h, w)
    out = np.empty((h, w), np.float64)
    if h == 0 or w == 0:
        return out
    _edt_kernel(occ, out, np.empty(n), np.empty(n), np.empty(n, np.int64),
                np.empty(n + 1))
    return out
