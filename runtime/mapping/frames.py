"""Robot <-> LiDAR poses. The grid and the scan matcher work with the LiDAR's own pose
(scans are in its frame); the navigation loop tracks the robot's. The mount is
settings.hardware.lidar (mount_x/y ahead/left of the robot centre, mount_yaw_deg from
robot forward, CCW), the same convention the drivers and the simulated world use."""
from __future__ import annotations

import math

from runtime.types import Pose


def lidar_mount(lidar_cfg) -> Pose:
    """The LiDAR's pose in the robot frame."""
    return Pose(float(lidar_cfg.mount_x), float(lidar_cfg.mount_y),
                math.radians(float(lidar_cfg.mount_yaw_deg)))


def lidar_pose(robot_pose: Pose, lidar_cfg) -> Pose:
    """World pose of the LiDAR when the robot is at robot_pose."""
    return robot_pose.compose(lidar_mount(lidar_cfg))


def robot_pose_from_lidar(lidar_world: Pose, lidar_cfg) -> Pose:
    """World pose of the robot given the LiDAR's (e.g. a scan matcher's correction)."""
    return lidar_world.compose(lidar_mount(lidar_cfg).inverse())
