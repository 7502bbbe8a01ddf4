"""RPLIDAR A1: the pty fake against the unmodified rplidar-roboticia protocol code, and the
driver's recovery (resync, overrun, unplug/replug, health error)."""
from __future__ import annotations

import asyncio
import math
import os
import time

import numpy as np
import pytest
import rplidar

from drivers.rplidar_a1 import LidarError, RplidarA1, open_lidar, probe
from drivers.sim.box_room import BoxRoom
from drivers.sim.lidar_fake import (RplidarFake, descriptor, encode_nodes, resample)
from runtime.clock import RealClock
from runtime.config import LidarConfig
from runtime.types import Pose

pytestmark = pytest.mark.timeout(60)


def room_source(room: BoxRoom):
    def source():
        s = room.lidar_scan(0.0)
        return s.angles, s.ranges
    return source


@pytest.fixture
def room():
    return BoxRoom(depth=4.0, width=3.0, pose=Pose(1.2, 1.0, 0.4))


@pytest.fixture
def fake(tmp_path, room):
    f = RplidarFake(room_source(room), str(tmp_path / "ttyLIDAR"), time_scale=3.0)
    f.start()
    yield f
    f.close()


def wait_for(cond, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def test_nodes_decode_with_the_library_parser():
    cw = np.array([0.0, 90.5, 359.98, 180.25])
    mm = np.array([1500.25, 0.0, 11999.75, 250.0])
    raw = encode_nodes(cw, mm, np.array([47, 0, 63, 10]))
    nodes = [rplidar._process_scan(raw[i:i + 5]) for i in range(0, len(raw), 5)]
    assert [n[0] for n in nodes] == [True, False, False, False]
    assert [n[1] for n in nodes] == [47, 0, 63, 10]
    assert np.allclose([n[2] for n in nodes], cw, atol=1 / 64)
    assert np.allclose([n[3] for n in nodes], mm, atol=0.25)
    # Descriptor: 30-bit length, mode in the top two bits, type last.
    assert descriptor(5, 1, 0x81) == bytes([0xA5, 0x5A, 5, 0, 0, 0x40, 0x81])
    assert descriptor(20, 0, 0x04) == bytes([0xA5, 0x5A, 20, 0, 0, 0, 0x04])


def test_resample_wraps_and_rejects_bad_input():
    a = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2])
    r = np.array([1.0, 2.0, 3.0, 4.0])
    out = resample(a, r, np.array([-0.1, 2 * np.pi - 0.1, np.pi / 2 + 0.1]))
    assert list(out) == [1.0, 1.0, 2.0]
    with pytest.raises(ValueError, match="equal"):
        resample(a, r[:2], a)


def test_fake_checks_the_serial_budget(tmp_path):
    src = lambda: (np.zeros(1), np.ones(1))
    with pytest.raises(ValueError, match="exceed"):
        RplidarFake(src, str(tmp_path / "x"), rate_hz=10.0, nodes_per_rev=360)
    RplidarFake(src, str(tmp_path / "x"), rate_hz=5.5, nodes_per_rev=360)  # 86 % of 115200


def test_unmodified_library_reads_info_and_health(fake):
    lidar = rplidar.RPLidar(fake.device_path)  # plain pyserial Serial on the pty
    try:
        info = lidar.get_info()
        assert info["model"] == 0x18 and info["firmware"] == (1, 29) and info["hardware"] == 7
        assert info["serialnumber"] == bytes(range(0x10, 0x20)).hex().upper()
        assert lidar.get_health() == ("Good", 0)
        fake.set_health(1, 0)
        assert lidar.get_health()[0] == "Warning"
    finally:
        lidar.disconnect()


def test_iter_scans_match_the_room_geometry(fake, room):
    lidar = open_lidar(fake.device_path)
    try:
        assert not fake.motor_running  # pyserial asserts DTR on open: motor stopped
        scans = []
        for scan in lidar.iter_scans():
            assert fake.motor_running  # iter_scans started it through DTR
            scans.append(scan)
            if len(scans) == 3:
                break
        lidar.stop()
        lidar.stop_motor()
        assert wait_for(lambda: not fake.motor_running)
    finally:
        lidar.disconnect()
    for scan in scans[1:]:  # the first may be partial (joined mid-revolution)
        assert 340 <= len(scan) <= 361
        q, cw, mm = (np.array(v, dtype=float) for v in zip(*scan))
        expected = room.lidar_ranges(-np.radians(cw))
        err = np.abs(mm / 1000.0 - expected)
        assert np.median(err) < 0.01
        assert np.percentile(err, 90) < 0.05
        assert (q > 0).all()


