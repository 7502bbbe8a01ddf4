"""First-person camera frames: a flat-shaded z-buffered triangle rasteriser (numba).

The scene becomes a triangle mesh once (floors per room, wall and body prisms, table legs
and slabs, 8-sided cylinders), coloured like the top-down view (COCO objects by label).
Each frame transforms the mesh into the camera frame, clips triangles against the near
plane, projects them with the same intrinsics the detection model uses and rasterises them
with a depth buffer, so drawn objects sit exactly inside their detection boxes.
"""
from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import cv2
import numpy as np
from numba import njit

from drivers.sim.camera_model import Intrinsics, camera_pose, to_camera
from drivers.sim.geometry import TOP_SLAB, leg_layout
from drivers.sim.scene import Body, Scene
from drivers.sim.topdown import ROOM_BGR, label_color
from runtime.config import Settings
from runtime.types import Detection, Pose

NEAR = 0.02
CEILING_BGR = (215, 222, 226)
WALL_BGR = (190, 205, 215)
FURNITURE_BGR = (95, 125, 150)
LIGHT = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])


def _prism(poly: Sequence[Tuple[float, float]], z0: float, z1: float, top: bool
           ) -> List[np.ndarray]:
    """Triangles (3 x 3 arrays) of a vertical prism over a convex CCW polygon."""
    tris = []
    n = len(poly)
    for i in range(n):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % n]
        a0, b0, a1, b1 = (ax, ay, z0), (bx, by, z0), (ax, ay, z1), (bx, by, z1)
        tris.append(np.array([a0, b0, b1]))
        tris.append(np.array([a0, b1, a1]))
    if top:
        for i in range(1, n - 1):
            tris.append(np.array([(poly[0][0], poly[0][1], z1), (poly[i][0], poly[i][1], z1),
                                  (poly[i + 1][0], poly[i + 1][1], z1)]))
    return tris


def _rect(x: float, y: float, yaw: float, w: float, d: float) -> List[Tuple[float, float]]:
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + c * px - s * py, y + s * px + c * py)
            for px, py in ((-w / 2, -d / 2), (w / 2, -d / 2), (w / 2, d / 2), (-w / 2, d / 2))]


def _circle(x: float, y: float, r: float, n: int = 8) -> List[Tuple[float, float]]:
    return [(x + r * math.cos(2 * math.pi * k / n), y + r * math.sin(2 * math.pi * k / n))
            for k in range(n)]


def _body_tris(b: Body) -> List[np.ndarray]:
    zlo, zhi = b.z_range
    x, y = b.position[0], b.position[1]
    if b.shape == "cylinder":
        return _prism(_circle(x, y, 0.5 * b.size[0]), zlo, zhi, True)
    if b.shape == "legs":
        r, pts = leg_layout(b)
        slab = min(TOP_SLAB, 0.5 * b.size[2])
        tris = _prism(_rect(x, y, b.yaw, b.size[0], b.size[1]), zhi - slab, zhi, True)
        for px, py in pts:
            tris += _prism(_rect(px, py, b.yaw, 2 * r, 2 * r), zlo, zhi - slab, False)
        return tris
    return _prism(_rect(x, y, b.yaw, b.size[0], b.size[1]), zlo, zhi, True)


def build_mesh(scene: Scene) -> Tuple[np.ndarray, np.ndarray]:
    """(T, 3, 3) world triangles and (T, 3) base BGR colours."""
    tris: List[np.ndarray] = []
    cols: List[Tuple[float, float, float]] = []

    def add(ts: List[np.ndarray], col: Tuple[int, int, int]) -> None:
        tris.extend(ts)
        cols.extend([tuple(float(c) for c in col)] * len(ts))  # type: ignore[misc]

    for room in scene.rooms:
        poly = list(room.polygon)
        base = ROOM_BGR.get(room.type, (200, 200, 200))
        floor = tuple(int(0.75 * c) for c in base)
        add([np.array([(poly[0][0], poly[0][1], 0.0), (poly[i][0], poly[i][1], 0.0),
                       (poly[i + 1][0], poly[i + 1][1], 0.0)]) for i in range(1, len(poly) - 1)],
            floor)  # type: ignore[arg-type]
    for i, w in enumerate(scene.walls):
        (ax, ay), (bx, by) = w.a, w.b
        L = math.hypot(bx - ax, by - ay)
        yaw = math.atan2(by - ay, bx - ax)
        shade = 0.92 + 0.08 * ((i * 37) % 5) / 4.0
        add(_prism(_rect(0.5 * (ax + bx), 0.5 * (ay + by), yaw, L + w.thickness, w.thickness),
                   0.0, w.height, True), tuple(int(c * shade) for c in WALL_BGR))  # type: ignore
    for f in scene.furniture:
        add(_body_tris(f), FURNITURE_BGR)
    for o in scene.objects:
        add(_body_tris(o), label_color(o.label))
    if not tris:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    return np.array(tris, dtype=np.float64), np.array(cols, dtype=np.float64)


