"""Negative evidence: the places the camera has looked at, and which labels it saw there.

"Expected object not found" needs to know that the robot DID look: a place counts as looked
at by a view when it lies inside the camera's field of view, within its trusted range, and
(when the view carries LiDAR free ranges) not behind the first obstacle along its bearing.
Looks are counted on a coarse grid (default 0.25 m); a label's hits are counted on the cells
within `hit_radius` of where it was detected. negative(label, p) = looks(p) - hits(label, p):
the number of views of p in which the label was not seen near p.

An object "should have been seen" (ViewCone.expects, what lowers a scene-graph node's
confidence) is judged in 3-D: its extent at the estimated position (object_sizes.py)
must project into the image (60 % of its width inside the horizontal field of view, 70 %
of its height inside the vertical one, a box of at least min_box_px), lie within range,
and not be occluded: by anything the LiDAR or the occupancy grid shows in front of it
across its width (a chair's legs stand for its seat), or, for an object standing on
furniture above the camera, by that furniture's top edge once the camera is close (a low
camera looks up at a table top; the object may sit up to support_edge behind the edge).
Conservative on purpose: a missed "should have seen" only delays forgetting a moved
object, a wrong one drops a target the robot is driving to.
view_for_frame() builds the view of one frame from the settings and the robot pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from runtime.perception.object_sizes import prior

Cell = Tuple[int, int]


@dataclass(frozen=True)
class ViewCone:
    """What one camera frame covered, in the world frame.

    bearings (radians, relative to theta, ascending) and ranges (metres) optionally give the
    free range along each bearing, e.g. from the LiDAR scan, so places behind walls are not
    counted as looked at.
    """

    x: float
    y: float
    theta: float
    fov: float
    max_range: float
    min_range: float = 0.0
    bearings: Optional[np.ndarray] = None
    ranges: Optional[np.ndarray] = None
    occlusion_margin: float = 0.15
    # 3-D camera (None: a 2-D cone; expects() then falls back to contains())
    z: Optional[float] = None           # camera height above the floor, m
    pitch: float = 0.0                  # rad, positive looks down
    vfov: float = 0.0                   # vertical field of view, rad
    focal: float = 0.0                  # focal length, px (for the smallest box)
    min_box_px: float = 10.0
    edge_margin: float = math.radians(3.0)   # a centre this close to the edge may be cut
    support_edge: float = 0.6           # how far behind a support edge an object may sit, m
    lidar_z: float = 0.18               # scan plane height, m

    def __post_init__(self) -> None:
        if not 0.0 < self.fov <= 2.0 * math.pi:
            raise ValueError("ViewCone.fov: got %r, expected a value in (0, 2 pi] rad"
                             % (self.fov,))
        if not self.max_range > self.min_range >= 0.0:
            raise ValueError("ViewCone ranges: got min %r max %r, expected 0 <= min < max"
                             % (self.min_range, self.max_range))
        if (self.bearings is None) != (self.ranges is None):
            raise ValueError("ViewCone: bearings and ranges go together")
        if self.bearings is not None and len(self.bearings) != len(self.ranges):
            raise ValueError("ViewCone: %d bearings but %d ranges"
                             % (len(self.bearings), len(self.ranges)))
        if self.z is not None and not 0.0 < self.vfov < math.pi:
            raise ValueError("ViewCone.vfov: got %r, expected a value in (0, pi) rad for a "
                             "3-D view" % (self.vfov,))

    def contains(self, px: Any, py: Any) -> np.ndarray:
        px = np.asarray(px, dtype=np.float64)
        py = np.asarray(py, dtype=np.float64)
        dx, dy = px - self.x, py - self.y
        dist = np.hypot(dx, dy)
        rel = (np.arctan2(dy, dx) - self.theta + math.pi) % (2.0 * math.pi) - math.pi
        ok = (np.abs(rel) <= 0.5 * self.fov) & (dist <= self.max_range) & \
            (dist >= self.min_range)
        if self.bearings is not None and len(self.bearings):
            b = np.asarray(self.bearings, dtype=np.float64)
            r = np.asarray(self.ranges, dtype=np.float64)
            k = np.clip(np.searchsorted(b, rel), 1, len(b) - 1) if len(b) > 1 else \
                np.zeros(rel.shape, np.int64)
            if len(b) > 1:
                k = np.where(np.abs(b[k - 1] - rel) < np.abs(b[k] - rel), k - 1, k)
            free = np.where(np.isfinite(r[k]), r[k], self.max_range)
            ok &= dist <= free + self.occlusion_margin
        return ok

    def _free_in_span(self, lo: float, hi: float) -> float:
        """Nearest LiDAR/grid return between relative bearings lo and hi (inf: none)."""
        if self.bearings is None or not len(self.bearings):
            return math.inf
        b = np.asarray(self.bearings, dtype=np.float64)
        r = np.asarray(self.ranges, dtype=np.float64)
        i, j = int(np.searchsorted(b, lo)), int(np.searchsorted(b, hi, side="right"))
        if j <= i:   # narrower than the beam spacing: the nearest beam
            k = int(np.argmin(np.abs(b - 0.5 * (lo + hi))))
            i, j = k, k + 1
        seg = r[i:j]
        seg = seg[np.isfinite(seg)]
        return float(seg.min()) if seg.size else math.inf

    def expects(self, positions: Any, labels: Sequence[str]) -> np.ndarray:
        """Whether each object (world x, y, z of its centre; its label for the size)
        should have been detected in this view (see the module doc)."""
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        if self.z is None:
            return self.contains(pos[:, 0], pos[:, 1])
        dx, dy = pos[:, 0] - self.x, pos[:, 1] - self.y
        dist = np.hypot(dx, dy)
        rel = (np.arctan2(dy, dx) - self.theta + math.pi) % (2.0 * math.pi) - math.pi
        out = np.zeros(len(pos), dtype=bool)
        half_v, half_h = 0.5 * self.vfov, 0.5 * self.fov
        for i, label in enumerate(labels):
            d, b = float(dist[i]), float(rel[i])
            if not self.min_range <= d <= self.max_range or d < 1e-3:
                continue
            pr = prior(label)
            near = max(d - pr.half_depth, 1e-3)
            # horizontal: most of its width inside the image
            ha = math.atan2(0.5 * pr.width, near)
            left, right = b + ha, b - ha
            if abs(b) > half_h - self.edge_margin or \
                    min(left, half_h) - max(right, -half_h) < 0.6 * (left - right):
                continue
            h = pr.height
            z_bot, z_top = float(pos[i, 2]) - 0.5 * h, float(pos[i, 2]) + 0.5 * h
            # vertical field of view: elevation angles of the extent against the image's
            lo = math.atan2(z_bot - self.z, near) + self.pitch
            hi = math.atan2(z_top - self.z, near) + self.pitch
            if min(hi, half_v) - max(lo, -half_v) < 0.7 * (hi - lo):
                continue
            if self.focal > 0 and min(h, pr.width) * self.focal / near < self.min_box_px:
                continue
            above = z_bot > self.z + 0.05    # on furniture, above the camera
            edge = max(near - self.support_edge, 0.0)
            # anything the LiDAR or the grid shows in front, across its width, may hide
            # it (a chair's legs stand for its seat and back) unless it may be the
            # object's own support (just in front of an object above the scan plane),
            # whose top edge is then tested below
            free = self._free_in_span(right, left)
            if free < d - pr.half_depth - self.occlusion_margin:
                if not (z_bot > self.lidar_z + 0.05 and free >= near - 1.0):
                    continue
                edge = min(edge, free)
                above = True
            # the support's near top edge hides what stands on it once the camera is close
            if above and self.z + (z_top - self.z) * edge / near < z_bot:
                continue
            out[i] = True
        return out


class NegativeEvidence:
    """Look and hit counts on a dense grid that grows to cover every view (vectorised)."""

    GROW_MARGIN = 16   # cells added around a view that leaves the grid, to grow rarely

    def __init__(self, cell: float = 0.25, hit_radius: float = 0.5) -> None:
        if cell <= 0 or hit_radius < 0:
            raise ValueError("NegativeEvidence: cell > 0 and hit_radius >= 0 expected")
        self.cell = float(cell)
        self.hit_radius = float(hit_radius)
        self._r0 = 0                      # absolute (row, col) of array element [0, 0]
        self._c0 = 0
        self.looks = np.zeros((0, 0), np.int32)
        self.hits: Dict[str, np.ndarray] = {}
        self.views = 0

    def _cell(self, x: float, y: float) -> Cell:
        return (int(math.floor(y / self.cell)), int(math.floor(x / self.cell)))

    def _ensure(self, r_lo: int, r_hi: int, c_lo: int, c_hi: int) -> None:
        """Grow the arrays to hold absolute rows r_lo..r_hi and columns c_lo..c_hi."""
        h, w = self.looks.shape
        if h and self._r0 <= r_lo and r_hi < self._r0 + h and self._c0 <= c_lo and \
                c_hi < self._c0 + w:
            return
        m = self.GROW_MARGIN
        if h:
            r_lo, c_lo = min(r_lo - m, self._r0), min(c_lo - m, self._c0)
            r_hi, c_hi = max(r_hi + m, self._r0 + h - 1), max(c_hi + m, self._c0 + w - 1)
        else:
            r_lo, c_lo, r_hi, c_hi = r_lo - m, c_lo - m, r_hi + m, c_hi + m

        def moved(a: np.ndarray) -> np.ndarray:
            b = np.zeros((r_hi - r_lo + 1, c_hi - c_lo + 1), np.int32)
            if a.size:
                b[self._r0 - r_lo:self._r0 - r_lo + h, self._c0 - c_lo:self._c0 - c_lo + w] = a
            return b
        self.looks = moved(self.looks)
        self.hits = {k: moved(v) for k, v in self.hits.items()}
        self._r0, self._c0 = r_lo, c_lo

    def _index(self, cl: Cell) -> Optional[Cell]:
        r, c = cl[0] - self._r0, cl[1] - self._c0
        h, w = self.looks.shape
        return (r, c) if 0 <= r < h and 0 <= c < w else None

    def record(self, view: ViewCone, seen: Iterable[Tuple[str, Tuple[float, float]]]) -> int:
        """Count one view and the labels detected in it (label, (x, y)); returns cells seen."""
        c, rng = self.cell, view.max_range
        c_lo, c_hi = math.floor((view.x - rng) / c), math.floor((view.x + rng) / c)
        r_lo, r_hi = math.floor((view.y - rng) / c), math.floor((view.y + rng) / c)
        self._ensure(r_lo, r_hi, c_lo, c_hi)
        cx = (np.arange(c_lo, c_hi + 1) + 0.5) * c
        cy = (np.arange(r_lo, r_hi + 1) + 0.5) * c
        xx, yy = np.meshgrid(cx, cy)
        mask = view.contains(xx, yy)
        sub = (slice(r_lo - self._r0, r_hi - self._r0 + 1),
               slice(c_lo - self._c0, c_hi - self._c0 + 1))
        self.looks[sub] += mask
        marked: Dict[str, np.ndarray] = {}
        reach = self.hit_radius + 0.5 * c
        for label, (x, y) in seen:
            near = (xx - x) ** 2 + (yy - y) ** 2 <= reach * reach
            prev = marked.get(label)
            marked[label] = near if prev is None else (prev | near)
        for label, m in marked.items():
            if label not in self.hits:
                self.hits[label] = np.zeros_like(self.looks)
            self.hits[label][sub] += m & mask
        self.views += 1
        return int(mask.sum())

    def looked(self, x: float, y: float) -> int:
        ix = self._index(self._cell(x, y))
        return int(self.looks[ix]) if ix is not None else 0

    def negative(self, label: str, x: float, y: float) -> int:
        """Views of (x, y) in which `label` was not detected near it."""
        ix = self._index(self._cell(x, y))
        if ix is None:
            return 0
        hits = self.hits.get(label)
        return max(0, int(self.looks[ix]) - (int(hits[ix]) if hits is not None else 0))

    def looked_area(self) -> float:
        return int(np.count_nonzero(self.looks)) * self.cell * self.cell

    def _entries(self, a: np.ndarray) -> List[List[int]]:
        rows, cols = np.nonzero(a)
        return [[int(r) + self._r0, int(q) + self._c0, int(a[r, q])] for r, q in zip(rows, cols)]

    def to_dict(self) -> Dict[str, Any]:
        """Sparse: [absolute row, absolute col, count] per non-zero cell."""
        return {"cell": self.cell, "hit_radius": self.hit_radius, "views": self.views,
                "looks": self._entries(self.looks),
                "hits": {l: self._entries(h) for l, h in sorted(self.hits.items())}}

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "NegativeEvidence":
        e = cls(float(d["cell"]), float(d["hit_radius"]))
        e.views = int(d["views"])
        entries = [(int(r), int(c), int(n)) for r, c, n in d["looks"]]
        hits = {str(l): [(int(r), int(c), int(n)) for r, c, n in h]
                for l, h in d["hits"].items()}
        allc = entries + [t for h in hits.values() for t in h]
        if allc:
            e._ensure(min(t[0] for t in allc), max(t[0] for t in allc),
                      min(t[1] for t in allc), max(t[1] for t in allc))
        for r, c, n in entries:
            e.looks[r - e._r0, c - e._c0] = n
        for l, h in hits.items():
            a = np.zeros_like(e.looks)
            for r, c, n in h:
                a[r - e._r0, c - e._c0] = n
            e.hits[l] = a
        return e


def view_for_frame(settings: Any, pose: Any, scan: Any = None, grid: Any = None) -> ViewCone:
    """The 3-D view of one camera frame, for SceneGraph.update / SymbolicLayer.observe.

    settings: runtime.config.Settings (robot.camera intrinsics, mount and max_range,
    hardware.camera size, hardware.lidar mount); pose: the robot's world Pose when the
    frame was taken (the camera mount is applied here); scan: that moment's LiDAR Scan
    (LiDAR frame), whose returns set the free range per bearing; grid: an occupancy grid
    with resolution, origin and occupied() (runtime.mapping.grid.SemanticGrid), whose
    occupied cells along each bearing also end the free range. Without scan and grid the
    view has no occlusion information (only the field of view and range limit it).
    """
    cam = settings.robot.camera
    width, height = settings.hardware.camera.width, settings.hardware.camera.height
    fov = 2.0 * math.atan(0.5 * width / cam.fx)
    vfov = 2.0 * math.atan(0.5 * height / cam.fy)
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    cx = pose.x + cam.x * c - cam.y * s
    cy = pose.y + cam.x * s + cam.y * c
    theta = pose.theta + math.radians(cam.yaw_deg)
    bearings = ranges = None
    if scan is not None:
        lid = settings.hardware.lidar
        a = np.asarray(scan.angles, np.float64) + math.radians(lid.mount_yaw_deg)
        r = np.asarray(scan.ranges, np.float64)
        ok = np.asarray(scan.quality) > 0
        # LiDAR hits relative to the camera
        lx = lid.mount_x + r * np.cos(a) - cam.x
        ly = lid.mount_y + r * np.sin(a) - cam.y
        rel = (np.arctan2(ly, lx) - math.radians(cam.yaw_deg) + math.pi) % (2 * math.pi) \
            - math.pi
        order = np.argsort(rel, kind="stable")
        bearings = rel[order]
        ranges = np.where(ok, np.hypot(lx, ly), np.inf)[order]
    if grid is not None:
        gb = np.linspace(-0.5 * fov, 0.5 * fov, 64) if bearings is None else bearings
        gr = _grid_free_range(grid, cx, cy, theta, gb, cam.max_range)
        if bearings is None:
            bearings, ranges = gb, gr
        else:
            ranges = np.minimum(ranges, gr)
    return ViewCone(cx, cy, theta, fov, cam.max_range, bearings=bearings, ranges=ranges,
                    z=cam.z, pitch=math.radians(cam.pitch_deg), vfov=vfov, focal=cam.fy,
                    lidar_z=settings.hardware.lidar.mount_z)


def _grid_free_range(grid: Any, x: float, y: float, theta: float, rel: np.ndarray,
                     max_range: float) -> np.ndarray:
    """Distance to the first occupied cell along each bearing (inf when none)."""
    res = float(grid.resolution)
    occ = np.asarray(grid.occupied())
    ox, oy = grid.origin
    steps = np.arange(0.5 * res, max_range + res, 0.5 * res)
    a = theta + np.asarray(rel, np.float64)
    px = x + np.cos(a)[:, None] * steps[None, :]
    py = y + np.sin(a)[:, None] * steps[None, :]
    col = np.floor((px - ox) / res).astype(np.int64)
    row = np.floor((py - oy) / res).astype(np.int64)
    inb = (row >= 0) & (row < occ.shape[0]) & (col >= 0) & (col < occ.shape[1])
    hit = np.zeros(px.shape, dtype=bool)
    hit[inb] = occ[row[inb], col[inb]]
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    return np.where(first >= 0, steps[np.maximum(first, 0)], np.inf)
