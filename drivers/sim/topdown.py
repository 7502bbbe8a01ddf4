"""Top-down picture of a scene (rooms, walls, doorways, furniture, labelled objects)."""
from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import cv2
import numpy as np

from drivers.sim.scene import Scene, box_corners
from runtime.types import Pose

ROOM_BGR = {"kitchen": (170, 225, 250), "living room": (200, 235, 200),
            "bedroom": (235, 210, 200), "bathroom": (240, 235, 180),
            "office": (215, 200, 235), "hallway": (215, 215, 215)}


def label_color(label: str) -> Tuple[int, int, int]:
    """A stable, saturated BGR colour per label (shared with the first-person view)."""
    h = 0
    for ch in label:
        h = (h * 131 + ord(ch)) & 0xFFFFFF
    hue = h % 180
    hsv = np.uint8([[[hue, 200, 220]]])
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


def render_topdown(scene: Scene, px_per_m: float = 80.0, margin: float = 0.4,
                   poses: Sequence[Pose] = (), robot_radius: float = 0.1,
                   labels: bool = True) -> np.ndarray:
    """A BGR uint8 image of the scene seen from above, +x right and +y up."""
    xmin, ymin, xmax, ymax = scene.bounds()
    W = int(math.ceil((xmax - xmin + 2 * margin) * px_per_m))
    H = int(math.ceil((ymax - ymin + 2 * margin) * px_per_m))
    img = np.full((H, W, 3), 255, dtype=np.uint8)

    def px(x: float, y: float) -> Tuple[int, int]:
        return (int(round((x - xmin + margin) * px_per_m)),
                int(round(H - (y - ymin + margin) * px_per_m)))

    def poly(pts: List[Tuple[float, float]]) -> np.ndarray:
        return np.array([px(x, y) for x, y in pts], dtype=np.int32)

    for room in scene.rooms:
        cv2.fillPoly(img, [poly(list(room.polygon))], ROOM_BGR.get(room.type, (230, 230, 230)))
    for w in scene.walls:
        (ax, ay), (bx, by) = w.a, w.b
        L = math.hypot(bx - ax, by - ay)
        yaw = math.atan2(by - ay, bx - ax)
        c = box_corners(0.5 * (ax + bx), 0.5 * (ay + by), yaw, L + w.thickness, w.thickness)
        cv2.fillPoly(img, [poly(c)], (40, 40, 40))
    for d in scene.doorways:
        cv2.circle(img, px(*d.center), max(2, int(0.08 * px_per_m)), (0, 140, 255), -1)
    for f in scene.furniture:
        cv2.fillPoly(img, [poly(f.footprint())], (150, 150, 150))
        cv2.polylines(img, [poly(f.footprint())], True, (90, 90, 90), 1, cv2.LINE_AA)
    # Big things first so small objects on top of them stay visible.
    for o in sorted(scene.objects, key=lambda o: (o.support is not None,
                                                 -o.size[0] * o.size[1])):
        col = label_color(o.label)
        if o.shape == "cylinder":
            cv2.circle(img, px(o.position[0], o.position[1]),
                       max(2, int(0.5 * o.size[0] * px_per_m)), col, -1, cv2.LINE_AA)
        else:
            cv2.fillPoly(img, [poly(o.footprint())], col)
        cv2.polylines(img, [poly(o.footprint())], True, (30, 30, 30), 1, cv2.LINE_AA)
    if labels:
        for room in scene.rooms:
            cx = sum(p[0] for p in room.polygon) / len(room.polygon)
            cy = sum(p[1] for p in room.polygon) / len(room.polygon)
            cv2.putText(img, room.type.upper(), px(cx - 0.5, cy), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5, (110, 110, 110), 1, cv2.LINE_AA)
        for f in scene.furniture:
            cv2.putText(img, f.kind, px(f.position[0] - 0.2, f.position[1]),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.3, (60, 60, 60), 1, cv2.LINE_AA)
        for o in scene.objects:
            cv2.putText(img, o.label, px(o.position[0] + 0.05, o.position[1] + 0.05),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1, cv2.LINE_AA)
    for p in poses:
        c = px(p.x, p.y)
        cv2.circle(img, c, max(3, int(robot_radius * px_per_m)), (0, 0, 220), 2, cv2.LINE_AA)
        tip = px(p.x + 0.25 * math.cos(p.theta), p.y + 0.25 * math.sin(p.theta))
        cv2.arrowedLine(img, c, tip, (0, 0, 220), 2, cv2.LINE_AA, tipLength=0.3)
    return img


def scale_bar(img: np.ndarray, px_per_m: float) -> None:
    h = img.shape[0]
    cv2.line(img, (10, h - 12), (10 + int(px_per_m), h - 12), (0, 0, 0), 2)
    cv2.putText(img, "1 m", (12, h - 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                cv2.LINE_AA)


def overlay_grid(img: np.ndarray, mask: np.ndarray, origin: Tuple[float, float], res: float,
                 scene: Scene, px_per_m: float = 80.0, margin: float = 0.4,
                 color: Tuple[int, int, int] = (0, 0, 255), alpha: float = 0.35,
                 ) -> np.ndarray:
    """Blend a grid mask (row = y) over a top-down image made with the same parameters."""
    xmin, ymin, _, _ = scene.bounds()
    H, W = img.shape[:2]
    out = img.copy()
    rows, cols = np.nonzero(mask)
    x = origin[0] + (cols + 0.5) * res
    y = origin[1] + (rows + 0.5) * res
    u = np.round((x - xmin + margin) * px_per_m).astype(int)
    v = np.round(H - (y - ymin + margin) * px_per_m).astype(int)
    keep = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    half = max(1, int(0.5 * res * px_per_m))
    layer = out.copy()
    for uu, vv in zip(u[keep], v[keep]):
        cv2.rectangle(layer, (uu - half, vv - half), (uu + half, vv + half), color, -1)
    return cv2.addWeighted(layer, alpha, out, 1 - alpha, 0)


__all__ = ["render_topdown", "label_color", "overlay_grid", "scale_bar", "ROOM_BGR"]
