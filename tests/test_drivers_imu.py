"""MPU-9250: the driver (unchanged smbus2 code path) against the register fake."""
from __future__ import annotations

import errno
import math
import time

import numpy as np
import pytest

from drivers.mpu9250 import (HeadingIntegrator, ImuError, ImuReader, Mpu9250, integrate_yaw)
from drivers.sim.box_room import EARTH_FIELD_UT, GRAVITY
from drivers.sim.mpu9250_fake import (AK8963_ADDR, GYRO_CONFIG, INT_STATUS, WHO_AM_I,
                                      Mpu9250Bus)
from runtime.clock import RealClock
from runtime.config import ImuConfig

pytestmark = pytest.mark.timeout(60)


class Motion:
    """Physical truth the fake reads: still robot at heading `theta`, turning at `wz`."""

    def __init__(self, theta=0.0, wz=0.0, temp=24.0):
        self.theta, self.wz, self.temp = theta, wz, temp
        self.mag_scale = 1.0

    def __call__(self):
        c, s = math.cos(self.theta), math.sin(self.theta)
        bx, by, bz = (v * self.mag_scale for v in EARTH_FIELD_UT)
        return ((0.0, 0.0, GRAVITY), (0.0, 0.0, self.wz),
                (c * bx + s * by, -s * bx + c * by, bz), self.temp)


class SimTime:
    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += dt


def make(cfg=None, motion=None, **kw):
    st = SimTime()
    motion = motion or Motion()
    bus = Mpu9250Bus(motion, now=st.now, **kw)
    imu = Mpu9250(bus, cfg or ImuConfig(), sleep=st.sleep)
    return imu, bus, st, motion


def samples(imu, st, n, dt=None):
    dt = dt or 1.0 / imu.rate_hz
    out = []
    for _ in range(n):
        st.sleep(dt)
        assert imu.data_ready()
        out.append(imu.sample(st.t))
    return out


def test_configure_writes_the_register_map():
    imu, bus, st, _ = make(ImuConfig(rate_hz=200, gyro_range_dps=1000, accel_range_g=8,
                                     dlpf_hz=20))
    imu.configure()
    regs = bus.snapshot()
    assert regs["PWR_MGMT_1"] == 0x01 and regs["CONFIG"] == 4 and regs["SMPLRT_DIV"] == 4
    assert regs["GYRO_CONFIG"] == 2 << 3 and regs["ACCEL_CONFIG"] == 2 << 3
    assert regs["INT_PIN_CFG"] & 0x02 and regs["AK_CNTL1"] == 0x16
    assert imu.who_am_i == 0x71 and imu.rate_hz == 200.0
    assert imu.mag_adjust == pytest.approx(tuple((a - 128) / 256 + 1 for a in bus.asa))


def test_at_rest_reads_one_g_still_gyro_mag_and_temperature():
    imu, bus, st, motion = make(motion=Motion(theta=0.7, temp=31.5),
                                gyro_bias=(0.01, -0.02, 0.008))
    imu.configure()
    imu.calibrate_gyro(1.0)
    assert imu.gyro_bias[2] == pytest.approx(0.008, abs=0.002)
    ss = samples(imu, st, 50)
    acc = np.array([s.accel for s in ss]).mean(axis=0)
    gyr = np.array([s.gyro for s in ss]).mean(axis=0)
    assert np.linalg.norm(acc) == pytest.approx(GRAVITY, rel=0.01)
    assert acc[2] == pytest.approx(GRAVITY, rel=0.01)
    assert np.abs(gyr).max() < math.radians(0.2)
    assert ss[-1].temperature == pytest.approx(31.5, abs=0.05)
    mags = np.array([s.mag for s in ss if s.mag is not None])
    assert len(mags) >= 40  # continuous 100 Hz
    m = mags.mean(axis=0)
    truth = np.array(motion()[2])
    assert np.allclose(m, truth, atol=0.5)  # ASA and the AK8963 axis swap undone
    assert math.atan2(-m[1], m[0]) == pytest.approx(0.7, abs=0.03)  # compass heading


def test_gyro_reads_the_turn_rate_and_heading_integrates():
    motion = Motion()
    imu, bus, st, _ = make(motion=motion)
    imu.configure()
    motion.wz = 1.2  # rad/s CCW: ~69 deg/s, inside +-500
    ss = samples(imu, st, 100)  # 1 s
    assert np.mean([s.gyro[2] for s in ss[10:]]) == pytest.approx(1.2, rel=0.01)
    h = HeadingIntegrator()
    for s in ss:
        h.add(s)
    assert h.heading == pytest.approx(1.2 * (ss[-1].stamp - ss[0].stamp), rel=0.03)
    assert integrate_yaw(ss, ss[0].stamp, ss[-1].stamp) == pytest.approx(h.heading, rel=1e-6)


