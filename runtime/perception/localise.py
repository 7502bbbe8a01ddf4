"""Target localisation by RGB-LiDAR fusion (GRIP-R): a detection box -> the object's centre.

Bearing: the angular midpoint of the box's left and right edge rays. Range, from the
geometry at hand, best first:

1. LiDAR. The returns whose hit points, seen from the camera, fall inside the box's
   bearing span are grouped by depth (jumps larger than perception.cluster_gap, or 5 % of
   the range, separate surfaces; a chair's legs at one depth are one group). A group is
   the object's only if the box's vertical extent at that range contains the scan plane,
   it is not wider than the object can be (object_sizes.py), and it is not beyond the
   camera-only ranges below: occlusion only shrinks a box, so those are upper bounds of
   the near face (the wall seen past an object is rejected; when the two disagree beyond
   their noise, one is off, and only the looser bounds it). The nearest group must also
   fit the box's size: nothing in front of it can hide the object there, so a box far
   narrower or shorter than the object at that range means the object is farther, seen
   past these returns (door jambs, a counter end). Of the groups that span at least half
   the box the nearest wins (an occluder in front spans part of it; for legged things
   any group, but not a wide run of adjacent returns, which no leg makes, nor a lone leg
   off the box's middle: legs stand at the corners; first, though, a legged object is
   placed from three or four of its own posts in a right-angled corner, legs.py); without
   one, the object's support (2.) before a partial group, and of those one the camera's
   range (3./4.) agrees with, else that range (a chair's leg before a dark oven). The
   near face is the group's lower quartile depth; the centre lies the prior's half depth
   behind it along the ray (the face's width tells which side is seen when the
   footprint is long). A long box (a couch, a bed) is placed from the L of its visible
   faces instead when they tell which side is which (footprint.py), with the rest of
   the face's surface: past something nearer in front, and past a box edge the image
   border cuts (the LiDAR sees beyond the camera).
2. A group under the object that the box's bottom clears (its support: a counter, a
   table, a nightstand; on a table the beams pass under, with nothing in the box's
   span, the nearest of the thin posts beside it, its legs, that agrees; and when a
   surface in the span puts the object at the surface itself, not behind an edge, it
   may be the wall behind a desk: its legs in front, if the box agrees better) gives the
   support's edge height z_s = cam_z + r_s slope_bottom, since from a camera below the
   support top the visible part starts at that edge; the object's top then stands at
   z_s + H and the top edge ray ranges it (not in front of the edge: a range a
   height-prior sigma short of it is placed at it), the nearest top point's: a flat
   thing (a tv) seen at an angle has its centre behind that by half of what its box's
   width leaves of its length (flat_half_depth). When the top leaves the image (close
   up), the object stands between the support's edge and where the tallest plausible
   one would meet the image's top ray, at most a furniture top's depth (0.8 m) behind
   the edge: the middle of the two (and not on a support so far that the box, cut
   short, would span more height than the object has).
   A support range more than twice the box's sigma off the box's own range (3./4.) is a
   conflict (the surface hit may be background or something low in front): no estimate;
   with the top cut off, so is one three width-range sigmas off the box width's range.
3. The box's bottom edge on the floor, when the bottom is below the horizon and not cut
   by the image border: range = cam_z / -slope_bottom to the near bottom edge, plus the
   half depth.
4. The box height and the typical height (d = H / (slope_top - slope_bottom)); when the
   bottom may be hidden (above the horizon: on furniture, behind its edge) this is an
   upper bound and the box width with the typical width bounds it from the other side.
   3. and 4. err independently: when both exist and agree they are fused by inverse
   variance, else the surer holds, less surely; but when the LiDAR shows nothing in the
   box's span in front of its near face (nothing at the scan plane hides part of it) the
   height range holds (from a 12 cm camera the floor line is the noisier cue).

Uncertainty (one sigma, metres) adds the terms of what the estimate relied on: LiDAR noise
(perception.sigma_range_frac per metre) and the segment's spread, the box edges' noise
(perception.sigma_box_edge_frac of the box size, through the range's sensitivity to that
edge), the size prior's spread, the half depth's spread, the bearing's lateral error
(sigma_bearing_deg, growing by sigma_bearing_edge_deg at the image edge), and for a sliver
(a box narrower than the object's longest side with one side cut or hidden) where along
the unseen part the centre may lie. An estimate less sure than perception.max_sigma is
not reported, and neither is one that would put the box's bottom under the floor (its
near face farther than where the bottom ray meets the floor: what was ranged lies behind
the object, or the box is something smaller than its label).
"""
from __future__ import annotations

import logging
import math
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from runtime.perception.camera import CameraModel
from runtime.perception.footprint import fit_box
from runtime.perception.legs import leg_fits, leg_points
from runtime.perception.object_sizes import SIZES, Prior, flat_half_depth, prior
from runtime.types import Detection, ObjectObservation, Pose, Scan, wrap_angle

log = logging.getLogger(__name__)

