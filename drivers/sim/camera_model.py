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