def test_motor_pwm_mode_and_no_nodes_while_motor_stopped(tmp_path, room):
    with RplidarFake(room_source(room), str(tmp_path / "ttyA2"), motor_control="pwm",
                     time_scale=3.0) as f:
        lidar = open_lidar(f.device_path)
        try:
            lidar.start()  # SCAN without the motor: acknowledged, but no nodes flow
            time.sleep(0.2)
            assert lidar._serial.in_waiting == 0
            lidar._set_pwm(660)
            assert wait_for(lambda: f.motor_running and lidar._serial.in_waiting > 50)
            lidar.stop()
            lidar._set_pwm(0)
            assert wait_for(lambda: not f.motor_running)
        finally:
            lidar.disconnect()


async def _scans(drv, n, timeout=3.0):
    return [await drv.next_scan(timeout=timeout) for _ in range(n)]


async def test_driver_streams_scans_in_the_lidar_frame(fake, room):
    drv = RplidarA1(LidarConfig(port=fake.device_path), RealClock())
    drv.start(asyncio.get_running_loop())
    try:
        scans = await _scans(drv, 3)
    finally:
        drv.close()
    assert wait_for(lambda: not fake.motor_running and not fake.scanning)  # STOP, motor off
    s = scans[-1]
    assert drv.status()["info"]["model"] == 0x18 and drv.status()["health"] == "Good"
    assert 340 <= len(s.angles) <= 361
    assert (s.angles >= -math.pi).all() and (s.angles < math.pi).all()
    ok = np.isfinite(s.ranges)
    err = np.abs(s.ranges[ok] - room.lidar_ranges(s.angles[ok]))
    assert np.median(err) < 0.01
    assert scans[0].stamp < scans[1].stamp < scans[2].stamp


async def test_driver_survives_unplug_mid_scan(fake):
    drv = RplidarA1(LidarConfig(port=fake.device_path), RealClock(), reconnect_s=0.1)
    drv.start(asyncio.get_running_loop())
    try:
        await _scans(drv, 2)
        fake.unplug()
        assert not os.path.exists(fake.device_path)
        await asyncio.sleep(0.5)
        assert drv.state in ("disconnected", "connecting")
        with pytest.raises(asyncio.TimeoutError):
            await drv.next_scan(timeout=0.3)
        fake.plug()
        scans = await _scans(drv, 2, timeout=5.0)
        assert len(scans[-1].angles) > 300
        assert drv.counters["reconnects"] >= 1
    finally:
        drv.close()


async def test_driver_resyncs_after_line_noise_and_overrun(fake):
    drv = RplidarA1(LidarConfig(port=fake.device_path), RealClock(), reconnect_s=0.1)
    drv.start(asyncio.get_running_loop())
    try:
        await _scans(drv, 1)
        fake.inject(b"\x03\x00")  # a torn node: every following node is misframed
        await _scans(drv, 2, timeout=5.0)
        assert drv.counters["resyncs"] >= 1
        # A burst far beyond the library's 3000-byte budget: it STOPs, flushes, rescans.
        before = fake.commands.count(0x20)
        fake.inject(encode_nodes(np.zeros(1000), np.full(1000, 1000.0), np.full(1000, 30),
                                 first_new=False))
        await _scans(drv, 2, timeout=5.0)
        assert fake.commands.count(0x20) > before
    finally:
        drv.close()


async def test_driver_reports_health_error_without_crashing(tmp_path, room):
    f = RplidarFake(room_source(room), str(tmp_path / "ttyBad"), time_scale=3.0,
                    health=(2, 0x8004), clears_on_reset=False)
    with f:
        drv = RplidarA1(LidarConfig(port=f.device_path), RealClock(), reconnect_s=5.0)
        drv.start(asyncio.get_running_loop())
        try:
            assert await asyncio.get_running_loop().run_in_executor(
                None, wait_for, lambda: "hardware failure" in drv.last_error, 6.0)
            assert 0x40 in f.commands  # it tried a core reset first
            assert not f.scanning
        finally:
            drv.close()


