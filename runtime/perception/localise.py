"""Target localisation by RGB-LiDAR fusion (GRIP-R): a detection box -> the object's centre.

Bearing: the angular midpoint of the box's left and right edge rays. Range, from the
geometry at hand, best first:

1. LiDAR. The returns whose hit points, seen from the camera, fall inside the box's
   bearing span are taken in bearing order and segmented at depth discontinuities (a jump
   larger than perception.cluster_gap, or 5 % of the range). A segment is the object's
   only if the box's vertical extent at that range contains the scan plane and it is
   consistent with what the camera alone says: not far nearer than the box's bottom edge
   on the floor (an occluder in front: a door jamb, a counter end), not much wider than
   the object can be at that range (object_sizes.py), not far off the range its typical
   height gives. Of the consistent segments the one closest to the camera-only estimates
   wins (the nearest when there are none). The object's near face is the segment's lower
   quartile depth; the centre lies the prior's half depth behind it along the ray (the
   face's width tells which side is seen when the footprint is long).
2. A segment under the object that the box's bottom clears (its support: a counter, a
   table, a nightstand) gives the support's edge height z_s = cam_z + r_s slope_bottom,
   since from a camera below the support top the visible part starts at that edge; the
   object's top then stands at z_s + H and the top edge ray ranges it.
3. The box's bottom edge on the floor, when the bottom is below the horizon and not cut
   by the image border: range = cam_z / -slope_bottom to the near bottom edge, plus the
   half depth.
4. The box height and the typical height (d = H / (slope_top - slope_bottom)); when the
   bottom may be hidden (above the horizon: on furniture, behind its edge) this is an
   upper bound and the box width with the typical width bounds it from the other side.

Uncertainty (one sigma, metres) adds the terms of what the estimate relied on: LiDAR noise
(perception.sigma_range_frac per metre) and the segment's spread, the box edges' noise
(perception.sigma_box_edge_frac of the box size, through the range's sensitivity to that
edge), the size prior's spread, the half depth's spread, and the bearing's lateral error
(sigma_bearing_deg, growing by sigma_bearing_edge_deg at the image edge).
"""
from __future__ import annotations

import logging
import math
from typing import Any, List, Optional, Tuple

import numpy as np

from runtime.perception.camera import CameraModel
from runtime.perception.object_sizes import SIZES, Prior, prior
from runtime.types import Detection, ObjectObservation, Pose, Scan, wrap_angle

log = logging.getLogger(__name__)

# Slack of the vertical consistency check: the box is loose and the LiDAR plane not level.
_VERTICAL_SLACK = 0.05       # m
_VERTICAL_SLACK_PER_M = 0.03  # m per m of range
_EDGE_PX = 1.5                # a box this close to the image border is truncated there