# Slack of the vertical consistency check: the box is loose and the LiDAR plane not level.
_VERTICAL_SLACK = 0.03       # m
_VERTICAL_SLACK_PER_M = 0.03  # m per m of range
_EDGE_PX = 1.5                # a box this close to the image border is truncated there
_SUPPORT_DEPTH_M = 0.8        # furniture tops are rarely deeper (a dining table's 0.8 m)
_TABLE_HALF_M = 0.6           # a table's legs stand this far either side of what is on it
_ON_SUPPORT_SD_M = 0.05       # where on its support an object stands, beyond the bounds
_LONG_M = 1.0                 # footprints this long are fitted from their faces (footprint.py)
_CONFLICT_SD = 2.0            # a support range this many box sigmas off the box's: conflict
_CONFLICT_WIDTH_SD = 3.0      # ... or this many width sigmas off the width's (top cut off)
_LEG_RUN_M = 0.15             # a run of adjacent returns wider than this is no leg
_IN_FRONT_M = 0.4             # a return this far before a box's near face may hide part of it
_BELOW_PX = 3.0               # a box whose top is this far below another's bottom: not its support
_FLOOR_MATCH_M = 0.3          # ... when its floor line is within this of the support's range
_PARTIAL_SD = 2.5             # a partial LiDAR group within this many camera sigmas: the object's
_OBLIQUE_SPAN = 1.5           # a box seen obliquely from below spans up to this much more
_FLOOR_BOUND_SD = 3.0         # box-edge sigmas the floor bound allows
_PAST_CUT = math.radians(15.0)  # a legged thing's posts are sought this far past a cut edge


