"""SimRobot: the Robot interface over a SimWorld, in process, on a virtual clock.

Timing (virtual seconds on ``self.clock``): a primitive takes a command latency, a
trapezoidal wheel-speed profile (sim.forward_speed / sim.turn_rate_dps cruise, fixed
ramps) and a settle time; a blocked primitive ends when the firmware would notice the
stall (STALL_DETECT_S after contact). The LiDAR completes a revolution every
1 / sim.lidar_rate_hz s, the camera a frame every 1 / hardware.camera.fps s, the IMU
samples at hardware.imu.rate_hz into a bounded buffer. ``next_scan`` / ``next_frame``
wait on the clock for the next completion, so with the default ``VirtualClock(auto=True)``
an episode runs as fast as the CPU allows and concurrent tasks share one time line.

The world is moved when a primitive ends; a sensor reading taken while it moves is not
hidden from the motion: a frame captured during a primitive sees the pose along the
profile at its stamp, and a LiDAR revolution that overlaps a primitive is swept (each
eighth of the revolution cast from the pose at its time), as a real spinning LiDAR on a
moving robot is. ``next_scan(since=t)`` / ``next_frame(since=t)`` wait for a revolution
that started (a frame captured) at or after t, so stop-and-go sensing sees none of that.
``stop()`` aborts a running primitive: the robot then travels the part of the
profile that elapsed and the result is ABORTED. Frames carry the camera model's
detections; images are rendered only with ``render=True`` (the fast path skips them).
"""
from __future__ import annotations

import asyncio
import logging
import math
from typing import List, Optional

import numpy as np

from drivers.sim.encoder import TICKS_PER_REV  # the firmware's fwconfig value
from drivers.sim.scene import Scene
from drivers.sim.world import SimWorld
from runtime.clock import Clock, VirtualClock
from runtime.config import Settings
from runtime.odometry import wheel_odometry
from runtime.primitive_limits import PrimitiveLimits, check_primitive
from runtime.robot import Robot, RobotError
from runtime.types import (Frame, ImuSample, Outcome, Pose, Primitive, PrimitiveKind,
                           PrimitiveResult, Scan, wrap_angle)

log = logging.getLogger(__name__)

LATENCY_S = 0.03         # command to first wheel motion (serial link + firmware tick)
SETTLE_S = 0.04          # wheels at rest to DONE reported
STALL_DETECT_S = 0.25    # firmware's stall detection after the wheels stop turning
FORWARD_ACCEL = 0.6      # m/s^2 (firmware ramp)
TURN_ACCEL = 6.0         # rad/s^2 of the body
IMU_BUFFER = 4096
SWEEP_CHUNKS = 8         # a revolution overlapping a motion is cast from 8 poses


