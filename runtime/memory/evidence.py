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
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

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
    def __init__(self, cell: float = 0.25, hit_radius: float = 0.5) -> None:
        if cell <= 0 or hit_radius < 0:
            raise ValueError("NegativeEvidence: cell > 0 and hit_radius >= 0 expected")
        self.cell = float(cell)
        self.hit_radius = float(hit_radius)
        self.looks: Dict[Cell, int] = {}
        self.hits: Dict[str, Dict[Cell, int]] = {}
        self.views = 0

    def _cell(self, x: float, y: float) -> Cell:
        return (int(math.floor(y / self.cell)), int(math.floor(x / self.cell)))

    def _cells_in(self, view: ViewCone) -> List[Cell]:
        c, r = self.cell, view.max_range
        cols = np.arange(math.floor((view.x - r) / c), math.floor((view.x + r) / c) + 1)
        rows = np.arange(math.floor((view.y - r) / c), math.floor((view.y + r) / c) + 1)
        cc, rr = np.meshgrid(cols, rows)
        mask = view.contains((cc + 0.5) * c, (rr + 0.5) * c)
        return list(zip(rr[mask].tolist(), cc[mask].tolist()))

    def record(self, view: ViewCone, seen: Iterable[Tuple[str, Tuple[float, float]]]) -> int:
        """Count one view and the labels detected in it (label, (x, y)); returns cells seen."""
        cells = self._cells_in(view)
        for cl in cells:
            self.looks[cl] = self.looks.get(cl, 0) + 1
        inview = set(cells)
        marked: Dict[str, set] = {}
        rad = int(math.ceil(self.hit_radius / self.cell))
        for label, (x, y) in seen:
            r, c = self._cell(x, y)
            for dr in range(-rad, rad + 1):
                for dc in range(-rad, rad + 1):
                    cl = (r + dr, c + dc)
                    cx, cy = (cl[1] + 0.5) * self.cell, (cl[0] + 0.5) * self.cell
                    if cl in inview and math.hypot(cx - x, cy - y) <= self.hit_radius + \
                            0.5 * self.cell:
                        marked.setdefault(label, set()).add(cl)
        for label, cl_set in marked.items():
            h = self.hits.setdefault(label, {})
            for cl in cl_set:
                h[cl] = h.get(cl, 0) + 1
        self.views += 1
        return len(cells)

    def looked(self, x: float, y: float) -> int:
        return self.looks.get(self._cell(x, y), 0)

    def negative(self, label: str, x: float, y: float) -> int:
        """Views of (x, y) in which `label` was not detected near it."""
        cl = self._cell(x, y)
        return max(0, self.looks.get(cl, 0) - self.hits.get(label, {}).get(cl, 0))

    def looked_area(self) -> float:
        return len(self.looks) * self.cell * self.cell

    def to_dict(self) -> Dict[str, Any]:
        return {"cell": self.cell, "hit_radius": self.hit_radius, "views": self.views,
                "looks": [[r, c, n] for (r, c), n in sorted(self.looks.items())],
                "hits": {l: [[r, c, n] for (r, c), n in sorted(h.items())]
                         for l, h in sorted(self.hits.items())}}

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "NegativeEvidence":
        e = cls(float(d["cell"]), float(d["hit_radius"]))
        e.views = int(d["views"])
        e.looks = {(int(r), int(c)): int(n) for r, c, n in d["looks"]}
        e.hits = {str(l): {(int(r), int(c)): int(n) for r, c, n in h}
                  for l, h in d["hits"].items()}
        return e
