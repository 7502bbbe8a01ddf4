"""An I2C bus holding an MPU-9250 (and its AK8963 magnetometer), register for register.

`Mpu9250Bus` has the smbus2.SMBus methods the driver calls (read_byte_data,
write_byte_data, read_i2c_block_data, write_i2c_block_data, read_word_data, close, the
context manager), so drivers/mpu9250.py runs unchanged against it. What it models, from
the MPU-9250 register map (RM-MPU-9250A-00) and the AK8963 datasheet:

MPU-9250 at 0x68 (0x69 with AD0 high)
  reset values 0x00 except PWR_MGMT_1 = 0x01 and WHO_AM_I (0x75) = 0x71;
  PWR_MGMT_1 (0x6B): H_RESET (bit 7) restores the reset values (the chip NACKs for
  `reset_busy_s` afterwards, as it boots), SLEEP (bit 6) freezes the data registers;
  CONFIG (0x1A) DLPF_CFG, ACCEL_CONFIG2 (0x1D) A_DLPFCFG, SMPLRT_DIV (0x19): samples are
  produced at internal / (1 + SMPLRT_DIV), internal = 1 kHz with the DLPF on (DLPF_CFG
  1..6, FCHOICE_B = 0; otherwise 8 kHz undivided), and low-passed (first order) at the configured
  bandwidth; GYRO_CONFIG (0x1B) / ACCEL_CONFIG (0x1C) full-scale bits [4:3] set the
  scaling (131 / 65.5 / 32.8 / 16.4 LSB per deg/s; 16384 / 8192 / 4096 / 2048 LSB per g);
  data registers 0x3B..0x48 big-endian signed (accel, temperature, gyro), latched at
  the start of each I2C transaction as the chip's shadow registers do; temperature
  count = (T - 21 C) * 333.87; INT_STATUS (0x3A) RAW_DATA_RDY_INT (bit 0) set for each
  new sample when INT_ENABLE bit 0 is set, cleared by reading INT_STATUS (or by any read
  with INT_PIN_CFG.INT_ANYRD_2CLEAR); INT_PIN_CFG BYPASS_EN (bit 1) with USER_CTRL
  I2C_MST_EN (bit 5) clear connects the auxiliary bus: only then does 0x0C answer;
  the 512-byte FIFO: USER_CTRL FIFO_EN (bit 6) and FIFO_RST (bit 2, self-clearing),
  FIFO_EN (0x23) TEMP 0x80, GYRO_X/Y/Z 0x40/0x20/0x10, ACCEL 0x08, each sample's enabled
  registers pushed in register order, the oldest overwritten when full (FIFO_OFLOW_INT,
  INT_STATUS bit 4), FIFO_COUNTH/L (0x72/0x73), FIFO_R_W (0x74, a burst pops bytes).
AK8963 at 0x0C
  WIA (0x00) = 0x48; ST1 (0x02) DRDY bit 0, DOR bit 1; HXL..HZH (0x03..0x08) little-endian
  signed; ST2 (0x09) HOFL bit 3 (|x|+|y|+|z| > 4912 uT), BITM bit 4; reading ST2 ends a
  read, and while a read is open (ST1 or data read, ST2 not yet) the data are not
  overwritten; reading data or ST2 clears DRDY and DOR; CNTL1 (0x0A) MODE bits 3:0
  (0 power-down, 1 single, 2 continuous 8 Hz, 6 continuous 100 Hz, 8 self-test,
  15 fuse-ROM access) and BIT (bit 4: 16-bit 0.15 uT/LSB, else 14-bit 0.6 uT/LSB);
  CNTL2 (0x0B) SRST; ASAX..ASAZ (0x10..0x12) readable only in fuse-ROM mode. The AK8963
  axes are the MPU's with x and y swapped and z reversed; the fake converts from body.

Readings come from `source()` (`source(t)`, the sample's time, with timed_source=True),
returning the physical (accel m/s^2, gyro rad/s, mag uT,
temperature C) in the body frame (the chip's axes: x forward, y left, z up), e.g. the
simulated world's IMU model; the fake adds the gyro bias and white noise it is given.
Errors: `fail_next(n, errno)` makes the next n transactions raise OSError like the
kernel's i2c-dev (EREMOTEIO for a NACK, ETIMEDOUT for a stuck bus); `fail_until(t)`
fails everything until a time; absent addresses NACK with EREMOTEIO.
"""
from __future__ import annotations

