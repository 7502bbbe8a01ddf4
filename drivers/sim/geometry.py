"""Compile a Scene into the primitive arrays the numba kernels work on.

Walls become boxes (extended by half their thickness so corners close); bodies become a
box (shape "box"), a circle (shape "cylinder"), or four leg circles plus a 4 cm top slab
(shape "legs"). Each primitive remembers its owner: the index of the body in
``Geometry.bodies`` (furniture then objects), or -1 for walls.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

from drivers.sim.raycast import (B_ZHI, B_ZLO, BOX_COLS, C_ZHI, C_ZLO, CIRCLE_COLS)
from drivers.sim.scene import Body, Scene

TOP_SLAB = 0.04
# LiDAR reflectivity by material: dark fabric and black screens return weakly.
REFLECTIVITY = {"matte": 1.0, "dark": 0.25, "glossy": 0.6}
WALL_REFLECTIVITY = 0.9


def leg_layout(body: Body) -> Tuple[float, List[Tuple[float, float]]]:
    """Leg radius and the four leg centres (world x, y) of a "legs" body."""
    w, d = body.size[0], body.size[1]
    r = max(0.012, min(0.025, 0.12 * min(w, d)))
    inset = 1.5 * r
    c, s = math.cos(body.yaw), math.sin(body.yaw)
    cx, cy = body.position[0], body.position[1]
    pts = []
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        px, py = sx * (0.5 * w - inset), sy * (0.5 * d - inset)
        pts.append((cx + c * px - s * py, cy + s * px + c * py))
    return r, pts


@dataclass
class Geometry:
    boxes: np.ndarray         # (N, BOX_COLS) float64
    box_owner: np.ndarray     # (N,) int64
    circles: np.ndarray       # (M, CIRCLE_COLS) float64
    circle_owner: np.ndarray  # (M,) int64
    bodies: List[Body]

    def at_height(self, z: float) -> Tuple[np.ndarray, np.ndarray]:
        """The boxes and circles cut by the horizontal plane at height z."""
        bm = (self.boxes[:, B_ZLO] <= z) & (self.boxes[:, B_ZHI] >= z)
        cm = (self.circles[:, C_ZLO] <= z) & (self.circles[:, C_ZHI] >= z)
        return (np.ascontiguousarray(self.boxes[bm]), np.ascontiguousarray(self.circles[cm]))

    def below(self, z: float) -> Tuple[np.ndarray, np.ndarray]:
        """The primitives reaching below height z (what a robot of that height hits)."""
        bm = self.boxes[:, B_ZLO] < z
        cm = self.circles[:, C_ZLO] < z
        return (np.ascontiguousarray(self.boxes[bm]), np.ascontiguousarray(self.circles[cm]))


def compile_scene(scene: Scene) -> Geometry:
    boxes: List[List[float]] = []
    bown: List[int] = []
    circles: List[List[float]] = []
    cown: List[int] = []
    for w in scene.walls:
        (ax, ay), (bx, by) = w.a, w.b
        L = math.hypot(bx - ax, by - ay)
        yaw = math.atan2(by - ay, bx - ax)
        boxes.append([0.5 * (ax + bx), 0.5 * (ay + by), math.cos(yaw), math.sin(yaw),
                      0.5 * L + 0.5 * w.thickness, 0.5 * w.thickness, 0.0, w.height,
                      WALL_REFLECTIVITY])
        bown.append(-1)
    bodies: List[Body] = list(scene.furniture) + list(scene.objects)
    for i, b in enumerate(bodies):
        zlo, zhi = b.z_range
        ref = REFLECTIVITY[b.material]
        x, y = b.position[0], b.position[1]
        if b.shape == "cylinder":
            circles.append([x, y, 0.5 * b.size[0], zlo, zhi, ref])
            cown.append(i)
        elif b.shape == "legs":
            r, pts = leg_layout(b)
            slab = min(TOP_SLAB, 0.5 * b.size[2])
            for px, py in pts:
                circles.append([px, py, r, zlo, zhi - slab, ref])
                cown.append(i)
            boxes.append([x, y, math.cos(b.yaw), math.sin(b.yaw), 0.5 * b.size[0],
                          0.5 * b.size[1], zhi - slab, zhi, ref])
            bown.append(i)
        else:
            boxes.append([x, y, math.cos(b.yaw), math.sin(b.yaw), 0.5 * b.size[0],
                          0.5 * b.size[1], zlo, zhi, ref])
            bown.append(i)
    return Geometry(
        boxes=np.array(boxes, dtype=np.float64).reshape(-1, BOX_COLS),
        box_owner=np.array(bown, dtype=np.int64),
        circles=np.array(circles, dtype=np.float64).reshape(-1, CIRCLE_COLS),
        circle_owner=np.array(cown, dtype=np.int64),
        bodies=bodies)
