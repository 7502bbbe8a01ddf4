"""The hardware-in-the-loop rig: device fakes wired to one simulated world.

With hardware.backend = "sim", HardwareRobot asks this rig for its devices and opens
them with the real drivers:

    LiDAR    RplidarFake on a pty (symlink <workdir>/ttyLIDAR) scanning world.lidar_scan
    IMU      Mpu9250Bus (register fake, passed in place of smbus2.SMBus) reading
             world.imu_sample
    camera   drivers/sim/camera_fake.py as the pipeline process, fed by a FrameServer
             rendering world.render_frame
    RP2040   the real firmware in the MicroPython unix port on a pty (FirmwareSim,
             symlink <workdir>/ttyRP2040) whose simulated HAL closes its control loop
             through the PlantLink: each control tick's intended wheel travel goes
             to world.move_wheels, the firmware waits for the answer and its encoders
             count only the travel the world accepted (a world that does not answer
             stalls the robot), and a robot driving into an obstacle has its wheels
             held (stall)

SimWorld is not thread-safe and four threads touch it (plant link, LiDAR, IMU, frame
server), so every access goes through one lock. The world's sensor models add the
noise and biases; the register and serial fakes add none of their own. `world` may be
any object with the SimWorld methods used here, render_frame taking a `pose` keyword
(drivers/sim/box_room.BoxRoom in tests).
"""
from __future__ import annotations

import collections
import inspect
import logging
import math
import os
import shutil
import tempfile
import threading
import time
from typing import Any, Deque, Dict, List, Optional, Tuple

import numpy as np

from drivers.sim.camera_fake import FrameServer
from drivers.sim.lidar_fake import RplidarFake
from drivers.sim.mpu9250_fake import Mpu9250Bus
from runtime.config import Settings
from runtime.types import wrap_angle

log = logging.getLogger(__name__)

# Without a plant tick for this long (real seconds) the wheels are taken to be at rest.
REST_AFTER_S = 0.1
# Each of the two moving averages (simulated seconds) that smooth the world's stepwise
# heading into the IMU fake's rates (HilRig._rates), at least: rounded up to whole IMU
# sample periods, so the plant ticks' ripple does not alias into the sampled rate. The
# rate lags by one window and settles two windows after the world stops.
RATE_WINDOW_S = 0.03
# Fastest turn (rad/s) and speed (m/s) the IMU fake's history ramps a tick's step at:
# within the gyro's +-500 deg/s (8.7 rad/s) and well above what the robot drives.
MAX_TURN_RATE = 6.0
MAX_SPEED = 1.0


def build_world(settings: Settings) -> Any:
    """The simulated apartment named by [sim] (scene file, or generated from the seed)."""
    from drivers.sim.world import SimWorld
    sim = settings.sim
    if sim.scene_path:
        from drivers.sim.scene import load_scene
        from runtime.paths import resolve
        scene = load_scene(resolve(sim.scene_path))
    else:
        from drivers.sim.generator import generate_scene
        scene = generate_scene(sim.scene_seed)
    return SimWorld(scene, rng_seed=sim.scene_seed, noise=sim.noise, settings=settings)