class _Estimate:
    """One range hypothesis: the centre's range, its sigma and where it came from."""

    __slots__ = ("rng", "sd", "source", "shift")

    def __init__(self, rng: float, sd: float, source: str,
                 shift: Optional[float] = None) -> None:
        self.rng, self.sd, self.source = rng, sd, source
        self.shift = shift   # the centre's bearing relative to the box's, when it differs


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
                 stamp: Optional[float] = None,
                 others: Sequence[Detection] = ()) -> Optional[ObjectObservation]:
        """The detection's world position (the object's centre) with its uncertainty, or
        None when it cannot be placed (no usable range, or beyond camera.max_range).
        `others` are the frame's other detections: a floor-standing one boxed below this
        box, whose floor line meets the LiDAR surface under it, is what the LiDAR hit
        there, not this object's support (a cup above a backpack, on a desk behind it)."""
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
            below = self._floor_things_below(box, others, detection)
            est = self._lidar_estimate(scan, box, bearing, pr, cam_only, below)
        if est is None:
            if not self.p.box_fallback or not cam_only:
                log.debug("localise %s: no LiDAR return fits and no box range",
                          detection.label)
                return None
            est = _fuse_camera(cam_only, self._clear_in_front(scan, box, bearing, pr,
                                                              cam_only))
        elif cam_only and est.source == "support":
            # An object on furniture ranged from a support: the LiDAR's surface under the
            # box may be background (the real support a table on legs it does not hit)
            # or something low in front. When the box's own range disagrees by more than
            # twice its sigma the cues conflict, and no position is better than a wrong one.
            cam_est = _fuse_camera(cam_only)
            if abs(est.rng - cam_est.rng) > _CONFLICT_SD * cam_est.sd:
                log.debug("localise %s: support range %.2f m and box range %.2f +- %.2f m "
                          "conflict", detection.label, est.rng, cam_est.rng, cam_est.sd)
                return None
        elif est.source == "support":
            # the top cut off, the box's width is the only other cue (loose: detector
            # boxes pad small things), so only a gross disagreement counts
            w = self._width_range(box, pr)
            if w is not None and \
                    abs(est.rng - (w[0] + pr.half_depth)) > _CONFLICT_WIDTH_SD * w[1]:
                log.debug("localise %s: support range %.2f m and width range %.2f m "
                          "conflict", detection.label, est.rng, w[0] + pr.half_depth)
                return None
        rng = est.rng
        box_bearing = bearing
        if est.shift is not None:
            bearing = wrap_angle(bearing + est.shift)
        if not math.isfinite(rng) or rng <= 0.0:
            return None
        if rng > cam.max_range + pr.half_depth:
            log.debug("localise %s: %.2f m is beyond camera.max_range %.2f m",
                      detection.label, rng, cam.max_range)
            return None
        floor_max = self._floor_bound(box, pr)
        if rng > floor_max:
            # what was ranged lies behind the object (a wall past it): placed there, the
            # object would be partly under the floor
            log.debug("localise %s: %.2f m puts the box bottom below the floor (at most "
                      "%.2f m)", detection.label, rng, floor_max)
            return None

        px = cam.x + rng * math.cos(bearing)
        py = cam.y + rng * math.sin(bearing)
        pz = cam.z + rng * 0.5 * (box.slope_top + box.slope_bot)  # mid-height at rng
        wx, wy = robot_pose.transform_point(px, py)
        sigma_r = self.p.sigma_range_frac * rng + est.sd
        bearing_sd = math.radians(self.p.sigma_bearing_deg
                                  + self.p.sigma_bearing_edge_deg * cam.off_centre(uc))
        # A sliver of the object (a box narrower than its longest side, a side cut by the
        # image border or hidden by something nearer, e.g. a door jamb) placed at the
        # box's middle: its centre may lie up to half the missing length toward a hidden
        # side. (A centre fitted to the returns, est.shift, accounts for it already.)
        lateral = 0.0
        if pr.known and pr.length > 0.0 and scan is not None and est.shift is None:
            face = max(rng - pr.half_depth, 0.05)
            visible = box.angular_width * face
            if visible < pr.length and self._hidden_side(scan, box, box_bearing, face):
                lateral = (pr.length - visible) / (2.0 * math.sqrt(3.0))
        sigma = max(self.p.sigma_min,
                    math.sqrt(sigma_r ** 2 + (rng * bearing_sd) ** 2 + lateral ** 2))
        if sigma > self.p.max_sigma:
            log.debug("localise %s: sigma %.2f m exceeds perception.max_sigma %.2f m",
                      detection.label, sigma, self.p.max_sigma)
            return None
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
        # 3. the bottom edge on the floor (things that stand on the floor, per the size
        # table, and whose bottom is below the horizon: every support is above the camera)
        near = cam.floor_range(box.slope_bot)
        if not box.bottom_cut and math.isfinite(near) and pr.mount == "floor":
            # d(range)/d(slope) = range^2 / cam_z
            sd = near * near / max(cam.z, 1e-3) * box.dslope_bot
            out.append(_Estimate(near + pr.half_depth, math.hypot(sd, pr.half_depth_sd),
                                 "floor"))
        # 4. the height prior (an upper bound when the bottom may be hidden)
        span = box.span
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

    def _floor_bound(self, box: "_Box", pr: Prior) -> float:
        """The farthest the centre can be: every visible point of the object is above the
        floor, so the one on the box's bottom ray is no farther than where that ray meets
        the floor (a bottom cut by the image or hidden by something in front only lies
        higher than the object's own, which tightens it), and the centre is at most half
        the footprint's diagonal from it. Infinite for a bottom at or above the horizon;
        the box edge's noise is allowed for."""
        s = box.slope_bot + _FLOOR_BOUND_SD * box.dslope_bot
        return self.camera.floor_range(s) + 0.5 * pr.width_max

    def _clear_in_front(self, scan: Optional[Scan], box: "_Box", bearing: float, pr: Prior,
                        cam_only: List[_Estimate]) -> bool:
        """Whether the LiDAR shows nothing in the box's bearing span well in front of the
        height prior's near face: then nothing at the scan plane hides part of the box
        and its height range is exact up to its noise (not only a bound)."""
        h = [e for e in cam_only if e.source == "box"]
        if scan is None or not h or not np.any(scan.valid):
            return False
        rel, dist = self._returns(scan, bearing)
        inside = (rel >= box.rel_right) & (rel <= box.rel_left) & (dist > 1e-6)
        face = h[0].rng - pr.half_depth
        return not bool(np.any(inside & (dist < face - _IN_FRONT_M)))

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

    def _floor_things_below(self, box: "_Box", others: Sequence[Detection],
                            detection: Detection) -> List[float]:
        """Floor-line ranges of the other detections of floor-standing things whose box
        spans this box's middle column and whose top lies below this box's bottom: an
        object stands on its support's top, which the camera (below it) sees as the
        edge where the object's box starts, so a thing boxed wholly lower, with a gap
        between, does not carry it."""
        out: List[float] = []
        cam = self.camera
        uc = 0.5 * (box.x1 + box.x2)
        for o in others:
            if o is detection:
                continue
            try:
                ox1, oy1, ox2, oy2 = _check_box(o)
            except ValueError:
                continue
            if prior(o.label).mount != "floor" or not ox1 <= uc <= ox2 or \
                    oy1 < box.y2 + _BELOW_PX or oy2 >= cam.height - _EDGE_PX:
                continue
            near = cam.floor_range(cam.slope(0.5 * (ox1 + ox2), oy2))
            if math.isfinite(near):
                out.append(near)
        return out

    def _lidar_estimate(self, scan: Scan, box: "_Box", bearing: float, pr: Prior,
                        cam_only: List[_Estimate], below: Sequence[float] = ()
                        ) -> Optional[_Estimate]:
        if not np.any(scan.valid):
            return None
        rel, dist = self._returns(scan, bearing)
        inside = (rel >= box.rel_right) & (rel <= box.rel_left) & (dist > 1e-6)
        if np.count_nonzero(inside) < self.p.min_beams:
            # a box narrower than the beams' spacing (a bottle 3 m away) catches one
            # return or none: what it stands on reaches past it, so look a beam further
            wide = max(box.rel_left, 1.5 * box.beam_step)
            inside = (rel >= min(box.rel_right, -1.5 * box.beam_step)) & (rel <= wide) & \
                (dist > 1e-6)
            if np.count_nonzero(inside) < self.p.min_beams:
                return None
        order = np.argsort(rel[inside], kind="stable")
        side = rel[inside][order]
        depth = (dist[inside] * np.cos(rel[inside]))[order]
        # Occlusion only shrinks a box, so every camera-only range is an upper bound of the
        # near face (exact when nothing hides the object): returns beyond it are background.
        bounds = [e.rng - pr.half_depth + 2.5 * e.sd + 0.1 for e in cam_only]
        bound = min(bounds) if bounds else math.inf
        if len(cam_only) == 2 and abs(cam_only[0].rng - cam_only[1].rng) > \
                2.0 * math.hypot(cam_only[0].sd, cam_only[1].sd):
            # the two disagree beyond their noise: one is off (a loose box edge), so
            # only the looser bounds the face
            bound = max(bounds)
        if pr.shape == "legs":
            found = self._legs_estimate(rel, dist, box, pr, bound, cam_only)
            if found is not None:
                return found
        groups = self._depth_groups(depth, side, box.beam_step, pr.shape != "legs")
        nearest = float(depth.min())
        box_ang = box.rel_left - box.rel_right
        cut_sides = box.left_cut or box.right_cut
        cands = []
        supports: List[float] = []
        # a long piece of furniture on the floor (a couch, a bed) is seen end-on too
        narrowest = min(pr.width_lo, pr.width_min) \
            if pr.mount == "floor" and pr.length >= _LONG_M else pr.width_lo
        for idx in groups:
            if idx.size < self.p.min_beams:
                continue
            seg = depth[idx]
            face = float(np.percentile(seg, 25))
            where = self._vertical(face, box)
            if where == "under":
                # the support's edge under the object: its returns at the box's middle
                # (seen obliquely its corner, nearer, is not where the object stands)
                mid = np.abs(side[idx] - 0.5 * (box.rel_left + box.rel_right)) \
                    <= 0.25 * (box.rel_left - box.rel_right) + 0.5 * box.beam_step
                at = float(np.median(seg[mid])) if np.any(mid) else face
                # a detected floor thing below the box, at this range: what was hit
                if not any(abs(at - r) <= _FLOOR_MATCH_M + 0.1 * r for r in below):
                    supports.append(at)
                continue
            if where != "cut" or face > bound:
                continue
            ext = float(side[idx].max() - side[idx].min()) + box.beam_step
            if pr.shape == "legs" and _longest_run(np.sort(side[idx]), box.beam_step) \
                    * face > _LEG_RUN_M:
                continue   # a solid surface (a wall seen between the legs), not legs
            if ext * face > 1.25 * pr.width_max + 0.1:
                continue   # wider than the object can be: a wall, a big piece of furniture
            # Nothing in front of the nearest returns can hide the object there, so its
            # box would be at least as wide as its narrowest side: a narrower box means
            # the object is farther, seen past these returns (door jambs, a table end).
            if pr.known and face <= nearest + self.p.cluster_gap:
                if not cut_sides and box_ang < 0.6 * narrowest / face:
                    continue
                if not (box.top_cut or box.bottom_cut) and \
                        box.span * face < 0.6 * pr.height * (1.0 - 2.0 * pr.height_rel_sd):
                    continue
            cover = min(1.0, ext / max(box_ang, 1e-6))
            if pr.shape == "legs" and cover < 0.5 and not cut_sides:
                # A legged thing's legs stand at its corners: the nearest pair spans the
                # box, or seen corner-on the nearest leg stands at the box's middle. One
                # leg elsewhere in the box is another thing's (a table's, a chair's).
                mid = 0.5 * (box.rel_left + box.rel_right)
                if abs(float(np.mean(side[idx])) - mid) > box_ang / 6.0:
                    continue
            cands.append((cover, face, idx))
        # the object's returns span most of its (visible-part) box; an occluder in front
        # covers part of it; of the groups that span it, the nearest (a chair or a table
        # shows the LiDAR its legs only: the nearest group). Without such a group, what
        # the object stands on ranges it better than a partial occluder.
        main = [c for c in cands if c[0] >= 0.5 or pr.shape == "legs"]
        if not main and supports:
            # the object stands on the farthest of them that agrees (what is nearer is
            # furniture in front of its support, e.g. a coffee table before a tv stand)
            # and whose range the camera-only ranges (upper bounds) do not rule out
            for face in sorted(supports, reverse=True):
                found = self._support_estimate(face, box, pr)
                if found is None and pr.mount == "wall":
                    found = self._on_wall_estimate(face, box, pr)
                if found is not None and found.rng - pr.half_depth <= bound:
                    return self._wall_or_legs(found, face, rel, dist, box, pr, bound,
                                              cam_only)
        if not main:
            found = self._support_on_posts(rel, dist, box, pr, bound)
            if found is not None:
                return found
        if cands:
            floor = [e for e in cam_only if e.source == "floor"]
            if pr.shape == "legs" and floor and len(main) > 1:
                # legs in front (a table's, another chair's) show at their own depth: of
                # the groups, the nearest that the box's floor line agrees with
                e = floor[0]
                ok = [c for c in main if abs(c[1] + pr.half_depth - e.rng) <= 1.0 * e.sd]
                main = ok or main
            if main:
                cover, face, idx = min(main, key=lambda c: c[1])
            else:
                # Only parts of the box: the object's own returns, its face mostly hidden,
                # or what stands in front (a chair's legs before an oven). Of them, one the
                # camera's range agrees with; with none, the camera's range holds.
                if cam_only:
                    e = _fuse_camera(cam_only)
                    agree = [c for c in cands
                             if abs(c[1] + pr.half_depth - e.rng) <= _PARTIAL_SD * e.sd]
                    if not agree:
                        return None
                    cands = agree
                cover, face, idx = max(cands, key=lambda c: (c[0], -c[1]))
            seg = depth[idx]
            # something nearer just past a box edge (a door jamb) may hide part of the
            # face: its width then says nothing about which side is seen
            near_edge = (dist < face - self.p.cluster_gap) & (
                ((rel > box.rel_left) & (rel <= box.rel_left + 3.0 * box.beam_step)) |
                ((rel < box.rel_right) & (rel >= box.rel_right - 3.0 * box.beam_step)))
            size = SIZES.get(pr.label)
            if size is not None and size.shape == "box" and \
                    max(size.hi[0], size.hi[1]) >= _LONG_M:
                pts = np.column_stack((seg, seg * np.tan(side[idx])))
                dims = ((size.lo[0], size.hi[0]), (size.lo[1], size.hi[1]))
                fit = None
                # followed up to the footprint's diagonal the surface may run on into a
                # wall or the next piece of furniture: then up to its length only; last,
                # past the box's own edges too (something above the scan plane, a coffee
                # table's top, may hide the rest of it from the camera only)
                for reach, past in ((math.hypot(size.hi[0], size.hi[1]) + 0.1, False),
                                    (max(size.hi[0], size.hi[1]) + 0.05, False),
                                    (max(size.hi[0], size.hi[1]) + 0.05, True)):
                    face_pts, whole = self._whole_face(pts, rel, dist, box, reach, past)
                    fit = fit_box(face_pts, dims,
                                  (None if box.right_cut or past else box.rel_right,
                                   None if box.left_cut or past else box.rel_left), whole)
                    if fit is not None:
                        break
                if fit is not None:
                    mad = float(np.median(np.abs(seg - np.median(seg)))) * 1.4826
                    return _Estimate(math.hypot(fit.x, fit.y), math.hypot(mad, fit.sd),
                                     "lidar", math.atan2(fit.y, fit.x))
            centre, half_sd = self._centre_from_face(face, (cover * box_ang) * face, box,
                                                     np.sort(side[idx]), pr,
                                                     bool(np.any(near_edge)))
            mad = float(np.median(np.abs(seg - np.median(seg)))) * 1.4826
            return _Estimate(centre, math.hypot(mad, half_sd), "lidar")
        return None

    def _whole_face(self, pts: np.ndarray, rel: np.ndarray, dist: np.ndarray,
                    box: "_Box", reach: float, past: bool = False
                    ) -> Tuple[np.ndarray, bool]:
        """The face's returns with the rest of its surface: past something nearer in
        front (an occluder splits a face into pieces), and past a box edge cut by the
        image border (the LiDAR sees beyond the camera). The surface continues while each
        next return is within a few beams' spacing of the last, up to `reach` metres from
        the face's other end; a nearer return is skipped, a farther jump ends it, and so
        does an uncut box edge unless `past` (then the face goes on past it only
        unbroken). Also whether the face is whole: both its ends are such a
        jump, with nothing nearer between (then its length is the object's side's)."""
        ang = np.arctan2(pts[:, 1], pts[:, 0])
        order = np.argsort(rel, kind="stable")
        r_s, d_s = rel[order], dist[order]
        step = box.beam_step
        extra = []
        free = 0
        for sign, cut, edge in ((1.0, box.left_cut, box.rel_left),
                                (-1.0, box.right_cut, box.rel_right)):
            i_end = int(np.argmax(ang * sign))
            last = pts[i_end]
            other = pts[int(np.argmin(ang * sign))]
            pos = int(np.searchsorted(r_s, float(ang[i_end]) + 0.5 * step * sign))
            hidden = False
            for j in (range(pos, r_s.size) if sign > 0 else range(pos - 1, -1, -1)):
                a, d = float(r_s[j]), float(d_s[j])
                beyond = not cut and (a - edge) * sign > step
                if beyond and not past:
                    break                      # the object's own edge in the image
                p = np.array([d * math.cos(a), d * math.sin(a)])
                lr = float(np.hypot(*last))
                if d < lr - self.p.cluster_gap:
                    if beyond:
                        break                  # past its own edge, unbroken only
                    hidden = True
                    continue                   # something in front
                if float(np.hypot(*(p - last))) > max(0.15, 3.0 * step * d) * \
                        (1.0 + abs(a - math.atan2(last[1], last[0])) / step / 3.0) or \
                        float(np.hypot(*(p - other))) > reach:
                    free += int(not hidden and d > lr + self.p.cluster_gap)
                    break
                extra.append(p)
                last = p
                hidden = False
        out = np.vstack([pts] + [np.array(extra)]) if extra else pts
        return out, free == 2

    def _legs_estimate(self, rel: np.ndarray, dist: np.ndarray, box: "_Box", pr: Prior,
                       bound: float, cam_only: Sequence[_Estimate] = ()
                       ) -> Optional[_Estimate]:
        """A legged object placed from the posts among the returns in its box (legs.py):
        the best reading of three or four that passes the checks below, else of the
        pairs the one nearest the camera-only range; None when none shows one
        footprint's corners."""
        size = SIZES.get(pr.label)
        if size is None:
            return None
        step = box.beam_step
        win = (rel >= box.rel_right - 0.5 * step) & (rel <= box.rel_left + 0.5 * step)
        if np.count_nonzero(win) < 2:
            return None
        # what lies behind the posts is what shows them thin: all returns find them, and
        # those a few beams past the box's edges tell whether a post at an edge is one
        far = bound + math.hypot(size.hi[0], size.hi[1])
        # (past an edge the image border cuts the object may go on: its posts are there)
        right = box.rel_right - (_PAST_CUT if box.right_cut else 0.5 * step)
        left = box.rel_left + (_PAST_CUT if box.left_cut else 0.5 * step)
        near_win = (rel >= right - 3.0 * step) & (rel <= left + 3.0 * step)
        posts = [q for q in leg_points(rel[near_win], dist[near_win], step)
                 if math.hypot(*q) <= far and right <= math.atan2(q[1], q[0]) <= left]
        span = box.span
        cam = _fuse_camera(cam_only) if cam_only else None
        pairs = []
        for fit in leg_fits(posts, ((size.lo[0], size.hi[0]), (size.lo[1], size.hi[1])),
                            box.rel_right, box.rel_left, step, (rel, dist),
                            (box.right_cut, box.left_cut)):
            rng = math.hypot(fit.x, fit.y)
            near = rng - pr.half_depth
            if near > bound:
                continue   # farther than the box allows: another thing's legs
            # nothing at the scan plane in front of these posts hides the object there, so
            # a box far shorter than it would be at their range says they are another's
            if not (box.top_cut or box.bottom_cut) and \
                    span * near < 0.6 * pr.height * (1.0 - 2.0 * pr.height_rel_sd):
                continue
            if fit.legs >= 3 or not cam_only:
                return _Estimate(rng, fit.sd, "lidar", math.atan2(fit.y, fit.x))
            pairs.append((abs(rng - cam.rng) / math.hypot(cam.sd, fit.sd), fit, rng))
        if pairs:
            # pairs of posts read as a side are many among chairs round a table (any two
            # of their legs a side's length apart): of those, the camera's range picks
            _, fit, rng = min(pairs, key=lambda p: p[0])
            return _Estimate(rng, fit.sd, "lidar", math.atan2(fit.y, fit.x))
        return None

    def _returns(self, scan: Scan, bearing: float) -> Tuple[np.ndarray, np.ndarray]:
        """The valid returns seen from the camera: bearing relative to `bearing` (left
        positive, wrapped) and planar distance."""
        cam = self.camera
        valid = scan.valid
        ang = np.asarray(scan.angles, dtype=np.float64)[valid] + self.lidar_yaw
        r = np.asarray(scan.ranges, dtype=np.float64)[valid]
        dx = self.lidar_x + r * np.cos(ang) - cam.x
        dy = self.lidar_y + r * np.sin(ang) - cam.y
        rel = (np.arctan2(dy, dx) - bearing + math.pi) % (2.0 * math.pi) - math.pi
        return rel, np.hypot(dx, dy)

    def _hidden_side(self, scan: Scan, box: "_Box", bearing: float, face: float) -> bool:
        """Whether a box edge is cut by the image border or has a LiDAR return nearer
        than the face just past it (on one side or both: seen through a gap)."""
        rel, dist = self._returns(scan, bearing)
        near = dist < face - self.p.cluster_gap
        reach = 3.0 * box.beam_step
        left = box.left_cut or bool(np.any(
            near & (rel > box.rel_left) & (rel <= box.rel_left + reach)))
        right = box.right_cut or bool(np.any(
            near & (rel < box.rel_right) & (rel >= box.rel_right - reach)))
        return left or right

    def _depth_groups(self, depth: np.ndarray, side: np.ndarray, step: float,
                      contiguous: bool) -> List[np.ndarray]:
        """Indices of the returns grouped by depth: one surface, or several at one depth
        (a chair's legs). With `contiguous` a group is also split where its bearings
        leave a gap of more than three beams (two things that merely share a depth)."""
        order = np.argsort(depth, kind="stable")
        d = depth[order]
        gap = np.maximum(self.p.cluster_gap, 0.05 * d[:-1])
        breaks = np.flatnonzero(np.diff(d) > gap) + 1
        out = []
        for g in np.split(order, breaks):
            if not contiguous or g.size < 2:
                out.append(g)
                continue
            g = g[np.argsort(side[g], kind="stable")]
            cuts = np.flatnonzero(np.diff(side[g]) > 3.0 * step) + 1
            out.extend(np.split(g, cuts))
        return out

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
                          pr: Prior, hidden_side: bool = False) -> Tuple[float, float]:
        """Range of the centre behind a near face of this width, and its sigma."""
        s = SIZES.get(pr.label)
        if s is not None and s.shape == "box":
            w = 0.5 * (s.lo[0] + s.hi[0])
            d = 0.5 * (s.lo[1] + s.hi[1])
            big, small = max(w, d), min(w, d)
            # the face is cut by the box edges only when the segment reaches them
            whole = side[0] > box.rel_right + box.beam_step and \
                side[-1] < box.rel_left - box.beam_step
            if big - small > 0.2 and whole and not hidden_side:
                if width > 0.5 * (big + small):
                    return face + 0.5 * small, 0.1 * small + 0.05
                return face + 0.5 * big, 0.15 * big + 0.05
        return face + pr.half_depth, pr.half_depth_sd

    def _wall_or_legs(self, found: _Estimate, face: float, rel: np.ndarray,
                      dist: np.ndarray, box: "_Box", pr: Prior, bound: float,
                      cam_only: List[_Estimate]) -> _Estimate:
        """A support range `found` on the surface at `face` that puts the object's near
        face at the surface itself (within 0.1 m behind it) may be of a wall behind a
        desk the beams pass under, not of an edge the object stands behind: the desk's
        legs, thin posts up to a furniture top's depth in front of the surface, then
        range it, when the box's own range agrees with them better."""
        if box.top_cut or not cam_only or pr.mount == "wall" or \
                found.rng - pr.half_depth - face >= 0.1:
            return found   # (a clock is on its wall by definition)
        legs = self._support_on_posts(rel, dist, box, pr, bound,
                                      (face - _SUPPORT_DEPTH_M, face - 0.1))
        if legs is None:
            return found
        cam_est = _fuse_camera(cam_only)
        return legs if abs(legs.rng - cam_est.rng) < abs(found.rng - cam_est.rng) else found

    def _on_wall_estimate(self, surface: float, box: "_Box", pr: Prior
                          ) -> Optional[_Estimate]:
        """A wall-hung thing (a clock) on the surface the LiDAR hits under its box: it
        hangs there, whatever its size, when the box spans a height it can have at that
        range. (Standing on it, the height prior's top ray would have to meet it: a clock
        at the large end of its sizes, 0.08 m taller than the typical one, missed that by
        0.28 m of range, and the nearer furniture under the box was taken instead.)"""
        span = box.span
        if span <= 0.0 or box.top_cut or box.bottom_cut:
            return None
        tall = span * surface
        tol = surface * box.dspan
        # Seen obliquely from below, the near end of its top edge sits higher in the image
        # and the far end of its bottom edge lower: the box spans up to half as much again
        # (0.39-0.53 m for a 0.30 m clock 1.8 m up, from a camera pitched up 20 deg).
        if not pr.height * (1.0 - 2.0 * pr.height_rel_sd) - tol <= tall <= \
                _OBLIQUE_SPAN * pr.height * (1.0 + 2.0 * pr.height_rel_sd) + tol:
            return None
        # its back on the wall: the centre half its thickness in front of the surface
        return _Estimate(surface - 0.5 * pr.width_min, 0.5 * pr.width_min, "support")

    def _support_on_posts(self, rel: np.ndarray, dist: np.ndarray, box: "_Box", pr: Prior,
                          bound: float, between: Tuple[float, float] = (0.0, math.inf)
                          ) -> Optional[_Estimate]:
        """An object above the scan plane on a table the beams pass under (nothing it
        stands on in its box's span): the table's legs, thin posts (legs.py) within half
        a table's length of the box's middle ray that the box's bottom clears (and at a
        depth `between`), range its near edge (2.), the nearest that agrees first (the
        far legs are the back edge's)."""
        if box.slope_bot <= 0.0 or box.bottom_cut:
            return None
        mid = 0.5 * (box.rel_left + box.rel_right)
        ahead = np.abs(rel - mid) < 0.5 * math.pi
        depths = []
        for x, y in leg_points(rel[ahead], dist[ahead], box.beam_step):
            a, d = math.atan2(y, x), math.hypot(x, y)
            depth = d * math.cos(a - mid)
            if abs(d * math.sin(a - mid)) <= _TABLE_HALF_M and depth <= bound and \
                    between[0] <= depth < between[1] and self._vertical(depth, box) == "under":
                depths.append(depth)
        for depth in sorted(depths):
            found = self._support_estimate(depth, box, pr)
            if found is not None and found.rng - pr.half_depth <= bound:
                return found
        return None

    def _support_estimate(self, support: float, box: "_Box", pr: Prior
                          ) -> Optional[_Estimate]:
        """Range of an object standing on what the LiDAR hit at `support` (2.)."""
        if box.slope_top <= 1e-4 or box.slope_bot <= 0.0:
            return None
        cam = self.camera
        z_s = cam.z + support * box.slope_bot
        if box.top_cut:
            # Close up the top leaves the image: the object stands somewhere on the support
            # behind its front edge (where on it, a prior), and its top, above the image's
            # top ray, bounds how far: (z_s + H_max - cam_z) / slope_top.
            # The box spans less than the object (its top is cut): at the support's range
            # the box's span must fit under the tallest plausible one.
            h_max = pr.height * (1.0 + 2.0 * pr.height_rel_sd)
            span = box.span - box.dspan
            if span > 0.0 and support > h_max / span:
                return None
            # Nor does it stand farther behind the edge than a furniture top is deep.
            far = max(support, min((z_s + h_max - cam.z) / box.slope_top,
                                   support + _SUPPORT_DEPTH_M))
            near = 0.5 * (support + far)
            s = SIZES.get(pr.label)
            behind = 0.5 * min(s.lo[0], s.lo[1]) if s is not None and s.shape == "box" \
                else pr.half_depth
            # anywhere between the two, about evenly: sd = span / sqrt(12)
            return _Estimate(near + min(behind, pr.half_depth),
                             math.hypot(0.29 * (far - support) + _ON_SUPPORT_SD_M,
                                        support * box.dslope_bot), "support")
        near = (z_s + pr.height - cam.z) / box.slope_top
        sd_z = math.hypot(support * box.dslope_bot, pr.height * pr.height_rel_sd)
        sd = math.hypot(sd_z / box.slope_top, near * box.dslope_top / box.slope_top)
        if not support - 0.1 <= near <= support + 1.2:
            # What it stands on is in front of it: a height range up to one height-prior
            # sigma short of the support's edge is the prior's error (a 0.6 m tv, the
            # typical one 0.5 m), and the edge bounds it, when the box's own range agrees
            # (else the surface hit is background, and a nearer one may carry it).
            # Farther short, or beyond 1.2 m behind, it is not what the object stands on.
            short = support - near
            if not 0.0 < short <= 0.1 + pr.height * pr.height_rel_sd / box.slope_top:
                return None
            cam_only = self._camera_estimates(box, pr)
            if not cam_only:
                return None
            cam_est = _fuse_camera(cam_only)
            if abs(support + pr.half_depth - cam_est.rng) > _CONFLICT_SD * cam_est.sd:
                return None
            near = support
        # the top edge is the object's nearest top point: a flat thing seen at an angle
        # (a tv from the side, its box a sliver) has its centre well behind it
        half, half_sd = pr.half_depth, pr.half_depth_sd
        flat = None if box.left_cut or box.right_cut else \
            flat_half_depth(pr.label, near * box.angular_width)
        if flat is not None:
            half, half_sd = flat
        return _Estimate(near + half, math.hypot(sd, half_sd), "support")


