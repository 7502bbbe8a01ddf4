"""Pinhole camera with its mounting on the robot: pixels -> rays in the robot frame.

Robot frame: x forward, y left, z up, origin on the floor under the robot centre. The
camera sits at (x, y, z) and is turned by yaw (CCW) and pitch (positive looks down). The
intrinsics are given at the configured frame size and scale with the actual one.
No lens distortion model: the localiser's bearing uncertainty grows toward the image edge
instead (settings.perception.sigma_bearing_edge_deg).
"""
from __future__ import annotations

import math
from typing import Any, Optional, Tuple


class CameraModel:
    def __init__(self, geometry: Any, width: int, height: int,
                 image_size: Optional[Tuple[int, int]] = None) -> None:
        if width <= 0 or height <= 0:
            raise ValueError("camera: configured frame size must be positive, got %dx%d"
                             % (width, height))
        w, h = image_size if image_size is not None else (width, height)
        if w <= 0 or h <= 0:
            raise ValueError("camera: image size must be positive, got %dx%d" % (w, h))
        sx, sy = w / float(width), h / float(height)
        self.width, self.height = int(w), int(h)
        self.fx, self.fy = geometry.fx * sx, geometry.fy * sy
        self.cx, self.cy = geometry.cx * sx, geometry.cy * sy
        self.x, self.y, self.z = geometry.x, geometry.y, geometry.z
        yaw, pitch = math.radians(geometry.yaw_deg), math.radians(geometry.pitch_deg)
        self._cy_, self._sy_ = math.cos(yaw), math.sin(yaw)
        self._cp, self._sp = math.cos(pitch), math.sin(pitch)
        self.max_range = geometry.max_range

    def ray(self, u: float, v: float) -> Tuple[float, float, float]:
        """Direction (not unit) through pixel (u, v), in the robot frame."""
        fwd, left, up = 1.0, -(u - self.cx) / self.fx, -(v - self.cy) / self.fy
        # pitch down by p about the left axis, then yaw about z
        x = fwd * self._cp + up * self._sp
        z = -fwd * self._sp + up * self._cp
        return (x * self._cy_ - left * self._sy_, x * self._sy_ + left * self._cy_, z)

    def bearing(self, u: float, v: float) -> float:
        """Horizontal angle (CCW from robot forward) of the ray through (u, v)."""
        dx, dy, _ = self.ray(u, v)
        return math.atan2(dy, dx)

    def slope(self, u: float, v: float) -> float:
        """Rise of the ray per metre of horizontal distance (+ above the camera)."""
        dx, dy, dz = self.ray(u, v)
        return dz / max(math.hypot(dx, dy), 1e-12)

    def floor_range(self, slope: float) -> float:
        """Horizontal distance at which a ray of this slope meets the floor (inf for a
        ray at or above the horizon)."""
        return self.z / -slope if slope < -1e-4 else math.inf

    def off_centre(self, u: float) -> float:
        """0 on the optical axis, 1 at the image's left or right edge."""
        half = max(self.cx, self.width - self.cx, 1.0)
        return min(abs(u - self.cx) / half, 1.0)
