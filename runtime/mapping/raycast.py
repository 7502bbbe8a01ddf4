"""Scan integration: log-odds ray casting of one LiDAR revolution into the grid.

Each beam is traversed with the exact grid walk of Amanatides and Woo (every cell the
segment passes through, not a Bresenham approximation). A beam with a return adds l_free
to the cells before its end point and l_occ to the end cell; a beam with no return
(inf, beyond range_max, or quality 0) clears up to ``clear_range`` and marks nothing
occupied; beams shorter than range_min are ignored. Within one scan every cell is updated
at most once, and a cell that any beam hit is not also cleared by another: without this
the cells next to the robot, crossed by hundreds of beams, would saturate after one scan.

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
                          l_free, l_min, l_max, stamp, half_life, foot_r):
    """Integrate one scan taken from lidar pose (px, py, pth). Returns the number of cell
    updates. tag: a per-scan even number; mark[r, c] == tag (free) or tag + 1 (hit) means
    the cell was already updated by this scan. foot_r: radius in cells around the LiDAR
    cleared as free (the robot stands there; the LiDAR cannot see inside range_min)."""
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
    for i in range(n):
        rg = ranges[i]
        if rg < range_min:
            continue
        hit = rg <= range_max and quality[i] != 0
        if not hit:
            rg = clear_range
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
            if m != tag and m != tag + 1:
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
