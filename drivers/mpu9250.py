"""MPU-9250 IMU over I2C (smbus2): configuration, burst reads, AK8963, bias, heading.

The driver takes an smbus2.SMBus (or anything with its methods: the register fake in
drivers/sim/mpu9250_fake.py is passed in its place) and does, per the register map:

- WHO_AM_I (0x75) must read 0x71 (MPU-9250) or 0x73 (MPU-9255);
- reset (PWR_MGMT_1.H_RESET, 100 ms boot), wake with the PLL clock, DLPF (CONFIG and
  ACCEL_CONFIG2), sample rate (SMPLRT_DIV = 1 kHz / rate - 1), gyro and accel
  full-scale ranges, data-ready interrupt, and I2C bypass so the AK8963 answers at 0x0C;
  every configuration write is read back;
- 14-byte burst reads from ACCEL_XOUT_H (accel, temperature, gyro; big-endian);
- the AK8963: WIA check, fuse-ROM sensitivity adjustment (ASA), continuous 100 Hz
  16-bit mode, ST1..ST2 burst reads (overflowed samples dropped), axes turned into the
  MPU's frame;
- gyro bias calibration while the robot stands still, and heading integration;
- I2C errors: each transaction is retried; when the retries run out the driver is
  `degraded` (reported in status()) and raises ImuError; the next good transaction
  clears it, after checking the chip kept its configuration (a brown-out resets it).

The chip's axes are taken as the body frame (x forward, y left, z up): mount it so, or
rotate before use. Blocking calls: run them in a thread (ImuReader) or an executor.
"""
from __future__ import annotations

import errno
import logging
import math
import struct
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from drivers.stream_bridge import RingBuffer
from runtime.clock import Clock
from runtime.config import ImuConfig
from runtime.types import ImuSample

log = logging.getLogger(__name__)

Vec = Tuple[float, float, float]
GRAVITY = 9.80665

SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG, ACCEL_CONFIG2 = 0x19, 0x1A, 0x1B, 0x1C, 0x1D
INT_PIN_CFG, INT_ENABLE, INT_STATUS, ACCEL_XOUT_H = 0x37, 0x38, 0x3A, 0x3B
USER_CTRL, PWR_MGMT_1, PWR_MGMT_2, WHO_AM_I = 0x6A, 0x6B, 0x6C, 0x75
FIFO_EN, FIFO_COUNTH, FIFO_R_W = 0x23, 0x72, 0x74
FIFO_SIZE = 512
FIFO_ACCEL_TEMP_GYRO = 0xF8   # FIFO_EN: TEMP, GYRO X/Y/Z, ACCEL: the 14-byte burst layout
FIFO_FRAME = 14
USER_FIFO_EN, USER_FIFO_RST = 0x40, 0x04
INT_FIFO_OFLOW = 0x10         # INT_STATUS / INT_ENABLE: the FIFO overflowed
WHO_AM_I_VALUES = (0x71, 0x73)
AK8963_ADDR, AK_WIA, AK_ST1, AK_CNTL1, AK_CNTL2, AK_ASAX = 0x0C, 0x00, 0x02, 0x0A, 0x0B, 0x10
AK8963_ID = 0x48

GYRO_FS = {250: (0, 131.0), 500: (1, 65.5), 1000: (2, 32.8), 2000: (3, 16.4)}
ACCEL_FS = {2: (0, 16384.0), 4: (1, 8192.0), 8: (2, 4096.0), 16: (3, 2048.0)}
# Gyro DLPF bandwidth -> (CONFIG.DLPF_CFG, ACCEL_CONFIG2.A_DLPFCFG of the nearest accel band)
DLPF = {250: (0, 0), 184: (1, 1), 92: (2, 2), 41: (3, 3), 20: (4, 4), 10: (5, 5), 5: (6, 6)}
TEMP_LSB_PER_C, TEMP_OFFSET_C = 333.87, 21.0
AK_UT_PER_LSB_16 = 0.15


class ImuError(RuntimeError):
    """The IMU is absent, is another chip, or its I2C transactions keep failing."""


