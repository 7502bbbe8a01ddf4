"""Ring views: the floor a viewpoint frames for a goal that can only be seen from afar.

A goal on furniture (a cup on a counter, a hair drier on a vanity) is hidden by the
support's top from closer than about 1.6 m (target_memory.ELEVATED_MIN_RANGE), so floor
looked at from nearer says nothing about it, and a viewpoint is worth the unlooked floor
at a ring around it, not the floor under it. RingViews casts N_RAYS rays from a cell one
cell at a time, stops each at the first opaque cell (occupied or unknown: a wall, or space
nobody has seen through) and adds up the floor values of the samples between r_in and
r_out, each weighted by the area of its sector bin (2 pi r / N_RAYS x resolution), so the
sum is in m^2 like the explorer's box gain. The casts cost about 3 k samples a view, so
the explorer casts them only for its best views by `upper`, the ring's floor with no
occlusion (one convolution for the whole map).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

N_RAYS = 72


def ring_outer(r_in: float, area: float) -> float:
    """The outer radius of the ring from r_in that holds `area` m^2."""
    return math.sqrt(r_in * r_in + area / math.pi)


class RingViews:
    def __init__(self, resolution: float, r_in: float, r_out: float,
                 n_rays: int = N_RAYS) -> None:
        if not 0.0 <= r_in < r_out:
            raise ValueError("RingViews: expected 0 <= r_in < r_out, got %r, %r"
                             % (r_in, r_out))
        self.resolution = float(resolution)
        n = int(math.ceil(r_out / resolution))
        radii = (np.arange(1, n + 1) * resolution)[None, :]          # (1, n) m
        ang = (np.arange(n_rays) * 2.0 * math.pi / n_rays)[:, None]  # (rays, 1)
        # integer cell offsets along each ray (row: +y, col: +x, as the grid)
        self.dr = np.rint(np.sin(ang) * radii / resolution).astype(np.int64)
        self.dc = np.rint(np.cos(ang) * radii / resolution).astype(np.int64)
        self.reach = k = n + 1
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1] * resolution
        rr = np.hypot(yy, xx)
        self._kernel = (((rr >= r_in) & (rr <= r_out)) * resolution ** 2).astype(np.float32)
        inside = (radii >= r_in) & (radii <= r_out)
        self.area = np.where(inside, 2.0 * math.pi * radii / n_rays * resolution,
                             0.0).repeat(n_rays, 0)[None].astype(np.float32)  # m^2

    def gains(self, floor: np.ndarray, opaque: np.ndarray, rows: np.ndarray,
              cols: np.ndarray) -> np.ndarray:
        """m^2 of `floor` (per-cell value, e.g. unlooked free floor) inside the ring that
        the cells (rows, cols) see past no opaque cell; outside the array is opaque."""
        rows = np.asarray(rows, np.int64)
        cols = np.asarray(cols, np.int64)
        out = np.zeros(rows.shape, np.float64)
        if rows.size == 0:
            return out
        # padded by the ring's reach so every sample is in the array (the pad is opaque)
        k = self.reach
        h, w = floor.shape
        fl = np.zeros((h + 2 * k, w + 2 * k), np.float32)
        fl[k:k + h, k:k + w] = floor
        op = np.ones(fl.shape, bool)
        op[k:k + h, k:k + w] = opaque
        fl, op = fl.ravel(), op.ravel()
        offs = (self.dr * (w + 2 * k) + self.dc)[None]          # (1, rays, n)
        base = (rows + k) * (w + 2 * k) + cols + k
        for lo in range(0, rows.size, 128):   # bounded memory: 128 x rays x samples
            idx = base[lo:lo + 128, None, None] + offs
            # a ray is blocked from its first opaque sample on
            seen = ~np.logical_or.accumulate(op[idx], axis=2)
            out[lo:lo + 128] = (fl[idx] * seen * self.area).sum(axis=(1, 2))
        return out

    def upper(self, floor: np.ndarray) -> np.ndarray:
        """Per cell, m^2 of `floor` inside its ring if nothing hid any of it."""
        return cv2.filter2D(np.asarray(floor, np.float32), -1, self._kernel,
                            borderType=cv2.BORDER_CONSTANT).astype(np.float64)
