"""A box-shaped object's centre from the LiDAR returns on its visible faces.

A solid box shows a planar scanner either one face or two that meet at a corner. The
faces nearest the camera are fitted as an L (the closeness criterion of Zhang et al.,
"Efficient L-shape fitting for vehicle detection using laser scanners", 2017, with the
edges restricted to those that face the camera): the orientation whose two perpendicular
camera-facing edge lines the returns hug best. The centre then lies half the object's
extent behind each seen edge, the extents being the returns' own where they are longer
than the size table's typical ones (object_sizes.py) and the typical ones otherwise (a
face whose far end the box or an occluder cuts off). Which side is which is told by a
face longer than the short side can be (one of the two at a corner), or by a face the
caller knows whole (a jump to something farther at each end) no longer than the short
side: that side, end-on. Sides too alike ever to tell (a bed's 0.9-1.8 by 2.0 m) seen at
a corner place the centre between the two readings; otherwise, and when the
returns do not lie on the fitted edges or spread beyond the largest size (a corner into
a wall, another thing in line), fit_box returns None and the caller falls back on the
size prior's mean half depth. A face seen square-on spans the detection box's own edges
too (something low in front may hide part of it from the scanner only). Returns off
their neighbours' surface (a leg in front, a gap) are left out first.

Points are 2-D, metres, in a frame whose origin is the camera.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

Range = Tuple[float, float]

_ANGLES = np.radians(np.arange(0.0, 90.0, 1.0))   # an L repeats every 90 degrees
_MIN_POINTS = 5
_MIN_SPREAD_M = 0.25
_SLAB_MARGIN_M = 0.05      # the camera this far inside an axis' extent sees no edge on it
_EXTRA_M = 0.15            # returns spread this much beyond the largest size are not one box
_ON_EDGE_SHARE = 0.85      # share of the returns that must lie on the fitted edges
_ALIKE = 0.8              # sides this alike (short max / long min) are never told apart
_D0 = 0.01                 # closeness floor (m): points on a line count alike


class BoxFit:
    """The fitted centre (x, y), its sigma (m) and how many faces were seen."""

    __slots__ = ("x", "y", "sd", "faces")

    def __init__(self, x: float, y: float, sd: float, faces: int) -> None:
        self.x, self.y, self.sd, self.faces = x, y, sd, faces


def _edges(c: np.ndarray) -> Tuple[Optional[float], float, float]:
    """The camera-facing edge of the returns' extent along one axis (None when the camera
    lies inside it), with the extent's low and high ends."""
    lo, hi = float(c.min()), float(c.max())
    if lo > _SLAB_MARGIN_M:
        return lo, lo, hi
    if hi < -_SLAB_MARGIN_M:
        return hi, lo, hi
    return None, lo, hi


def _on_surface(pts: np.ndarray) -> np.ndarray:
    """The returns that continue their bearing neighbours' surface: one nearer than the
    median of its five neighbours is a thin thing in front (a leg, a pole), one farther
    something seen past an edge; either would pull the fitted edge lines."""
    order = np.argsort(np.arctan2(pts[:, 1], pts[:, 0]), kind="stable")
    p = pts[order]
    r = np.hypot(p[:, 0], p[:, 1])
    n = r.size
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        w = np.concatenate((r[max(0, i - 2):i], r[i + 1:i + 3]))
        if w.size and abs(r[i] - float(np.median(w))) > 0.1 + 0.03 * r[i]:
            keep[i] = False
    return p[keep]


def _score(pts: np.ndarray, theta: float) -> float:
    e1 = np.array([math.cos(theta), math.sin(theta)])
    e2 = np.array([-e1[1], e1[0]])
    best = np.full(pts.shape[0], np.inf)
    for e in (e1, e2):
        c = pts @ e
        edge, _, _ = _edges(c)
        if edge is not None:
            best = np.minimum(best, np.abs(c - edge))
    if not np.any(np.isfinite(best)):
        return -math.inf
    return float(np.sum(1.0 / np.maximum(best[np.isfinite(best)], _D0)))


