"""Correlative scan matching (after Olson 2009) around the odometry / IMU prior.

The map's occupied cells are turned into a likelihood field L = exp(-d^2 / 2 sigma^2),
d the distance to the nearest occupied cell. A pose's score is the mean of L over the
scan's end points placed from that pose (0..1; 1 = every return on a wall). The search:
a coarse pass on the cell lattice over the whole window (every 1 deg in heading), then a
fine pass around the best coarse pose at a quarter cell and 0.25 deg with bilinear
interpolation, never leaving the window. When the best score is below match_min_score,
too few beams returned, the map has too little structure, or the match is ambiguous
(poses far apart, or headings far apart, score nearly as well: a long corridor, a single
wall, a round room), the prior is returned with ok=False: a wrong correction is worse
than drift the next scans can still fix.

On an incremental grid (the default) the field is the grid's live layer (truncated at
5 sigma, updated where the map changed: runtime.mapping.layers), the coarse pass shifts
each rotated beam by whole cells, and the fine pass alternates heading and translation
blocks instead of trying all 729 combinations; the reference grid (incremental=False)
keeps the whole-grid field and the exhaustive passes. bench/bench_step.py compares both
on the simulator (accuracy and time: BENCHMARKS.md).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from numba import njit

from runtime.mapping.distance import distance_to_occupied
from runtime.types import Pose, Scan, wrap_angle

log = logging.getLogger(__name__)

MAX_POINTS = 360
MIN_POINTS = 20
# Degeneracy test: if lattice poses this far (m) from the best still score within
# AMBIGUITY_MARGIN of it, the scan does not pin the pose down (long corridor, one wall)
AMBIGUITY_MARGIN = 0.03
AMBIGUOUS_SPREAD = 0.15
# ... and if headings this far (rad) from the best do (a round or symmetric room)
AMBIGUOUS_HEADING = math.radians(5.0)
# Search windows beyond these are refused: the lattice grows with their square
MAX_WINDOW_XY = 2.0
MAX_WINDOW_THETA = math.pi / 2
FINE_ROUNDS = 6   # heading / translation alternations of the fine pass (at most)


@dataclass(frozen=True)
class MatchResult:
    """pose: corrected LiDAR pose (the prior when ok is False); score: mean hit likelihood
    at pose; prior_score: the same at the prior; points: beams used; reason: why a match
    was rejected ("" when ok)."""

    pose: Pose
    score: float
    ok: bool
    prior_score: float = 0.0
    points: int = 0
    reason: str = ""


@njit(cache=True, _nrt=False)
def _coarse(field, xs, ys, ox, oy, res, px, py, pth, thetas, nxy, best, scores):
    """Exhaustive lattice search. best = [score, dx_cells, dy_cells, theta];
    scores[ti, dy + nxy, dx + nxy] keeps every candidate's score."""
    h, w = field.shape
    n = xs.shape[0]
    best[0] = -1.0
    for ti in range(thetas.shape[0]):
        th = pth + thetas[ti]
        c = math.cos(th)
        s = math.sin(th)
        for dyi in range(-nxy, nxy + 1):
            for dxi in range(-nxy, nxy + 1):
                acc = 0.0
                bx = (px - ox) / res + dxi
                by = (py - oy) / res + dyi
                for i in range(n):
                    cx = bx + (c * xs[i] - s * ys[i]) / res
                    cy = by + (s * xs[i] + c * ys[i]) / res
                    ci = int(math.floor(cx))
                    ri = int(math.floor(cy))
                    if 0 <= ri < h and 0 <= ci < w:
                        acc += field[ri, ci]
                sc = acc / n
                scores[ti, dyi + nxy, dxi + nxy] = sc
                if sc > best[0]:
                    best[0] = sc
                    best[1] = dxi
                    best[2] = dyi
                    best[3] = thetas[ti]


