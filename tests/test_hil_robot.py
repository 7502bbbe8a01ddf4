"""End to end over the fakes: HardwareRobot (the four real drivers) on the HIL rig, the
firmware running in MicroPython with its plant link to the simulated apartment."""
from __future__ import annotations

import asyncio
import math

import pytest

from runtime.clock import RealClock
from runtime.config import Settings
from runtime.hardware_robot import HardwareRobot
from runtime.primitive_limits import IMU_UNAVAILABLE, PrimitiveLimits, check_primitive
from runtime.types import Outcome, Primitive, wrap_angle

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(120)]


def _imu_agrees(res, turned):
    """The gyro yaw is the world's turn within 2 deg, or (a reader starved past the
    chip's FIFO on a loaded machine) reported unavailable: never a wrong number."""
    if math.isnan(res.imu_yaw):
        assert IMU_UNAVAILABLE in res.detail, res.detail
    else:
        assert res.imu_yaw == pytest.approx(turned, abs=math.radians(2.0)), res


async def test_hardware_robot_moves_the_world_and_streams_sensors():
    s = Settings()
    s.hardware.backend = "sim"
    s.sim.scene_seed = 1
    s.sim.noise = False
    s.sim.time_scale = 2.0
    s.hardware.imu.calibration_s = 1.0
    s.hardware.camera.width, s.hardware.camera.height = 160, 120
    clock = RealClock(time_scale=s.sim.time_scale)
    robot = HardwareRobot(s, clock)
    await robot.start()
    try:
        world = robot.rig.world
        scan = await robot.next_scan(timeout=10.0)
        assert len(scan.angles) > 300 and scan.valid.sum() > 100
        frame = await robot.next_frame(timeout=10.0)
        assert frame.image.shape == (120, 160, 3)

        p0 = world.pose
        res = await robot.execute(Primitive.forward(0.10))
        p1 = world.pose
        assert res.outcome is Outcome.DONE, res.detail
        moved = p1.relative_to(p0)
        assert moved.x == pytest.approx(0.10, abs=0.02) and abs(moved.y) < 0.02
        assert res.odom.x == pytest.approx(0.10, abs=0.02)
        _imu_agrees(res, wrap_angle(p1.theta - p0.theta))

        t_rot = clock.now()
        res = await robot.execute(Primitive.rotate(math.pi / 2))
        p2 = world.pose
        assert res.outcome is Outcome.DONE, res.detail
        assert wrap_angle(p2.theta - p1.theta) == pytest.approx(math.pi / 2, abs=math.radians(8))
        # The IMU saw the turn the world made (gyro integrated over the primitive).
        _imu_agrees(res, wrap_angle(p2.theta - p1.theta))
        samples = robot.imu_since(t_rot)
        assert len(samples) > 20
        assert max(s.gyro[2] for s in samples) > 0.5  # rad/s during the turn

        # Refused exactly as SimRobot refuses it (one validator), and nothing moves.
        limits = PrimitiveLimits.from_nav(s.nav)
        for bad in (Primitive.forward(1.5), Primitive.rotate(4.0), Primitive.forward(0.0)):
            res = await robot.execute(bad)
            assert res.outcome is Outcome.ERROR, res
            assert res.detail == "rejected: " + check_primitive(bad, limits), res.detail
        assert world.pose == p2

        # Cancelling a running primitive stops the wheels (the link sends STOP).
        task = asyncio.ensure_future(robot.execute(Primitive.rotate(math.pi)))
        for _ in range(200):
            if abs(wrap_angle(world.pose.theta - p2.theta)) > 0.3:
                break
            await asyncio.sleep(0.02)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await asyncio.sleep(0.4)
        p3 = world.pose
        await asyncio.sleep(0.4)
        assert world.pose == p3, "still turning after the cancel"
        assert 0.3 < abs(wrap_angle(p3.theta - p2.theta)) < math.pi - 0.5

        after = await robot.next_scan(timeout=10.0)
        assert after.stamp > scan.stamp
        h = robot.health()
        assert h["lidar"]["state"] == "scanning" and h["imu"]["state"] == "ok"
        assert h["camera"]["state"] == "streaming" and h["rig"]["plant_ticks"] > 0
    finally:
        await robot.close()
    assert robot.rig.lidar is None  # the rig was torn down with the robot