class _Trapezoid:
    """Position / velocity / acceleration of a rest-to-rest trapezoidal profile."""

    def __init__(self, total: float, vmax: float, amax: float) -> None:
        self.total = abs(total)
        self.amax = amax
        if self.total >= vmax * vmax / amax:
            self.vpeak = vmax
            self.ta = vmax / amax
            self.tc = (self.total - vmax * vmax / amax) / vmax
        else:
            self.vpeak = math.sqrt(self.total * amax)
            self.ta = self.vpeak / amax
            self.tc = 0.0
        self.duration = 2.0 * self.ta + self.tc

    def position(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(t, 0.0, self.duration)
        a, ta, tc, vp = self.amax, self.ta, self.tc, self.vpeak
        up = 0.5 * a * t * t
        cruise = 0.5 * a * ta * ta + vp * (t - ta)
        td = t - ta - tc
        down = 0.5 * a * ta * ta + vp * tc + vp * td - 0.5 * a * td * td
        return np.where(t < ta, up, np.where(t < ta + tc, cruise, down))

    def velocity(self, t: np.ndarray) -> np.ndarray:
        a, ta, tc, vp = self.amax, self.ta, self.tc, self.vpeak
        v = np.where(t < ta, a * t, np.where(t < ta + tc, vp, vp - a * (t - ta - tc)))
        return np.where((t < 0) | (t > self.duration), 0.0, v)

    def accel(self, t: np.ndarray) -> np.ndarray:
        a, ta, tc = self.amax, self.ta, self.tc
        acc = np.where(t < ta, a, np.where(t < ta + tc, 0.0, -a))
        return np.where((t < 0) | (t > self.duration), 0.0, acc)

    def time_at(self, s: float) -> float:
        """When the profile has covered distance s (0 <= s <= total)."""
        s = min(max(s, 0.0), self.total)
        a, ta, tc, vp = self.amax, self.ta, self.tc, self.vpeak
        s1 = 0.5 * a * ta * ta
        if s <= s1:
            return math.sqrt(2.0 * s / a)
        if s <= s1 + vp * tc:
            return ta + (s - s1) / vp
        rem = self.total - s
        return self.duration - math.sqrt(max(0.0, 2.0 * rem / a))


def load_configured_scene(settings: Settings) -> Scene:
    """The scene [sim] names: scene_path if set, else generated from scene_seed."""
    if settings.sim.scene_path:
        from drivers.sim.scene import load_scene
        from runtime.paths import resolve
        return load_scene(resolve(settings.sim.scene_path))
    from drivers.sim.generator import generate_scene
    return generate_scene(settings.sim.scene_seed)


class SimRobot(Robot):
    """The simulated robot (see the module doc).

    With a manual ``VirtualClock(auto=False)`` every wait (execute, next_scan, next_frame)
    blocks until the caller advances the clock; a RealClock runs in (scaled) real time.
    """

    def __init__(self, settings: Optional[Settings] = None, scene: Optional[Scene] = None,
                 seed: int = 0, clock: Optional[Clock] = None, render: bool = False,
                 noise: Optional[bool] = None, start_pose: Optional[Pose] = None,
                 world: Optional[SimWorld] = None) -> None:
        self.settings = settings or Settings()
        s = self.settings
        self.limits = PrimitiveLimits.from_nav(s.nav)
        if world is None:
            scene = scene if scene is not None else load_configured_scene(s)
            world = SimWorld(scene, rng_seed=seed, noise=s.sim.noise if noise is None
                             else noise, settings=s, pose=start_pose)
        self.world = world
        self.scene = world.scene
        self.clock = clock if clock is not None else VirtualClock(auto=True)
        self.render = bool(render)
        self._started = False
        self._closed = False
        self._moving = False
        self._abort = False
        self._sleep_task: Optional[asyncio.Future] = None
        self._motion_t0 = 0.0
        self._frame_seq = 0
        self._scans = 0
        self._last_result: Optional[PrimitiveResult] = None
        self.scan_period = 1.0 / s.sim.lidar_rate_hz
        self.frame_period = 1.0 / s.hardware.camera.fps
        self.imu_period = 1.0 / s.hardware.imu.rate_hz
        self._imu_t = np.zeros(IMU_BUFFER)
        self._imu_acc = np.zeros((IMU_BUFFER, 3))
        self._imu_gyro = np.zeros((IMU_BUFFER, 3))
        self._imu_mag = np.zeros((IMU_BUFFER, 3))
        self._imu_n = 0            # samples written in total (ring index = n % size)
        self._imu_next = 0         # index k of the next sample, stamp k * imu_period
        self._fwd = _Trapezoid(s.nav.forward_step, s.sim.forward_speed, FORWARD_ACCEL)
        # The last (or running) motion: (t_move_start, t_move_end, start, end, profile,
        # fraction), for sensor readings taken while the robot moved.
        self._motion: Optional[tuple] = None

    # --- lifecycle -------------------------------------------------------------------

    async def start(self) -> None:
        if self._closed:
            raise RobotError("SimRobot was closed; create a new one")
        self._started = True
        self._imu_next = int(math.floor(self.clock.now() / self.imu_period)) + 1
        log.info("SimRobot started in %s at %s", self.scene.name, self.world.pose)

    async def close(self) -> None:
        if self._closed:
            return
        await self.stop()
        self._closed = True
        self._started = False

    def _check_open(self) -> None:
        if self._closed:
            raise RobotError("SimRobot is closed")
        if not self._started:
            raise RobotError("SimRobot not started: await robot.start() first")

    # --- motion ----------------------------------------------------------------------

    def _validate(self, p: Primitive) -> str:
        # The same check (and message) as HardwareRobot: runtime/primitive_limits.py.
        return check_primitive(p, self.limits) or ""

    def _profile(self, p: Primitive) -> _Trapezoid:
        sim = self.settings.sim
        if p.kind is PrimitiveKind.FORWARD:
            if abs(abs(p.amount) - self._fwd.total) < 1e-12:
                return self._fwd
            return _Trapezoid(p.amount, sim.forward_speed, FORWARD_ACCEL)
        return _Trapezoid(p.amount, math.radians(sim.turn_rate_dps), TURN_ACCEL)

    def primitive_duration(self, p: Primitive) -> float:
        """Virtual seconds an unobstructed primitive takes (latency + profile + settle)."""
        err = self._validate(p)
        if err:
            raise ValueError(err)
        return LATENCY_S + self._profile(p).duration + SETTLE_S

    def _wheels(self, p: Primitive, fraction: float):
        half_b = 0.5 * self.settings.robot.wheel_base
        if p.kind is PrimitiveKind.FORWARD:
            d = p.amount * fraction
            return d, d
        return -half_b * p.amount * fraction, half_b * p.amount * fraction

    async def execute(self, primitive: Primitive) -> PrimitiveResult:
        if self._closed or not self._started:
            return PrimitiveResult(primitive, Outcome.ERROR,
                                   detail="robot %s" % ("closed" if self._closed
                                                        else "not started"))
        err = self._validate(primitive)
        if err:
            log.warning("rejected primitive: %s", err)
            return PrimitiveResult(primitive, Outcome.ERROR, detail="rejected: " + err)
        if self._moving:
            return PrimitiveResult(primitive, Outcome.ERROR,
                                   detail="rejected: another primitive is running")
        world = self.world
        prof = self._profile(primitive)
        t0 = self.clock.now()
        self._fill_rest_imu(t0)
        start = world.pose
        world.begin_motion()
        dl, dr = self._wheels(primitive, 1.0)
        # Plan now (for the duration), move the world when the motion ends.
        planned, moved_l, moved_r, blocked = world.plan_wheels(dl, dr)
        frac = (abs(moved_l) + abs(moved_r)) / max(abs(dl) + abs(dr), 1e-12)
        if blocked:
            duration = LATENCY_S + prof.time_at(frac * prof.total) + STALL_DETECT_S
        else:
            duration = LATENCY_S + prof.duration + SETTLE_S
        self._moving = True
        self._abort = False
        self._motion_t0 = t0
        t_stop = prof.time_at(frac * prof.total) if blocked else prof.duration
        self._motion = (t0 + LATENCY_S, t0 + LATENCY_S + t_stop, start, planned, prof, frac)
        outcome = Outcome.BLOCKED if blocked else Outcome.DONE
        try:
            self._sleep_task = asyncio.ensure_future(self.clock.sleep(duration))
            try:
                await self._sleep_task
            except asyncio.CancelledError:
                if not self._abort:
                    raise
        finally:
            elapsed = self.clock.now() - t0
            if elapsed + 1e-9 < duration:
                # Aborted (stop() or cancellation): only the elapsed part of the profile.
                covered = float(prof.position(np.array([elapsed - LATENCY_S]))[0])
                f = min(frac, covered / max(prof.total, 1e-12))
                if f > 0:
                    planned, moved_l, moved_r, blocked = world.plan_wheels(
                        *self._wheels(primitive, f))
                else:
                    planned, moved_l, moved_r = start, 0.0, 0.0
                outcome = Outcome.ABORTED
                duration = elapsed
                frac = f
                self._motion = (t0 + LATENCY_S, t0 + max(elapsed, LATENCY_S), start,
                                planned, prof, f)
            world.set_pose(planned, check=False)
            world.bumps += 1 if blocked else 0
            world.hold()
            self._moving = False
            self._sleep_task = None
        end = world.pose
        gyro_yaw = self._motion_imu(primitive, prof, t0, duration, frac, start, end, blocked)
        result = PrimitiveResult(
            primitive, outcome, odom=self._odom(moved_l, moved_r), imu_yaw=gyro_yaw,
            duration=duration, ticks=self._ticks(moved_l, moved_r),
            detail=("collision after %.3f of the commanded motion" % frac) if
            outcome is Outcome.BLOCKED else ("aborted after %.3f s" % duration
                                             if outcome is Outcome.ABORTED else ""))
        self._last_result = result
        return result

    def _odom(self, ml: float, mr: float) -> Pose:
        """Encoder dead reckoning over the primitive, in the start frame."""
        return wheel_odometry(ml, mr, self.settings.robot.wheel_base)

    def _ticks(self, ml: float, mr: float):
        k = TICKS_PER_REV / (2.0 * math.pi * self.settings.robot.wheel_radius)
        return (int(round(ml * k)), int(round(mr * k)))

    async def stop(self) -> None:
        """Stop now: aborts a running primitive (its result is ABORTED)."""
        if self._moving and self._sleep_task is not None and not self._sleep_task.done():
            self._abort = True
            self._sleep_task.cancel()
        self.world.hold()

    # --- IMU -------------------------------------------------------------------------

    def _push_imu(self, stamps: np.ndarray, acc: np.ndarray, gyro: np.ndarray,
                  mag: np.ndarray) -> None:
        n = len(stamps)
        if n == 0:
            return
        if n > IMU_BUFFER:
            stamps, acc, gyro, mag = stamps[-IMU_BUFFER:], acc[-IMU_BUFFER:], \
                gyro[-IMU_BUFFER:], mag[-IMU_BUFFER:]
            self._imu_n += n - IMU_BUFFER
            n = IMU_BUFFER
        idx = (self._imu_n + np.arange(n)) % IMU_BUFFER
        self._imu_t[idx] = stamps
        self._imu_acc[idx] = acc
        self._imu_gyro[idx] = gyro
        self._imu_mag[idx] = mag
        self._imu_n += n

    def _next_stamps(self, until: float) -> np.ndarray:
        k1 = int(math.floor(until / self.imu_period + 1e-9))
        if k1 < self._imu_next:
            return np.zeros(0)
        k0 = max(self._imu_next, k1 - IMU_BUFFER + 1)
        self._imu_next = k1 + 1
        return np.arange(k0, k1 + 1) * self.imu_period

    def _fill_rest_imu(self, until: float) -> None:
        """Samples at rest up to `until` (never over a running primitive)."""
        if self._moving:
            until = min(until, self._motion_t0)
        st = self._next_stamps(until)
        if len(st):
            n = len(st)
            p = self.world.pose
            z = np.zeros(n)
            acc, gyro, mag = self.world.imu_arrays(n, z, z, z, np.full(n, p.theta))
            self._push_imu(st, acc, gyro, mag)

    def _motion_imu(self, p: Primitive, prof: _Trapezoid, t0: float, duration: float,
                    frac: float, start: Pose, end: Pose, blocked: bool) -> float:
        """IMU samples over the primitive from the true motion; returns the gyro yaw."""
        st = self._next_stamps(t0 + duration)
        if len(st) == 0:
            return 0.0
        tau = st - t0 - LATENCY_S
        # Scale the commanded profile to the true motion; after a contact it stays put.
        t_stop = prof.time_at(frac * prof.total) if frac < 1.0 else prof.duration
        moving = (tau >= 0) & (tau <= t_stop)
        true_dth = wrap_angle(end.theta - start.theta)
        true_ds = math.hypot(end.x - start.x, end.y - start.y)
        cmd = max(prof.position(np.array([t_stop]))[0], 1e-12)
        vel = np.where(moving, prof.velocity(tau), 0.0) / cmd
        acc_p = np.where(moving, prof.accel(tau), 0.0) / cmd
        pos = prof.position(np.minimum(tau, t_stop)) / cmd
        omega = vel * true_dth
        v = vel * true_ds * (1.0 if p.kind is PrimitiveKind.ROTATE or p.amount > 0 else -1.0)
        a = acc_p * true_ds
        theta = start.theta + pos * true_dth
        if p.kind is PrimitiveKind.ROTATE:
            v = np.zeros_like(v)
            a = np.zeros_like(a)
        n = len(st)
        acc, gyro, mag = self.world.imu_arrays(n, omega, a, v, theta,
                                               xy=(0.5 * (start.x + end.x),
                                                   0.5 * (start.y + end.y)))
        if blocked:
            # The bump: a short deceleration spike on x at contact.
            hit = int(np.searchsorted(tau, t_stop))
            if hit < n:
                acc[hit, 0] -= 3.0
        self._push_imu(st, acc, gyro, mag)
        # Gyro integration over the primitive (rectangle rule at the sample rate).
        return float(np.sum(gyro[:, 2]) * self.imu_period)

    def imu_since(self, stamp: float) -> List[ImuSample]:
        if not self._started:
            return []
        self._fill_rest_imu(self.clock.now())
        n = min(self._imu_n, IMU_BUFFER)
        if n == 0:
            return []
        start = self._imu_n - n
        idx = (start + np.arange(n)) % IMU_BUFFER
        t = self._imu_t[idx]
        sel = idx[t > stamp]
        acc, gyro, mag = self._imu_acc, self._imu_gyro, self._imu_mag
        return [ImuSample(float(self._imu_t[i]), (float(acc[i, 0]), float(acc[i, 1]),
                                                  float(acc[i, 2])),
                          (float(gyro[i, 0]), float(gyro[i, 1]), float(gyro[i, 2])),
                          (float(mag[i, 0]), float(mag[i, 1]), float(mag[i, 2])), 31.0)
                for i in sel]

    # --- sensors ---------------------------------------------------------------------

    async def _wait_until(self, t: float, timeout: Optional[float]) -> None:
        wait = max(0.0, t - self.clock.now())
        if timeout is not None and timeout < wait:
            await self.clock.sleep(max(0.0, timeout))
            raise asyncio.TimeoutError()
        await self.clock.sleep(wait)

    def _pose_at(self, t: float) -> Pose:
        """The true pose at clock time t (along the last motion's profile)."""
        m = self._motion
        if m is None or not (self._moving or self._overlaps_motion(t - 1e-9, t + 1e-9)):
            return self.world.pose
        ms, me, start, end, prof, frac = m
        if t <= ms:
            return start
        if t >= me:
            return end
        total = max(frac * prof.total, 1e-12)
        f = float(prof.position(np.array([t - ms]))[0]) / total
        f = min(max(f, 0.0), 1.0)
        dth = wrap_angle(end.theta - start.theta)
        return Pose(start.x + f * (end.x - start.x), start.y + f * (end.y - start.y),
                    wrap_angle(start.theta + f * dth))

    def _overlaps_motion(self, t0: float, t1: float) -> bool:
        m = self._motion
        return m is not None and t0 < m[1] and t1 > m[0] and m[2] != m[3]

    def _in_sweep(self, t: float) -> Pose:
        """Pose at t for a beam of a revolution known to overlap the last motion."""
        ms, me, start, end = self._motion[:4]
        if t <= ms:
            return start
        if t >= me:
            return end
        return self._pose_at(t)

    def _cast_from(self, pose: Pose, stamp: float) -> Scan:
        world = self.world
        saved = world._pose  # a sensor reading, not a teleport: keep the motion state
        world._pose = pose
        try:
            return world.lidar_scan(stamp)
        finally:
            world._pose = saved

    def _swept_scan(self, t: float) -> Scan:
        """A revolution ending at t that overlapped a motion: each angular sector is cast
        from the pose at the time the beam swept it."""
        period = self.scan_period
        parts = []
        first = None
        for j in range(SWEEP_CHUNKS):
            tj = t - period + (j + 0.5) * period / SWEEP_CHUNKS
            sc = self._cast_from(self._in_sweep(tj), t)
            first = first or sc
            lo, hi = 2.0 * math.pi * j / SWEEP_CHUNKS, 2.0 * math.pi * (j + 1) / SWEEP_CHUNKS
            sel = (sc.angles >= lo) & (sc.angles < hi)
            parts.append((sc.angles[sel], sc.ranges[sel], sc.quality[sel]))
        return Scan(stamp=t, angles=np.concatenate([p[0] for p in parts]),
                    ranges=np.concatenate([p[1] for p in parts]),
                    quality=np.concatenate([p[2] for p in parts]),
                    range_min=first.range_min, range_max=first.range_max)

    async def next_scan(self, timeout: Optional[float] = None,
                        since: Optional[float] = None) -> Scan:
        self._check_open()
        now = self.clock.now()
        k = math.floor(now / self.scan_period + 1e-9) + 1
        if since is not None:  # the revolution (k - 1) * period .. k * period starts >= since
            k = max(k, int(math.ceil(float(since) / self.scan_period - 1e-9)) + 1)
        t = k * self.scan_period
        await self._wait_until(t, timeout)
        self._check_open()
        self._scans += 1
        if self._overlaps_motion(t - self.scan_period, t):
            return self._swept_scan(t)
        return self._cast_from(self._pose_at(t), t)

    async def next_frame(self, timeout: Optional[float] = None,
                         since: Optional[float] = None) -> Frame:
        self._check_open()
        now = self.clock.now()
        k = math.floor(now / self.frame_period + 1e-9) + 1
        if since is not None:
            k = max(k, int(math.ceil(float(since) / self.frame_period - 1e-9)))
        t = k * self.frame_period
        await self._wait_until(t, timeout)
        self._check_open()
        self._frame_seq += 1
        world = self.world
        saved = world._pose
        world._pose = self._pose_at(t)  # mid-motion frames see the pose at their stamp
        try:
            image = world.render_frame() if self.render else None
            dets = tuple(world.detections(t))
        finally:
            world._pose = saved
        return Frame(stamp=t, image=image, seq=self._frame_seq, detections=dets)

    def health(self) -> dict:
        w = self.world
        last = self._last_result
        return {
            "backend": "sim",
            "scene": self.scene.name,
            "virtual_time": self.clock.now(),
            "started": self._started, "closed": self._closed,
            "lidar": {"ok": not self._closed, "scans": self._scans,
                      "rate_hz": self.settings.sim.lidar_rate_hz},
            "camera": {"ok": not self._closed, "frames": self._frame_seq,
                       "render": self.render},
            "imu": {"ok": not self._closed, "samples": self._imu_n,
                    "rate_hz": self.settings.hardware.imu.rate_hz},
            "motors": {"ok": not self._closed, "moving": self._moving, "bumps": w.bumps,
                       "last": None if last is None else last.outcome.value},
            "truth": {"x": w.pose.x, "y": w.pose.y, "theta": w.pose.theta},
        }