@njit(cache=True, _nrt=False)
def _coarse_shifted(field, xs, ys, ox, oy, res, px, py, pth, thetas, nxy, scores):
    """_coarse with the beams rotated once per heading: every lattice translation is a
    whole number of cells, so a beam's cell is shifted, not recomputed, and each beam adds
    one (2 nxy + 1)^2 block of the field to the scores (same summation order per pose)."""
    h, w = field.shape
    n = xs.shape[0]
    side = 2 * nxy + 1
    bx = (px - ox) / res
    by = (py - oy) / res
    for ti in range(thetas.shape[0]):
        th = pth + thetas[ti]
        c = math.cos(th)
        s = math.sin(th)
        for a in range(side):
            for b in range(side):
                scores[ti, a, b] = 0.0
        for i in range(n):
            c0 = int(math.floor(bx + (c * xs[i] - s * ys[i]) / res)) - nxy
            r0 = int(math.floor(by + (s * xs[i] + c * ys[i]) / res)) - nxy
            if r0 >= 0 and r0 + side <= h and c0 >= 0 and c0 + side <= w:
                for a in range(side):
                    for b in range(side):
                        scores[ti, a, b] += field[r0 + a, c0 + b]
            else:
                for a in range(side):
                    if 0 <= r0 + a < h:
                        for b in range(side):
                            if 0 <= c0 + b < w:
                                scores[ti, a, b] += field[r0 + a, c0 + b]
        for a in range(side):
            for b in range(side):
                scores[ti, a, b] = scores[ti, a, b] / n


@njit(cache=True, _nrt=False)
def _score_rotated(field, rx, ry, ox, oy, res, x, y):
    """Mean bilinear likelihood of beams already rotated (rx, ry), translated by (x, y)
    (field values sit at cell centres)."""
    h, w = field.shape
    n = rx.shape[0]
    acc = 0.0
    for i in range(n):
        cx = (x + rx[i] - ox) / res - 0.5
        cy = (y + ry[i] - oy) / res - 0.5
        c0 = int(math.floor(cx))
        r0 = int(math.floor(cy))
        if r0 < 0 or c0 < 0 or r0 + 1 >= h or c0 + 1 >= w:
            continue
        fx = cx - c0
        fy = cy - r0
        acc += ((1 - fx) * (1 - fy) * field[r0, c0] + fx * (1 - fy) * field[r0, c0 + 1]
                + (1 - fx) * fy * field[r0 + 1, c0] + fx * fy * field[r0 + 1, c0 + 1])
    return acc / n


@njit(cache=True, _nrt=False)
def _rotate(xs, ys, th, rx, ry):
    c = math.cos(th)
    s = math.sin(th)
    for i in range(xs.shape[0]):
        rx[i] = c * xs[i] - s * ys[i]
        ry[i] = s * xs[i] + c * ys[i]


@njit(cache=True, _nrt=False)
def _fine_bounded(field, xs, ys, rx, ry, ox, oy, res, px, py, pth, dxy, nxy, dth, nth,
                  lo, hi, best):
    """Fine search around the best coarse pose: (2 nxy + 1)^2 translations of dxy and
    2 nth + 1 headings of dth, scored with bilinear interpolation; beams rotated once per
    heading (rx, ry: scratch of len(xs)); only candidates inside the search window
    (lo/hi = [x, y, theta] bounds) count, so a heading outside it is never returned."""
    best[0] = -1.0
    for ti in range(-nth, nth + 1):
        th = pth + ti * dth
        if th < lo[2] or th > hi[2]:
            continue
        _rotate(xs, ys, th, rx, ry)
        for dyi in range(-nxy, nxy + 1):
            y = py + dyi * dxy
            if y < lo[1] or y > hi[1]:
                continue
            for dxi in range(-nxy, nxy + 1):
                x = px + dxi * dxy
                if x < lo[0] or x > hi[0]:
                    continue
                sc = _score_rotated(field, rx, ry, ox, oy, res, x, y)
                if sc > best[0]:
                    best[0] = sc
                    best[1] = x
                    best[2] = y
                    best[3] = th


@njit(cache=True, _nrt=False)
def _fine_coordinate(field, xs, ys, rx, ry, ox, oy, res, px, py, pth, dxy, nxy, dth, nth,
                     lo, hi, rounds, best):
    """_fine_bounded's lattice searched one coordinate block at a time: all headings at
    the current translation, then the translations at the best heading (all of them in
    the first round, the 3 x 3 around the current one after), until a round moves
    nothing or `rounds` are done. The score is smooth at this scale (quarter cells,
    quarter degrees), so this lands on the exhaustive optimum or next to it at a fraction
    of the cost."""
    bt = 0
    bx = 0
    by = 0
    best[0] = -1.0
    for rnd in range(rounds):
        moved = False
        x = px + bx * dxy
        y = py + by * dxy
        for ti in range(-nth, nth + 1):
            th = pth + ti * dth
            if th < lo[2] or th > hi[2]:
                continue
            _rotate(xs, ys, th, rx, ry)
            sc = _score_rotated(field, rx, ry, ox, oy, res, x, y)
            if sc > best[0]:
                best[0] = sc
                if ti != bt:
                    moved = True
                bt = ti
        th = pth + bt * dth
        _rotate(xs, ys, th, rx, ry)
        if rnd == 0:
            y0, y1, x0, x1 = -nxy, nxy, -nxy, nxy
        else:
            y0, y1 = max(-nxy, by - 1), min(nxy, by + 1)
            x0, x1 = max(-nxy, bx - 1), min(nxy, bx + 1)
        cx = bx
        cy = by
        for dyi in range(y0, y1 + 1):
            y = py + dyi * dxy
            if y < lo[1] or y > hi[1]:
                continue
            for dxi in range(x0, x1 + 1):
                x = px + dxi * dxy
                if x < lo[0] or x > hi[0] or (dxi == cx and dyi == cy and rnd > 0):
                    continue
                sc = _score_rotated(field, rx, ry, ox, oy, res, x, y)
                if sc > best[0]:
                    best[0] = sc
                    if dxi != bx or dyi != by:
                        moved = True
                    bx = dxi
                    by = dyi
        if not moved and rnd > 0:
            break
    best[1] = px + bx * dxy
    best[2] = py + by * dxy
    best[3] = pth + bt * dth


