"""A legged object's centre (a chair, a table) from the LiDAR returns on its legs.

Below the seat or the top, a planar scanner meets only legs: thin posts at the corners,
each one or two beams wide, with what lies behind them seen between. leg_points finds the
returns that are such posts (a short run of beams nearer than both of its neighbours, or
nearer than one with the other a nearer thing's edge and clearly background beyond: a
chair's leg seen past the leg of a chair in front); leg_fits reads the posts that can be
one object's (no two farther apart than its footprint's diagonal, spanning the detection
box's bearings as the corner posts of its silhouette do), best first, and places the
centre: the middle of the farthest-apart pair when that is a diagonal, or half the other
side behind or beside a pair that is a side. Three or four posts must make a right-angled
corner of the object's size whose fourth corner, when the beams saw through its place,
is no corner; two are ambiguous (a side, a diagonal, two things' legs), so the footprint
their reading implies must span the box (past an edge the image cuts, or something well
in front hides, reach it: a chair behind another is boxed only where it shows).
The depth groups of localise.py treat a leg like a surface, so one chair's front legs join
another chair's or the table's at the same depth, and a lone post counts for nothing
below min_beams: with two to four of its legs hit, the common case from 1 to 4 m, this
does better (bench_localisation.py).

Points are 2-D, metres, in a frame whose origin is the camera and whose x axis is the
detection box's bearing; bearings are relative to that axis (left positive).
"""
from __future__ import annotations

import math
from itertools import combinations
from typing import Iterator, List, Optional, Sequence, Tuple

import numpy as np

Range = Tuple[float, float]

_POST_MAX_M = 0.10         # a run of returns wider than this is no leg
_JUMP_M = 0.10             # the returns either side of a post are at least this much farther
_BEHIND_M = 0.30           # ... and beside one seen past an occluder, this much farther
_HIDES_M = 0.40            # a return this much nearer than a footprint past a box edge hides it
_RUN_DEPTH_M = 0.06        # returns of one post lie within this depth of each other
_INSET_M = 0.04            # leg centres sit this far inside the footprint's edge
_FIT_M = 0.10              # slack when matching leg spacings to the size table
_RIGHT_ANGLE_M = 0.04      # a corner post's two sides and the diagonal: hypot agrees this well
_LEG_SEEN_M = 0.02         # beams this near a leg's axis (laterally) hit it
_PAST_M = 0.15             # a return this far behind a leg's place went past it
_MAX_LEGS = 10             # the nearest posts considered (4 of 10: 210 subsets)


class LegFit:
    """The fitted centre (x, y), its sigma (m) and the number of legs used."""

    __slots__ = ("x", "y", "sd", "legs")

    def __init__(self, x: float, y: float, sd: float, legs: int) -> None:
        self.x, self.y, self.sd, self.legs = x, y, sd, legs


def leg_points(rel: np.ndarray, dist: np.ndarray, step: float) -> List[Tuple[float, float]]:
    """Centres (x, y) of the thin posts among returns at bearings `rel` (sorted or not)
    and ranges `dist`, the beams `step` radians apart."""
    order = np.argsort(rel, kind="stable")
    a, r = np.asarray(rel, np.float64)[order], np.asarray(dist, np.float64)[order]
    n = a.size
    out: List[Tuple[float, float]] = []
    i = 0
    while i < n:
        j = i
        while j + 1 < n and a[j + 1] - a[j] <= 1.5 * step and \
                abs(r[j + 1] - r[i]) <= _RUN_DEPTH_M:
            j += 1
        rr = float(np.mean(r[i:j + 1]))
        width = (a[j] - a[i] + step) * rr
        # neighbours beyond the run (within two beams): farther, or none (nothing behind);
        # on one side nearer is an occluder's edge (a leg seen past another thing's leg)
        # when the other side is clearly background: a surface's end shows the same
        # past an occluder, but seldom with its next return that much farther
        left = _side(i == 0, a[i] - a[i - 1] > 2.5 * step if i else False, r[i - 1] - rr)
        right = _side(j == n - 1, a[j + 1] - a[j] > 2.5 * step if j < n - 1 else False,
                      r[(j + 1) % n] - rr)
        sides = {left, right}
        post = sides <= {"end", "gap", "behind", "far"} or \
            ("near" in sides and bool(sides & {"gap", "behind"}))
        if width <= _POST_MAX_M + step * rr and post:
            b = float(np.mean(a[i:j + 1]))
            rc = rr + 0.02                       # a leg's surface to its axis
            out.append((rc * math.cos(b), rc * math.sin(b)))
        i = j + 1
    return out


def _side(end: bool, gap: bool, jump: float) -> str:
    """What lies beside a run: "end" (the returns given end), "gap" (no return there:
    nothing behind), "behind" (a return well behind), "far" (a jump farther), "near" (an
    occluder's edge, a jump nearer) or "" (the same surface continues)."""
    if end:
        return "end"
    if gap:
        return "gap"
    if jump > _BEHIND_M:
        return "behind"
    if jump > _JUMP_M:
        return "far"
    return "near" if jump < -_JUMP_M else ""


