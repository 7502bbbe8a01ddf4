"""HIL rig over the simulated apartment: the real drivers read the fakes, and what they
read matches the world (LiDAR geometry, IMU at rest and turning, rendered frames)."""
from __future__ import annotations

import asyncio
import math
import threading
import time

import numpy as np
import pytest

from drivers.imx219 import Camera
from drivers.mpu9250 import Mpu9250
from drivers.rplidar_a1 import RplidarA1
from drivers.sim.hil import HilRig
from runtime.clock import RealClock
from runtime.config import Settings

pytestmark = [pytest.mark.hil, pytest.mark.timeout(90)]


@pytest.fixture(scope="module")
def rig():
    s = Settings()
    s.sim.noise = False
    s.sim.scene_seed = 3
    s.hardware.camera.width, s.hardware.camera.height = 160, 120
    r = HilRig(s, firmware=False).start()
    yield r
    r.close()


def test_lidar_driver_sees_the_apartment(rig):
    async def go():
        drv = RplidarA1(rig.settings.hardware.lidar, RealClock(), port=rig.lidar_port)
        drv.start(asyncio.get_running_loop())
        try:
            await drv.next_scan(timeout=5.0)
            return await drv.next_scan(timeout=5.0)
        finally:
            drv.close()

    scan = asyncio.run(go())
    truth = rig.world.lidar_scan(0.0)
    ok = np.isfinite(scan.ranges)
    assert ok.sum() > 200
    # Each driver beam against the world's nearest beam at the same LiDAR-frame angle.
    ta = np.mod(truth.angles, 2 * math.pi)
    idx = np.argmin(np.abs(np.angle(np.exp(1j * (np.mod(scan.angles[ok], 2 * math.pi)[:, None]
                                                  - ta[None, :])))), axis=1)
    err = np.abs(scan.ranges[ok] - truth.ranges[idx])
    fin = np.isfinite(err)
    assert np.median(err[fin]) < 0.01


def test_imu_reads_rest_and_the_turn_the_plant_link_makes(rig):
    imu = Mpu9250(rig.imu_bus, rig.settings.hardware.imu)
    imu.configure()
    time.sleep(0.05)
    rest = imu.sample(0.0)
    assert np.linalg.norm(rest.accel) == pytest.approx(9.81, abs=0.15)
    assert abs(rest.gyro[2]) < math.radians(2.0)  # world bias is zero with noise off
    truth_mag = rig.world.magnetic_field(rig.world.pose.x, rig.world.pose.y,
                                         rig.world.pose.theta)
    assert np.allclose(rest.mag, truth_mag, atol=0.5)
    # Turn in place at 1 rad/s through the same callback the firmware's ticks use.
    stop = threading.Event()
    theta0 = rig.world.pose.theta

    def wheels():
        d = 0.5 * rig.settings.robot.wheel_base * 1.0 * 0.01  # 10 ms ticks at 1 rad/s
        while not stop.is_set():
            rig._apply(-d, d)
            time.sleep(0.01)
    t = threading.Thread(target=wheels)
    t.start()
    try:
        time.sleep(0.3)
        rates = []
        for _ in range(20):
            time.sleep(0.011)
            rates.append(imu.sample(0.0).gyro[2])
    finally:
        stop.set()
        t.join()
    turned = rig.world.pose.theta - theta0
    assert turned > 0.2
    assert np.median(rates) == pytest.approx(1.0, rel=0.2)
    time.sleep(0.3)  # no ticks: the rig rests the wheels
    assert abs(imu.sample(0.0).gyro[2]) < math.radians(2.0)


def test_camera_driver_reads_rendered_frames(rig):
    async def go():
        cam = Camera(rig.settings.hardware.camera, RealClock(), argv=rig.camera_argv())
        cam.start(asyncio.get_running_loop())
        try:
            return await cam.next_frame(timeout=10.0)
        finally:
            cam.close()

    frame = asyncio.run(go())
    assert frame.image.shape == (120, 160, 3)
    expected = rig.world.render_frame(160, 120)
    assert np.abs(frame.image.astype(int) - expected.astype(int)).mean() < 1.0
    assert rig.frames.served >= 1


def test_a_slow_frame_does_not_hold_the_imu_and_plant_link_back():
    """The frame server draws outside the world lock: while one frame takes 0.5 s, the
    IMU fake's reads and the plant link's ticks (which take the lock every sample and
    every control tick) still run at once. Drawn under the lock, each waited the 0.5 s."""
    from drivers.sim.box_room import BoxRoom

    class SlowRoom(BoxRoom):
        def render_frame(self, width, height, pose=None):
            started.set()
            time.sleep(0.5)
            return super().render_frame(width, height, pose=pose)

    started = threading.Event()
    r = HilRig(Settings(), SlowRoom(), firmware=False)
    try:
        t = threading.Thread(target=r._render, args=(32, 24))
        t.start()
        assert started.wait(2.0)
        t0 = time.monotonic()
        r._imu_source()
        r._apply(0.0, 0.0)
        waited = time.monotonic() - t0
        t.join()
    finally:
        r.close()
    assert waited < 0.2
