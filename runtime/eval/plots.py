"""Report pictures drawn with OpenCV (already a dependency; no plotting library needed).

- bars: SR / SPL / SAE per variant with their 95 % intervals;
- spl_vs_geodesic: each episode's SPL term against its geodesic l_i, per variant;
- episode: one episode on the apartment's top-down view: the map the robot built (when
  given), its true trajectory, the relays of its chain, the start and the target.
"""
from __future__ import annotations

import math
from typing import Dict, List, Sequence, Tuple

import cv2
import numpy as np

from runtime.types import Pose

PALETTE = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
           (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23)]
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img, s, xy, scale=0.45, color=(0, 0, 0), thick=1) -> None:
    cv2.putText(img, s, (int(xy[0]), int(xy[1])), FONT, scale, color, thick, cv2.LINE_AA)


class _Axes:
    """A plot area with a y range [0, ymax] and an x range, in pixels."""

    def __init__(self, img, box, xr, yr, xlabel="", ylabel="", title="") -> None:
        self.img, self.box, self.xr, self.yr = img, box, xr, yr
        x0, y0, x1, y1 = box
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 0), 1)
        for k in range(6):
            v = yr[0] + (yr[1] - yr[0]) * k / 5
            y = self.py(v)
            cv2.line(img, (x0, y), (x1, y), (225, 225, 225), 1)
            _text(img, "%.1f" % v, (x0 - 34, y + 4), 0.4)
        _text(img, title, (x0, y0 - 12), 0.55, thick=1)
        _text(img, xlabel, ((x0 + x1) // 2 - 4 * len(xlabel), y1 + 38), 0.45)
        _text(img, ylabel, (6, y0 - 12), 0.45)

    def px(self, v: float) -> int:
        x0, _, x1, _ = self.box
        return int(round(x0 + (v - self.xr[0]) / max(self.xr[1] - self.xr[0], 1e-9)
                         * (x1 - x0)))

    def py(self, v: float) -> int:
        _, y0, _, y1 = self.box
        return int(round(y1 - (v - self.yr[0]) / max(self.yr[1] - self.yr[0], 1e-9)
                         * (y1 - y0)))


def bars(summary: Dict[str, dict], subset: str = "all", title: str = "") -> np.ndarray:
    """Grouped bars: per variant, SR / SPL / SAE with interval whiskers."""
    names = list(summary)
    W, H = max(520, 120 + 150 * len(names)), 420
    img = np.full((H, W, 3), 255, np.uint8)
    ax = _Axes(img, (60, 50, W - 20, H - 70), (0, len(names)), (0.0, 1.0),
               title=title or "SR / SPL / SAE per variant (%s, 95 %% CI)" %
               ("ALL" if subset == "all" else "L >= 5"))
    metrics = ("sr", "spl", "sae")
    for i, name in enumerate(names):
        s = summary[name][subset]
        for j, m in enumerate(metrics):
            if s.get(m) is None:
                continue
            xa = ax.px(i + 0.15 + 0.23 * j)
            xb = ax.px(i + 0.15 + 0.23 * (j + 1)) - 3
            col = PALETTE[j]
            cv2.rectangle(img, (xa, ax.py(s[m])), (xb, ax.py(0.0)), col, -1)
            lo, hi = s[m + "_ci"]
            xm = (xa + xb) // 2
            cv2.line(img, (xm, ax.py(lo)), (xm, ax.py(hi)), (0, 0, 0), 1)
            for v in (lo, hi):
                cv2.line(img, (xm - 4, ax.py(v)), (xm + 4, ax.py(v)), (0, 0, 0), 1)
        _text(img, "%s (n=%d)" % (name, summary[name][subset]["n"]),
              (ax.px(i + 0.1), H - 48), 0.42)
    for j, m in enumerate(metrics):
        cv2.rectangle(img, (W - 200 + 62 * j, 14), (W - 188 + 62 * j, 26), PALETTE[j], -1)
        _text(img, m.upper(), (W - 184 + 62 * j, 25), 0.42)
    return img


def spl_vs_geodesic(records_by_variant: Dict[str, Sequence]) -> np.ndarray:
    """Scatter of SPL_i against l_i (m); failures sit at 0 (drawn hollow)."""
    W, H = 640, 420
    img = np.full((H, W, 3), 255, np.uint8)
    gmax = max([r.geodesic for recs in records_by_variant.values() for r in recs] + [1.0])
    gmax = math.ceil(gmax)
    ax = _Axes(img, (60, 50, W - 150, H - 60), (0, gmax), (0.0, 1.0),
               xlabel="geodesic l_i (m)", ylabel="SPL_i", title="SPL against geodesic")
    for k in range(0, gmax + 1, max(1, gmax // 8)):
        _text(img, str(k), (ax.px(k) - 4, H - 42), 0.4)
    for i, (name, recs) in enumerate(records_by_variant.items()):
        col = PALETTE[i % len(PALETTE)]
        for r in recs:
            c = (ax.px(r.geodesic), ax.py(r.spl))
            cv2.circle(img, c, 4, col, -1 if r.success else 1, cv2.LINE_AA)
        cv2.circle(img, (W - 135, 60 + 20 * i), 5, col, -1)
        _text(img, name, (W - 125, 65 + 20 * i), 0.42)
    return img


def _map_overlay(img, grid, start: Pose, xmin: float, ymin: float, margin: float,
                 px_per_m: float, alpha: float = 0.5) -> np.ndarray:
    """The robot's grid (map frame = start pose) blended onto the world picture: every
    pixel looks up the map cell under it (occupied dark, free light blue)."""
    H, W = img.shape[:2]
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    wx = u / px_per_m + xmin - margin
    wy = (H - v) / px_per_m + ymin - margin
    c, s = math.cos(start.theta), math.sin(start.theta)
    dx, dy = wx - start.x, wy - start.y
    mx, my = c * dx + s * dy, -s * dx + c * dy          # start^-1 applied to the pixel
    col = np.floor((mx - grid.origin[0]) / grid.resolution).astype(np.int64)
    row = np.floor((my - grid.origin[1]) / grid.resolution).astype(np.int64)
    h, w = grid.shape
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    rr, cc = np.where(ok, row, 0), np.where(ok, col, 0)
    occ = ok & grid.occupied()[rr, cc]
    free = ok & grid.free()[rr, cc]
    out = img.astype(np.float32)
    for mask, colour in ((free, (255, 200, 120)), (occ, (20, 20, 20))):
        out[mask] = alpha * np.array(colour, np.float32) + (1 - alpha) * out[mask]
    return out.astype(np.uint8)


def episode(scene, rec, grid=None, px_per_m: float = 60.0, margin: float = 0.4
            ) -> np.ndarray:
    """The apartment, the robot's map, its true trajectory, relays, start and target."""
    from drivers.sim.topdown import render_topdown, scale_bar
    img = render_topdown(scene, px_per_m=px_per_m, margin=margin)
    xmin, ymin, _, _ = scene.bounds()
    H = img.shape[0]

    def to_px(x: float, y: float) -> Tuple[int, int]:
        return (int(round((x - xmin + margin) * px_per_m)),
                int(round(H - (y - ymin + margin) * px_per_m)))

    start = Pose(*rec.start)
    if grid is not None:
        img = _map_overlay(img, grid, start, xmin, ymin, margin, px_per_m)
    pts = np.array([to_px(x, y) for x, y in rec.trajectory], np.int32)
    if len(pts) > 1:
        cv2.polylines(img, [pts], False, (0, 0, 200) if rec.success else (0, 120, 255), 2,
                      cv2.LINE_AA)
    # The target's instances (ring = success radius) and the chain's relays (nearest
    # instance of each label to the trajectory: the ground truth, for the picture only).
    for o in scene.objects:
        if o.label == rec.target:
            cv2.circle(img, to_px(o.position[0], o.position[1]),
                       int(rec.success_radius * px_per_m), (0, 160, 0), 1, cv2.LINE_AA)
            cv2.drawMarker(img, to_px(o.position[0], o.position[1]), (0, 160, 0),
                           cv2.MARKER_STAR, 16, 2)
    traj = np.array(rec.trajectory, dtype=np.float64).reshape(-1, 2)
    for k, label in enumerate(rec.chain):
        inst = [o for o in scene.objects if o.label == label]
        if not inst or len(traj) == 0:
            continue
        o = min(inst, key=lambda o: float(np.min(np.hypot(traj[:, 0] - o.position[0],
                                                          traj[:, 1] - o.position[1]))))
        c = to_px(o.position[0], o.position[1])
        cv2.circle(img, c, 9, (200, 0, 200), 2, cv2.LINE_AA)
        _text(img, str(k + 1), (c[0] - 4, c[1] + 4), 0.4, (200, 0, 200), 1)
    s0 = to_px(start.x, start.y)
    cv2.circle(img, s0, 6, (255, 0, 0), -1, cv2.LINE_AA)
    tip = to_px(start.x + 0.3 * math.cos(start.theta), start.y + 0.3 * math.sin(start.theta))
    cv2.arrowedLine(img, s0, tip, (255, 0, 0), 2, cv2.LINE_AA, tipLength=0.3)
    if rec.final_pose:
        cv2.drawMarker(img, to_px(rec.final_pose[0], rec.final_pose[1]), (0, 0, 0),
                       cv2.MARKER_TILTED_CROSS, 12, 2)
    scale_bar(img, px_per_m)
    lines = ["%s  %s: %s -> %s" % ("SUCCESS" if rec.success else "FAILURE", rec.variant,
                                    rec.episode_id, rec.target),
             "SPL %.2f  SAE %.2f  path %.1f m (l %.1f m)  %d prim (l %d)" % (
                 rec.spl, rec.sae, rec.path_length, rec.geodesic, rec.primitives,
                 rec.min_primitives),
             "chain: " + (" -> ".join(rec.chain) if rec.chain else "(none)")]
    if not rec.success:
        lines.append(rec.failure[:90])
    band = np.full((8 + 18 * len(lines), img.shape[1], 3), 255, np.uint8)
    for k, line in enumerate(lines):
        _text(band, line, (6, 17 + 18 * k), 0.42)
    return np.vstack([band, img])


def mosaic(images: List[np.ndarray], cols: int = 2) -> np.ndarray:
    """Tile images (padded white) into one picture."""
    if not images:
        return np.full((10, 10, 3), 255, np.uint8)
    h = max(i.shape[0] for i in images)
    w = max(i.shape[1] for i in images)
    pad = [cv2.copyMakeBorder(i, 0, h - i.shape[0], 0, w - i.shape[1], cv2.BORDER_CONSTANT,
                              value=(255, 255, 255)) for i in images]
    while len(pad) % cols:
        pad.append(np.full((h, w, 3), 255, np.uint8))
    rows = [np.hstack(pad[k:k + cols]) for k in range(0, len(pad), cols)]
    return np.vstack(rows)


def write_png(path: str, img: np.ndarray) -> None:
    if not cv2.imwrite(path, img):
        raise OSError("could not write PNG %r (does the directory exist and does the name "
                      "end in .png?)" % path)


__all__ = ["bars", "spl_vs_geodesic", "episode", "mosaic", "write_png"]
