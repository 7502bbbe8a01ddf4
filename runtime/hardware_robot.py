"""HardwareRobot: the Robot built from the four device drivers.

    LiDAR   drivers.rplidar_a1.RplidarA1   (rplidar-roboticia over pyserial)
    IMU     drivers.mpu9250.Mpu9250        (smbus2) read by an ImuReader thread
    camera  drivers.imx219.Camera          (gst-launch pipe, OpenCV V4L2/file)
    motors  drivers.rp2040.Rp2040Link      (the firmware's serial protocol)

hardware.backend = "jetbot" opens the real devices named in [hardware]; "sim" starts the
HIL rig (drivers/sim/hil.py), which puts the fakes and the firmware in MicroPython in
front of a simulated apartment, and the same drivers open those instead.

Every primitive is validated with the IMU: the gyro z rate is integrated over the
primitive into PrimitiveResult.imu_yaw, and a disagreement with the wheels' heading
change (odom.theta) beyond nav.imu_tolerance_deg marks the result: its detail starts
with IMU_DISAGREES (runtime/primitive_limits.py; the navigation core decides what to do
with it). Only samples that cover the primitive count: with a gap longer than
MAX_IMU_GAP_PERIODS sample periods (an I2C outage, a reader starved past the chip's
FIFO) imu_yaw is nan and the detail says IMU_UNAVAILABLE, never a disagreement computed
from what was missed. Sensor failures never stop the robot: the drivers recover
on their own and health() says what is degraded. Only a motor board that cannot be
reached makes start() fail, since nothing could move.
"""
from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from typing import Any, Dict, List, Optional

from runtime.clock import Clock, VirtualClock
from runtime.config import Settings
from runtime.primitive_limits import IMU_DISAGREES, IMU_UNAVAILABLE, PrimitiveLimits, \
    rejected
from runtime.robot import Robot, RobotError
from runtime.types import Frame, ImuSample, Outcome, Primitive, \
    PrimitiveResult, Scan

log = logging.getLogger(__name__)

# IMU coverage of a primitive: no two samples (nor the primitive's ends and the nearest
# samples) further apart than this many sample periods. Across such a gap the integral
# interpolates the rate, which is exact enough for a ramped turn (its rate changes by
# at most accel x gap) but not for one sample in a long outage.
MAX_IMU_GAP_PERIODS = 5
# The gyro's reading lags the motion (its low-pass filter, the HIL world's smoothing):
# the heading change is integrated this many sample periods past the primitive's end,
# while the robot stands still.
IMU_LAG_PERIODS = 3
# Longest wait for the reader to deliver the samples up to there (the FIFO's depth).
IMU_WAIT_PERIODS = 36


# Longest RPLIDAR A1 revolution at its slowest usable motor speed (~4 Hz).
_REVOLUTION_MAX_S = 0.25


