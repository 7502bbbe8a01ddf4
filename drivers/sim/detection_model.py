"""The simulated detector: what YOLOv8 would report for the camera at a pose.

An object is a candidate when its 3D box projects into the image in front of the camera,
within settings.robot.camera.max_range (planar distance to its centre), with a clipped
box side >= sim.cam_min_box_px. A lattice of points on its surface (5 per axis) is tested
for a clear 3D line of sight by the numba ray kernel against walls, furniture and other
objects: the visible fraction is the share of clear points, and the box is the image
bounding box of the clear points only (a table top hides the lower part of what stands on
it from a low camera, a door jamb one side of what is behind the doorway: a real detector
boxes what it sees, not the whole object). Below sim.cam_min_visible it is occluded.
Otherwise it is missed with probability cam_miss_rate + (1 - cam_miss_rate) x (1 - q), where
the quality q = (0.5 + 0.5 visible) x size factor x in-frame factor x (1 - cam_far_miss x
(distance / max_range)^2) falls with occlusion, small boxes, the image border and range.
The score grows with q; the box edges are jittered by cam_box_jitter of the box size; with
probability cam_confusion_rate the label is a look-alike COCO class. Poisson(
cam_false_positive_rate) false positives per frame add boxes of commonly hallucinated
classes with scores uniform in 0.25-0.5 (the detector's threshold keeps the upper part).
"""
from __future__ import annotations

from typing import Dict, List, Tuple

import numpy as np
from numba import njit

from drivers.sim.camera_model import Intrinsics, camera_pose, project_boxes
from drivers.sim.coco import COCO_ID
from drivers.sim.geometry import Geometry
from drivers.sim.raycast import segment_blocked
from drivers.sim.scene import Scene
from runtime.config import Settings
from runtime.types import Detection, Pose

# Look-alike labels a small detector really mixes up (all COCO names).
CONFUSIONS: Dict[str, Tuple[str, ...]] = {
    "cup": ("bowl", "vase", "bottle"), "bowl": ("cup", "vase"), "vase": ("bottle", "cup"),
    "bottle": ("vase", "cup"), "wine glass": ("cup", "bottle"), "couch": ("chair", "bed"),
    "chair": ("couch",), "bed": ("couch",), "tv": ("laptop",), "laptop": ("tv", "keyboard"),
    "keyboard": ("laptop", "remote"), "remote": ("cell phone",), "cell phone": ("remote",),
    "backpack": ("handbag", "suitcase"), "handbag": ("backpack",), "suitcase": ("backpack",),
    "potted plant": ("vase",), "sink": ("toilet", "bowl"), "toilet": ("sink",),
    "oven": ("microwave",), "microwave": ("oven",), "teddy bear": ("dog",),
    "book": ("laptop",), "clock": ("vase",),
}
FALSE_POSITIVE_LABELS = ("chair", "book", "bottle", "cup", "potted plant", "tv", "person",
                         "clock", "handbag")
NEAR = 0.05
LATTICE = 5   # surface sample points per axis


def _surface_lattice(n: int) -> np.ndarray:
    """Unit-box points (-0.5..0.5) of an n x n x n lattice that lie on the surface."""
    g = np.linspace(-0.5, 0.5, n)
    pts = np.array([(a, b, c) for a in g for b in g for c in g])
    return pts[np.any(np.abs(pts) > 0.5 - 1e-9, axis=1)]


@njit(cache=True)
def visible_box(ox, oy, oz, pts, R, t, fx, fy, cx, cy, near, boxes, box_owner, circles,
                circle_owner, skip, out):
    """out = (u0, v0, u1, v1, visible fraction) over the points with a clear line of
    sight from o (the camera); u0 > u1 when none is clear."""
    u0 = np.inf
    v0 = np.inf
    u1 = -np.inf
    v1 = -np.inf
    clear = 0
    for i in range(pts.shape[0]):
        if segment_blocked(ox, oy, oz, pts[i, 0], pts[i, 1], pts[i, 2], boxes, box_owner,
                           circles, circle_owner, skip):
            continue
        clear += 1
        px = pts[i, 0] - t[0]
        py = pts[i, 1] - t[1]
        pz = pts[i, 2] - t[2]
        xc = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz
        yc = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz
        zc = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz
        if zc < near:
            zc = near
        u = fx * xc / zc + cx
        v = fy * yc / zc + cy
        u0 = min(u0, u)
        u1 = max(u1, u)
        v0 = min(v0, v)
        v1 = max(v1, v)
    out[0] = u0
    out[1] = v0
    out[2] = u1
    out[3] = v1
    out[4] = clear / max(pts.shape[0], 1)