def test_probe_reports_info_and_missing_ports(fake, tmp_path):
    out = probe(fake.device_path)
    assert out["model"] == 0x18 and out["health"] == "Good" and out["firmware"] == "1.29"
    with pytest.raises(LidarError, match="does not exist"):
        probe(str(tmp_path / "nothing"))


def test_an_independent_decoder_reads_the_fake_too(fake, room):
    """pyrplidar (unmodified, its own protocol code) decodes the same stream."""
    pytest.importorskip("pyrplidar")
    import contextlib
    import io
    import socket
    from pyrplidar import PyRPlidar
    lidar = PyRPlidar()
    with contextlib.redirect_stdout(io.StringIO()):
        lidar.connect(port=fake.device_path, baudrate=115200, timeout=3)
    try:
        info = lidar.get_info()
        assert info.model == 0x18 and info.hardware == 7
        assert lidar.get_health().status == 0
        # pyrplidar drives DTR with an ioctl a pty lacks: send the line level out of band.
        s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        s.sendto(b"0", fake.device_path + ".dtr")
        s.close()
        gen = lidar.start_scan()()
        nodes = [next(gen) for _ in range(800)]
        lidar.stop()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            lidar.disconnect()
    starts = [i for i, m in enumerate(nodes) if m.start_flag]
    assert len(starts) >= 2 and starts[1] - starts[0] == 360
    rev = [m for m in nodes[starts[0]:starts[1]] if m.distance > 0]
    cw = np.array([m.angle for m in rev])
    mm = np.array([m.distance for m in rev])
    err = np.abs(mm / 1000.0 - room.lidar_ranges(-np.radians(cw)))
    assert np.median(err) < 0.01


def test_a_second_opener_cannot_disturb_a_running_driver(fake):
    lidar = open_lidar(fake.device_path)
    try:
        with pytest.raises(LidarError, match="exclusively lock"):
            probe(fake.device_path)
    finally:
        lidar.disconnect()
    assert probe(fake.device_path)["health"] == "Good"  # free again


def test_raw_protocol_samplerate_checksum_and_reset_banner(fake):
    import serial
    import struct
    from drivers.sim.lidar_fake import BOOT_BANNER
    ser = serial.Serial(fake.device_path, 115200, timeout=1.0)
    try:
        ser.write(b"\xA5\x59")  # GET_SAMPLERATE
        desc = ser.read(7)
        assert desc == bytes([0xA5, 0x5A, 4, 0, 0, 0, 0x15])
        t_std, t_exp = struct.unpack("<HH", ser.read(4))
        assert t_std == round(1e6 / (5.5 * 360))  # ~505 us per sample
        bad = fake.stats["bad_requests"]
        ser.write(b"\xA5\xF0\x02\x94\x02\x00")  # MOTOR_PWM 660 with a wrong checksum
        time.sleep(0.1)
        assert fake.stats["bad_requests"] == bad + 1 and fake.pwm == 0
        ser.write(b"\xA5\xF0\x02\x94\x02" + bytes([0xA5 ^ 0xF0 ^ 0x02 ^ 0x94 ^ 0x02]))
        assert wait_for(lambda: fake.pwm == 660)
        assert not fake.motor_running  # an A1 ignores PWM: its motor follows DTR
        ser.write(b"\xA5\x40")  # RESET: the core reboots and prints its banner
        assert ser.read(len(BOOT_BANNER)) == BOOT_BANNER
    finally:
        ser.close()


async def test_driver_recovers_from_a_garbled_scan_descriptor(fake):
    fake.garble_descriptors(2)
    drv = RplidarA1(LidarConfig(port=fake.device_path), RealClock(), reconnect_s=0.1)
    drv.start(asyncio.get_running_loop())
    try:
        s = await drv.next_scan(timeout=8.0)
        assert len(s.angles) > 300
        assert drv.counters["resyncs"] >= 2
        assert "descriptor" in drv.last_error
    finally:
        drv.close()