def _heading_spread(scores: np.ndarray, thetas: np.ndarray, best: np.ndarray) -> float:
    """Largest heading difference (rad) from the best to a lattice pose, at any
    position, scoring within AMBIGUITY_MARGIN of the best."""
    near = np.flatnonzero((scores >= best[0] - AMBIGUITY_MARGIN).any(axis=(1, 2)))
    if near.size == 0:
        return 0.0
    return float(np.abs(thetas[near] - best[3]).max())


def _ambiguity(scores: np.ndarray, thetas: np.ndarray, best: np.ndarray, nxy: int) -> float:
    """Largest lattice distance (cells) from the best pose to a pose, at the best heading
    or its neighbours, scoring within AMBIGUITY_MARGIN of the best."""
    ti = int(np.argmin(np.abs(thetas - best[3])))
    band = scores[max(0, ti - 1):ti + 2]
    near = np.argwhere(band >= best[0] - AMBIGUITY_MARGIN)
    if near.size == 0:
        return 0.0
    d = np.hypot(near[:, 2] - nxy - best[1], near[:, 1] - nxy - best[2])
    return float(d.max())


def likelihood_field(occupied: np.ndarray, resolution: float, sigma: float) -> np.ndarray:
    d = distance_to_occupied(occupied) * resolution
    return np.exp(-0.5 * (d / sigma) ** 2)