class DetectionModel:
    def __init__(self, scene: Scene, geom: Geometry, settings: Settings,
                 intr: Intrinsics) -> None:
        self.settings = settings
        self.intr = intr
        self.geom = geom
        self.objects = list(scene.objects)
        self.owner = np.array([len(scene.furniture) + i for i in range(len(self.objects))],
                              dtype=np.int64)
        n = len(self.objects)
        self.corners = np.zeros((n, 8, 3))
        self.centres = np.zeros((n, 3))
        self.class_ids = np.array([COCO_ID[o.label] for o in self.objects], dtype=np.int64)
        unit = _surface_lattice(LATTICE)
        self.lattice = np.zeros((n, len(unit), 3))
        self._vb = np.empty(5)
        for i, o in enumerate(self.objects):
            x, y, z = o.position
            w, d, h = o.size
            c, s = np.cos(o.yaw), np.sin(o.yaw)
            k = 0
            for sz in (-0.5, 0.5):
                for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    px, py = 0.5 * w * sx, 0.5 * d * sy
                    self.corners[i, k] = (x + c * px - s * py, y + s * px + c * py, z + sz * h)
                    k += 1
            self.centres[i] = (x, y, z)
            lx, ly = unit[:, 0] * w, unit[:, 1] * d
            self.lattice[i] = np.stack([x + c * lx - s * ly, y + s * lx + c * ly,
                                        z + unit[:, 2] * h], axis=1)

    def project_boxes(self, R: np.ndarray, t: np.ndarray, intr: Intrinsics
                      ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clipped boxes (n, 4), in-frame fraction (n,) and validity mask (n,) for the
        camera at (R, t) (camera_model.camera_pose)."""
        n = len(self.objects)
        boxes, frac, ok = np.empty((n, 4)), np.empty(n), np.empty(n, dtype=np.bool_)
        project_boxes(self.corners, R, t, intr.fx, intr.fy, intr.cx, intr.cy,
                      float(intr.width), float(intr.height), NEAR, boxes, frac, ok)
        return boxes, frac, ok

    def detect(self, pose: Pose, rng: np.random.Generator, noise: bool) -> List[Detection]:
        sim = self.settings.sim
        intr = self.intr
        out: List[Detection] = []
        if len(self.objects):
            R, t = camera_pose(self.settings, pose)
            boxes, frac, ok = self.project_boxes(R, t, intr)
            dist = np.hypot(self.centres[:, 0] - t[0], self.centres[:, 1] - t[1])
            sides = np.minimum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])
            cand = np.flatnonzero(ok & (dist <= self.settings.robot.camera.max_range)
                                  & (sides >= sim.cam_min_box_px) & (frac >= 0.3))
            g = self.geom
            vb = self._vb
            max_range = self.settings.robot.camera.max_range
            for i in cand:
                visible_box(t[0], t[1], t[2], self.lattice[i], R, t, intr.fx, intr.fy,
                            intr.cx, intr.cy, NEAR, g.boxes, g.box_owner, g.circles,
                            g.circle_owner, self.owner[i], vb)
                vis = float(vb[4])
                if vis < max(sim.cam_min_visible, 1e-9) or vb[0] > vb[2]:
                    continue
                box = np.array([max(vb[0], 0.0), max(vb[1], 0.0), min(vb[2], intr.width),
                                min(vb[3], intr.height)])
                side = min(box[2] - box[0], box[3] - box[1])
                if side < sim.cam_min_box_px:
                    continue
                size_f = min(1.0, side / (3.0 * sim.cam_min_box_px))
                far = 1.0 - sim.cam_far_miss * min(1.0, dist[i] / max_range) ** 2
                quality = (0.5 + 0.5 * vis) * size_f * min(1.0, frac[i] / 0.6) * far
                label = self.objects[i].label
                if noise:
                    if rng.random() < sim.cam_miss_rate + (1 - sim.cam_miss_rate) * (1 - quality):
                        continue
                    bw, bh = box[2] - box[0], box[3] - box[1]
                    box += rng.normal(0.0, sim.cam_box_jitter, 4) * np.array([bw, bh, bw, bh])
                    if label in CONFUSIONS and rng.random() < sim.cam_confusion_rate:
                        opts = CONFUSIONS[label]
                        label = opts[int(rng.integers(len(opts)))]
                    score = 0.3 + 0.65 * quality + rng.normal(0.0, 0.04)
                else:
                    score = 0.3 + 0.65 * quality
                box[[0, 2]] = np.clip(box[[0, 2]], 0, intr.width)
                box[[1, 3]] = np.clip(box[[1, 3]], 0, intr.height)
                if box[2] - box[0] < 1 or box[3] - box[1] < 1:
                    continue
                out.append(Detection(label, float(min(0.99, max(0.05, score))),
                                     (float(box[0]), float(box[1]), float(box[2]),
                                      float(box[3])), COCO_ID[label]))
        if noise and sim.cam_false_positive_rate > 0:
            for _ in range(int(rng.poisson(sim.cam_false_positive_rate))):
                label = FALSE_POSITIVE_LABELS[int(rng.integers(len(FALSE_POSITIVE_LABELS)))]
                w = rng.uniform(20, 160)
                h = w * rng.uniform(0.6, 1.6)
                x1 = rng.uniform(0, intr.width - w)
                y1 = rng.uniform(0, max(1.0, intr.height - h))
                out.append(Detection(label, float(rng.uniform(0.25, 0.5)),
                                     (float(x1), float(y1), float(x1 + w),
                                      float(min(intr.height, y1 + h))), COCO_ID[label]))
        out.sort(key=lambda d: -d.score)
        return out