class _Estimate:
    """One range hypothesis: the centre's range, its sigma and where it came from."""

    __slots__ = ("rng", "sd", "source")

    def __init__(self, rng: float, sd: float, source: str) -> None:
        self.rng, self.sd, self.source = rng, sd, source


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
        """The detection's world position (the object's centre) with its uncertainty, or
        None when it cannot be placed (no usable range, or beyond camera.max_range)."""
        x1, y1, x2, y2 = _check_box(detection)
        cam = self.camera
        uc, vc = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        # The angular midpoint of the box edges, not the ray through the pixel midpoint:
        # an object's silhouette subtends equal angles either side of its centre, which
        # projects off-centre in pixels away from the optical axis.
        b_left, b_right = cam.bearing(x1, vc), cam.bearing(x2, vc)
        bearing = wrap_angle(b_right + 0.5 * wrap_angle(b_left - b_right))
        box = _Box(cam, x1, y1, x2, y2, bearing, self.p.sigma_box_edge_frac)
        pr = prior(detection.label)
        cam_only = self._camera_estimates(box, pr)
        est = None
        if scan is not None:
            est = self._lidar_estimate(scan, box, bearing, pr, cam_only)
        if est is None:
            if not self.p.box_fallback or not cam_only:
                log.debug("localise %s: no LiDAR return fits and no box range",
                          detection.label)
                return None
            est = min(cam_only, key=lambda e: e.sd)
        rng = est.rng
        if not math.isfinite(rng) or rng <= 0.0:
            return None
        if rng > cam.max_range + pr.half_depth:
            log.debug("localise %s: %.2f m is beyond camera.max_range %.2f m",
                      detection.label, rng, cam.max_range)
            return None

        px = cam.x + rng * math.cos(bearing)
        py = cam.y + rng * math.sin(bearing)
        pz = cam.z + rng * 0.5 * (box.slope_top + box.slope_bot)  # mid-height at rng
        wx, wy = robot_pose.transform_point(px, py)
        sigma_r = self.p.sigma_range_frac * rng + est.sd
        bearing_sd = math.radians(self.p.sigma_bearing_deg
                                  + self.p.sigma_bearing_edge_deg * cam.off_centre(uc))
        sigma = max(self.p.sigma_min, math.hypot(sigma_r, rng * bearing_sd))
        return ObjectObservation(
            label=detection.label, score=float(detection.score),
            position=(float(wx), float(wy), float(pz)), sigma=float(sigma),
            stamp=float(stamp if stamp is not None else (scan.stamp if scan else 0.0)),
            box=(float(x1), float(y1), float(x2), float(y2)), range_source=est.source)

    # --- ranges from the camera alone -------------------------------------------------

    def _camera_estimates(self, box: "_Box", pr: Prior) -> List[_Estimate]:
        """Centre ranges from the box: its bottom on the floor, its height, its width."""
        cam = self.camera
        out: List[_Estimate] = []
        # 3. the bottom edge on the floor (floor objects only: every support is above the
        # camera, so a bottom below the horizon stands on the floor)
        if not box.bottom_cut and box.slope_bot < -1e-4 and pr.mount != "wall":
            near = cam.z / -box.slope_bot
            # d(range)/d(slope) = range^2 / cam_z
            sd = near * near / max(cam.z, 1e-3) * box.dslope_bot
            out.append(_Estimate(near + pr.half_depth, math.hypot(sd, pr.half_depth_sd),
                                 "floor"))
        # 4. the height prior (an upper bound when the bottom may be hidden)
        span = box.slope_top - box.slope_bot
        if span > 1e-6 and not box.top_cut:
            near = pr.height / span
            sd = near * math.hypot(pr.height_rel_sd, box.dspan / span)
            hidden = box.slope_bot > 0.0 or box.bottom_cut
            if hidden:
                near_w = self._width_range(box, pr)
                if near_w is not None and near_w[0] < near:
                    near, sd = near_w
                else:
                    sd *= 1.5
            out.append(_Estimate(near + pr.half_depth, math.hypot(sd, pr.half_depth_sd),
                                 "box"))
        return out

    def _width_range(self, box: "_Box", pr: Prior) -> Optional[Tuple[float, float]]:
        """Near-face range from the box width and the typical width (None when cut)."""
        if box.left_cut or box.right_cut or not pr.known:
            return None
        ang = box.angular_width
        if ang <= 1e-6:
            return None
        near = pr.width / ang
        return near, near * pr.width_rel_sd

    # --- range from the LiDAR -----------------------------------------------------------

    def _lidar_estimate(self, scan: Scan, box: "_Box", bearing: float, pr: Prior,
                        cam_only: List[_Estimate]) -> Optional[_Estimate]:
        cam = self.camera
        valid = scan.valid
        if not np.any(valid):
            return None
        ang = np.asarray(scan.angles, dtype=np.float64)[valid] + self.lidar_yaw
        r = np.asarray(scan.ranges, dtype=np.float64)[valid]
        dx = self.lidar_x + r * np.cos(ang) - cam.x
        dy = self.lidar_y + r * np.sin(ang) - cam.y
        dist = np.hypot(dx, dy)
        rel = np.arctan2(dy, dx) - bearing
        rel = (rel + math.pi) % (2.0 * math.pi) - math.pi
        lo, hi = box.rel_right, box.rel_left
        inside = (rel >= lo) & (rel <= hi) & (dist > 1e-6)
        if np.count_nonzero(inside) < self.p.min_beams:
            return None
        order = np.argsort(rel[inside])
        side = rel[inside][order]
        depth = (dist[inside] * np.cos(rel[inside]))[order]
        gap = np.maximum(self.p.cluster_gap, 0.05 * np.minimum(depth[1:], depth[:-1]))
        breaks = np.flatnonzero(np.abs(np.diff(depth)) > gap) + 1
        floor = next((e for e in cam_only if e.source == "floor"), None)
        height = next((e for e in cam_only if e.source == "box"), None)
        best: Optional[Tuple[float, _Estimate]] = None
        support: Optional[float] = None
        for idx in np.split(np.arange(depth.size), breaks):
            if idx.size < self.p.min_beams:
                continue
            seg = depth[idx]
            face = float(np.percentile(seg, 25))
            where = self._vertical(face, box)
            if where == "under":
                support = face if support is None else min(support, face)
                continue
            if where != "cut":
                continue
            width = (float(side[idx[-1]] - side[idx[0]]) + box.beam_step) * face
            if width > 1.25 * pr.width_max + 0.1:
                continue   # wider than the object can be: a wall, a big piece of furniture
            centre, half_sd = self._centre_from_face(face, width, box, side[idx], pr)
            cost = 0.0
            refs = [e for e in (floor, height) if e is not None]
            for e in refs:
                z = (centre - e.rng) / math.hypot(e.sd, 0.05 + 0.03 * face)
                if e.source == "box" and (box.slope_bot > 0 or box.bottom_cut) and z < 0:
                    z = 0.0   # the height range is only an upper bound there
                cost += z * z
            if floor is not None and centre < floor.rng - 3.0 * floor.sd - 0.1:
                continue   # far nearer than the bottom edge on the floor: an occluder
            if refs and cost > 9.0 * len(refs):
                continue
            mad = float(np.median(np.abs(seg - np.median(seg)))) * 1.4826
            e = _Estimate(centre, math.hypot(mad, half_sd), "lidar")
            key = cost if refs else face
            if best is None or key < best[0]:
                best = (key, e)
        if best is not None:
            return best[1]
        if support is not None:
            return self._support_estimate(support, box, pr)
        return None

    def _vertical(self, rng: float, box: "_Box") -> str:
        """Where the scan plane meets the object's vertical extent at this range:
        "cut" (the object's own returns), "under" (the box's bottom clears the plane: the
        object stands on what was hit) or "over" (the box lies below the plane)."""
        slack = _VERTICAL_SLACK + _VERTICAL_SLACK_PER_M * rng
        z_top = self.camera.z + rng * box.slope_top
        z_bot = self.camera.z + rng * box.slope_bot
        if not box.bottom_cut and self.lidar_z < z_bot - slack:
            return "under"
        if not box.top_cut and self.lidar_z > z_top + slack:
            return "over"
        return "cut"

    def _centre_from_face(self, face: float, width: float, box: "_Box", side: np.ndarray,
                          pr: Prior) -> Tuple[float, float]:
        """Range of the centre behind a near face of this width, and its sigma."""
        s = SIZES.get(pr.label)
        if s is not None and s.shape == "box":
            w = 0.5 * (s.lo[0] + s.hi[0])
            d = 0.5 * (s.lo[1] + s.hi[1])
            big, small = max(w, d), min(w, d)
            # the face is cut by the box edges only when the segment reaches them
            whole = side[0] > box.rel_right + box.beam_step and \
                side[-1] < box.rel_left - box.beam_step
            if big - small > 0.2 and whole:
                if width > 0.5 * (big + small):
                    return face + 0.5 * small, 0.1 * small + 0.05
                return face + 0.5 * big, 0.15 * big + 0.05
        return face + pr.half_depth, pr.half_depth_sd

    def _support_estimate(self, support: float, box: "_Box", pr: Prior
                          ) -> Optional[_Estimate]:
        """Range of an object standing on what the LiDAR hit at `support` (2.)."""
        if box.top_cut or box.slope_top <= 1e-4 or box.slope_bot <= 0.0:
            return None
        cam = self.camera
        z_s = cam.z + support * box.slope_bot
        near = (z_s + pr.height - cam.z) / box.slope_top
        if not support - 0.1 <= near <= support + 1.2:
            return None
        sd_z = math.hypot(support * box.dslope_bot, pr.height * pr.height_rel_sd)
        sd = math.hypot(sd_z / box.slope_top, near * box.dslope_top / box.slope_top)
        return _Estimate(near + pr.half_depth, math.hypot(sd, pr.half_depth_sd), "support")


class _Box:
    """A detection box seen through the camera: edge slopes, cuts, noise in slope units."""

    def __init__(self, cam: CameraModel, x1: float, y1: float, x2: float, y2: float,
                 bearing: float, edge_frac: float) -> None:
        uc, vc = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        self.top_cut = y1 <= _EDGE_PX
        self.bottom_cut = y2 >= cam.height - _EDGE_PX
        self.left_cut = x1 <= _EDGE_PX
        self.right_cut = x2 >= cam.width - _EDGE_PX
        self.slope_top, self.slope_bot = cam.slope(uc, y1), cam.slope(uc, y2)
        edge_px = edge_frac * (y2 - y1) + 1.0
        self.dslope_top = self.dslope_bot = edge_px / cam.fy
        self.dspan = math.sqrt(2.0) * self.dslope_top
        self.angular_width = abs(wrap_angle(cam.bearing(x1, vc) - cam.bearing(x2, vc)))
        self.beam_step = math.radians(1.0)   # an RPLIDAR A1's beam spacing
        # the box's left (CCW, larger) and right edges relative to the centre bearing
        self.rel_left = wrap_angle(cam.bearing(x1, vc) - bearing)
        self.rel_right = wrap_angle(cam.bearing(x2, vc) - bearing)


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