class HardwareRobot(Robot):
    def __init__(self, settings: Settings, clock: Clock, *, rig: Any = None) -> None:
        self.settings = settings
        self.clock = clock
        self.rig = rig
        self._own_rig = rig is None
        self.lidar: Any = None
        self.imu: Any = None
        self.imu_reader: Any = None
        self.camera: Any = None
        self.link: Any = None
        self._imu_bus: Any = None
        self.started = False
        self.closed = False
        self.errors: Dict[str, str] = {}
        self.limits = PrimitiveLimits.from_nav(settings.nav)   # the same as SimRobot's
        self._last_scan_end: Optional[float] = None  # completion of the last scan handed out

    @property
    def time_scale(self) -> float:
        return float(getattr(self.clock, "time_scale", 1.0))

    # --- lifecycle ---------------------------------------------------------------------

    async def start(self) -> None:
        if self.started:
            return
        if self.closed:
            raise RobotError("this HardwareRobot was closed; make a new one")
        if isinstance(self.clock, VirtualClock):
            raise RobotError("HardwareRobot runs on real devices (or their real-time fakes): "
                             "give it a RealClock (time_scale > 1 for faster HIL runs), "
                             "not a VirtualClock")
        loop = asyncio.get_running_loop()
        hw = self.settings.hardware
        try:
            if hw.backend == "sim" and self.rig is None:
                from drivers.sim.hil import HilRig
                if abs(self.time_scale - self.settings.sim.time_scale) > 1e-9:
                    log.warning("clock time scale %g differs from sim.time_scale %g",
                                self.time_scale, self.settings.sim.time_scale)
                self.rig = HilRig(self.settings, time_scale=self.time_scale)
            if self.rig is not None and not self.rig.started:
                await loop.run_in_executor(None, self.rig.start)
            self._start_lidar(loop)
            await self._start_imu(loop)
            self._start_camera(loop)
            await self._start_link()
        except BaseException:
            await self.close()
            raise
        self.started = True

    def _start_lidar(self, loop: asyncio.AbstractEventLoop) -> None:
        from drivers.rplidar_a1 import RplidarA1
        cfg = self.settings.hardware.lidar
        port = self.rig.lidar_port if self.rig is not None else cfg.port
        self.lidar = RplidarA1(cfg, self.clock, port=port,
                               stall_timeout_s=cfg.stall_timeout_s * max(1.0, self.time_scale))
        self.lidar.start(loop)

    async def _start_imu(self, loop: asyncio.AbstractEventLoop) -> None:
        from drivers.mpu9250 import ImuError, ImuReader, Mpu9250
        cfg = self.settings.hardware.imu
        try:
            if self.rig is not None:
                bus = self.rig.imu_bus
            else:
                from smbus2 import SMBus
                bus = SMBus(cfg.i2c_bus)
            self._imu_bus = bus
            imu = Mpu9250(bus, cfg)
            await loop.run_in_executor(None, imu.configure)
        except (OSError, ImuError, ValueError) as exc:
            self.errors["imu"] = str(exc)
            log.error("IMU unavailable (%s): primitives go unvalidated (imu_yaw = nan)", exc)
            return
        self.imu = imu
        if cfg.calibration_s > 0:
            try:
                await loop.run_in_executor(None, imu.calibrate_gyro,
                                           cfg.calibration_s / self.time_scale)
            except ImuError as exc:
                self.errors["imu_calibration"] = str(exc)
                log.warning("gyro calibration skipped: %s", exc)
        self.imu_reader = ImuReader(imu, self.clock, time_scale=self.time_scale)
        self.imu_reader.start()

    def _start_camera(self, loop: asyncio.AbstractEventLoop) -> None:
        from drivers.imx219 import Camera
        argv = self.rig.camera_argv() if self.rig is not None else None
        self.camera = Camera(self.settings.hardware.camera, self.clock, argv=argv,
                             time_scale=self.time_scale)
        self.camera.start(loop)

    async def _start_link(self) -> None:
        cfg = self.settings.hardware.rp2040
        port = self.rig.rp2040_port if self.rig is not None and self.rig.rp2040_port \
            else cfg.port
        try:
            from drivers.rp2040 import Rp2040Link
        except ImportError as exc:
            raise RobotError("the RP2040 link driver (drivers/rp2040.py) is missing: %s" % exc)
        link = Rp2040Link(port, cfg, self.clock, geometry=self.settings.robot,
                          limits=self.limits)
        try:
            await link.connect()
        except Exception as exc:
            raise RobotError("RP2040 motor board on %s not reachable: %s" % (port, exc))
        self.link = link

    async def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        loop = asyncio.get_running_loop()
        if self.link is not None:
            try:
                await self.link.stop()
            except Exception as exc:  # the board may be gone; closing goes on
                log.warning("RP2040 stop on close failed: %s", exc)
            closer = getattr(self.link, "close", None)
            if closer is not None:
                try:
                    res = closer()
                    if asyncio.iscoroutine(res):
                        await res
                except Exception as exc:
                    log.warning("RP2040 link close failed: %s", exc)
        parts = [self.imu_reader, self.camera, self.lidar]
        await loop.run_in_executor(None, _close_all, parts)
        bus = self._imu_bus
        if bus is not None and (self.rig is None or bus is not self.rig.imu_bus):
            try:
                bus.close()
            except OSError:
                pass
        if self.rig is not None and self._own_rig:
            await loop.run_in_executor(None, self.rig.close)

    # --- motion ------------------------------------------------------------------------

    async def execute(self, primitive: Primitive) -> PrimitiveResult:
        if self.link is None or self.closed:
            return PrimitiveResult(primitive, Outcome.ERROR,
                                   detail="robot not started (or closed): no motor link")
        refused = rejected(primitive, self.limits)
        if refused is not None:
            log.warning("%s", refused.detail)
            return refused
        t0 = self.clock.now()
        try:
            # A cancellation propagates: Rp2040Link.execute sends STOP (shielded, bounded)
            # before re-raising, so a cancelled primitive never leaves the wheels driving.
            result = await self.link.execute(primitive)
        except Exception as exc:  # a link failure is an outcome, never an exception
            log.warning("executing %s failed: %s", primitive, exc)
            result = PrimitiveResult(primitive, Outcome.ERROR, duration=self.clock.now() - t0,
                                     detail="link error: %s" % exc)
        t1 = self.clock.now()
        return await self._validate(result, t0, t1)

    async def _validate(self, result: PrimitiveResult, t0: float, t1: float) -> PrimitiveResult:
        if self.imu_reader is None:
            return result
        from drivers.mpu9250 import integrate_yaw
        period = 1.0 / self.imu.rate_hz
        t_end = t1 + IMU_LAG_PERIODS * period
        # Let the samples up to t_end arrive: the reader drains the chip's FIFO every two
        # periods, later when starved; the FIFO holds IMU_WAIT_PERIODS of them.
        await self.clock.sleep(max(0.0, t_end - self.clock.now()) + 2.0 * period)
        for _ in range(IMU_WAIT_PERIODS):
            newest = getattr(self.imu_reader, "newest", None)
            if newest is not None and newest >= t_end:
                break
            await self.clock.sleep(period)
        samples = self.imu_reader.samples.between(t0 - period, t_end + period)
        gap = imu_gap(samples, t0, t_end)
        max_gap = MAX_IMU_GAP_PERIODS * period
        if gap > max_gap:
            why = ("no IMU samples during the primitive" if not samples else
                   "IMU samples do not cover the primitive (a %.2f s gap, at most %.2f s)"
                   % (gap, max_gap))
            note = "%s: %s" % (IMU_UNAVAILABLE, why)
            detail = result.detail + "; " + note if result.detail else note
            return dataclasses.replace(result, imu_yaw=float("nan"), detail=detail)
        yaw = integrate_yaw(samples, t0, t_end)
        detail = result.detail
        p = result.primitive
        want = result.odom.theta          # what the wheels say the robot turned
        tol = math.radians(self.settings.nav.imu_tolerance_deg)
        if abs(yaw - want) > tol:
            note = "%s: imu yaw %+.1f deg, wheels %+.1f deg (tolerance %.0f deg)" % (
                IMU_DISAGREES, math.degrees(yaw), math.degrees(want),
                self.settings.nav.imu_tolerance_deg)
            log.warning("%s: %s", p, note)
            detail = note + "; " + detail if detail else note
        return dataclasses.replace(result, imu_yaw=yaw, detail=detail)

    async def stop(self) -> None:
        if self.link is not None:
            await self.link.stop()

    # --- sensors -----------------------------------------------------------------------

    async def next_scan(self, timeout: Optional[float] = None,
                        since: Optional[float] = None) -> Scan:
        if self.lidar is None:
            raise RobotError("no LiDAR: robot not started")
        if since is None:
            return await self.lidar.next_scan(timeout)
        # A revolution started when the previous one completed (the driver stamps the
        # completion); skip those that began before `since` (they saw the motion).
        deadline = None if timeout is None else self.clock.now() + timeout
        while True:
            left = None if deadline is None else max(0.0, deadline - self.clock.now())
            scan = await self.lidar.next_scan(left)
            started = self._last_scan_end
            self._last_scan_end = scan.stamp
            if started is None or scan.stamp - started > _REVOLUTION_MAX_S:
                started = scan.stamp - _REVOLUTION_MAX_S  # not the one before: assume slow
            if started >= since:
                return scan

    async def next_frame(self, timeout: Optional[float] = None,
                         since: Optional[float] = None) -> Frame:
        if self.camera is None:
            raise RobotError("no camera: robot not started")
        deadline = None if timeout is None else self.clock.now() + timeout
        while True:
            left = None if deadline is None else max(0.0, deadline - self.clock.now())
            frame = await self.camera.next_frame(left)
            if since is None or frame.stamp >= since:
                return frame

    def imu_since(self, stamp: float) -> List[ImuSample]:
        if self.imu_reader is None:
            return []
        return self.imu_reader.samples.since(stamp)

    def health(self) -> dict:
        out: Dict[str, Any] = {"backend": self.settings.hardware.backend}
        out["lidar"] = self.lidar.status() if self.lidar is not None else {"state": "absent"}
        if self.imu is not None:
            out["imu"] = dict(self.imu.status(), samples=self.imu_reader.count)
        else:
            out["imu"] = {"state": "absent", "last_error": self.errors.get("imu", "")}
        out["camera"] = self.camera.status() if self.camera is not None else {"state": "absent"}
        if self.link is not None:
            try:
                out["rp2040"] = self.link.status()
            except Exception as exc:
                out["rp2040"] = {"state": "error", "last_error": str(exc)}
        else:
            out["rp2040"] = {"state": "absent"}
        if self.rig is not None:
            out["rig"] = self.rig.status()
        return out


def imu_gap(samples: List[ImuSample], t0: float, t1: float) -> float:
    """The longest stretch of [t0, t1] without an IMU sample (inf when none falls in it)."""
    stamps = [s.stamp for s in samples if t0 <= s.stamp <= t1]
    if not stamps:
        return float("inf")
    gap = max(stamps[0] - t0, t1 - stamps[-1])
    for a, b in zip(stamps, stamps[1:]):
        gap = max(gap, b - a)
    return gap


def _close_all(parts: List[Any]) -> None:
    for p in parts:
        if p is not None:
            try:
                p.close()
            except Exception:
                log.exception("closing %s failed", type(p).__name__)