def fit_box(pts: np.ndarray, dims: Tuple[Range, Range],
            edges: Tuple[Optional[float], Optional[float]] = (None, None),
            whole: bool = False) -> Optional[BoxFit]:
    """The centre of a box whose footprint is dims ((lo, hi) of each side, metres), from
    returns `pts` (N x 2) on its visible faces; None when the returns do not tell.
    `edges`: the bearings (radians) of the detection box's right and left edges where
    they are the object's own (not cut by the image border), else None: a face seen
    square-on ends there, however much of it the LiDAR saw. `whole`: the returns' ends
    are the face's (a jump to something farther beyond each): a face that short is the
    short side, seen end-on."""
    box_edges = edges
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < _MIN_POINTS:
        return None
    pts = _on_surface(pts)
    if pts.shape[0] < _MIN_POINTS or float(np.max(np.ptp(pts, axis=0))) < _MIN_SPREAD_M:
        return None
    scores = [_score(pts, t) for t in _ANGLES]
    theta = float(_ANGLES[int(np.argmax(scores))])
    axes = (np.array([math.cos(theta), math.sin(theta)]),
            np.array([-math.sin(theta), math.cos(theta)]))
    proj = [pts @ e for e in axes]
    edges = [_edges(c) for c in proj]
    ext = [hi - lo for _, lo, hi in edges]
    tol = 0.03 + 0.02 * float(np.median(np.hypot(pts[:, 0], pts[:, 1])))
    # an edge is seen when some returns lie on it, spread along the other axis
    seen = []
    for k in (0, 1):
        edge = edges[k][0]
        on = np.abs(proj[k] - edge) <= tol if edge is not None else np.zeros(0, bool)
        seen.append(edge is not None and np.count_nonzero(on) >= 2 and
                    float(np.ptp(proj[1 - k][on])) >= 0.1)
    # the returns must lie on the seen edges: a set that bends away (a corner into a
    # wall, another object in line) is not one box's faces
    on_edge = np.full(pts.shape[0], np.inf)
    for k in (0, 1):
        if seen[k]:
            on_edge = np.minimum(on_edge, np.abs(proj[k] - edges[k][0]))
    if np.mean(on_edge <= 2.0 * tol) < _ON_EDGE_SHARE:
        return None
    short_k = 0 if dims[0][1] <= dims[1][1] else 1
    short, long_ = dims[short_k], dims[1 - short_k]
    # a face longer than the short side can be is the long side (seen whole or not);
    # shorter, it may be either (its far end hidden), and the returns do not tell
    # (the ends are known to about a beam's spacing each)
    rr = float(np.median(np.hypot(pts[:, 0], pts[:, 1])))
    surely_long = [e > short[1] + 0.1 + 0.035 * rr for e in ext]
    if seen[0] and seen[1]:
        if surely_long[0] and surely_long[1]:
            return None
        readings = [(long_, short), (short, long_)]
        if surely_long[0] != surely_long[1]:
            readings = [readings[0] if surely_long[0] else readings[1]]
        elif short[1] < _ALIKE * long_[0]:
            return None   # the sides differ, yet neither face shows which it is
        fits = []
        for along in readings:
            if ext[0] > along[0][1] + _EXTRA_M or ext[1] > along[1][1] + _EXTRA_M:
                continue   # more than the object: the returns run on into something else
            centre = np.zeros(2)
            sd2 = 0.0
            for k in (0, 1):
                lo, hi = along[k]
                size = min(hi, max(ext[k], 0.5 * (lo + hi)))
                edge, e_lo, _ = edges[k]
                sign = 1.0 if edge == e_lo else -1.0
                centre += (edge + sign * 0.5 * size) * axes[k]
                sd2 += (0.25 * (hi - lo)) ** 2 + (0.5 * tol) ** 2
            fits.append((centre, sd2))
        if not fits:
            return None
        # which face is which undecided (a bed's sides), the corner still fixes the
        # centre to between the two readings
        centre = 0.5 * (fits[0][0] + fits[-1][0])
        apart = 0.5 * float(np.hypot(*(fits[0][0] - fits[-1][0])))
        sd = math.sqrt(max(f[1] for f in fits) + apart ** 2)
        return BoxFit(float(centre[0]), float(centre[1]), sd, 2)
    if seen[0] != seen[1]:
        k = 0 if seen[0] else 1
        if not surely_long[1 - k]:
            if whole and ext[1 - k] <= short[1] + tol and ext[1 - k] < long_[0] - 2.0 * tol:
                # the whole short side faces the camera: the centre is half the long
                # side behind it
                depth = 0.5 * (long_[0] + long_[1])
                edge, e_lo, _ = edges[k]
                sign = 1.0 if edge == e_lo else -1.0
                mid_along = 0.5 * (edges[1 - k][1] + edges[1 - k][2])
                centre = (edge + sign * 0.5 * depth) * axes[k] + mid_along * axes[1 - k]
                sd = 0.25 * (long_[1] - long_[0]) + 0.5 * tol
                return BoxFit(float(centre[0]), float(centre[1]), sd, 1)
            return None   # a face this short may be either side
        if ext[1 - k] > long_[1] + _EXTRA_M or ext[k] > short[1] + _EXTRA_M:
            return None
        # the long side faces the camera: the centre is half the short side behind it
        depth = 0.5 * (short[0] + short[1])
        edge, e_lo, _ = edges[k]
        sign = 1.0 if edge == e_lo else -1.0
        lo_a, hi_a = edges[1 - k][1], edges[1 - k][2]
        # where the box's own edges meet the face's line: the face spans those too
        # (the LiDAR's view of it may be cut short by something low in front)
        for b in box_edges:
            if b is None:
                continue
            ray = np.array([math.cos(b), math.sin(b)])
            den = float(ray @ axes[k])
            if abs(den) > 1e-6 and edge / den > 0.0:
                at = float((edge / den) * (ray @ axes[1 - k]))
                lo_a, hi_a = min(lo_a, at), max(hi_a, at)
        if hi_a - lo_a > long_[1] + _EXTRA_M:
            lo_a, hi_a = edges[1 - k][1], edges[1 - k][2]   # the box is loose: returns only
        mid_along = 0.5 * (lo_a + hi_a)
        centre = (edge + sign * 0.5 * depth) * axes[k] + mid_along * axes[1 - k]
        sd = 0.25 * (short[1] - short[0]) + 0.5 * tol
        return BoxFit(float(centre[0]), float(centre[1]), sd, 1)
    return None