def _fuse_camera(cam_only: List[_Estimate], clear: bool = False) -> _Estimate:
    """One range from the camera-only estimates (the floor line, the height prior). They
    err independently (bottom edge against box span and size), so when they agree their
    inverse-variance mean is better than either; when they do not, the surer one, with
    the disagreement in its sd (taking the nearer, as occlusion only moves both farther,
    was worse under harsh box noise: the floor line at range is the noisier). With
    `clear` (the LiDAR shows nothing in front to hide part of the box) a disagreement is
    the noise of the floor line, not occlusion: the height range holds as it is."""
    if len(cam_only) == 1:
        return cam_only[0]
    a, b = sorted(cam_only, key=lambda e: e.rng)[:2]
    gap = b.rng - a.rng
    if gap <= 2.0 * math.hypot(a.sd, b.sd):
        wa, wb = 1.0 / (a.sd * a.sd), 1.0 / (b.sd * b.sd)
        rng = (wa * a.rng + wb * b.rng) / (wa + wb)
        return _Estimate(rng, math.sqrt(1.0 / (wa + wb)),
                         a.source if wa >= wb else b.source)
    if clear:
        return next(e for e in cam_only if e.source == "box")
    best = min(a, b, key=lambda e: e.sd)
    return _Estimate(best.rng, math.hypot(best.sd, 0.5 * gap), best.source)