class HilRig:
    """Starts the fakes around a world and tells the drivers where they are."""

    def __init__(self, settings: Settings, world: Any = None, *, workdir: Optional[str] = None,
                 time_scale: Optional[float] = None, firmware: bool = True) -> None:
        self.settings = settings
        self.world = world
        self.time_scale = float(time_scale if time_scale is not None
                                else settings.sim.time_scale)
        self._own_workdir = workdir is None
        self.workdir = workdir or tempfile.mkdtemp(prefix="grip-hil-")
        self.with_firmware = firmware
        self.lock = threading.RLock()
        self.lidar: Optional[RplidarFake] = None
        self.imu_bus: Optional[Mpu9250Bus] = None
        self.frames: Optional[FrameServer] = None
        self.plant: Any = None
        self.firmware: Any = None
        self.rp2040_port = ""
        self._last_tick = time.monotonic()
        self._moving = False
        self._hist: Deque[Tuple[float, float, float]] = collections.deque(maxlen=512)
        self._last_theta = 0.0
        self._last_xy = (0.0, 0.0)
        self._wheels_take_dt = False
        # The IMU's sample period as the driver programs it (1 kHz / (1 + SMPLRT_DIV)).
        period = max(1, int(round(1000.0 / settings.hardware.imu.rate_hz))) / 1000.0
        self.rate_window_s = math.ceil(RATE_WINDOW_S / period - 1e-9) * period
        self.started = False

    # --- world access (all under the lock) ---------------------------------------------

    def _lidar_source(self) -> Tuple[np.ndarray, np.ndarray]:
        with self.lock:
            s = self.world.lidar_scan(time.monotonic())
        return s.angles, s.ranges

    def _imu_source(self, at: Optional[float] = None) -> Tuple[Any, Any, Any, float]:
        """The IMU fake's reading for its sample taken at `at` (monotonic; default now)."""
        with self.lock:
            # Under the lock: every tick recorded so far is stamped before this reading.
            now = time.monotonic() if at is None else min(at, time.monotonic())
            if self._moving and now - self._last_tick > REST_AFTER_S:
                self._moving = False
                hold = getattr(self.world, "hold", None)
                if hold is not None:
                    hold()
            s = self.world.imu_sample(now)
            w_world = float(getattr(self.world, "angular_velocity",
                                    getattr(self.world, "yaw_rate", 0.0)))
            v_world = float(getattr(self.world, "linear_velocity",
                                    getattr(self.world, "speed", 0.0)))
            w, v = self._rates(now)
        # The world's rates come from one tick's travel over that tick's (jittery) arrival
        # interval, so sampling them is biased; a gyro measures the heading's derivative.
        # Replace the true-rate part of the reading by the smoothed derivative of the
        # heading (_rates), which integrates back to exactly the heading the world turned.
        gyro = (s.gyro[0], s.gyro[1], s.gyro[2] - w_world + w)
        accel = (s.accel[0], s.accel[1] - v_world * w_world + v * w, s.accel[2])
        return accel, gyro, s.mag, s.temperature

    def _rates(self, now: float) -> Tuple[float, float]:
        """Yaw rate and speed as the gyro (and the accelerometer's centripetal term) sees
        them at `now`: the derivative of the heading (path length) smoothed by two moving
        averages of rate_window_s each.

        The world moves in steps, one per plant tick; _record turns each into a short ramp
        (a heading history that is piecewise linear in time). The derivative of its double
        moving average is a continuous rate whose integral over any span that starts and
        ends at rest is exactly the heading change, however the ticks jitter: the IMU
        turns exactly as far as the world did. A rate held from the window ending at the
        newest tick until the next one is biased by the jitter instead (a late tick makes
        the next window steep and holds it long: 96 to 121 deg read for 90 deg turns)."""
        if not self._hist:
            return 0.0, 0.0
        h = np.asarray(self._hist)
        t = h[:, 0]
        val = h[:, 1:] - h[-1, 1:]        # relative to the newest pose: exact zero at rest
        win = self.rate_window_s / self.time_scale      # real seconds
        q = np.array([now - 2.0 * win, now - win, now])
        # Running integral of the piecewise linear history at the breakpoints, then at q
        # (held constant before the first and after the last breakpoint).
        dt = np.diff(t)[:, None]
        cum = np.zeros_like(val)
        cum[1:] = np.cumsum(0.5 * (val[:-1] + val[1:]) * dt, axis=0)
        slope = np.zeros_like(val)
        slope[:-1] = np.diff(val, axis=0) / np.maximum(dt, 1e-12)
        i = np.searchsorted(t, q, side="right") - 1
        before = i < 0
        i = np.maximum(i, 0)
        x = np.maximum(q - t[i], 0.0)[:, None]
        seg_end = np.append(t[1:], np.inf)[i][:, None] - t[i][:, None]
        xr = np.minimum(x, seg_end)           # inside the segment: ramp; beyond: hold
        c = cum[i] + val[i] * xr + 0.5 * slope[i] * xr * xr + (val[i] + slope[i] * xr) * (x - xr)
        c[before] = (val[0] * (q[before] - t[0])[:, None]) if before.any() else c[before]
        rate = (c[2] - 2.0 * c[1] + c[0]) / (win * win) / self.time_scale  # per sim second
        return float(rate[0]), float(rate[1])

    def _record(self, now: float) -> None:
        """The world's pose after a tick into the heading / path history. The world jumps
        by a tick's travel at once; the history ramps to it from `now` (or from the end of
        a ramp still running) at up to MAX_TURN_RATE / MAX_SPEED, so a big tick (the
        firmware stalled while its motors ran) reads as a fast turn, not as a spike past
        the gyro's full scale. Nothing is lost: the ramp ends where the world is."""
        p = self.world.pose
        if not self._hist:
            self._hist.append((now, p.theta, 0.0))
            self._last_theta, self._last_xy = p.theta, (p.x, p.y)
            return
        t_last, th_last, s_last = self._hist[-1]
        dth = wrap_angle(p.theta - self._last_theta)
        ds = math.hypot(p.x - self._last_xy[0], p.y - self._last_xy[1])
        fwd = math.cos(math.atan2(p.y - self._last_xy[1], p.x - self._last_xy[0])
                       - p.theta) >= 0 if ds > 0 else True
        self._last_theta, self._last_xy = p.theta, (p.x, p.y)
        if dth == 0.0 and ds == 0.0:
            return
        start = max(now, t_last)
        dur = max(abs(dth) / MAX_TURN_RATE, ds / MAX_SPEED) / self.time_scale
        if start > t_last:
            self._hist.append((start, th_last, s_last))
        self._hist.append((start + dur, th_last + dth, s_last + (ds if fwd else -ds)))

    def _render(self, width: int, height: int) -> np.ndarray:
        # Only the pose is read under the lock: a frame takes tens of milliseconds to
        # draw, and the plant link and the IMU fake wait for the lock on every tick.
        with self.lock:
            pose = self.world.pose
        return self.world.render_frame(width, height, pose=pose)

    def _apply(self, d_left: float, d_right: float) -> Tuple[bool, bool, float, float]:
        """Plant-link callback: one firmware control tick of intended wheel travel.

        The world moves the robot as far as it can and says how far each wheel got; the
        firmware waits for this answer every control tick and its encoders count exactly
        that, so nothing slow may run here or hold the lock for long. Into an obstacle
        both wheels are held, and stay held on every tick the firmware keeps driving into
        it (its HAL keeps sending the drive's push), so the firmware's stall detection
        sees silent encoders."""
        with self.lock:
            # Stamped under the lock: an IMU reading taken before this tick was recorded
            # must never have a later stamp than the tick (it would lose the tick's turn).
            now = time.monotonic()
            dt = min(max((now - self._last_tick) * self.time_scale, 1e-3), 0.1)
            self._last_tick = now
            self._moving = d_left != 0.0 or d_right != 0.0
            if not self._hist:
                self._record(now - dt / self.time_scale)
            if self._wheels_take_dt:
                ml, mr, blocked = self.world.move_wheels(d_left, d_right, dt)
            else:  # a world without the dt argument (BoxRoom)
                ml, mr, blocked = self.world.move_wheels(d_left, d_right)
            self._record(now)
        return bool(blocked), bool(blocked), float(ml), float(mr)

    # --- lifecycle ---------------------------------------------------------------------

    @property
    def lidar_port(self) -> str:
        return os.path.join(self.workdir, "ttyLIDAR")

    @property
    def frame_socket(self) -> str:
        return os.path.join(self.workdir, "frames.sock")

    def camera_argv(self) -> List[str]:
        from drivers.imx219 import sim_argv
        return sim_argv(self.settings.hardware.camera, self.frame_socket, self.time_scale)

    def start(self) -> "HilRig":
        if self.started:
            return self
        if self.world is None:
            self.world = build_world(self.settings)
        self._wheels_take_dt = "dt" in inspect.signature(self.world.move_wheels).parameters
        self._warm_up_world()
        sim = self.settings.sim
        try:
            self.lidar = RplidarFake(self._lidar_source, self.lidar_port,
                                     rate_hz=sim.lidar_rate_hz, nodes_per_rev=sim.lidar_beams,
                                     time_scale=self.time_scale,
                                     baudrate=self.settings.hardware.lidar.baudrate,
                                     range_max_m=self.settings.hardware.lidar.range_max,
                                     seed=sim.scene_seed).start()
            self.imu_bus = Mpu9250Bus(self._imu_source,
                                      address=self.settings.hardware.imu.address,
                                      time_scale=self.time_scale, gyro_noise_dps=0.0,
                                      accel_noise_ug=0.0, mag_noise_ut=0.0,
                                      timed_source=True,
                                      seed=sim.scene_seed)
            self.frames = FrameServer(self._render, self.frame_socket).start()
            if self.with_firmware:
                self._start_firmware()
        except Exception:
            self.close()
            raise
        self.started = True
        log.info("HIL rig up in %s (time scale %g): lidar %s, rp2040 %s", self.workdir,
                 self.time_scale, self.lidar_port, self.rp2040_port or "-")
        return self

    def _warm_up_world(self) -> None:
        """Run the world's numba kernels once here, before any fake thread exists.

        A first call compiles for seconds while holding the world lock (and the GIL):
        inside the LiDAR fake's thread that would starve the plant link, the firmware,
        which waits for the world every control tick, would count no travel and report
        a stalled wheel mid-motion."""
        self._lidar_source()
        self._imu_source()
        self._render(64, 48)     # the camera fake's frames (numba rasteriser)
        plan = getattr(self.world, "plan_wheels", None)
        if plan is not None:
            with self.lock:
                plan(0.0, 0.0)   # the swept-collision kernel; nothing moves

    def _start_firmware(self) -> None:
        from drivers.sim.firmware_sim import FirmwareSim
        from drivers.sim.plant_link import PlantLink
        self.plant = PlantLink(self._apply).start()
        self.firmware = FirmwareSim(plant=self.plant.address, time_scale=self.time_scale,
                                    link=os.path.join(self.workdir, "ttyRP2040"))
        self.rp2040_port = self.firmware.start()

    def close(self) -> None:
        for name in ("firmware", "plant", "frames", "lidar"):
            part = getattr(self, name)
            if part is not None:
                try:
                    part.close()
                except Exception:  # tearing down must reach every part
                    log.exception("HIL rig: closing %s failed", name)
                setattr(self, name, None)
        if self.imu_bus is not None:
            self.imu_bus.close()
            self.imu_bus = None
        if self._own_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)
        self.started = False

    def __enter__(self) -> "HilRig":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def status(self) -> Dict[str, Any]:
        out: Dict[str, Any] = {"workdir": self.workdir, "time_scale": self.time_scale}
        if self.lidar is not None:
            out["lidar_fake"] = dict(self.lidar.stats, motor=self.lidar.motor_running)
        if self.imu_bus is not None:
            out["imu_fake"] = {"transactions": self.imu_bus.transactions,
                               "failures": self.imu_bus.failures}
        if self.frames is not None:
            out["frames_served"] = self.frames.served
        if self.plant is not None:
            out["plant_ticks"] = self.plant.n_ticks
        return out