_BE7 = struct.Struct(">7h")  # accel x y z, temperature, gyro x y z (big-endian)
_LE3 = struct.Struct("<3h")  # AK8963 HX HY HZ (little-endian)


class Mpu9250:
    """One MPU-9250 on an smbus2-compatible bus."""

    def __init__(self, bus: Any, config: ImuConfig, *, retries: Optional[int] = None,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        for key, table in (("gyro_range_dps", GYRO_FS), ("accel_range_g", ACCEL_FS),
                           ("dlpf_hz", DLPF)):
            if getattr(config, key) not in table:
                raise ValueError("hardware.imu.%s = %r: expected one of %s"
                                 % (key, getattr(config, key), sorted(table)))
        if config.dlpf_hz == 250:
            raise ValueError("hardware.imu.dlpf_hz = 250 runs the gyro at 8 kHz with no "
                             "sample-rate divider; expected 184 Hz or less")
        div = int(round(1000.0 / config.rate_hz)) - 1
        if not 0 <= div <= 255:
            raise ValueError("hardware.imu.rate_hz = %g: expected 3.9 .. 1000 Hz "
                             "(1 kHz / (1 + SMPLRT_DIV))" % config.rate_hz)
        self.bus = bus
        self.config = config
        self.address = config.address
        self.retries = config.i2c_retries if retries is None else retries
        self._sleep = sleep
        self._lock = threading.Lock()
        self.smplrt_div = div
        self.rate_hz = 1000.0 / (1 + div)
        self.gyro_lsb = GYRO_FS[config.gyro_range_dps][1] * 180.0 / math.pi  # per rad/s
        self.accel_lsb = ACCEL_FS[config.accel_range_g][1] / GRAVITY  # per m/s^2
        self.gyro_bias: Vec = (0.0, 0.0, 0.0)
        self.mag_adjust: Optional[Vec] = None  # None: no magnetometer
        self.degraded = False
        self.who_am_i = -1
        self.errors = 0
        self.failed_reads = 0
        self.last_error = ""
        self._expected: Dict[int, int] = {}
        self._configuring = False
        self.fifo_overflows = 0

    # --- I2C with retry ----------------------------------------------------------------

    def _xfer(self, what: str, reg: int, fn: Callable[..., Any], *args: Any) -> Any:
        """fn(*args) with retries; `what` % reg names it in errors (formatted only then)."""
        last: Optional[OSError] = None
        for attempt in range(self.retries + 1):
            try:
                with self._lock:
                    out = fn(*args)
            except OSError as exc:
                last = exc
                self.errors += 1
                if attempt < self.retries:
                    self._sleep(0.001 * (attempt + 1))
                continue
            if self.degraded:
                self.degraded = False
                log.info("IMU I2C recovered after %d failed reads", self.failed_reads)
                self._recheck()
            return out
        self.failed_reads += 1
        msg = "I2C %s at 0x%02x failed %d times: %s" % (what % reg, args[0],
                                                         self.retries + 1, _describe(last))
        if not self.degraded:
            log.warning("IMU degraded: %s", msg)
        self.degraded = True
        self.last_error = msg
        raise ImuError(msg)

    def read_reg(self, reg: int, addr: Optional[int] = None) -> int:
        a = self.address if addr is None else addr
        return self._xfer("read of 0x%02x", reg, self.bus.read_byte_data, a, reg)

    def write_reg(self, reg: int, value: int, addr: Optional[int] = None) -> None:
        a = self.address if addr is None else addr
        self._xfer("write of 0x%02x", reg, self.bus.write_byte_data, a, reg, value)

    def read_block(self, reg: int, n: int, addr: Optional[int] = None) -> List[int]:
        a = self.address if addr is None else addr
        out = self._xfer("burst read from 0x%02x", reg, self.bus.read_i2c_block_data, a, reg, n)
        if len(out) != n:
            raise ImuError("I2C burst read from 0x%02x returned %d bytes, expected %d"
                           % (reg, len(out), n))
        return out

    # --- setup -------------------------------------------------------------------------

    def probe(self) -> int:
        """WHO_AM_I; raises ImuError if another chip (or none) answers."""
        who = self.read_reg(WHO_AM_I)
        self.who_am_i = who
        if who not in WHO_AM_I_VALUES:
            raise ImuError("WHO_AM_I at 0x%02x reads 0x%02x, expected 0x71 (MPU-9250) or "
                           "0x73 (MPU-9255)" % (self.address, who))
        return who

    def configure(self) -> None:
        """Reset and configure the MPU-9250 and the AK8963. Raises ImuError."""
        self._configuring = True
        try:
            self._configure()
        finally:
            self._configuring = False

    def _configure(self) -> None:
        self.probe()
        try:
            with self._lock:
                self.bus.write_byte_data(self.address, PWR_MGMT_1, 0x80)  # H_RESET
        except OSError:
            pass  # the chip may NACK the reset write itself as it goes down
        self._sleep(0.1)  # boot time after H_RESET
        dlpf_cfg, a_dlpf = DLPF[self.config.dlpf_hz]
        settings = [
            (PWR_MGMT_1, 0x01),  # awake, PLL with the gyro clock
            (PWR_MGMT_2, 0x00),  # all axes on
            (CONFIG, dlpf_cfg),
            (SMPLRT_DIV, self.smplrt_div),
            (GYRO_CONFIG, GYRO_FS[self.config.gyro_range_dps][0] << 3),  # FCHOICE_B = 0
            (ACCEL_CONFIG, ACCEL_FS[self.config.accel_range_g][0] << 3),
            (ACCEL_CONFIG2, a_dlpf),
            (FIFO_EN, FIFO_ACCEL_TEMP_GYRO),  # every sample into the FIFO (ImuReader)
            (USER_CTRL, USER_FIFO_EN),  # FIFO on; I2C master off, so bypass connects aux
            (INT_PIN_CFG, 0x02),  # BYPASS_EN
            (INT_ENABLE, 0x01 | INT_FIFO_OFLOW),  # RAW_RDY_EN, FIFO_OFLOW_EN
        ]
        for reg, value in settings:
            self.write_reg(reg, value)
        self._expected = dict(settings)
        for reg, value in settings:
            got = self.read_reg(reg)
            if got != value:
                raise ImuError("register 0x%02x reads back 0x%02x after writing 0x%02x"
                               % (reg, got, value))
        self._sleep(0.02)  # let the PLL settle
        self.reset_fifo()
        try:
            self._configure_mag()
        except ImuError as exc:
            self.mag_adjust = None
            log.warning("AK8963 magnetometer unavailable: %s", exc)
        log.info("MPU-9250 at 0x%02x: WHO_AM_I 0x%02x, %.1f Hz, DLPF %d Hz, +-%d deg/s, "
                 "+-%d g, magnetometer %s", self.address, self.who_am_i, self.rate_hz,
                 self.config.dlpf_hz, self.config.gyro_range_dps, self.config.accel_range_g,
                 "on" if self.mag_adjust else "off")

    def _configure_mag(self) -> None:
        wia = self.read_reg(AK_WIA, AK8963_ADDR)
        if wia != AK8963_ID:
            raise ImuError("AK8963 WIA reads 0x%02x, expected 0x48" % wia)
        self.write_reg(AK_CNTL1, 0x00, AK8963_ADDR)  # power-down before a mode change
        self._sleep(0.01)
        self.write_reg(AK_CNTL1, 0x0F, AK8963_ADDR)  # fuse-ROM access
        self._sleep(0.01)
        asa = self.read_block(AK_ASAX, 3, AK8963_ADDR)
        self.write_reg(AK_CNTL1, 0x00, AK8963_ADDR)
        self._sleep(0.01)
        self.write_reg(AK_CNTL1, 0x16, AK8963_ADDR)  # 16-bit, continuous 100 Hz
        self._sleep(0.01)
        self.mag_adjust = tuple((a - 128) * 0.5 / 128.0 + 1.0 for a in asa)  # type: ignore

    def _recheck(self) -> None:
        """After an outage: a brown-out resets the chip; configure it again if so."""
        if self._configuring:
            return
        try:
            with self._lock:
                pwr = self.bus.read_byte_data(self.address, PWR_MGMT_1)
                gyro = self.bus.read_byte_data(self.address, GYRO_CONFIG)
        except OSError:
            return
        if self._expected and (pwr != self._expected[PWR_MGMT_1]
                               or gyro != self._expected[GYRO_CONFIG]):
            log.warning("IMU lost its configuration (PWR_MGMT_1 0x%02x): configuring again",
                        pwr)
            try:
                self.configure()
            except ImuError as exc:
                self.last_error = "reconfiguration failed: %s" % exc

    # --- reading -----------------------------------------------------------------------

    def data_ready(self) -> bool:
        return bool(self.read_reg(INT_STATUS) & 0x01)

    def reset_fifo(self) -> None:
        self.write_reg(USER_CTRL, USER_FIFO_EN | USER_FIFO_RST)

    def read_fifo(self) -> Optional[List[Tuple[int, ...]]]:
        """Every sample queued in the FIFO since the last call, oldest first, as read_raw
        tuples; None when it overflowed (samples lost: the FIFO is reset)."""
        flowed = self.read_reg(INT_STATUS) & INT_FIFO_OFLOW     # (reading clears it)
        hi, lo = self.read_block(FIFO_COUNTH, 2)
        count = (hi & 0x1F) << 8 | lo
        if flowed or count > FIFO_SIZE - FIFO_FRAME:
            return self._overflowed()
        out = []
        for _ in range(count // FIFO_FRAME // 2):   # two frames per burst (I2C block <= 32)
            b = bytes(self.read_block(FIFO_R_W, 2 * FIFO_FRAME))
            out.append(_BE7.unpack(b[:FIFO_FRAME]))
            out.append(_BE7.unpack(b[FIFO_FRAME:]))
        if count // FIFO_FRAME % 2:
            out.append(_BE7.unpack(bytes(self.read_block(FIFO_R_W, FIFO_FRAME))))
        if out and self.read_reg(INT_STATUS) & INT_FIFO_OFLOW:
            return self._overflowed()    # it overflowed while we read: frames shifted
        return out

    def _overflowed(self) -> None:
        # The oldest bytes were overwritten: frames no longer start on a frame boundary
        # (512 is no multiple of 14), so nothing in the FIFO can be trusted. Start again.
        self.fifo_overflows += 1
        self.reset_fifo()
        return None

    def read_raw(self) -> Tuple[int, ...]:
        """(ax, ay, az, temp, gx, gy, gz) counts from one 14-byte burst."""
        return _BE7.unpack(bytes(self.read_block(ACCEL_XOUT_H, 14)))

    def convert(self, raw: Sequence[int]) -> Tuple[Vec, Vec, float]:
        """Counts to SI: accel m/s^2, gyro rad/s (bias removed), temperature C."""
        ax, ay, az, t, gx, gy, gz = raw
        a = (ax / self.accel_lsb, ay / self.accel_lsb, az / self.accel_lsb)
        bx, by, bz = self.gyro_bias
        g = (gx / self.gyro_lsb - bx, gy / self.gyro_lsb - by, gz / self.gyro_lsb - bz)
        return a, g, t / TEMP_LSB_PER_C + TEMP_OFFSET_C

    def read_mag(self) -> Optional[Vec]:
        """A fresh magnetometer sample in uT (body axes), or None (none ready, overflow,
        or no magnetometer)."""
        if self.mag_adjust is None:
            return None
        b = self.read_block(AK_ST1, 8, AK8963_ADDR)  # ST1, HXL..HZH, ST2 (ends the read)
        if not b[0] & 0x01:
            return None
        if b[7] & 0x08:  # HOFL: magnetic overflow, the sample is invalid
            return None
        hx, hy, hz = _LE3.unpack(bytes(b[1:7]))
        ax, ay, az = self.mag_adjust
        k = AK_UT_PER_LSB_16
        return (hy * k * ay, hx * k * ax, -hz * k * az)  # AK8963 axes into the MPU frame

    def sample(self, stamp: float, with_mag: bool = True) -> ImuSample:
        a, g, t = self.convert(self.read_raw())
        mag = None
        if with_mag:
            try:
                mag = self.read_mag()
            except ImuError:
                mag = None  # a lost magnetometer read must not lose the inertial sample
        return ImuSample(stamp, a, g, mag, t)

    def calibrate_gyro(self, duration_s: float, max_rate_dps: float = 3.0) -> Vec:
        """Average the gyro over `duration_s` while still; raises ImuError if it moved."""
        n = max(10, int(duration_s * self.rate_hz))
        sums = [0.0, 0.0, 0.0]
        lo = [math.inf] * 3
        hi = [-math.inf] * 3
        self.gyro_bias = (0.0, 0.0, 0.0)
        got = 0
        deadline = n * 4
        while got < n and deadline > 0:
            deadline -= 1
            if not self.data_ready():
                self._sleep(0.25 / self.rate_hz)
                continue
            _, g, _ = self.convert(self.read_raw())
            for i in range(3):
                sums[i] += g[i]
                lo[i] = min(lo[i], g[i])
                hi[i] = max(hi[i], g[i])
            got += 1
        if got < n // 2:
            raise ImuError("gyro calibration got %d of %d samples: no data-ready" % (got, n))
        spread = max(hi[i] - lo[i] for i in range(3))
        if spread > math.radians(max_rate_dps):
            raise ImuError("robot moved during gyro calibration (spread %.1f deg/s, expected "
                           "< %.1f): keep it still" % (math.degrees(spread), max_rate_dps))
        self.gyro_bias = (sums[0] / got, sums[1] / got, sums[2] / got)
        log.info("gyro bias %.3f %.3f %.3f deg/s from %d samples",
                 *[math.degrees(b) for b in self.gyro_bias], got)
        return self.gyro_bias

    def status(self) -> Dict[str, Any]:
        return {"state": "degraded" if self.degraded else "ok", "who_am_i": self.who_am_i,
                "rate_hz": self.rate_hz, "magnetometer": self.mag_adjust is not None,
                "gyro_bias_dps": [round(math.degrees(b), 3) for b in self.gyro_bias],
                "i2c_errors": self.errors, "failed_reads": self.failed_reads,
                "fifo_overflows": self.fifo_overflows, "last_error": self.last_error}


def _describe(exc: Optional[OSError]) -> str:
    if exc is None:
        return "no error recorded"
    name = errno.errorcode.get(exc.errno or 0, "E?")
    return "%s (%s)" % (name, exc.strerror or exc)


def integrate_yaw(samples: Sequence[ImuSample], t0: float, t1: float) -> float:
    """Heading change (rad, CCW) from gyro z over [t0, t1], trapezoidal; nan if no data."""
    pts = [(s.stamp, s.gyro[2]) for s in samples if t0 <= s.stamp <= t1]
    if len(pts) < 2:
        return float("nan")
    yaw = 0.0
    for (ta, wa), (tb, wb) in zip(pts, pts[1:]):
        yaw += 0.5 * (wa + wb) * (tb - ta)
    # Cover the edges of the window with the nearest rate (zero-order hold).
    yaw += pts[0][1] * (pts[0][0] - t0) + pts[-1][1] * (t1 - pts[-1][0])
    return yaw


class HeadingIntegrator:
    """Running heading from gyro z (trapezoid); the bias is removed by the driver."""

    def __init__(self, heading: float = 0.0) -> None:
        self.heading = heading
        self._last: Optional[Tuple[float, float]] = None

    def add(self, sample: ImuSample) -> float:
        wz = sample.gyro[2]
        if self._last is not None and sample.stamp > self._last[0]:
            self.heading += 0.5 * (wz + self._last[1]) * (sample.stamp - self._last[0])
        self._last = (sample.stamp, wz)
        return self.heading


class ImuReader:
    """A thread draining the chip's FIFO into ImuSamples (stamped on `clock`).

    Every sample the chip takes is kept, however late the thread gets to run (the FIFO
    holds 36 samples: 0.36 s at 100 Hz), and stamped on the chip's own sample clock
    (one period apart, anchored to the read time), so the gyro integrates to the turn
    the robot made even while the thread is starved (the GIL, a busy CPU). A FIFO that
    overflowed is reset; the samples lost there are a gap that HardwareRobot's
    coverage check reports as "imu unavailable"."""

    def __init__(self, imu: Mpu9250, clock: Clock, buffer_s: float = 30.0,
                 time_scale: float = 1.0) -> None:
        self.imu = imu
        self.clock = clock
        self.samples: RingBuffer[ImuSample] = RingBuffer(max(16, int(buffer_s * imu.rate_hz)))
        self.heading = HeadingIntegrator()
        self.period = 1.0 / imu.rate_hz                   # clock seconds
        self._poll_s = 2.0 / (imu.rate_hz * time_scale)   # real seconds
        # Retries after an I2C error back off, but never past a third of what the FIFO
        # holds: a bus that comes back soon loses no sample.
        self._backoff_max = min(0.5, FIFO_SIZE // FIFO_FRAME / (imu.rate_hz * time_scale) / 3)
        self._last_stamp: Optional[float] = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.count = 0

    @property
    def newest(self) -> Optional[float]:
        """Stamp of the newest sample delivered (None before the first)."""
        return self._last_stamp

    def start(self) -> None:
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="mpu9250", daemon=True)
            self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _run(self) -> None:
        backoff = 0.0
        try:
            self.imu.reset_fifo()        # drop what piled up since configure()
        except ImuError:
            pass
        while not self._stop.wait(backoff or self._poll_s):
            try:
                t = self.clock.now()     # before the count: every queued sample is older
                frames = self.imu.read_fifo()
            except ImuError:
                # Degraded: try again, slower. The FIFO keeps sampling meanwhile; the next
                # good read stamps its backlog from the read time (re-anchored).
                backoff = min(self._backoff_max, max(0.005, backoff * 2))
                self._last_stamp = None
                continue
            except Exception:  # never let the reader die silently
                log.exception("IMU reader error")
                backoff = 0.5
                continue
            backoff = 0.0
            if frames is None:           # overflowed: samples lost, stamps start again
                self._last_stamp = None
                continue
            mag = None
            if frames:
                try:
                    mag = self.imu.read_mag()
                except ImuError:
                    pass      # a lost magnetometer read must not lose the inertial samples
            for s in self._stamped(frames, t, mag):
                self.heading.add(s)
                self.samples.append(s)
                self.count += 1

    def _stamped(self, frames: List[Tuple[int, ...]], t: float,
                 mag: Optional[Vec]) -> List[ImuSample]:
        """ImuSamples on the chip's sample clock: one period apart, continuing the last
        read, the newest about half a period before `t` (the time of the FIFO count).

        Read times jitter by milliseconds (the GIL, the bus): anchoring each batch to its
        read time would stretch or squeeze the intervals, and every squeezed one loses
        rate x interval of heading. So the grid only slews towards the read times (a
        twentieth of the error per read, at most a twentieth of a period, for the chip's
        clock drift) and is set anew only after a gap (an error, an overflow, or fewer
        samples than three periods of time explain)."""
        n = len(frames)
        if not n:
            return []
        p = self.period
        anchor = t - 0.5 * p - (n - 1) * p
        last = self._last_stamp
        if last is None:
            first = anchor
        else:
            first = last + p
            err = first - anchor
            if err < -3.0 * p:
                first = anchor          # fewer samples than time passed: a gap, kept
            else:
                # More samples than the read time suggests only means `t` is stale (the
                # thread was held up between the clock and the count): keep the grid.
                first -= 0.05 * max(-p, min(p, err))
        out = []
        for i, raw in enumerate(frames):
            a, g, temp = self.imu.convert(raw)
            out.append(ImuSample(first + i * p, a, g, mag if i == n - 1 else None, temp))
        self._last_stamp = out[-1].stamp
        return out
