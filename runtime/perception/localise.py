"""Target localisation by RGB-LiDAR fusion (GRIP-R): a detection box -> a world position.

Bearing: the box centre's ray through the camera intrinsics and extrinsics. Range: the
LiDAR beams whose hit points, seen from the camera, fall inside the box's horizontal
window. Their depths from the camera along the centre bearing are split into clusters at
jumps larger than perception.cluster_gap (the box edges let background beams through).
The range is the median of the nearest cluster that has at least perception.min_beams
returns, reaches the central part of the window (perception.window_fraction) or
straddles its centre (an occluder at one edge of the box does neither), and is
consistent with the box (the scan plane must cross the object's vertical extent at that
range). Nearest, not largest: the LiDAR plane cuts chairs, tables and plants through
their legs, and the wall behind shows in the gaps.

When no such return exists (an object on a table sits above the scan plane, or the scan
is missing) and perception.box_fallback is set, the range comes from the box height and
the label's typical height (object_sizes.py).

Uncertainty (one sigma, metres) combines the range error (perception.sigma_range_frac per
metre plus the cluster's spread, or the typical height's spread for the fallback) and the
lateral error of the bearing, which grows from sigma_bearing_deg on the optical axis by
sigma_bearing_edge_deg at the image edge. It grows with range and with an off-centre box.
"""
from __future__ import annotations

import logging
import math
from typing import Any, Optional, Tuple

import numpy as np

from runtime.perception.camera import CameraModel
from runtime.perception.object_sizes import typical_height
from runtime.types import Detection, ObjectObservation, Pose, Scan, wrap_angle

log = logging.getLogger(__name__)

# Slack of the vertical consistency check: the box is loose and the LiDAR plane not level.
_VERTICAL_SLACK = 0.05       # m
_VERTICAL_SLACK_PER_M = 0.03  # m per m of range
_EDGE_PX = 1.5                # a box this close to the image border is truncated there


