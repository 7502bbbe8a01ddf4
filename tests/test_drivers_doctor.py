"""grip doctor's device rows go through the drivers, and never hang or crash."""
from __future__ import annotations

import os
import pty
import time
import tty

import pytest

from drivers.sim.box_room import BoxRoom
from drivers.sim.lidar_fake import RplidarFake
from runtime.config import Settings
from runtime.doctor import FAIL, MISSING, OK, check_i2c, check_lidar, run_checks

pytestmark = pytest.mark.timeout(60)


def test_lidar_rows_report_info_and_health(tmp_path):
    room = BoxRoom()
    src = lambda: (room.lidar_scan(0).angles, room.lidar_scan(0).ranges)
    s = Settings()
    with RplidarFake(src, str(tmp_path / "ttyL"), health=(1, 0x21)) as fake:
        s.hardware.lidar.port = fake.device_path
        port, dev = check_lidar(s)
    assert port.status == OK
    assert dev.status == OK and "model 24" in dev.detail and "firmware 1.29" in dev.detail
    assert "0x0021" in dev.hint  # health Warning is shown
    s.hardware.lidar.port = str(tmp_path / "gone")
    assert [r.status for r in check_lidar(s)] == [MISSING, MISSING]


def test_a_silent_serial_device_fails_within_the_deadline():
    master, slave = pty.openpty()  # a serial device that never answers
    tty.setraw(slave)
    s = Settings()
    s.hardware.lidar.port = os.ttyname(slave)
    t0 = time.monotonic()
    try:
        _, dev = check_lidar(s)
    finally:
        os.close(master)
        os.close(slave)
    assert dev.status == FAIL and "no RPLIDAR reply" in dev.detail
    assert time.monotonic() - t0 < 15.0  # bounded, not a hang


def test_sim_backend_checks_the_fakes_through_the_drivers():
    s = Settings()
    s.hardware.backend = "sim"
    s.hardware.camera.width, s.hardware.camera.height = 64, 48
    rows = {r.name: r for r in run_checks(s)}
    assert rows["hil rig"].status == OK
    assert rows["lidar"].status == OK and "health Good" in rows["lidar"].detail
    assert rows["imu who_am_i"].status == OK and "0x71" in rows["imu who_am_i"].detail
    assert rows["camera"].status == OK and "64x48" in rows["camera"].detail


def test_i2c_rows_without_a_bus():
    s = Settings()
    s.hardware.imu.i2c_bus = 63
    rows = check_i2c(s)
    assert [r.status for r in rows] == [MISSING, MISSING] and "/dev/i2c-63" in rows[0].detail
