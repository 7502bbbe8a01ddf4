"""Spatial relations between scene-graph nodes and their affinity rho (GRIP paper, DovSG).

    rho_ij = exp(-||p_i - p_j||^2 / sigma^2) * cos(theta_ij)

Objects seen by a monocular detector carry no orientation of their own, so theta_ij is taken
as the angular offset between the displacement p_i - p_j and the relation's reference axis:
the vertical for on-top-of (cos = dz / d: straight above scores 1, beside scores 0) and the
floor plane for next-to (cos = horizontal / d). in-room (against a region polygon) has
d = 0 inside the polygon and theta = 0, so rho = 1.

Rules: i on-top-of j when i's centre is higher than j's by at least `min_dz` and within
`on_top_radius` horizontally; each node gets at most one support (the one with the highest
rho). i next-to j (both directions) when they are within `next_to_radius` horizontally and
neither stands on the other.
"""
from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np
from numba import njit

REL_NONE = 0
REL_ON_TOP_OF = 1
REL_NEXT_TO = 2
REL_IN_ROOM = 3
RELATION_NAMES = {REL_ON_TOP_OF: "on-top-of", REL_NEXT_TO: "next-to", REL_IN_ROOM: "in-room"}
RELATION_CODES = {v: k for k, v in RELATION_NAMES.items()}


def rho(p_i: Sequence[float], p_j: Sequence[float], sigma: float, cos_theta: float) -> float:
    """The paper's spatial affinity for one pair (reference implementation for explain())."""
    d2 = sum((float(a) - float(b)) ** 2 for a, b in zip(p_i, p_j))
    return math.exp(-d2 / (sigma * sigma)) * cos_theta


@njit(cache=True)
def relation_kernel(pos, on_top_radius, next_to_radius, min_dz, max_dz, sigma, rel, aff):
    """Fill rel[i, j] (relation code of i towards j) and aff[i, j] (rho) for n nodes."""
    n = pos.shape[0]
    inv_s2 = 1.0 / (sigma * sigma)
    for i in range(n):
        for j in range(n):
            rel[i, j] = REL_NONE
            aff[i, j] = 0.0
    support = np.full(n, -1, np.int64)
    best = np.zeros(n)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            h = math.sqrt(dx * dx + dy * dy)
            d2 = dx * dx + dy * dy + dz * dz
            if h <= on_top_radius and min_dz <= dz <= max_dz:
                r = math.exp(-d2 * inv_s2) * (dz / math.sqrt(d2))
                if r > best[i]:
                    best[i] = r
                    support[i] = j
    for i in range(n):
        j = support[i]
        if j >= 0:
            rel[i, j] = REL_ON_TOP_OF
            aff[i, j] = best[i]
    for i in range(n):
        for j in range(i + 1, n):
            if rel[i, j] != REL_NONE or rel[j, i] != REL_NONE:
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            h = math.sqrt(dx * dx + dy * dy)
            if h > next_to_radius:
                continue
            d2 = h * h + dz * dz
            c = 1.0 if d2 == 0.0 else h / math.sqrt(d2)
            r = math.exp(-d2 * inv_s2) * c
            rel[i, j] = REL_NEXT_TO
            rel[j, i] = REL_NEXT_TO
            aff[i, j] = r
            aff[j, i] = r


def compute_relations(pos: np.ndarray, on_top_radius: float, next_to_radius: float,
                      sigma: float, min_dz: float = 0.05,
                      max_dz: float = 1.5) -> Tuple[np.ndarray, np.ndarray]:
    """(rel, rho) matrices for node positions pos (n x 3)."""
    n = pos.shape[0]
    rel = np.zeros((n, n), np.int8)
    aff = np.zeros((n, n))
    if n:
        relation_kernel(np.ascontiguousarray(pos, dtype=np.float64), float(on_top_radius),
                        float(next_to_radius), float(min_dz), float(max_dz), float(sigma),
                        rel, aff)
    return rel, aff


def warmup() -> None:
    """Compile (or load from the numba cache) the relation kernel; run at startup."""
    compute_relations(np.array([[0.0, 0.0, 0.8], [0.0, 0.0, 0.4]]), 0.45, 1.0, 1.0)


def point_in_polygon(x: float, y: float, poly: Sequence[Tuple[float, float]]) -> bool:
    """Even-odd rule; points on an edge may go either way."""
    inside = False
    n = len(poly)
    for k in range(n):
        x1, y1 = poly[k]
        x2, y2 = poly[(k + 1) % n]
        if (y1 > y) != (y2 > y):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < xc:
                inside = not inside
    return inside
