"""Scan integration: log-odds ray casting of one LiDAR revolution into the grid.

Each beam is traversed with the exact grid walk of Amanatides and Woo (every cell the
segment passes through, not a Bresenham approximation). Within one scan every cell is
updated at most once, and a cell that any beam hit is not also cleared by another: without
this the cells next to the robot, crossed by hundreds of beams, would saturate after one
scan. Beams fall in four classes:

- a return in [range_min, range_max] (finite, quality > 0): l_free on the cells before its
  end point, l_occ on the end cell;
- a return beyond range_max: the beam really travelled that far, so it clears up to
  ``clear_range`` (mapping.max_clear_range, at most range_max) and marks nothing;
- a return shorter than range_min: ignored (too close to trust);
- no return (inf, or quality 0; the RPLIDAR reports distance 0). The RPLIDAR cannot tell
  open space from a dropout, a dark or grazing surface, or a wall closer than range_min,
  so such a beam is weak evidence. It clears (up to ``nr_clear``, mapping.no_return_clear,
  default 0 = never) only when (a) every beam within mapping.no_return_window_deg on both
  sides, and at least one on each side, has no return within range_max either (open
  space, not a dropout inside a wall: see open_no_return_beams), (b) the cell lies wholly
  beyond range_min from the LiDAR (a wall touching the robot also reads 0), and (c) the
  walk stops at the first cell holding occupied evidence (log-odds > 0, or hit in this
  scan): a no-return beam never erases an obstacle already in the map nor what lies
  behind it.

The cells within the robot's footprint are cleared too: the robot stands on them, and the
LiDAR cannot see inside its minimum range.

Decay (see grid.py) is lazy: ``tref`` holds the time a cell's log-odds was last brought
up to date; before a cell is updated its value is first decayed to the scan stamp.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, _nrt=False)
def _decay_factor(stamp, tref, half_life):
    if half_life <= 0.0 or stamp <= tref:
        return 1.0
    return math.exp(-0.6931471805599453 * (stamp - tref) / half_life)


@njit(cache=True, _nrt=False)
def _touch(logodds, tref, r, c, delta, stamp, half_life, l_min, l_max):
    v = logodds[r, c] * _decay_factor(stamp, tref[r, c], half_life) + delta
    if v < l_min:
        v = l_min
    elif v > l_max:
        v = l_max
    logodds[r, c] = v
    tref[r, c] = stamp


@njit(cache=True, _nrt=False)
def integrate_scan_kernel(logodds, tref, mark, tag, ox, oy, res, px, py, pth, angles,
                          ranges, quality, range_min, range_max, clear_range, l_occ,
                          l_free, l_min, l_max, stamp, half_life, foot_r, open_ok,
                          nr_clear):
    """Integrate one scan taken from lidar pose (px, py, pth). Returns the number of cell
    updates. tag: a per-scan even number; mark[r, c] == tag (free) or tag + 1 (hit) means
    the cell was already updated by this scan. foot_r: radius in cells around the LiDAR
    cleared as free (the robot stands there; the LiDAR cannot see inside range_min).
    open_ok[i] != 0: no-return beam i may clear up to nr_clear metres (see the module
    docstring); nr_clear <= 0 disables clearing along no-return beams."""
    h, w = logodds.shape
    n = angles.shape[0]
    x0 = (px - ox) / res
    y0 = (py - oy) / res
    updates = 0
    # pass 1: hits (so a cell hit by one beam is never cleared by another)
    for i in range(n):
        rg = ranges[i]
        if not (rg >= range_min and rg <= range_max) or quality[i] == 0:
            continue
        a = pth + angles[i]
        ex = x0 + rg * math.cos(a) / res
        ey = y0 + rg * math.sin(a) / res
        c = int(math.floor(ex))
        r = int(math.floor(ey))
        if r < 0 or r >= h or c < 0 or c >= w:
            continue
        if mark[r, c] != tag + 1:
            mark[r, c] = tag + 1
            _touch(logodds, tref, r, c, l_occ, stamp, half_life, l_min, l_max)
            updates += 1
    # pass 2: the robot's own footprint, then free space along every beam
    c0 = int(math.floor(x0))
    r0 = int(math.floor(y0))
    fr = int(math.ceil(foot_r))
    for r in range(max(0, r0 - fr), min(h, r0 + fr + 1)):
        for c in range(max(0, c0 - fr), min(w, c0 + fr + 1)):
            if (r + 0.5 - y0) ** 2 + (c + 0.5 - x0) ** 2 <= foot_r * foot_r:
                m = mark[r, c]
                if m != tag and m != tag + 1:
                    mark[r, c] = tag
                    _touch(logodds, tref, r, c, l_free, stamp, half_life, l_min, l_max)
                    updates += 1
    rmin2 = (range_min / res) ** 2
    for i in range(n):
        rg = ranges[i]
        guarded = False
        if quality[i] != 0 and rg < np.inf:
            if rg < range_min:
                continue
            hit = rg <= range_max
            if not hit:
                rg = clear_range
        else:
            if open_ok[i] == 0 or nr_clear <= 0.0:
                continue
            hit = False
            guarded = True
            rg = nr_clear
        a = pth + angles[i]
        dx = math.cos(a)
        dy = math.sin(a)
        length = rg / res
        ex = x0 + length * dx
        ey = y0 + length * dy
        c1 = int(math.floor(ex))
        r1 = int(math.floor(ey))
        c = c0
        r = r0
        sc = 1 if dx > 0 else -1
        sr = 1 if dy > 0 else -1
        # parametric distance (in cells along the beam) to the next column / row boundary
        if dx != 0.0:
            nb = (c + 1 - x0) if dx > 0 else (x0 - c)
            tmx = nb / abs(dx)
            tdx = 1.0 / abs(dx)
        else:
            tmx = np.inf
            tdx = np.inf
        if dy != 0.0:
            nb = (r + 1 - y0) if dy > 0 else (y0 - r)
            tmy = nb / abs(dy)
            tdy = 1.0 / abs(dy)
        else:
            tmy = np.inf
            tdy = np.inf
        steps = abs(c1 - c0) + abs(r1 - r0)
        for _ in range(steps + 1):
            last = c == c1 and r == r1
            if last and hit:
                break
            if r < 0 or r >= h or c < 0 or c >= w:
                break  # beams start inside the grid, so once outside they stay outside
            m = mark[r, c]
            if guarded:
                if m == tag + 1 or logodds[r, c] > 0.0:
                    break  # an obstacle: weak evidence must neither erase nor pass it
                # distance from the LiDAR to the cell's nearest point, in cells
                nx = max(c - x0, x0 - (c + 1), 0.0)
                ny = max(r - y0, y0 - (r + 1), 0.0)
                near = nx * nx + ny * ny < rmin2
            else:
                near = False
            if m != tag and m != tag + 1 and not near:
                mark[r, c] = tag
                _touch(logodds, tref, r, c, l_free, stamp, half_life, l_min, l_max)
                updates += 1
            if last:
                break
            if tmx < tmy:
                if tmx > length:
                    break
                tmx += tdx
                c += sc
            else:
                if tmy > length:
                    break
                tmy += tdy
                r += sr
    return updates


@njit(cache=True, _nrt=False)
def _open_sorted_kernel(sa, closed, window, out):
    """sa: beam angles sorted ascending within one turn; closed[k]: beam k (sorted order)
    has a return within range_max. out[k] = 1 when beam k has no such return, nor has any
    beam within `window` radians of it on either side, and each side has at least one."""
    n = sa.shape[0]
    two_pi = 2.0 * math.pi
    for k in range(n):
        out[k] = 0
        if closed[k]:
            continue
        ok = True
        fwd = 0
        for s in range(1, n):  # counter-clockwise neighbours, wrapping once
            j = k + s
            d = sa[j - n] + two_pi - sa[k] if j >= n else sa[j] - sa[k]
            if d > window:
                break
            if closed[j - n if j >= n else j]:
                ok = False
                break
            fwd += 1
        if not ok or fwd == 0:
            continue
        back = 0
        for s in range(1, n):  # clockwise neighbours
            j = k - s
            d = sa[k] - (sa[j + n] - two_pi) if j < 0 else sa[k] - sa[j]
            if d > window:
                break
            if closed[j + n if j < 0 else j]:
                ok = False
                break
            back += 1
        if ok and back > 0:
            out[k] = 1


def open_no_return_beams(angles: np.ndarray, closed: np.ndarray, window: float
                         ) -> np.ndarray:
    """Per beam (input order): 1 where the beam has no return and neither has any beam
    within `window` radians on both sides (at least one beam on each side): a run of
    no-return beams looking into open space, not a dropout inside a wall. closed: bool
    per beam, True for a return within range_max (short returns included: an obstacle)."""
    a = np.mod(np.asarray(angles, dtype=np.float64), 2.0 * math.pi)
    order = np.argsort(a, kind="stable")
    out_sorted = np.zeros(a.shape[0], np.uint8)
    _open_sorted_kernel(np.ascontiguousarray(a[order]),
                        np.ascontiguousarray(np.asarray(closed, dtype=np.bool_)[order]),
                        float(window), out_sorted)
    out = np.empty_like(out_sorted)
    out[order] = out_sorted
    return out
