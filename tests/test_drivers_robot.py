"""HardwareRobot without hardware: clear errors, nothing left running, no motion."""
from __future__ import annotations

import threading

import pytest

from runtime.clock import RealClock
from runtime.config import Settings
from runtime.hardware_robot import HardwareRobot
from runtime.robot import RobotError
from runtime.types import Outcome, Primitive

pytestmark = pytest.mark.timeout(60)


def missing_devices(tmp_path) -> Settings:
    s = Settings()
    s.hardware.lidar.port = str(tmp_path / "ttyUSB9")
    s.hardware.rp2040.port = str(tmp_path / "ttyACM9")
    s.hardware.imu.i2c_bus = 63
    s.hardware.camera.source = "file"
    s.hardware.camera.device = str(tmp_path / "none.mp4")
    return s


async def test_missing_motor_board_fails_start_and_cleans_up(tmp_path):
    before = {t.name for t in threading.enumerate()}
    robot = HardwareRobot(missing_devices(tmp_path), RealClock())
    with pytest.raises(RobotError, match="RP2040 motor board on .*ttyACM9 not reachable"):
        await robot.start()
    assert "imu" in robot.errors and "i2c-63" in robot.errors["imu"]
    res = await robot.execute(Primitive.forward(0.1))  # never moves: an ERROR outcome
    assert res.outcome is Outcome.ERROR and "not started" in res.detail
    await robot.close()  # idempotent
    left = {t.name for t in threading.enumerate()} - before
    assert not left & {"rplidar", "camera", "mpu9250"}


async def test_sensor_calls_before_start_are_named_errors(tmp_path):
    robot = HardwareRobot(missing_devices(tmp_path), RealClock())
    with pytest.raises(RobotError, match="LiDAR"):
        await robot.next_scan(timeout=0.1)
    with pytest.raises(RobotError, match="camera"):
        await robot.next_frame(timeout=0.1)
    assert robot.imu_since(0.0) == []
    assert robot.health()["imu"]["state"] == "absent"


async def test_a_virtual_clock_is_refused(tmp_path):
    from runtime.clock import VirtualClock
    robot = HardwareRobot(missing_devices(tmp_path), VirtualClock())
    with pytest.raises(RobotError, match="RealClock"):
        await robot.start()
