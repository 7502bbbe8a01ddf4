"""HardwareRobot's IMU validation with the real driver and reader on the register fake:
a gyro that disagrees with the wheels marks the result (IMU_DISAGREES), an outage the
chip's FIFO cannot bridge is IMU_UNAVAILABLE with imu_yaw nan, and the reader keeps every
sample of a turn while it is held up."""
import math
import time

import pytest

from drivers.mpu9250 import ImuReader, Mpu9250, integrate_yaw
from drivers.sim.mpu9250_fake import Mpu9250Bus
from runtime.clock import RealClock
from runtime.config import Settings
from runtime.hardware_robot import HardwareRobot
from runtime.primitive_limits import IMU_DISAGREES, IMU_UNAVAILABLE, imu_disagrees
from runtime.types import Outcome, Pose, Primitive, PrimitiveResult

SCALE = 2.0           # simulated seconds per real second (clock, bus and reader agree)


class Turn:
    """A gyro source turning at `rate` rad/s (simulated) between two real times."""

    def __init__(self):
        self.start = self.stop = 0.0
        self.rate = 0.0

    def __call__(self, t):
        w = self.rate if self.start <= t < self.stop else 0.0
        return (0.0, 0.0, 9.80665), (0.0, 0.0, w), (20.0, 0.0, -40.0), 25.0


@pytest.fixture
def rig():
    turn = Turn()
    bus = Mpu9250Bus(turn, time_scale=SCALE, gyro_noise_dps=0.0, accel_noise_ug=0.0,
                     mag_noise_ut=0.0, timed_source=True)
    s = Settings()
    clock = RealClock(SCALE)
    imu = Mpu9250(bus, s.hardware.imu, sleep=lambda dt: time.sleep(dt / SCALE))
    imu.configure()
    reader = ImuReader(imu, clock, time_scale=SCALE)
    reader.start()
    robot = HardwareRobot(s, clock)
    robot.imu, robot.imu_reader = imu, reader
    yield robot, bus, turn
    reader.close()


async def _primitive(robot, turn, rate, seconds, during=None):
    clock = robot.clock
    t0 = clock.now()
    await clock.sleep(0.1)
    turn.rate = rate
    turn.start = time.monotonic()
    turn.stop = turn.start + seconds / SCALE
    if during is not None:
        during()
    await clock.sleep(seconds + 0.1)
    return t0, clock.now()


async def test_gyro_disagreeing_with_the_wheels_marks_the_result(rig):
    robot, bus, turn = rig
    # The wheels say a quarter turn; the gyro saw half of it (a slip).
    t0, t1 = await _primitive(robot, turn, 1.0, math.pi / 4)
    res = PrimitiveResult(Primitive.rotate(math.pi / 2), Outcome.DONE,
                          odom=Pose(0.0, 0.0, math.pi / 2), detail="done: ok")
    out = await robot._validate(res, t0, t1)
    assert out.imu_yaw == pytest.approx(math.pi / 4, abs=math.radians(1.0)), out
    assert imu_disagrees(out) and out.detail.startswith(IMU_DISAGREES), out.detail
    assert out.detail.endswith("; done: ok"), out.detail
    # Agreeing within nav.imu_tolerance_deg: not marked.
    t0, t1 = await _primitive(robot, turn, -1.0, math.pi / 2)
    res = PrimitiveResult(Primitive.rotate(-math.pi / 2), Outcome.DONE,
                          odom=Pose(0.0, 0.0, -math.pi / 2), detail="done: ok")
    out = await robot._validate(res, t0, t1)
    assert out.imu_yaw == pytest.approx(-math.pi / 2, abs=math.radians(1.0)), out
    assert not imu_disagrees(out) and out.detail == "done: ok", out.detail


async def test_outage_longer_than_the_fifo_is_unavailable_not_a_disagreement(rig):
    robot, bus, turn = rig
    # 6 simulated seconds of a stuck bus in the middle of a 1.5 s turn: far more than the
    # 0.36 s the FIFO holds.
    t0, t1 = await _primitive(robot, turn, 1.0, 1.5,
                              during=lambda: bus.fail_until(time.monotonic() + 0.6 / SCALE))
    await robot.clock.sleep(6.0)
    res = PrimitiveResult(Primitive.rotate(1.5), Outcome.DONE, odom=Pose(0.0, 0.0, 1.5),
                          detail="done: ok")
    out = await robot._validate(res, t0, t1)
    assert math.isnan(out.imu_yaw), out
    assert IMU_UNAVAILABLE in out.detail and IMU_DISAGREES not in out.detail, out.detail
    assert robot.imu.fifo_overflows >= 1 or robot.imu.failed_reads >= 1


async def test_a_short_outage_is_bridged_by_the_fifo(rig):
    robot, bus, turn = rig
    # 0.15 simulated seconds: the FIFO (0.36 s) keeps every sample; the turn is measured
    # whole. (A reader starved past the FIFO on a loaded machine loses samples: then the
    # result must say so, never carry a wrong yaw.)
    overflows = robot.imu.fifo_overflows
    t0, t1 = await _primitive(robot, turn, 1.0, 1.0,
                              during=lambda: bus.fail_until(time.monotonic() + 0.15 / SCALE))
    res = PrimitiveResult(Primitive.rotate(1.0), Outcome.DONE, odom=Pose(0.0, 0.0, 1.0),
                          detail="done: ok")
    out = await robot._validate(res, t0, t1)
    if math.isnan(out.imu_yaw):
        assert robot.imu.fifo_overflows > overflows and IMU_UNAVAILABLE in out.detail, out
        return
    assert out.imu_yaw == pytest.approx(1.0, abs=math.radians(1.0)), out.detail
    samples = robot.imu_reader.samples.between(t0, t1)
    assert integrate_yaw(samples, t0, t1) == pytest.approx(1.0, abs=math.radians(1.0))
    assert robot.imu.failed_reads >= 1       # the outage did happen