@njit(cache=True, nogil=True)
def _raster_tri(p, col, fx, fy, cx, cy, img, zbuf):
    """Rasterise one camera-frame triangle (all z > near) with a depth test on 1/z."""
    H = img.shape[0]
    W = img.shape[1]
    u = np.empty(3)
    v = np.empty(3)
    iz = np.empty(3)
    for k in range(3):
        iz[k] = 1.0 / p[k, 2]
        u[k] = fx * p[k, 0] * iz[k] + cx
        v[k] = fy * p[k, 1] * iz[k] + cy
    area = (u[1] - u[0]) * (v[2] - v[0]) - (u[2] - u[0]) * (v[1] - v[0])
    if abs(area) < 1e-12:
        return
    x0 = max(int(math.floor(min(u[0], min(u[1], u[2])))), 0)
    x1 = min(int(math.ceil(max(u[0], max(u[1], u[2])))), W - 1)
    y0 = max(int(math.floor(min(v[0], min(v[1], v[2])))), 0)
    y1 = min(int(math.ceil(max(v[0], max(v[1], v[2])))), H - 1)
    inv = 1.0 / area
    for yy in range(y0, y1 + 1):
        py = yy + 0.5
        for xx in range(x0, x1 + 1):
            px = xx + 0.5
            w0 = ((u[1] - px) * (v[2] - py) - (u[2] - px) * (v[1] - py)) * inv
            w1 = ((u[2] - px) * (v[0] - py) - (u[0] - px) * (v[2] - py)) * inv
            w2 = 1.0 - w0 - w1
            if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                continue
            z = w0 * iz[0] + w1 * iz[1] + w2 * iz[2]
            if z > zbuf[yy, xx]:
                zbuf[yy, xx] = z
                img[yy, xx, 0] = col[0]
                img[yy, xx, 1] = col[1]
                img[yy, xx, 2] = col[2]


# nogil: the HIL rig renders in the frame server's thread while its IMU and LiDAR
# threads must keep sampling on time.
@njit(cache=True, nogil=True)
def rasterize(tris, cols, fx, fy, cx, cy, near, img, zbuf):
    """Draw camera-frame triangles (T, 3, 3) with colours (T, 3) into img (H, W, 3)."""
    poly = np.empty((4, 3))
    tri = np.empty((3, 3))
    col = np.empty(3, dtype=np.uint8)
    for t in range(tris.shape[0]):
        for k in range(3):
            col[k] = np.uint8(min(255.0, max(0.0, cols[t, k])))
        # Sutherland-Hodgman against z = near: a triangle becomes 0, 3 or 4 vertices.
        n = 0
        for k in range(3):
            a = tris[t, k]
            b = tris[t, (k + 1) % 3]
            ina = a[2] > near
            inb = b[2] > near
            if ina:
                poly[n] = a
                n += 1
            if ina != inb:
                s = (near - a[2]) / (b[2] - a[2])
                for m in range(3):
                    poly[n, m] = a[m] + s * (b[m] - a[m])
                poly[n, 2] = near + 1e-9
                n += 1
        for k in range(1, n - 1):
            tri[0] = poly[0]
            tri[1] = poly[k]
            tri[2] = poly[k + 1]
            _raster_tri(tri, col, fx, fy, cx, cy, img, zbuf)


class Renderer:
    def __init__(self, scene: Scene, settings: Settings, intr: Intrinsics) -> None:
        self.settings = settings
        self.intr = intr
        self.tris, base = build_mesh(scene)
        if len(self.tris):
            n = np.cross(self.tris[:, 1] - self.tris[:, 0], self.tris[:, 2] - self.tris[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            shade = 0.65 + 0.35 * np.abs(n @ LIGHT)
            self.cols = base * shade[:, None]
        else:
            self.cols = base

    def render(self, pose: Pose, width: int, height: int) -> np.ndarray:
        if not (isinstance(width, int) and isinstance(height, int) and 8 <= width <= 4096
                and 8 <= height <= 4096):
            raise ValueError("frame size must be integers in 8..4096, got %r x %r"
                             % (width, height))
        intr = self.intr.scaled(width, height)
        R, t = camera_pose(self.settings, pose)
        img = np.empty((height, width, 3), dtype=np.uint8)
        img[:] = CEILING_BGR
        zbuf = np.zeros((height, width), dtype=np.float64)
        if len(self.tris):
            cam = np.ascontiguousarray(to_camera(self.tris, R, t))
            rasterize(cam, self.cols, intr.fx, intr.fy, intr.cx, intr.cy, NEAR, img, zbuf)
        return img


def draw_detections(img: np.ndarray, dets: Sequence[Detection], intr_from: Intrinsics,
                    ) -> np.ndarray:
    """Boxes (given at intr_from's size) drawn onto a copy of img, scaled to its size."""
    out = img.copy()
    sx, sy = img.shape[1] / intr_from.width, img.shape[0] / intr_from.height
    for d in dets:
        x1, y1, x2, y2 = d.box
        p1 = (int(round(x1 * sx)), int(round(y1 * sy)))
        p2 = (int(round(x2 * sx)), int(round(y2 * sy)))
        cv2.rectangle(out, p1, p2, (0, 0, 255), 2)
        cv2.putText(out, "%s %.2f" % (d.label, d.score), (p1[0] + 2, max(12, p1[1] - 4)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 255), 1, cv2.LINE_AA)
    return out


__all__ = ["Renderer", "build_mesh", "rasterize", "draw_detections"]
