"""Pinhole camera geometry shared by the detection model and the renderer.

Camera frame is OpenCV's: x right, y down, z along the optical axis. The camera sits at
settings.robot.camera (x, y ahead/left of the robot centre, z above the floor, yaw CCW,
pitch positive looking down); intrinsics are given at hardware.camera width x height and
scale with the requested image size.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

import numpy as np
from numba import njit

from runtime.config import Settings
from runtime.types import Pose


@dataclass(frozen=True)
class Intrinsics:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def scaled(self, width: int, height: int) -> "Intrinsics":
        sx, sy = width / self.width, height / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, width, height)


def intrinsics_from(settings: Settings) -> Intrinsics:
    g = settings.robot.camera
    hw = settings.hardware.camera
    return Intrinsics(g.fx, g.fy, g.cx, g.cy, hw.width, hw.height)


def camera_pose(settings: Settings, robot: Pose) -> Tuple[np.ndarray, np.ndarray]:
    """(R, t): rows of R are the camera x, y, z axes in the world; t its position."""
    g = settings.robot.camera
    cx, cy = robot.transform_point(g.x, g.y)
    yaw = robot.theta + math.radians(g.yaw_deg)
    pitch = math.radians(g.pitch_deg)
    f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    z_axis = math.cos(pitch) * f - math.sin(pitch) * up
    y_axis = -(math.sin(pitch) * f + math.cos(pitch) * up)
    x_axis = -left
    return np.stack([x_axis, y_axis, z_axis]), np.array([cx, cy, g.z])


def to_camera(points: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """World points (..., 3) in the camera frame."""
    return (points - t) @ R.T


@njit(cache=True)
def to_pixel(x, y, z, R, t, fx, fy, cx, cy, near):
    """(u, v, depth) of world point (x, y, z) for the camera at (R, t); a point closer
    than the near plane is projected as if on it (its depth is returned unclamped)."""
    px = x - t[0]
    py = y - t[1]
    pz = z - t[2]
    xc = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz
    yc = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz
    zc = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz
    zp = zc if zc > near else near
    return fx * xc / zp + cx, fy * yc / zp + cy, zc


@njit(cache=True)
def project_boxes(corners, R, t, fx, fy, cx, cy, width, height, near, boxes, frac, ok):
    """Image boxes of 3D boxes given by their corners (n, 8, 3).

    boxes[i] = clipped (x1, y1, x2, y2); frac[i] = clipped / unclipped area; ok[i] =
    some corner is in front of the camera and the clipped box is not empty. Corners
    behind the near plane are clamped to it (the box then spills far off-image and its
    in-frame fraction drops).
    """
    for i in range(corners.shape[0]):
        u0 = np.inf
        v0 = np.inf
        u1 = -np.inf
        v1 = -np.inf
        zmax = -np.inf
        for k in range(corners.shape[1]):
            u, v, zc = to_pixel(corners[i, k, 0], corners[i, k, 1], corners[i, k, 2], R, t,
                                fx, fy, cx, cy, near)
            if zc > zmax:
                zmax = zc
            u0 = min(u0, u)
            u1 = max(u1, u)
            v0 = min(v0, v)
            v1 = max(v1, v)
        area_raw = max(u1 - u0, 1e-9) * max(v1 - v0, 1e-9)
        a0 = min(max(u0, 0.0), width)
        a1 = min(max(u1, 0.0), width)
        b0 = min(max(v0, 0.0), height)
        b1 = min(max(v1, 0.0), height)
        boxes[i, 0] = a0
        boxes[i, 1] = b0
        boxes[i, 2] = a1
        boxes[i, 3] = b1
        area = (a1 - a0) * (b1 - b0)
        frac[i] = area / area_raw
        ok[i] = zmax > near and area > 0.0
