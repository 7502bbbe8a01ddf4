"""Negative evidence: the places the camera has looked at, and which labels it saw there.

"Expected object not found" needs to know that the robot DID look: a place counts as looked
at by a view when it lies inside the camera's field of view, within its trusted range, and
(when the view carries LiDAR free ranges) not behind the first obstacle along its bearing.
Looks are counted on a coarse grid (default 0.25 m); a label's hits are counted on the cells
within `hit_radius` of where it was detected. negative(label, p) = looks(p) - hits(label, p):
the number of views of p in which the label was not seen near p.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Tuple

import numpy as np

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
    """The view of one camera frame taken with the robot at `pose` (world frame)."""
    cam = settings.robot.camera
    fov = 2.0 * math.atan(0.5 * settings.hardware.camera.width / cam.fx)
    theta = pose.theta + math.radians(cam.yaw_deg)
    cx = pose.x + cam.x * math.cos(pose.theta) - cam.y * math.sin(pose.theta)
    cy = pose.y + cam.x * math.sin(pose.theta) + cam.y * math.cos(pose.theta)
    bearings = ranges = None
    if scan is not None:
        lid = settings.hardware.lidar
        a = np.asarray(scan.angles, np.float64) + math.radians(lid.mount_yaw_deg)
        rel = (a + pose.theta - theta + math.pi) % (2 * math.pi) - math.pi
        order = np.argsort(rel)
        bearings = rel[order]
        r = np.asarray(scan.ranges, np.float64)[order]
        ranges = np.where(np.asarray(scan.quality)[order] > 0, r, np.inf)
    return ViewCone(cx, cy, theta, fov, cam.max_range, bearings=bearings, ranges=ranges)