class Localiser:
    """localise() with the camera model built once from the settings."""

    def __init__(self, settings: Any, image_size: Optional[Tuple[int, int]] = None) -> None:
        cam_cfg = settings.hardware.camera
        self.camera = CameraModel(settings.robot.camera, cam_cfg.width, cam_cfg.height,
                                  image_size)
        lidar = settings.hardware.lidar
        self.lidar_x, self.lidar_y = lidar.mount_x, lidar.mount_y
        self.lidar_z = lidar.mount_z
        self.lidar_yaw = math.radians(lidar.mount_yaw_deg)
        self.p = settings.perception

    def localise(self, detection: Detection, scan: Optional[Scan], robot_pose: Pose,
                 stamp: Optional[float] = None) -> Optional[ObjectObservation]:
        """The detection's world position with its uncertainty, or None when it cannot be
        placed (no LiDAR return and no fallback, beyond camera.max_range, above the horizon
        with no return)."""
        x1, y1, x2, y2 = _check_box(detection)
        cam = self.camera
        uc, vc = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        # The angular midpoint of the box edges, not the ray through the pixel midpoint:
        # an object's silhouette subtends equal angles either side of its centre, which
        # projects off-centre in pixels away from the optical axis.
        b_left, b_right = cam.bearing(x1, vc), cam.bearing(x2, vc)
        bearing = wrap_angle(b_right + 0.5 * wrap_angle(b_left - b_right))
        top_cut = y1 <= _EDGE_PX
        bottom_cut = y2 >= cam.height - _EDGE_PX
        slope_top, slope_bot = cam.slope(uc, y1), cam.slope(uc, y2)

        rng, spread, source = None, 0.0, "lidar"
        if scan is not None:
            found = self._lidar_range(scan, x1, x2, vc, bearing, slope_top, slope_bot,
                                      top_cut, bottom_cut)
            if found is not None:
                rng, spread = found
        if rng is None:
            if not self.p.box_fallback:
                log.debug("localise %s: no LiDAR return in the box window", detection.label)
                return None
            found = self._box_range(detection.label, slope_top, slope_bot, top_cut or bottom_cut)
            if found is None:
                return None
            rng, spread = found
            source = "box"
        if not math.isfinite(rng) or rng <= 0.0:
            return None
        if rng > cam.max_range:
            log.debug("localise %s: %.2f m is beyond camera.max_range %.2f m",
                      detection.label, rng, cam.max_range)
            return None

        # Position: along the centre bearing from the camera, at the fused range.
        px = cam.x + rng * math.cos(bearing)
        py = cam.y + rng * math.sin(bearing)
        pz = cam.z + rng * 0.5 * (slope_top + slope_bot)  # mid-height of the box at rng
        wx, wy = robot_pose.transform_point(px, py)

        sigma_r = self.p.sigma_range_frac * rng + spread
        bearing_sd = math.radians(self.p.sigma_bearing_deg
                                  + self.p.sigma_bearing_edge_deg * cam.off_centre(uc))
        sigma = max(self.p.sigma_min, math.hypot(sigma_r, rng * bearing_sd))
        return ObjectObservation(
            label=detection.label, score=float(detection.score),
            position=(float(wx), float(wy), float(pz)), sigma=float(sigma),
            stamp=float(stamp if stamp is not None else (scan.stamp if scan else 0.0)),
            box=(float(x1), float(y1), float(x2), float(y2)), range_source=source)

    # --- range from the LiDAR ---------------------------------------------------------

    def _lidar_range(self, scan: Scan, x1: float, x2: float, vc: float, bearing: float,
                     slope_top: float, slope_bot: float, top_cut: bool,
                     bottom_cut: bool) -> Optional[Tuple[float, float]]:
        cam = self.camera
        valid = scan.valid
        if not np.any(valid):
            return None
        ang = np.asarray(scan.angles, dtype=np.float64)[valid] + self.lidar_yaw
        r = np.asarray(scan.ranges, dtype=np.float64)[valid]
        # hit points in the robot frame, then seen from the camera
        dx = self.lidar_x + r * np.cos(ang) - cam.x
        dy = self.lidar_y + r * np.sin(ang) - cam.y
        dist = np.hypot(dx, dy)
        rel = np.arctan2(dy, dx) - bearing
        rel = (rel + math.pi) % (2.0 * math.pi) - math.pi
        uc = 0.5 * (x1 + x2)
        half = 0.5 * (x2 - x1)
        frac = self.p.window_fraction

        def rel_bearing(u: float) -> float:
            return wrap_angle(cam.bearing(u, vc) - bearing)

        # image left is the larger (CCW) angle
        inside = (rel >= rel_bearing(x2)) & (rel <= rel_bearing(x1)) & (dist > 1e-6)
        if np.count_nonzero(inside) < self.p.min_beams:
            return None
        # depth along the centre bearing: a flat face across the ray reads one range
        depth = dist[inside] * np.cos(rel[inside])
        side = rel[inside]
        central = (side >= rel_bearing(uc + frac * half)) & \
            (side <= rel_bearing(uc - frac * half))
        order = np.argsort(depth)
        depth, side, central = depth[order], side[order], central[order]
        breaks = np.flatnonzero(np.diff(depth) > self.p.cluster_gap) + 1
        for idx in np.split(np.arange(depth.size), breaks):
            if idx.size < self.p.min_beams:
                continue
            # The object's returns reach the central window or straddle the centre (a
            # chair's legs); an occluder at one edge of the box does neither.
            if not (np.any(central[idx]) or (np.any(side[idx] > 0) and np.any(side[idx] < 0))):
                continue
            cluster = depth[idx]
            rng = float(np.median(cluster))
            if self._crosses_scan_plane(rng, slope_top, slope_bot, top_cut, bottom_cut):
                mad = float(np.median(np.abs(cluster - rng))) * 1.4826
                return rng, mad
        return None

    def _crosses_scan_plane(self, rng: float, slope_top: float, slope_bot: float,
                            top_cut: bool, bottom_cut: bool) -> bool:
        """Whether the object's vertical extent at this range includes the LiDAR plane."""
        slack = _VERTICAL_SLACK + _VERTICAL_SLACK_PER_M * rng
        z_top = self.camera.z + rng * slope_top
        z_bot = self.camera.z + rng * slope_bot
        if not bottom_cut and self.lidar_z < z_bot - slack:
            return False
        if not top_cut and self.lidar_z > z_top + slack:
            return False
        return True

    # --- range from the box size --------------------------------------------------------

    def _box_range(self, label: str, slope_top: float, slope_bot: float,
                   truncated: bool) -> Optional[Tuple[float, float]]:
        height, rel_sd = typical_height(label)
        span = slope_top - slope_bot
        if span <= 1e-6:
            return None
        rng = height / span
        # A box cut by the image border is shorter than the object: the range is an upper
        # bound, so the uncertainty doubles.
        sd = rel_sd * rng * (2.0 if truncated else 1.0)
        return rng, sd


def localise(detection: Detection, scan: Optional[Scan], robot_pose: Pose, settings: Any,
             stamp: Optional[float] = None,
             image_size: Optional[Tuple[int, int]] = None) -> Optional[ObjectObservation]:
    """A detection in the world frame (see the module doc), or None when it cannot be placed.

    scan is in the LiDAR frame (hardware.lidar mount), robot_pose the robot in the world at
    the frame's time, image_size (w, h) the frame's size when it differs from
    hardware.camera's. Raises ValueError for a malformed box.
    """
    return Localiser(settings, image_size).localise(detection, scan, robot_pose, stamp)


def _check_box(detection: Detection) -> Tuple[float, float, float, float]:
    try:
        x1, y1, x2, y2 = (float(v) for v in detection.box)
    except (TypeError, ValueError):
        raise ValueError("localise: detection box must be (x1, y1, x2, y2) numbers, got %r"
                         % (getattr(detection, "box", None),)) from None
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)) or x2 <= x1 or y2 <= y1:
        raise ValueError("localise: detection box must be finite with x2 > x1 and y2 > y1, "
                         "got %r" % ((x1, y1, x2, y2),))
    return x1, y1, x2, y2