def match_scan(grid, scan: Scan, prior_pose: Pose, window_xy: Optional[float] = None,
               window_theta: Optional[float] = None, min_score: Optional[float] = None,
               sigma: Optional[float] = None) -> MatchResult:
    """Align `scan` to `grid` (a SemanticGrid) near `prior_pose` (the LiDAR pose).

    Windows default to settings.mapping.match_window_xy / match_window_deg; window_theta
    is in radians. Integrate the scan at the returned pose afterwards.
    """
    cfg = grid.cfg
    wxy = cfg.match_window_xy if window_xy is None else float(window_xy)
    wth = math.radians(cfg.match_window_deg) if window_theta is None else float(window_theta)
    smin = cfg.match_min_score if min_score is None else float(min_score)
    sig = cfg.match_sigma if sigma is None else float(sigma)
    if not (0 <= wxy <= MAX_WINDOW_XY):
        raise ValueError("match window_xy must be a finite distance in 0..%g m, got %r"
                         % (MAX_WINDOW_XY, wxy))
    if not (0 <= wth <= MAX_WINDOW_THETA):
        raise ValueError("match window_theta must be a finite angle in 0..%g rad, got %r"
                         % (MAX_WINDOW_THETA, wth))
    if not (0 < sig < math.inf):
        raise ValueError("match sigma must be a finite distance > 0, got %r" % (sig,))
    if not (0 <= smin <= 1):
        raise ValueError("match min_score must be in 0..1, got %r" % (smin,))
    if not (math.isfinite(prior_pose.x) and math.isfinite(prior_pose.y)
            and math.isfinite(prior_pose.theta)):
        raise ValueError("prior pose must be finite, got %r" % (prior_pose,))
    use = scan.valid & (np.asarray(scan.quality) > 0)
    r = np.asarray(scan.ranges, np.float64)[use]
    a = np.asarray(scan.angles, np.float64)[use]
    if r.size > MAX_POINTS:  # evenly thinned: neighbouring beams carry the same wall
        keep = np.linspace(0, r.size - 1, MAX_POINTS).astype(np.int64)
        r, a = r[keep], a[keep]
    xs = np.ascontiguousarray(r * np.cos(a))
    ys = np.ascontiguousarray(r * np.sin(a))
    if r.size < MIN_POINTS:
        return MatchResult(prior_pose, 0.0, False, 0.0, int(r.size),
                           "only %d returns (need %d)" % (r.size, MIN_POINTS))
    incremental = getattr(grid, "incremental", False) and sig == cfg.match_sigma
    if incremental:   # the grid's live field, truncated at 5 sigma (mapping.layers)
        layers = grid._geometry()
        n_occ, field = layers.n_occupied, layers.field
    else:
        occ = grid.occupied()
        n_occ = int(occ.sum())
    if n_occ < MIN_POINTS:
        return MatchResult(prior_pose, 0.0, False, 0.0, int(r.size),
                           "map has too little structure to match against")
    if not incremental:
        key = (grid.occupancy_version, grid.geometry_version, sig)
        cache = grid._match_field
        if cache is None or cache[0] != key:
            cache = (key, likelihood_field(occ, grid.resolution, sig))
            grid._match_field = cache
        field = cache[1]
    ox, oy = grid.origin
    res = grid.resolution
    rx, ry = np.empty_like(xs), np.empty_like(ys)
    _rotate(xs, ys, prior_pose.theta, rx, ry)
    prior_score = float(_score_rotated(field, rx, ry, ox, oy, res, prior_pose.x,
                                       prior_pose.y))
    nxy = int(math.ceil(wxy / res))
    nth = int(math.ceil(math.degrees(wth)))
    thetas = np.linspace(-wth, wth, 2 * nth + 1) if nth > 0 else np.zeros(1)
    best = np.empty(4)
    scores = np.empty((thetas.size, 2 * nxy + 1, 2 * nxy + 1))
    if incremental:
        _coarse_shifted(field, xs, ys, ox, oy, res, prior_pose.x, prior_pose.y,
                        prior_pose.theta, thetas, nxy, scores)
        ti, dyi, dxi = np.unravel_index(int(np.argmax(scores)), scores.shape)
        best[:] = (scores[ti, dyi, dxi], dxi - nxy, dyi - nxy, thetas[ti])
    else:
        _coarse(field, xs, ys, ox, oy, res, prior_pose.x, prior_pose.y, prior_pose.theta,
                thetas, nxy, best, scores)
    spread = _ambiguity(scores, thetas, best, nxy) * res
    turn_spread = _heading_spread(scores, thetas, best)
    cx = prior_pose.x + best[1] * res
    cy = prior_pose.y + best[2] * res
    cth = prior_pose.theta + best[3]
    dth_coarse = (thetas[1] - thetas[0]) if thetas.size > 1 else math.radians(1.0)
    # the fine pass stays inside the searched window (the lattice's extent, +-wth)
    ext = nxy * res + 1e-9
    lo = np.array([prior_pose.x - ext, prior_pose.y - ext, prior_pose.theta - wth - 1e-12])
    hi = np.array([prior_pose.x + ext, prior_pose.y + ext, prior_pose.theta + wth + 1e-12])
    if incremental:
        _fine_coordinate(field, xs, ys, rx, ry, ox, oy, res, cx, cy, cth, res / 4.0, 4,
                         dth_coarse / 4.0, 4, lo, hi, FINE_ROUNDS, best)
    else:
        _fine_bounded(field, xs, ys, rx, ry, ox, oy, res, cx, cy, cth, res / 4.0, 4,
                      dth_coarse / 4.0, 4, lo, hi, best)
    score = float(best[0])
    pose = Pose(float(best[1]), float(best[2]), wrap_angle(float(best[3])))
    if score < smin:
        return MatchResult(prior_pose, score, False, prior_score, int(r.size),
                           "best score %.2f below match_min_score %.2f" % (score, smin))
    if spread > AMBIGUOUS_SPREAD:
        return MatchResult(prior_pose, score, False, prior_score, int(r.size),
                           "ambiguous: poses %.2f m apart score within %.2f of the best "
                           "(a corridor or a bare wall)" % (spread, AMBIGUITY_MARGIN))
    if turn_spread > AMBIGUOUS_HEADING:
        return MatchResult(prior_pose, score, False, prior_score, int(r.size),
                           "ambiguous: headings %.1f deg apart score within %.2f of the "
                           "best (a round or symmetric room)"
                           % (math.degrees(turn_spread), AMBIGUITY_MARGIN))
    if score < prior_score:  # the search includes the prior's neighbourhood; keep the prior
        pose, score = prior_pose, prior_score
    return MatchResult(pose, score, True, prior_score, int(r.size), "")
