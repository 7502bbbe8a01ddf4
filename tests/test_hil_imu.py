"""The IMU over the HIL rig: HardwareRobot's gyro yaw agrees with the turn the world made,
a disagreement reaches the caller as a marked result, and an I2C outage longer than the
chip's FIFO is reported as "imu unavailable", never as a disagreement.

Real time and the shared CPU: a primitive the IMU could not cover (a starved reader whose
FIFO overflowed) is allowed to report "imu unavailable"; what is never allowed is a
finite imu_yaw that is wrong."""
from __future__ import annotations

import asyncio
import math
import time

import pytest

from runtime.clock import RealClock
from runtime.config import Settings
from runtime.hardware_robot import HardwareRobot
from runtime.primitive_limits import IMU_DISAGREES, IMU_UNAVAILABLE, imu_disagrees
from runtime.types import Outcome, Primitive, wrap_angle

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(180)]


def _settings():
    s = Settings()
    s.hardware.backend = "sim"
    s.sim.scene_seed = 2003            # the apartment of the report (96.5..121 deg read)
    s.hardware.camera.source = "sim"
    return s


@pytest.fixture
async def robot():
    s = _settings()
    r = HardwareRobot(s, RealClock(s.sim.time_scale))
    await r.start()
    yield r
    await r.close()


async def _turn(robot, deg):
    world = robot.rig.world
    th0 = world.pose.theta
    res = await robot.execute(Primitive.rotate(math.radians(deg)))
    return res, wrap_angle(world.pose.theta - th0)


async def test_imu_yaw_agrees_with_the_world_within_2_deg_per_turn(robot):
    measured = 0
    for deg in (90, -90, 90, -90, 90, -90):
        res, turned = await _turn(robot, deg)
        assert res.outcome is Outcome.DONE, res
        if math.isnan(res.imu_yaw):
            assert IMU_UNAVAILABLE in res.detail and not imu_disagrees(res), res.detail
            continue
        measured += 1
        err = math.degrees(abs(res.imu_yaw - turned))
        assert err <= 2.0, (deg, math.degrees(res.imu_yaw), math.degrees(turned), res.detail)
        # The marker says exactly whether the gyro disagrees with the wheels.
        off = abs(res.imu_yaw - res.odom.theta) > math.radians(
            robot.settings.nav.imu_tolerance_deg)
        assert imu_disagrees(res) == off, res.detail
    assert measured >= 2, "the IMU covered fewer than 2 of 6 turns"


async def test_an_i2c_outage_is_imu_unavailable_not_a_disagreement(robot):
    world = robot.rig.world
    th0 = world.pose.theta
    task = asyncio.ensure_future(robot.execute(Primitive.rotate(math.radians(-90))))
    for _ in range(400):
        if abs(wrap_angle(world.pose.theta - th0)) > 0.2:
            break
        await asyncio.sleep(0.005)
    # Longer than the chip's FIFO holds (36 samples, 0.36 s): samples are lost.
    robot.rig.imu_bus.fail_until(time.monotonic() + 0.7)
    res = await task
    assert res.outcome is Outcome.DONE, res
    assert math.isnan(res.imu_yaw), res
    assert IMU_UNAVAILABLE in res.detail and IMU_DISAGREES not in res.detail, res.detail
    # The IMU recovers and validates the next primitive again.
    await asyncio.sleep(0.3)
    for _ in range(3):
        res, turned = await _turn(robot, 90)
        if not math.isnan(res.imu_yaw):
            assert math.degrees(abs(res.imu_yaw - turned)) <= 2.0, res
            break
    else:
        pytest.fail("the IMU never came back after the outage: %s" % res.detail)
    assert robot.health()["imu"]["state"] == "ok"