def _spacings(dims: Tuple[Range, Range]) -> Tuple[Range, Range]:
    return tuple((max(0.05, lo - 2 * _INSET_M), max(0.05, hi - 2 * _INSET_M))
                 for lo, hi in dims)  # type: ignore[return-value]


def _centre(sub: Sequence[Tuple[float, float]], sp: Tuple[Range, Range]) -> Optional[list]:
    """Readings of legs `sub` of a footprint with leg spacings `sp`: centre, sd and (for
    two posts, whose reading needs checking) the implied footprint's corners."""
    pts = np.asarray(sub, np.float64)
    (a_lo, a_hi), (b_lo, b_hi) = sp
    diag_lo, diag_hi = math.hypot(a_lo, b_lo), math.hypot(a_hi, b_hi)
    i, j = max(combinations(range(len(pts)), 2),
               key=lambda ij: float(np.hypot(*(pts[ij[0]] - pts[ij[1]]))))
    d = float(np.hypot(*(pts[i] - pts[j])))
    mid = 0.5 * (pts[i] + pts[j])
    side_hi = max(a_hi, b_hi)
    square = abs(a_lo - b_lo) < 1e-6 and abs(a_hi - b_hi) < 1e-6
    if len(pts) >= 3:
        # three or four corners of one rectangle: the farthest pair is a diagonal and
        # every other post sees it at a right angle, at side lengths that fit
        if not diag_lo - _FIT_M <= d <= diag_hi + _FIT_M:
            return None
        for k in range(len(pts)):
            if k in (i, j):
                continue
            s1 = float(np.hypot(*(pts[k] - pts[i])))
            s2 = float(np.hypot(*(pts[k] - pts[j])))
            if abs(math.hypot(s1, s2) - d) > _RIGHT_ANGLE_M or \
                    min(s1, s2) < min(a_lo, b_lo) - _FIT_M or \
                    max(s1, s2) > side_hi + _FIT_M:
                return None
            if square and abs(s1 - s2) > _FIT_M:
                return None   # a square footprint's sides are equal
        return [(float(mid[0]), float(mid[1]), 0.04 + 0.03 * (4 - min(4, len(pts))), None)]
    if d > side_hi + _FIT_M:
        # two posts farther apart than any side: a diagonal (a square's other two
        # corners lie across it at the same distance)
        if not square:
            return None
        u = (pts[j] - pts[i]) / max(d, 1e-9)
        half = 0.5 * d + _INSET_M * math.sqrt(2.0)
        nrm = np.array([-u[1], u[0]])
        corners = np.array([mid + half * u, mid - half * u, mid + half * nrm, mid - half * nrm])
        return [(float(mid[0]), float(mid[1]), 0.1, corners)]
    # a side: the other side lies behind it (away from the camera)
    if a_lo - _FIT_M <= d <= a_hi + _FIT_M and not b_lo - _FIT_M <= d <= b_hi + _FIT_M:
        other = 0.5 * (b_lo + b_hi)
    elif b_lo - _FIT_M <= d <= b_hi + _FIT_M and not a_lo - _FIT_M <= d <= a_hi + _FIT_M:
        other = 0.5 * (a_lo + a_hi)
    elif a_lo - _FIT_M <= d <= a_hi + _FIT_M:
        other = d if abs(a_lo - b_lo) < 1e-6 and abs(a_hi - b_hi) < 1e-6 else \
            0.25 * (a_lo + a_hi + b_lo + b_hi)
    else:
        return None
    # the other side lies to either side of the pair's line (behind it when the pair is
    # the front; beside it when the pair recedes): the silhouette decides, both are kept
    u = (pts[j] - pts[i]) / max(d, 1e-9)
    nrm = np.array([-u[1], u[0]])
    sd = 0.08 + 0.25 * (max(a_hi, b_hi) - min(a_lo, b_lo))
    hu, hn = 0.5 * d + _INSET_M, 0.5 * other + _INSET_M
    out = []
    for n_ in (nrm, -nrm):
        c = mid + 0.5 * other * n_
        corners = np.array([c + sx * hu * u + sy * hn * n_ for sx in (-1, 1) for sy in (-1, 1)])
        out.append((float(c[0]), float(c[1]), sd, corners))
    return out


def _seen_through(q: np.ndarray, returns: Optional[Tuple[np.ndarray, np.ndarray]]) -> bool:
    """Whether the beams aimed at a leg's place at q went past it: every return within a
    leg's width of its bearing lies well behind it (none hit it, nothing hides it)."""
    if returns is None:
        return False
    rel, dist = returns
    rho = float(np.hypot(q[0], q[1]))
    at = np.abs(rel - math.atan2(q[1], q[0])) <= _LEG_SEEN_M / max(rho, 0.1)
    return bool(np.any(at)) and bool(np.all(dist[at] > rho + _PAST_M))