def _longest_run(sides: np.ndarray, step: float) -> float:
    """Angular width of the widest run of adjacent beams among sorted bearings."""
    if sides.size == 0:
        return 0.0
    breaks = np.flatnonzero(np.diff(sides) > 1.5 * step)
    starts = np.concatenate(([0], breaks + 1))
    ends = np.concatenate((breaks, [sides.size - 1]))
    return float(np.max(sides[ends] - sides[starts])) + step


class _Box:
    """A detection box seen through the camera: edge slopes, cuts, noise in slope units."""

    def __init__(self, cam: CameraModel, x1: float, y1: float, x2: float, y2: float,
                 bearing: float, edge_frac: float) -> None:
        uc, vc = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
        self.x1, self.y1, self.x2, self.y2 = x1, y1, x2, y2
        self.top_cut = y1 <= _EDGE_PX
        self.bottom_cut = y2 >= cam.height - _EDGE_PX
        self.left_cut = x1 <= _EDGE_PX
        self.right_cut = x2 >= cam.width - _EDGE_PX
        self.slope_top, self.slope_bot = cam.slope(uc, y1), cam.slope(uc, y2)
        self.span = self.slope_top - self.slope_bot   # vertical extent, in slope units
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
             image_size: Optional[Tuple[int, int]] = None,
             others: Sequence[Detection] = ()) -> Optional[ObjectObservation]:
    """A detection in the world frame (see the module doc), or None when it cannot be placed.

    scan is in the LiDAR frame (hardware.lidar mount), robot_pose the robot in the world at
    the frame's time, image_size (w, h) the frame's size when it differs from
    hardware.camera's, others the frame's other detections. Raises ValueError for a
    malformed box.
    """
    return Localiser(settings, image_size).localise(detection, scan, robot_pose, stamp,
                                                    others)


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
