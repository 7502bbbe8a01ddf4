"""A rectangular room computed in closed form: ground truth for the device fakes.

It offers the slice of the SimWorld interface the HIL rig uses (pose, move_wheels,
lidar_scan, imu_sample, render_frame), with exact geometry, so driver tests can check
what a fake reports against what the room must look like. The full apartment lives in
drivers/sim/world.py; the rig takes either.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable, Optional, Tuple

import numpy as np

from runtime.types import ImuSample, Pose, Scan, wrap_angle

GRAVITY = 9.80665
# Earth field at mid latitudes in the world frame (microtesla): north along +x, down.
EARTH_FIELD_UT = (20.0, 0.0, -44.0)


def box_ranges(pose: Pose, angles: np.ndarray, width: float, depth: float) -> np.ndarray:
    """Range from `pose` along each beam (angles CCW in the pose frame) to the walls of
    the box [0, depth] x [0, width] (x forward, y left)."""
    a = pose.theta + np.asarray(angles, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 1e-12, (depth - pose.x) / c,
                      np.where(c < -1e-12, (0.0 - pose.x) / c, np.inf))
        ty = np.where(s > 1e-12, (width - pose.y) / s,
                      np.where(s < -1e-12, (0.0 - pose.y) / s, np.inf))
    return np.minimum(tx, ty)


class BoxRoom:
    """A differential-drive robot in an empty rectangular room."""

    def __init__(self, depth: float = 4.0, width: float = 3.0, pose: Optional[Pose] = None,
                 wheel_base: float = 0.12, beams: int = 720, radius: float = 0.10,
                 now: Callable[[], float] = time.monotonic) -> None:
        if depth <= 2 * radius or width <= 2 * radius:
            raise ValueError("room %gx%g m is too small for a robot of radius %g m"
                             % (depth, width, radius))
        self.depth, self.width = depth, width
        self.pose = pose or Pose(depth / 2.0, width / 2.0, 0.0)
        self.wheel_base = wheel_base
        self.radius = radius
        self.beams = beams
        self._now = now
        self._lock = threading.Lock()
        self._last_move_t = now()
        self.yaw_rate = 0.0
        self.speed = 0.0

    def lidar_ranges(self, angles: np.ndarray) -> np.ndarray:
        return box_ranges(self.pose, angles, self.width, self.depth)

    def lidar_scan(self, stamp: float) -> Scan:
        angles = np.arange(self.beams) * (2 * np.pi / self.beams)
        ranges = self.lidar_ranges(angles)
        return Scan(stamp, angles, ranges, np.full(self.beams, 47, dtype=np.uint8))

    def move_wheels(self, d_left: float, d_right: float) -> Tuple[float, float, bool]:
        """Move by the given wheel travels (m); a wall stops the robot (blocked)."""
        with self._lock:
            t = self._now()
            dt = max(t - self._last_move_t, 1e-3)
            self._last_move_t = t
            ds = 0.5 * (d_left + d_right)
            dth = (d_right - d_left) / self.wheel_base
            p = self.pose
            mid = p.theta + 0.5 * dth
            nx, ny = p.x + ds * math.cos(mid), p.y + ds * math.sin(mid)
            r = self.radius
            blocked = not (r <= nx <= self.depth - r and r <= ny <= self.width - r)
            if blocked:
                # Translation stops at the wall; the wheels slip. Rotation in place is free.
                nx, ny, d_left, d_right = p.x, p.y, -0.5 * dth * self.wheel_base, \
                    0.5 * dth * self.wheel_base
                ds = 0.0
            self.pose = Pose(nx, ny, wrap_angle(p.theta + dth))
            self.yaw_rate = dth / dt
            self.speed = ds / dt
            return d_left, d_right, blocked

    def imu_sample(self, stamp: float) -> ImuSample:
        with self._lock:
            if self._now() - self._last_move_t > 0.1:  # no motor update: standing still
                self.yaw_rate = self.speed = 0.0
            th = self.pose.theta
            c, s = math.cos(th), math.sin(th)
            bx, by, bz = EARTH_FIELD_UT
            # World field into the body frame (rotate by -theta about z).
            mag = (c * bx + s * by, -s * bx + c * by, bz)
            ay = self.speed * self.yaw_rate  # centripetal
            return ImuSample(stamp, (0.0, ay, GRAVITY), (0.0, 0.0, self.yaw_rate), mag, 24.0)

    def render_frame(self, width: int, height: int, pose: Optional[Pose] = None
                     ) -> np.ndarray:
        """A floor/wall image whose wall colour shows the heading (cheap, deterministic)."""
        img = np.empty((height, width, 3), dtype=np.uint8)
        theta = (self.pose if pose is None else pose).theta
        hue = int(((theta + math.pi) / (2 * math.pi)) * 255) & 0xFF
        img[: height // 2] = (hue, 128, 255 - hue)
        img[height // 2:] = (60, 60, 60)
        return img