def test_full_scale_ranges_scale_and_saturate():
    for rng in (250, 2000):
        motion = Motion(wz=math.radians(200))
        imu, _, st, _ = make(ImuConfig(gyro_range_dps=rng), motion)
        imu.configure()
        ss = samples(imu, st, 30)
        assert math.degrees(ss[-1].gyro[2]) == pytest.approx(200, rel=0.01)
    motion = Motion(wz=math.radians(400))  # beyond +-250 deg/s
    imu, _, st, _ = make(ImuConfig(gyro_range_dps=250), motion)
    imu.configure()
    assert math.degrees(samples(imu, st, 30)[-1].gyro[2]) == pytest.approx(32767 / 131, rel=1e-3)


def test_data_ready_clears_on_read_and_sleep_freezes():
    imu, bus, st, _ = make()
    imu.configure()
    st.sleep(0.011)
    assert bus.read_byte_data(0x68, INT_STATUS) & 1
    assert not bus.read_byte_data(0x68, INT_STATUS) & 1  # no new sample in between
    bus.write_byte_data(0x68, 0x6B, 0x41)  # SLEEP
    st.sleep(0.1)
    assert not imu.data_ready()


def test_wrong_chip_and_absent_chip_are_named():
    imu, bus, st, _ = make()
    bus.regs[WHO_AM_I] = 0x68  # an MPU-6050 answers
    with pytest.raises(ImuError, match="reads 0x68, expected 0x71"):
        imu.probe()
    st2 = SimTime()
    bus2 = Mpu9250Bus(Motion(), address=0x69, now=st2.now)
    imu2 = Mpu9250(bus2, ImuConfig(address=0x68), sleep=st2.sleep)
    with pytest.raises(ImuError, match="EREMOTEIO"):
        imu2.probe()
    with pytest.raises(ValueError, match="rate_hz"):
        Mpu9250(bus2, ImuConfig(rate_hz=2.0))


def test_magnetometer_needs_bypass_and_drops_overflow():
    imu, bus, st, motion = make()
    with pytest.raises(OSError) as ei:
        bus.read_byte_data(AK8963_ADDR, 0x00)  # bypass off after power-on
    assert ei.value.errno == errno.EREMOTEIO
    imu.configure()
    st.sleep(0.02)
    assert imu.read_mag() is not None
    motion.mag_scale = 120.0  # a magnet on the robot: |x|+|y|+|z| > 4912 uT
    st.sleep(0.02)
    assert imu.read_mag() is None
    with pytest.raises(ValueError, match="over 32"):
        bus.read_i2c_block_data(0x68, 0x3B, 33)


def test_i2c_error_burst_degrades_then_recovers():
    imu, bus, st, _ = make()
    imu.configure()
    st.sleep(0.01)
    bus.fail_next(3 * (imu.retries + 1), errno.EREMOTEIO)
    for _ in range(3):
        with pytest.raises(ImuError, match="EREMOTEIO"):
            imu.read_raw()
    assert imu.status()["state"] == "degraded" and imu.status()["failed_reads"] == 3
    bus.fail_next(imu.retries, errno.ETIMEDOUT)  # fewer than the retries: absorbed
    imu.read_raw()
    assert imu.status()["state"] == "ok"


def test_brown_out_during_outage_is_reconfigured():
    imu, bus, st, _ = make(ImuConfig(gyro_range_dps=1000))
    imu.configure()
    bus.fail_until(st.t + 1.0)
    with pytest.raises(ImuError, match="ETIMEDOUT"):
        imu.read_raw()
    bus.power_cycle()  # the chip lost power meanwhile: registers back to reset values
    st.sleep(1.0)
    imu.read_raw()
    assert bus.read_byte_data(0x68, GYRO_CONFIG) == 2 << 3 and not imu.degraded