import errno as _errno
import math
import os
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

Vec = Tuple[float, float, float]
SourceFn = Callable[..., Tuple[Vec, Vec, Optional[Vec], float]]   # () or (t)

GRAVITY = 9.80665
I2C_SMBUS_BLOCK_MAX = 32

# MPU-9250 registers
SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG, ACCEL_CONFIG2 = 0x19, 0x1A, 0x1B, 0x1C, 0x1D
INT_PIN_CFG, INT_ENABLE, INT_STATUS = 0x37, 0x38, 0x3A
ACCEL_XOUT_H, TEMP_OUT_H, GYRO_XOUT_H = 0x3B, 0x41, 0x43
USER_CTRL, PWR_MGMT_1, PWR_MGMT_2, WHO_AM_I = 0x6A, 0x6B, 0x6C, 0x75
FIFO_EN, FIFO_COUNTH, FIFO_COUNTL, FIFO_R_W = 0x23, 0x72, 0x73, 0x74
FIFO_SIZE = 512
MPU9250_ID = 0x71
GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)
ACCEL_LSB_PER_G = (16384.0, 8192.0, 4096.0, 2048.0)
TEMP_LSB_PER_C, TEMP_OFFSET_C = 333.87, 21.0
GYRO_DLPF_HZ = (250.0, 184.0, 92.0, 41.0, 20.0, 10.0, 5.0, 3600.0)
ACCEL_DLPF_HZ = (218.1, 218.1, 99.0, 44.8, 21.2, 10.2, 5.05, 420.0)

# AK8963 registers
AK8963_ADDR = 0x0C
AK_WIA, AK_INFO, AK_ST1, AK_HXL, AK_ST2, AK_CNTL1, AK_CNTL2, AK_ASAX = \
    0x00, 0x01, 0x02, 0x03, 0x09, 0x0A, 0x0B, 0x10
AK8963_ID = 0x48
AK_MODE_POWER_DOWN, AK_MODE_SINGLE, AK_MODE_CONT1, AK_MODE_CONT2 = 0x0, 0x1, 0x2, 0x6
AK_MODE_SELF_TEST, AK_MODE_FUSE = 0x8, 0xF
AK_UT_PER_LSB_16, AK_UT_PER_LSB_14 = 0.15, 0.6
AK_OVERFLOW_UT = 4912.0


def _i16_be(value: float) -> Tuple[int, int]:
    v = int(max(-32768, min(32767, round(value)))) & 0xFFFF
    return v >> 8, v & 0xFF


