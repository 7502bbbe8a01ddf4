"""Camera coverage: which mapped cells the camera has really looked at.

The LiDAR maps a room in one revolution, but the detector only finds the goal where the
camera looked, close enough for the object to be a usable box. A cell counts as looked at
by a frame when it lies inside the camera's horizontal field of view, within the look
range, and not behind the first LiDAR return along its bearing. Exploration chases
free cells nobody looked at yet, not only the LiDAR's unknown frontier.

A view counts in full only up close: its weight falls linearly from 1 at FULL_VIEW_M to
FAR_VIEW_WEIGHT at the look range (far objects make small boxes the detector often misses),
and a cell counts as looked at once its weights add up to 1. The array is aligned with the
SemanticGrid and follows it when the grid grows.
"""
from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from runtime.types import Pose, Scan


FULL_VIEW_M = 1.5
FAR_VIEW_WEIGHT = 0.35


class CameraCoverage:
    def __init__(self, grid: Any, hfov: float, look_range: float, min_range: float = 0.2,
                 lidar_yaw: float = math.pi) -> None:
        self.grid = grid
        self.hfov = float(hfov)
        self.look_range = float(look_range)
        self.min_range = float(min_range)
        self.lidar_yaw = float(lidar_yaw)
        self._origin = grid.origin
        self.looked = np.zeros(grid.shape, np.float32)

    def _follow(self) -> None:
        """Re-align after the grid grew (its origin moved by whole cells)."""
        g = self.grid
        if g.shape == self.looked.shape and g.origin == self._origin:
            return
        res = g.resolution
        dc = int(round((self._origin[0] - g.origin[0]) / res))
        dr = int(round((self._origin[1] - g.origin[1]) / res))
        out = np.zeros(g.shape, np.float32)
        h, w = self.looked.shape
        out[dr:dr + h, dc:dc + w] = self.looked
        self.looked = out
        self._origin = g.origin

    def array(self) -> np.ndarray:
        """Accumulated view weight per cell (>= 1: looked at)."""
        self._follow()
        return self.looked

    def forget(self) -> None:
        """Nothing looked at any more (a second sweep of the map)."""
        self.looked = np.zeros(self.grid.shape, np.float32)
        self._origin = self.grid.origin

    def unlooked(self) -> np.ndarray:
        """bool per cell: not yet looked at well enough."""
        return self.array() < 1.0

    def record(self, camera_pose: Pose, scan: Optional[Scan],
               lidar_pose: Optional[Pose] = None) -> int:
        """Count the cells the frame taken from camera_pose looked at; returns them."""
        w = self._wedge(camera_pose, scan, lidar_pose)
        if w is None:
            return 0
        r0, c0, ok, dist, _ = w
        sub = self.looked[r0:r0 + ok.shape[0], c0:c0 + ok.shape[1]]
        span = max(self.look_range - FULL_VIEW_M, 1e-6)
        wgt = 1.0 - (1.0 - FAR_VIEW_WEIGHT) * np.clip((dist - FULL_VIEW_M) / span, 0.0, 1.0)
        sub[ok] = np.minimum(sub[ok] + wgt[ok], 1e4)
        return int(ok.sum())

    def unlooked_by_heading(self, viewer: Pose, headings: Sequence[float],
                            scan: Optional[Scan], lidar_pose: Optional[Pose] = None,
                            weight: Optional[np.ndarray] = None) -> List[float]:
        """m^2 of free floor nobody looked at that a frame would cover from a camera at
        viewer's position turned to each of `headings` (world angles): the distances, bearings and LiDAR free ranges of the window are
        computed once and only the field-of-view mask differs per heading; `weight`
        (per grid cell) weighs the floor as the explorer does (the camera's
        few cm of offset between headings is ignored: this ranks turns, it records
        nothing)."""
        w = self._wedge(Pose(viewer.x, viewer.y, 0.0), scan, lidar_pose, full_circle=True)
        if w is None:
            return [0.0 for _ in headings]
        r0, c0, ok, _, bearing = w
        hh, ww = ok.shape
        base = ok & (self.looked[r0:r0 + hh, c0:c0 + ww] < 1.0) & \
            self.grid.free()[r0:r0 + hh, c0:c0 + ww]
        rows, cols = np.nonzero(base)
        b = bearing[rows, cols]
        a2 = self.grid.resolution ** 2
        # the room prior's weight per cell (room_prior.py), as in the explorer's gain
        wgt = None if weight is None else weight[r0:r0 + hh, c0:c0 + ww][rows, cols]
        out = []
        for th in headings:
            rel = (b - th + math.pi) % (2 * math.pi) - math.pi
            inside = np.abs(rel) <= 0.5 * self.hfov
            n = np.count_nonzero(inside) if wgt is None else wgt[inside].sum()
            out.append(float(n) * a2)
        return out

    def _wedge(self, camera_pose: Pose, scan: Optional[Scan], lidar_pose: Optional[Pose],
               full_circle: bool = False):
        """(r0, c0, seen mask, distances, bearings) over the look range's window around the
        camera: within range, not behind the first LiDAR return, and inside the horizontal
        field of view unless full_circle."""
        self._follow()
        g = self.grid
        res = g.resolution
        R = self.look_range
        r0, c0 = g.world_to_cell(camera_pose.x - R, camera_pose.y - R)
        r1, c1 = g.world_to_cell(camera_pose.x + R, camera_pose.y + R)
        h, w = g.shape
        r0, c0 = max(0, r0), max(0, c0)
        r1, c1 = min(h - 1, r1), min(w - 1, c1)
        if r0 > r1 or c0 > c1:
            return None
        rows = np.arange(r0, r1 + 1)
        cols = np.arange(c0, c1 + 1)
        ys = g.origin[1] + (rows + 0.5) * res
        xs = g.origin[0] + (cols + 0.5) * res
        dx = xs[None, :] - camera_pose.x
        dy = ys[:, None] - camera_pose.y
        dist = np.hypot(dx, dy)
        bearing = np.arctan2(dy, dx)
        ok = (dist <= R) & (dist >= self.min_range)
        if not full_circle:
            rel = (bearing - camera_pose.theta + math.pi) % (2 * math.pi) - math.pi
            ok &= np.abs(rel) <= 0.5 * self.hfov
        if scan is not None and lidar_pose is not None:
            free = free_range_at(scan, lidar_pose, bearing, camera_pose)
            ok &= dist <= free + 0.5 * res
        return r0, c0, ok, dist, bearing


