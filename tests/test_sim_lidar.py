"""LiDAR model against hand-computed geometry, the scan plane, and the noise model."""
import math

import numpy as np
import pytest

from drivers.sim.simple_scenes import room_scene
from drivers.sim.world import SimWorld
from runtime.config import Settings
from runtime.types import Pose


def _world(scene, pose, noise=False, settings=None):
    return SimWorld(scene, rng_seed=1, noise=noise, settings=settings or Settings(), pose=pose)


def _box_ranges(ox, oy, world_angles, x0, y0, x1, y1):
    """Distance from (ox, oy) to the inside of the rectangle [x0, x1] x [y0, y1]."""
    c, s = np.cos(world_angles), np.sin(world_angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 1e-12, (x1 - ox) / c, np.where(c < -1e-12, (x0 - ox) / c, np.inf))
        ty = np.where(s > 1e-12, (y1 - oy) / s, np.where(s < -1e-12, (y0 - oy) / s, np.inf))
    return np.minimum(tx, ty)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.2])
def test_empty_room_ranges_match_geometry(theta):
    s = Settings()
    s.hardware.lidar.mount_x = 0.05
    s.hardware.lidar.mount_y = -0.02
    scene = room_scene(depth=4.0, width=3.0, thickness=0.1)
    pose = Pose(1.2, 0.9, theta)
    scan = _world(scene, pose, settings=s).lidar_scan(1.5)
    assert scan.stamp == 1.5 and len(scan.angles) == 360
    assert np.all(np.diff(scan.angles) > 0) and 0 <= scan.angles[0] < scan.angles[-1] < 2 * math.pi
    # The LiDAR frame: mounted 5 cm ahead, 2 cm right, zero angle facing backwards (180 deg).
    ox, oy = pose.transform_point(0.05, -0.02)
    world = pose.theta + math.pi + scan.angles
    expect = _box_ranges(ox, oy, world, 0.05, 0.05, 3.95, 2.95)
    np.testing.assert_allclose(scan.ranges, expect, atol=1e-9)
    assert np.all(scan.quality > 0)


def test_beam_straight_ahead_and_behind():
    scene = room_scene(depth=4.0, width=3.0)
    scan = _world(scene, Pose(1.0, 1.5, 0.0)).lidar_scan(0.0)
    # local 0 deg looks backwards (mount_yaw 180): wall at x = 0.05.
    assert scan.ranges[0] == pytest.approx(0.95)
    assert scan.ranges[180] == pytest.approx(2.95)     # robot forward
    assert scan.ranges[270] == pytest.approx(1.45)     # local 270 = robot left (+y)


def test_cylinder_is_hit_at_its_surface_and_low_objects_are_not_seen():
    scene = room_scene(depth=4.0, width=3.0, objects=[
        dict(name="potted plant", pos=(3.0, 1.0), size=(0.4, 0.4, 0.8), shape="cylinder"),
        dict(name="sports ball", pos=(2.0, 1.0), size=(0.12, 0.12, 0.12), shape="cylinder"),
    ])
    scan = _world(scene, Pose(1.0, 1.0, 0.0)).lidar_scan(0.0)
    # The ball (12 cm tall) is under the 18 cm scan plane: the beam reaches the plant.
    assert scan.ranges[180] == pytest.approx(3.0 - 0.2 - 1.0, abs=1e-9)


def test_table_shows_only_its_legs():
    table = dict(name="dining table", pos=(2.0, 2.0), size=(1.0, 0.6, 0.75), shape="legs")
    scene = room_scene(depth=4.0, width=3.0, objects=[table])
    # Leg centres: inset 1.5 r (r = 2.5 cm) from the corners.
    leg_x, leg_y = 2.0 - (0.5 - 0.0375), 2.0 - (0.3 - 0.0375)
    on_leg = _world(scene, Pose(1.0, leg_y, 0.0)).lidar_scan(0.0)
    assert on_leg.ranges[180] == pytest.approx(leg_x - 0.025 - 1.0, abs=1e-9)
    between = _world(scene, Pose(1.0, 2.0, 0.0)).lidar_scan(0.0)
    assert between.ranges[180] == pytest.approx(2.95, abs=1e-9)   # under the top


def test_out_of_range_is_inf_with_zero_quality():
    s = Settings()
    s.hardware.lidar.range_max = 2.0
    scene = room_scene(depth=8.0, width=3.0)
    scan = _world(scene, Pose(1.0, 1.5, 0.0), settings=s).lidar_scan(0.0)
    assert math.isinf(scan.ranges[180]) and scan.quality[180] == 0
    assert scan.ranges[0] == pytest.approx(0.95)
    assert not scan.valid[180] and scan.valid[0]


def test_noise_is_about_one_percent_with_few_dropouts():
    scene = room_scene(depth=4.0, width=3.0)
    pose = Pose(1.2, 0.9, 0.3)
    world = _world(scene, pose, noise=True)
    errs, drops, total = [], 0, 0
    for k in range(40):
        scan = world.lidar_scan(k * 0.18)
        ox, oy = pose.transform_point(0.0, 0.0)
        expect = _box_ranges(ox, oy, pose.theta + math.pi + scan.angles, 0.05, 0.05, 3.95, 2.95)
        ok = np.isfinite(scan.ranges)
        assert np.all((scan.quality > 0) == ok)
        errs.append((scan.ranges[ok] - expect[ok]) / expect[ok])
        drops += int((~ok).sum())
        total += len(ok)
    rel = np.concatenate(errs)
    assert 0.006 < rel.std() < 0.016
    assert abs(rel.mean()) < 0.002
    assert 0.002 < drops / total < 0.08
    # Start angles differ from one revolution to the next (the A1 is not synchronised).
    a = [world.lidar_scan(0.0).angles[0] for _ in range(3)]
    assert len(set(a)) == 3