class Mpu9250Bus:
    """An I2C bus with one MPU-9250 on it; pass it where smbus2.SMBus(bus) would go."""

    def __init__(self, source: SourceFn, *, address: int = 0x68,
                 now: Callable[[], float] = time.monotonic, time_scale: float = 1.0,
                 gyro_bias: Vec = (0.0, 0.0, 0.0), gyro_noise_dps: float = 0.01,
                 accel_noise_ug: float = 300.0, mag_noise_ut: float = 0.3,
                 asa: Tuple[int, int, int] = (0xB0, 0xB3, 0xA7), reset_busy_s: float = 0.05,
                 seed: int = 0, timed_source: bool = False) -> None:
        if address not in (0x68, 0x69):
            raise ValueError("MPU-9250 address 0x%02x: expected 0x68 or 0x69" % address)
        self.source = source
        # timed_source: source(t) takes the sample's own time on the now() clock, the tick
        # of the chip's sample clock, not the (later, jittery) time of the read that
        # latched it; a rate read at the read time aliases with whatever moves the source.
        self.timed_source = timed_source
        self.address = address
        self._now = now
        self.time_scale = time_scale
        self.gyro_bias = gyro_bias
        self.gyro_noise_dps = gyro_noise_dps  # per sqrt(Hz), datasheet typical 0.01
        self.accel_noise_ug = accel_noise_ug  # per sqrt(Hz), datasheet typical 300
        self.mag_noise_ut = mag_noise_ut
        self.asa = asa
        self.reset_busy_s = reset_busy_s
        self._rng = np.random.default_rng(seed)
        self._lock = threading.RLock()
        self._fail: List[int] = []
        self._fail_until = -1.0
        self._fail_errno = _errno.ETIMEDOUT
        self.transactions = 0
        self.failures = 0
        self.closed = False
        self._power_on()

    # --- error injection ---------------------------------------------------------------

    def fail_next(self, n: int, err: int = _errno.EREMOTEIO) -> None:
        """The next n transactions fail with OSError(err)."""
        with self._lock:
            self._fail.extend([err] * n)

    def fail_until(self, t: float, err: int = _errno.ETIMEDOUT) -> None:
        """Every transaction fails until `now() >= t` (a stuck bus)."""
        with self._lock:
            self._fail_until, self._fail_errno = t, err

    def power_cycle(self) -> None:
        """A brown-out: both chips back to their power-on state."""
        with self._lock:
            self._power_on()

    # --- smbus2.SMBus surface ----------------------------------------------------------

    def read_byte_data(self, i2c_addr: int, register: int, force: Optional[bool] = None) -> int:
        return self._transaction(i2c_addr, register, 1, None)[0]

    def write_byte_data(self, i2c_addr: int, register: int, value: int,
                        force: Optional[bool] = None) -> None:
        self._transaction(i2c_addr, register, 0, [value])

    def read_word_data(self, i2c_addr: int, register: int, force: Optional[bool] = None) -> int:
        lo, hi = self._transaction(i2c_addr, register, 2, None)  # SMBus words are LE
        return lo | (hi << 8)

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int,
                            force: Optional[bool] = None) -> List[int]:
        if length > I2C_SMBUS_BLOCK_MAX:
            raise ValueError("Desired block length over %d bytes" % I2C_SMBUS_BLOCK_MAX)
        return self._transaction(i2c_addr, register, length, None)

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int],
                             force: Optional[bool] = None) -> None:
        if len(data) > I2C_SMBUS_BLOCK_MAX:
            raise ValueError("Data length cannot exceed %d bytes" % I2C_SMBUS_BLOCK_MAX)
        self._transaction(i2c_addr, register, 0, list(data))

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> "Mpu9250Bus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- bus ---------------------------------------------------------------------------

    def _nack(self, err: int) -> OSError:
        self.failures += 1
        return OSError(err, os.strerror(err))

    def _transaction(self, addr: int, reg: int, nread: int,
                     data: Optional[List[int]]) -> List[int]:
        if not isinstance(reg, int) or not 0 <= reg <= 0xFF:
            raise ValueError("register %r: expected 0..255" % (reg,))
        with self._lock:
            self.transactions += 1
            if self.closed:
                raise self._nack(_errno.EBADF)
            if self._fail:
                raise self._nack(self._fail.pop(0))
            now = self._now()
            if now < self._fail_until:
                raise self._nack(self._fail_errno)
            if addr == self.address:
                if now < self._busy_until:
                    raise self._nack(_errno.EREMOTEIO)
                self._update(now)
                if data is not None:
                    for i, v in enumerate(data):
                        self._mpu_write((reg + i) & 0xFF, int(v) & 0xFF, now)
                    return []
                # A burst from FIFO_R_W reads successive FIFO bytes (no auto-increment).
                return [self._mpu_read(reg if reg == FIFO_R_W else (reg + i) & 0xFF)
                        for i in range(nread)]
            if addr == AK8963_ADDR and self._aux_bypassed():
                self._update(now)
                if data is not None:
                    for i, v in enumerate(data):
                        self._ak_write((reg + i) & 0xFF, int(v) & 0xFF, now)
                    return []
                return [self._ak_read((reg + i) & 0xFF) for i in range(nread)]
            raise self._nack(_errno.EREMOTEIO)

    # --- MPU-9250 ----------------------------------------------------------------------

    def _power_on(self) -> None:
        self.regs = bytearray(128)
        self.regs[PWR_MGMT_1] = 0x01
        self.regs[WHO_AM_I] = MPU9250_ID
        self._busy_until = -1.0
        self._last_sample_t = self._now()
        self._filt: Optional[np.ndarray] = None  # accel(3), gyro(3), temp
        self._data_ready = False
        self.fifo = bytearray()
        self._fifo_oflow = False
        self._ak_power_on()

    def _aux_bypassed(self) -> bool:
        return bool(self.regs[INT_PIN_CFG] & 0x02) and not (self.regs[USER_CTRL] & 0x20)

    def _sample_rate(self) -> Tuple[float, float, float]:
        """(output rate, gyro bandwidth, accel bandwidth) in Hz for the current config."""
        dlpf = self.regs[CONFIG] & 0x07
        fchoice_b = self.regs[GYRO_CONFIG] & 0x03
        if 1 <= dlpf <= 6 and fchoice_b == 0:
            rate = 1000.0 / (1 + self.regs[SMPLRT_DIV])
        else:  # the divider only acts with the DLPF on
            rate = 8000.0
        a_cfg = self.regs[ACCEL_CONFIG2]
        a_bw = 1046.0 if a_cfg & 0x08 else ACCEL_DLPF_HZ[a_cfg & 0x07]
        g_bw = 8800.0 if fchoice_b else GYRO_DLPF_HZ[dlpf]
        return rate, g_bw, a_bw

    def _update(self, now: float) -> None:
        """Produce the samples due since the last transaction (the chip's ADC clock)."""
        self._ak_update(now)
        if self.regs[PWR_MGMT_1] & 0x40:  # SLEEP: registers hold their last values
            self._last_sample_t = now
            return
        rate, g_bw, a_bw = self._sample_rate()
        period = 1.0 / (rate * self.time_scale)
        k = int((now - self._last_sample_t) / period)
        if k <= 0:
            return
        # Every sample due is produced at its own time (the FIFO keeps each), at most a
        # FIFO's worth: older ones would be overwritten anyway.
        n = min(k, FIFO_SIZE // 14 + 1)
        t_first = self._last_sample_t + (k - n + 1) * period
        self._last_sample_t += k * period
        for i in range(n):
            self._sample(t_first + i * period, rate, g_bw, a_bw, k - n + 1 if i == 0 else 1)
        if self.regs[INT_ENABLE] & 0x01:
            self._data_ready = True

    def _sample(self, t: float, rate: float, g_bw: float, a_bw: float, steps: int) -> None:
        """One sample at time t (`steps` sample periods after the previous one): the
        data registers, and the FIFO when it is on."""
        accel, gyro, _, temp = self._read_source(t)
        g_sigma = math.radians(self.gyro_noise_dps) * math.sqrt(min(g_bw, rate / 2))
        a_sigma = self.accel_noise_ug * 1e-6 * GRAVITY * math.sqrt(min(a_bw, rate / 2))
        x = np.array([accel[0], accel[1], accel[2],
                      gyro[0] + self.gyro_bias[0], gyro[1] + self.gyro_bias[1],
                      gyro[2] + self.gyro_bias[2], temp], dtype=np.float64)
        if self._filt is None:
            self._filt = x.copy()
        else:
            # `steps` steps of a first-order low-pass at the configured bandwidth.
            bw = np.array([a_bw] * 3 + [g_bw] * 3 + [5.0])
            keep = np.exp(-2.0 * math.pi * bw / rate) ** min(steps, 10000)
            self._filt = x + (self._filt - x) * keep
        y = self._filt.copy()
        y[:3] += self._rng.normal(0.0, a_sigma, 3)
        y[3:6] += self._rng.normal(0.0, g_sigma, 3)
        a_lsb = ACCEL_LSB_PER_G[(self.regs[ACCEL_CONFIG] >> 3) & 3] / GRAVITY
        g_lsb = GYRO_LSB_PER_DPS[(self.regs[GYRO_CONFIG] >> 3) & 3] * 180.0 / math.pi
        counts = [y[0] * a_lsb, y[1] * a_lsb, y[2] * a_lsb,
                  (y[6] - TEMP_OFFSET_C) * TEMP_LSB_PER_C,
                  y[3] * g_lsb, y[4] * g_lsb, y[5] * g_lsb]
        for i, c in enumerate(counts):
            self.regs[ACCEL_XOUT_H + 2 * i], self.regs[ACCEL_XOUT_H + 2 * i + 1] = _i16_be(c)
        if self.regs[USER_CTRL] & 0x40:
            self._fifo_push()

    def _fifo_push(self) -> None:
        """The enabled sensors' data registers into the FIFO, in register order; when full
        the oldest bytes are overwritten (FIFO_MODE 0) and FIFO_OFLOW_INT is set."""
        en = self.regs[FIFO_EN]
        data = bytearray()
        if en & 0x08:
            data += self.regs[ACCEL_XOUT_H:ACCEL_XOUT_H + 6]
        if en & 0x80:
            data += self.regs[TEMP_OUT_H:TEMP_OUT_H + 2]
        for bit, off in ((0x40, 0), (0x20, 2), (0x10, 4)):
            if en & bit:
                data += self.regs[GYRO_XOUT_H + off:GYRO_XOUT_H + off + 2]
        self.fifo += data
        if len(self.fifo) > FIFO_SIZE:
            del self.fifo[:len(self.fifo) - FIFO_SIZE]
            self._fifo_oflow = True

    def _read_source(self, t: float) -> Tuple[Vec, Vec, Optional[Vec], float]:
        if self.timed_source:
            return self.source(t)  # type: ignore[call-arg]
        return self.source()

    def _mpu_read(self, reg: int) -> int:
        if reg >= 0x80:
            return 0
        if reg == INT_STATUS:
            v = (0x01 if self._data_ready else 0x00) | (0x10 if self._fifo_oflow else 0x00)
            self._data_ready = False
            self._fifo_oflow = False
            return v
        if reg == FIFO_COUNTH:
            return (len(self.fifo) >> 8) & 0x1F
        if reg == FIFO_COUNTL:
            return len(self.fifo) & 0xFF
        if reg == FIFO_R_W:
            if not self.fifo:
                return 0xFF   # reading an empty FIFO
            v = self.fifo[0]
            del self.fifo[0]
            return v
        if self.regs[INT_PIN_CFG] & 0x10:  # INT_ANYRD_2CLEAR
            self._data_ready = False
        return self.regs[reg]

    def _mpu_write(self, reg: int, value: int, now: float) -> None:
        if reg >= 0x80 or reg == WHO_AM_I or ACCEL_XOUT_H <= reg <= 0x48 or reg == INT_STATUS:
            return  # read-only
        if reg == PWR_MGMT_1 and value & 0x80:
            self._power_on()
            self._busy_until = now + self.reset_busy_s / self.time_scale
            return
        if reg == USER_CTRL and value & 0x04:   # FIFO_RST, self-clearing
            self.fifo = bytearray()
            value &= ~0x04 & 0xFF
        if reg in (FIFO_COUNTH, FIFO_COUNTL):
            return
        if reg == FIFO_R_W:
            return    # writing the FIFO is not modelled
        self.regs[reg] = value

    # --- AK8963 ------------------------------------------------------------------------

    def _ak_power_on(self) -> None:
        self.ak = bytearray(0x13)
        self.ak[AK_WIA] = AK8963_ID
        self.ak[AK_INFO] = 0x9A
        self._ak_mode_t = self._now()
        self._ak_reading = False
        self._ak_single_at: Optional[float] = None

    def _ak_update(self, now: float) -> None:
        mode = self.ak[AK_CNTL1] & 0x0F
        if mode in (AK_MODE_CONT1, AK_MODE_CONT2):
            period = (0.125 if mode == AK_MODE_CONT1 else 0.01) / self.time_scale
            k = int((now - self._ak_mode_t) / period)
            if k > 0:
                self._ak_mode_t += k * period
                self._ak_measure(self._ak_mode_t)
        elif mode in (AK_MODE_SINGLE, AK_MODE_SELF_TEST) and self._ak_single_at is not None \
                and now >= self._ak_single_at:
            self._ak_single_at = None
            self._ak_measure(now, self_test=mode == AK_MODE_SELF_TEST)
            self.ak[AK_CNTL1] &= 0xF0  # back to power-down after one measurement

    def _ak_measure(self, t: float, self_test: bool = False) -> None:
        if self._ak_reading:  # data protection: a read is open, this sample is skipped
            self.ak[AK_ST1] |= 0x02  # DOR
            return
        if self.ak[AK_ST1] & 0x01:
            self.ak[AK_ST1] |= 0x02  # the previous sample was never read
        if self_test:
            body = (0.0, 0.0, 0.0)
            chip = (0.0, 0.0, -200.0 * AK_UT_PER_LSB_16)  # internal field, per datasheet sign
        else:
            _, _, mag, _ = self._read_source(t)
            body = mag if mag is not None else (0.0, 0.0, 0.0)
            n = self._rng.normal(0.0, self.mag_noise_ut, 3)
            # Body (MPU axes) to AK8963 axes: x and y swap, z flips.
            chip = (body[1] + n[0], body[0] + n[1], -body[2] + n[2])
        bit16 = bool(self.ak[AK_CNTL1] & 0x10)
        ut_per_lsb = AK_UT_PER_LSB_16 if bit16 else AK_UT_PER_LSB_14
        limit = 32760 if bit16 else 8190
        overflow = sum(abs(c) for c in chip) > AK_OVERFLOW_UT
        for i, c in enumerate(chip):
            adj = (self.asa[i] - 128) * 0.5 / 128 + 1.0
            raw = int(max(-limit, min(limit, round(c / adj / ut_per_lsb)))) & 0xFFFF
            self.ak[AK_HXL + 2 * i] = raw & 0xFF  # little-endian
            self.ak[AK_HXL + 2 * i + 1] = raw >> 8
        self.ak[AK_ST2] = (0x08 if overflow else 0) | (0x10 if bit16 else 0)
        self.ak[AK_ST1] |= 0x01

    def _ak_read(self, reg: int) -> int:
        if reg >= len(self.ak):
            return 0
        if AK_ASAX <= reg <= AK_ASAX + 2:
            return self.asa[reg - AK_ASAX] if (self.ak[AK_CNTL1] & 0x0F) == AK_MODE_FUSE else 0
        v = self.ak[reg]
        if AK_HXL <= reg <= AK_ST2:  # polling ST1 alone does not open a read
            self._ak_reading = reg != AK_ST2
            self.ak[AK_ST1] &= ~0x03 & 0xFF
        return v

    def _ak_write(self, reg: int, value: int, now: float) -> None:
        if reg == AK_CNTL1:
            self.ak[AK_CNTL1] = value & 0x1F
            mode = value & 0x0F
            self._ak_mode_t = now
            if mode in (AK_MODE_SINGLE, AK_MODE_SELF_TEST):
                self._ak_single_at = now + 0.0072 / self.time_scale  # 7.2 ms conversion
        elif reg == AK_CNTL2 and value & 0x01:
            self._ak_power_on()
        elif reg in (0x0C, 0x0F):  # ASTC, I2CDIS
            self.ak[reg] = value

    def snapshot(self) -> Dict[str, int]:
        """Register state for tests and the debug shell."""
        with self._lock:
            return {"PWR_MGMT_1": self.regs[PWR_MGMT_1], "CONFIG": self.regs[CONFIG],
                    "SMPLRT_DIV": self.regs[SMPLRT_DIV], "GYRO_CONFIG": self.regs[GYRO_CONFIG],
                    "ACCEL_CONFIG": self.regs[ACCEL_CONFIG],
                    "INT_PIN_CFG": self.regs[INT_PIN_CFG], "AK_CNTL1": self.ak[AK_CNTL1]}