def free_range_at(scan: Scan, lidar_pose: Pose, bearing: np.ndarray,
                  viewer: Pose) -> np.ndarray:
    """Distance from `viewer` to the first LiDAR return along world bearings (inf where the
    beam had no return; the LiDAR and camera are a few cm apart, which is ignored)."""
    a = np.asarray(scan.angles, np.float64) + lidar_pose.theta
    r = np.where(scan.valid & (np.asarray(scan.quality) > 0),
                 np.asarray(scan.ranges, np.float64), np.inf)
    a = (a + math.pi) % (2 * math.pi) - math.pi
    order = np.argsort(a, kind="stable")
    a, r = a[order], r[order]
    if a.size == 0:
        return np.full(np.shape(bearing), np.inf)
    b = np.asarray(bearing)
    k = np.searchsorted(a, b)
    k0 = np.clip(k - 1, 0, a.size - 1)
    k1 = np.clip(k, 0, a.size - 1)
    # the two beams around the bearing: the nearer return wins (an occluder's edge)
    return np.minimum(r[k0], r[k1])


def box_sum(values: np.ndarray, radius: int) -> np.ndarray:
    """Sum of `values` (bool or float) in the (2 radius + 1)^2 window around every cell
    (cells outside the array count 0); an integral image, slices only."""
    m = np.asarray(values, np.float64)
    r = int(radius)
    h, w = m.shape
    ii = np.zeros((h + 2 * r + 1, w + 2 * r + 1), np.float64)
    ii[r + 1:r + 1 + h, r + 1:r + 1 + w] = m
    ii = ii.cumsum(0).cumsum(1)
    k = 2 * r + 1
    return ii[k:, k:] - ii[:-k, k:] - ii[k:, :-k] + ii[:-k, :-k]


def hfov_of(settings: Any) -> Tuple[float, float]:
    """(horizontal, vertical) field of view of the configured camera, radians."""
    cam = settings.robot.camera
    hw = settings.hardware.camera
    return (2.0 * math.atan(0.5 * hw.width / cam.fx), 2.0 * math.atan(0.5 * hw.height / cam.fy))