def _hidden(edge: float, step: float, near: float,
            returns: Optional[Tuple[np.ndarray, np.ndarray]]) -> bool:
    """Whether a return within three beams past a box edge (step signed outward) lies
    nearer than `near`: something in front hides the object there."""
    if returns is None:
        return False
    rel, dist = returns
    past = (rel - edge) * math.copysign(1.0, step)
    return bool(np.any((past > 0.0) & (past <= 3.0 * abs(step)) & (dist < near - _HIDES_M)))


def leg_fits(legs: Sequence[Tuple[float, float]], dims: Tuple[Range, Range],
             box_right: float, box_left: float, step: float,
             returns: Optional[Tuple[np.ndarray, np.ndarray]] = None,
             cut: Tuple[bool, bool] = (False, False)) -> Iterator[LegFit]:
    """The readings of a legged object with footprint dims ((lo, hi) per side, metres)
    from post centres `legs`, given the detection box's edge bearings, best first (more
    posts, then corners nearer the box's edges, then nearer): the caller's own checks
    may reject one. With `returns` (bearings, ranges of the scan) three posts whose
    fourth corner the beams saw through are no object's: three posts of different
    things make a right angle by chance, and among chairs round a table often. `cut`
    (right, left): a box edge the image border cuts, past which the object may go on
    (as past one where `returns` show something well in front)."""
    if len(legs) < 2:
        return
    sp = _spacings(dims)
    diag = math.hypot(sp[0][1], sp[1][1]) + _FIT_M
    legs = sorted(legs, key=lambda q: q[0] * q[0] + q[1] * q[1])[:_MAX_LEGS]
    pts = np.asarray(legs, np.float64)
    bear = np.arctan2(pts[:, 1], pts[:, 0])
    rng = np.hypot(pts[:, 0], pts[:, 1])
    subsets = []
    for k in range(2, min(4, len(legs)) + 1):
        for sub in combinations(range(len(legs)), k):
            p = pts[list(sub)]
            if any(float(np.hypot(*(p[a] - p[b]))) > diag for a, b in combinations(range(k), 2)):
                continue
            # the corner posts of the silhouette stand at the box's edges
            lo, hi = float(bear[list(sub)].min()), float(bear[list(sub)].max())
            miss = max(0.0, lo - box_right) + max(0.0, box_left - hi)
            if cut[0] and lo < box_right:
                miss = max(0.0, box_left - hi)
            if cut[1] and hi > box_left:
                miss = max(0.0, lo - box_right)
            if k >= 3 and miss > 0.5 * (box_left - box_right) + step:
                continue   # (a pair's reading is checked against the box below)
            subsets.append(((k, -round(miss / step), -float(rng[list(sub)].min())), sub))
    subsets.sort(key=lambda s: s[0], reverse=True)
    for _, sub in subsets:
        readings = _centre([legs[i] for i in sub], sp)
        if not readings:
            continue
        if len(sub) == 3:
            i, j = max(combinations(sub, 2),
                       key=lambda ij: float(np.hypot(*(pts[ij[0]] - pts[ij[1]]))))
            k = next(m for m in sub if m not in (i, j))
            if _seen_through(pts[i] + pts[j] - pts[k], returns):
                continue
        fits = []
        for c in readings:
            if c[3] is None:
                fits.append((0.0, c))
                continue
            # two posts are read as a side or a diagonal: the footprint that reading
            # implies must fill the box as the object's silhouette does
            cb = np.arctan2(c[3][:, 1], c[3][:, 0])
            off_r, off_l = float(cb.min()) - box_right, box_left - float(cb.max())
            # past a cut edge, or one something nearer hides, the footprint may go on,
            # but must reach it
            near = float(np.min(np.hypot(c[3][:, 0], c[3][:, 1])))
            open_r = cut[0] or _hidden(box_right, -step, near, returns)
            open_l = cut[1] or _hidden(box_left, step, near, returns)
            off = max(max(off_r, 0.0) if open_r else abs(off_r),
                      max(off_l, 0.0) if open_l else abs(off_l))
            if off <= 1.5 * step + 0.1 * (box_left - box_right):
                fits.append((off, c))
        if fits:
            c = min(fits, key=lambda f: f[0])[1]
            yield LegFit(c[0], c[1], c[2], len(sub))


def fit_legs(legs: Sequence[Tuple[float, float]], dims: Tuple[Range, Range],
             box_right: float, box_left: float, step: float) -> Optional[LegFit]:
    """The best reading of leg_fits; None when no two posts can be the object's corners."""
    return next(leg_fits(legs, dims, box_right, box_left, step), None)
