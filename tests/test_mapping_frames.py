"""Robot <-> LiDAR pose conversion with the configured mount."""
import math

import pytest

from runtime.config import LidarConfig
from runtime.mapping.frames import lidar_pose, robot_pose_from_lidar
from runtime.types import Pose


def test_mount_offset_and_yaw_are_applied_and_inverted():
    cfg = LidarConfig(mount_x=0.05, mount_y=-0.02, mount_yaw_deg=180.0)
    robot = Pose(1.0, 2.0, math.pi / 2)
    lp = lidar_pose(robot, cfg)
    # 5 cm ahead of a robot facing +y is +y; 2 cm to its right is +x
    assert (lp.x, lp.y) == pytest.approx((1.02, 2.05))
    assert math.remainder(lp.theta - (math.pi / 2 + math.pi), 2 * math.pi) == pytest.approx(0)
    back = robot_pose_from_lidar(lp, cfg)
    assert (back.x, back.y) == pytest.approx((1.0, 2.0))
    assert math.remainder(back.theta - robot.theta, 2 * math.pi) == pytest.approx(0, abs=1e-12)


def test_warm_up_runs_every_kernel():
    from runtime.mapping.warmup import warm_up
    assert warm_up() > 0.0
