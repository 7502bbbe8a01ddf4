"""Wheel odometry of a differential drive: one formula for every robot.

SimRobot (simulated encoders) and the RP2040 link (firmware ticks) both report a
primitive's displacement with wheel_odometry(), so their PrimitiveResult.odom agree.
"""
from __future__ import annotations

import math

from runtime.types import Pose, wrap_angle


def wheel_odometry(d_left: float, d_right: float, wheel_base: float) -> Pose:
    """Displacement after the wheels travelled d_left / d_right metres (signed, forward
    positive), in the start pose's frame, as a constant-curvature arc; heading wrapped to
    [-pi, pi)."""
    if not wheel_base > 0.0:
        raise ValueError("wheel_base must be > 0 m, got %r" % (wheel_base,))
    ds = 0.5 * (d_left + d_right)
    dth = (d_right - d_left) / wheel_base
    if abs(dth) < 1e-9:
        return Pose(ds, 0.0, 0.0)
    r = ds / dth
    return Pose(r * math.sin(dth), r * (1.0 - math.cos(dth)), wrap_angle(dth))
