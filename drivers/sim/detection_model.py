"""The simulated detector: what YOLOv8 would report for the camera at a pose.

An object is a candidate when its 3D box projects into the image in front of the camera,
within settings.robot.camera.max_range (planar distance to its centre), with a clipped
box side >= sim.cam_min_box_px. Its visible fraction is the share of five sample points
(box centre, and four points near the top face) with a clear 3D line of sight, tested by
the numba ray kernel against walls, furniture and other objects (a table top hides what is
on it from a low camera). Below sim.cam_min_visible it is occluded. Otherwise it is
detected with probability (1 - cam_miss_rate) x (0.5 + 0.5 visible) x (size factor),
with a score that grows with visibility and size, box edges jittered by a few percent, and
with probability cam_confusion_rate a look-alike COCO label. Poisson(cam_false_positive_rate)
false positives per frame add boxes of commonly hallucinated classes with low scores.
"""
from __future__ import annotations

from typing import Dict, List, Tuple

import numpy as np

from drivers.sim.camera_model import Intrinsics, camera_pose, project_boxes
from drivers.sim.coco import COCO_ID
from drivers.sim.geometry import Geometry
from drivers.sim.raycast import visible_fraction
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
        self.samples = np.zeros((n, 5, 3))
        self.centres = np.zeros((n, 3))
        self.class_ids = np.array([COCO_ID[o.label] for o in self.objects], dtype=np.int64)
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
            self.samples[i, 0] = (x, y, z)
            for k, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
                px, py = 0.3 * w * sx, 0.3 * d * sy
                self.samples[i, k + 1] = (x + c * px - s * py, y + s * px + c * py,
                                          z + 0.35 * h)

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
            for i in cand:
                vis = visible_fraction(t[0], t[1], t[2], self.samples[i], g.boxes, g.box_owner,
                                       g.circles, g.circle_owner, self.owner[i])
                if vis < max(sim.cam_min_visible, 1e-9):
                    continue
                size_f = min(1.0, sides[i] / (3.0 * sim.cam_min_box_px))
                quality = (0.5 + 0.5 * vis) * size_f * min(1.0, frac[i] / 0.6)
                label = self.objects[i].label
                box = boxes[i].copy()
                if noise:
                    if rng.random() < sim.cam_miss_rate + (1 - sim.cam_miss_rate) * (1 - quality):
                        continue
                    bw, bh = box[2] - box[0], box[3] - box[1]
                    box += rng.normal(0.0, 0.03, 4) * np.array([bw, bh, bw, bh])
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