def _within(timeout: float, cond) -> bool:
    """Poll cond until it holds or timeout seconds pass."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return bool(cond())


def test_reader_thread_keeps_sampling_through_error_bursts():
    bus = Mpu9250Bus(Motion(wz=0.3), time_scale=1.0)
    imu = Mpu9250(bus, ImuConfig(rate_hz=100))
    imu.configure()
    reader = ImuReader(imu, RealClock())
    reader.start()
    try:
        # deadlines, not fixed sleeps: on a loaded machine the reader thread may not run
        # for a few hundred ms (the stuck bus lasts until it has been seen, then clears)
        assert _within(3.0, lambda: reader.count > 10)
        bus.fail_until(math.inf)
        assert _within(3.0, lambda: imu.degraded)
        n0 = reader.count
        bus.fail_until(0.0)
        assert _within(3.0, lambda: not imu.degraded and reader.count > n0 + 10)
        ss = reader.samples.since(0.0)
        assert all(a.stamp < b.stamp for a, b in zip(ss, ss[1:]))
        assert ss[-1].gyro[2] == pytest.approx(0.3, abs=0.02)
    finally:
        reader.close()


def test_an_independent_driver_reads_the_register_fake_too():
    """mpu9250-jmdev (unmodified, its own register handling) agrees with the physics."""
    pytest.importorskip("mpu9250_jmdev")
    import contextlib
    import io
    with contextlib.redirect_stdout(io.StringIO()):
        from mpu9250_jmdev.mpu_9250 import MPU9250
        from mpu9250_jmdev.registers import AK8963_ADDRESS, GFS_500, MPU9050_ADDRESS_68
    motion = Motion(theta=0.4, wz=math.radians(100.0), temp=27.0)
    bus = Mpu9250Bus(motion, time_scale=50.0, gyro_noise_dps=0.0, accel_noise_ug=0.0,
                     mag_noise_ut=0.0)
    peer = MPU9250(address_ak=AK8963_ADDRESS, address_mpu_master=MPU9050_ADDRESS_68,
                   bus=None, gfs=GFS_500)  # SMBus(None) opens nothing: the fake goes in
    peer.bus = bus
    peer.configure()
    time.sleep(0.05)
    assert peer.searchMPUDevice()
    ax, ay, az = peer.readAccelerometerMaster()
    assert (ax, ay) == (pytest.approx(0.0, abs=0.01), pytest.approx(0.0, abs=0.01))
    assert az == pytest.approx(1.0, abs=0.01)  # g
    assert peer.readGyroscopeMaster()[2] == pytest.approx(100.0, rel=0.01)  # deg/s
    assert peer.readTemperatureMaster() == pytest.approx(27.0, abs=0.1)
    time.sleep(0.02)
    hx, hy, hz = peer.readMagnetometerMaster()  # AK8963 axes: x=MPU y, y=MPU x, z=-MPU z
    _, _, (mx, my, mz), _ = motion()
    assert (hx, hy, hz) == (pytest.approx(my, abs=0.3), pytest.approx(mx, abs=0.3),
                            pytest.approx(-mz, abs=0.3))


def test_config_rate_bound_is_what_the_driver_accepts(tmp_path):
    from runtime.config import parse_file
    from runtime.cli import main as grip
    # below the MPU-9250's slowest rate (SMPLRT_DIV 255: 1000 / 256 = 3.906 Hz)
    for bad in (1.0, 3.5, 3.9):
        path = tmp_path / "imu.toml"
        path.write_text("[hardware.imu]\nrate_hz = %r\n" % bad)
        _, problems = parse_file(str(path))
        assert [p.path for p in problems] == ["hardware.imu.rate_hz"], problems
        assert "[3.91, 1000] Hz" in problems[0].expected
        assert grip(["config", "check", str(path)]) != 0
    # every rate the config accepts, the driver configures, within one divider step
    lo = ImuConfig.__dataclass_fields__["rate_hz"].metadata["lo"]
    hi = ImuConfig.__dataclass_fields__["rate_hz"].metadata["hi"]
    rates = list(np.geomspace(lo, hi, 400)) + [lo, hi, 3.92, 999.9]
    for rate in rates:
        path = tmp_path / "ok.toml"
        path.write_text("[hardware.imu]\nrate_hz = %r\n" % float(rate))
        settings, problems = parse_file(str(path))
        assert problems == [], rate
        bus = Mpu9250Bus(Motion(), now=SimTime().now)
        imu = Mpu9250(bus, settings.hardware.imu)
        assert 0 <= imu.smplrt_div <= 255
        assert imu.rate_hz == pytest.approx(1000.0 / (1 + imu.smplrt_div))
        assert abs(1000.0 / imu.rate_hz - 1000.0 / rate) <= 0.5 + 1e-9, rate
    assert grip(["config", "check", str(path)]) == 0
