"""SimWorld: the robot's true state in a scene and the models of its sensors and wheels.

One world serves three clients: SimRobot (in process, virtual time), and the HIL rig's
device fakes (RPLIDAR, MPU-9250, camera pipe) plus the firmware's plant link, which moves
the wheels. Everything is SI and in the world frame of docs/architecture.md (metres,
radians, CCW).

What it exposes:

- ``pose``: true robot Pose (centre of the footprint). ``set_pose`` teleports.
- ``move_wheels(d_left, d_right, dt=None) -> (moved_left, moved_right, blocked)``:
  the wheels turn by the given travel (metres at the tyre; what the encoders count). The
  floor turns it into true motion with noise drawn once per motion segment (a segment
  starts with the first non-zero call after rest or after ``begin_motion``): translation
  scale error (sim.forward_sigma per 10 cm), rotation scale error (sim.rotate_sigma_deg
  per 90 deg), heading drift while driving straight, and with sim.slip_prob a slip that
  loses 20-70 % of the motion while the encoders still count. Motion is swept in 5 mm
  sub-steps against the footprint (circle of robot.radius) and the obstacles lower than
  sim.robot_height; on contact the robot stops at the last pose outside every obstacle,
  the returned travel is what the wheels turned before contact and ``blocked`` is True.
  A robot that keeps pushing into the obstacle gets zero travel and ``blocked`` on every
  call; zero travel is no push (rest, not blocked). The HIL plant link relies on this: it
  passes each firmware tick's intended travel and the encoders count what is returned.
  With ``dt`` the call also sets ``linear_velocity``, ``angular_velocity`` and
  ``linear_accel`` (what an IMU fake reads while the robot moves); a zero call rests.
- ``lidar_scan(stamp) -> Scan``: one RPLIDAR A1 revolution in the LiDAR frame
  (hardware.lidar mount; CCW angles in [0, 2 pi), about 1 deg apart with a random start
  phase), ranges with ~1 % noise quantised to 0.25 mm, inf for no return (beyond range,
  closer than range_min, or a dropout: more likely on dark surfaces and glancing hits),
  quality 0..63 (0 = no return). Only obstacles cut by the scan plane
  (hardware.lidar.mount_z) are seen: low things (a ball, a low shelf) are not.
- ``imu_sample(stamp) -> ImuSample`` and ``imu_arrays(...)``: body-frame gyro (true rates +
  per-world bias + white noise), accelerometer (+9.81 on z at rest, forward and centripetal
  acceleration while moving), magnetometer (earth field rotated into the body, plus the
  indoor disturbance near steel appliances and the robot's own hard-iron offset), in uT.
- ``detections(stamp) -> List[Detection]``: the camera model (detection_model.py). Its
  noise comes from a generator of its own per observation, seeded by (world seed, frame
  counter, stamp, true pose): independent across observations (never the same first draw
  at every pose), reproducible for an episode replayed with the same seed.
- ``render_frame(width, height, pose=None) -> np.ndarray``: BGR uint8 first-person view
  (from the robot's pose by default), consistent with the detection boxes (render.py).
"""
from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np

from drivers.sim.camera_model import intrinsics_from
from drivers.sim.detection_model import DetectionModel
from drivers.sim.geometry import compile_scene
from drivers.sim.raycast import (cast_rays, clearance, imu_fill, lidar_returns,
                                 sweep_motion)
from drivers.sim.scene import Scene
from runtime.config import Settings
from runtime.types import Detection, ImuSample, Pose, Scan, wrap_angle

G = 9.80665
SWEEP_STEP = 0.005
EARTH_H_UT = 20.0     # horizontal earth field, typical mid-latitude
EARTH_Z_UT = -43.0    # vertical component (down is negative in a z-up frame)
STEEL = {"refrigerator": 1.0, "oven": 0.8, "microwave": 0.5, "sink": 0.4, "radiator": 0.9,
         "toilet": 0.2, "tv": 0.3}


class SimWorld:
    def __init__(self, scene: Scene, rng_seed: int = 0, noise: bool = True,
                 settings: Optional[Settings] = None, pose: Optional[Pose] = None) -> None:
        self.scene = scene
        self.settings = settings or Settings()
        self.noise = bool(noise)
        self.seed = int(rng_seed)
        self.rng = np.random.default_rng(rng_seed)
        self._frames = 0
        s = self.settings
        self.radius = s.robot.radius
        self.base = s.robot.wheel_base
        self.geom = compile_scene(scene)
        self._lidar_boxes, self._lidar_circles = self.geom.at_height(s.hardware.lidar.mount_z)
        self._coll_boxes, self._coll_circles = self.geom.below(s.sim.robot_height)
        self.intrinsics = intrinsics_from(s)
        self._detector = DetectionModel(scene, self.geom, s, self.intrinsics)
        self._renderer = None
        self._gt = None
        n = s.sim.lidar_beams
        self._beam = np.arange(n, dtype=np.float64) * (2.0 * math.pi / n)
        self._r = np.empty(n)
        self._cos = np.empty(n)
        self._ref = np.empty(n)
        self._sweep = np.empty(5)
        self._empty = np.empty(0)
        self._empty2 = np.empty((0, 9))
        # Per-world sensor biases (a real IMU's turn-on bias).
        nz = 1.0 if self.noise else 0.0
        self.gyro_bias = nz * self.rng.uniform(-1, 1, 3) * math.radians(s.sim.gyro_bias_dps)
        self.accel_bias = nz * self.rng.uniform(-1, 1, 3) * 0.05
        self.mag_hard_iron = nz * self.rng.uniform(-1, 1, 3) * 6.0
        self.north = float(self.rng.uniform(-math.pi, math.pi))   # world angle of north
        self._steel = [(o.position[0], o.position[1], STEEL[o.label])
                       for o in scene.objects if o.label in STEEL]
        self._steel += [(f.position[0], f.position[1], STEEL[f.kind])
                        for f in scene.furniture if f.kind in STEEL]
        self.linear_velocity = 0.0
        self.angular_velocity = 0.0
        self.linear_accel = 0.0
        self._at_rest = True
        self._seg = (0.0, 0.0, 0.0, 1.0)   # translation scale, rotation scale, drift, slip
        self.bumps = 0
        if pose is None:
            pose = self.ground_truth().sample_start_poses(1, seed=rng_seed)[0]
        self._pose = Pose()
        self.set_pose(pose)

    # --- state -----------------------------------------------------------------------

    @property
    def pose(self) -> Pose:
        return self._pose

    def set_pose(self, pose: Pose, check: bool = True) -> None:
        """Teleport the robot (ValueError when its footprint would overlap an obstacle)."""
        vals = (pose.x, pose.y, pose.theta)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("pose must be finite, got %r" % (pose,))
        if check:
            cl = self.clearance(pose.x, pose.y)
            if cl < self.radius - 1e-9:
                raise ValueError("pose (%.3f, %.3f) is %.3f m from an obstacle; the robot "
                                 "(radius %.3f m) would overlap it" % (pose.x, pose.y, cl,
                                                                       self.radius))
        self._pose = Pose(float(pose.x), float(pose.y), wrap_angle(float(pose.theta)))
        self.hold()

    def clearance(self, x: float, y: float) -> float:
        """Distance (m) from a point to the nearest obstacle the robot can hit."""
        return float(clearance(x, y, self._coll_boxes, self._coll_circles))

    def ground_truth(self):
        """GroundTruth at the mapping resolution for this robot (built once)."""
        if self._gt is None:
            from drivers.sim.groundtruth import GroundTruth
            self._gt = GroundTruth(self.scene, self.settings.mapping.resolution, self.radius,
                                   self.settings.sim.robot_height)
        return self._gt

    # --- wheels ----------------------------------------------------------------------

    def hold(self) -> None:
        """The robot is at rest: zero rates; the next motion draws new floor noise."""
        self.linear_velocity = self.angular_velocity = self.linear_accel = 0.0
        self._at_rest = True

    def begin_motion(self) -> None:
        """Start a new motion segment (fresh actuation noise), e.g. at each primitive."""
        sim = self.settings.sim
        if not self.noise:
            self._seg = (0.0, 0.0, 0.0, 1.0)
        else:
            step = self.settings.nav.forward_step
            slip = 1.0
            if self.rng.random() < sim.slip_prob:
                slip = float(self.rng.uniform(0.3, 0.8))
            self._seg = (float(self.rng.normal(0.0, sim.forward_sigma / step)),
                         float(self.rng.normal(0.0, math.radians(sim.rotate_sigma_deg)
                                               / (0.5 * math.pi))),
                         float(self.rng.normal(0.0, 0.08)), slip)
        self._at_rest = False

    @property
    def slipping(self) -> bool:
        return self._seg[3] < 1.0

    def move_wheels(self, d_left: float, d_right: float, dt: Optional[float] = None
                    ) -> Tuple[float, float, bool]:
        for name, v in (("d_left", d_left), ("d_right", d_right)):
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError("%s must be a finite wheel travel in metres, got %r"
                                 % (name, v))
        if dt is not None and not (isinstance(dt, (int, float)) and dt > 0 and
                                   math.isfinite(dt)):
            raise ValueError("dt must be a positive number of seconds, got %r" % (dt,))
        if d_left == 0.0 and d_right == 0.0:
            self.hold()
            return 0.0, 0.0, False
        if self._at_rest:
            self.begin_motion()
        old_th = self._pose.theta
        true_ds, pose, frac, is_blocked = self._integrate(d_left, d_right)
        self._pose = pose
        if is_blocked:
            self.bumps += 1
        if dt is not None:
            v = frac * true_ds / dt
            self.linear_accel = 0.0 if is_blocked else (v - self.linear_velocity) / dt
            self.linear_velocity = 0.0 if is_blocked else v
            self.angular_velocity = 0.0 if is_blocked else wrap_angle(pose.theta - old_th) / dt
        return float(frac * d_left), float(frac * d_right), is_blocked

    def plan_wheels(self, d_left: float, d_right: float) -> Tuple[Pose, float, float, bool]:
        """Where move_wheels would put the robot (same segment noise), without moving it:
        (pose, moved_left, moved_right, blocked)."""
        if self._at_rest:
            self.begin_motion()
        _, pose, frac, blocked = self._integrate(d_left, d_right)
        return pose, float(frac * d_left), float(frac * d_right), blocked

    def _integrate(self, d_left: float, d_right: float) -> Tuple[float, Pose, float, bool]:
        s_t, s_r, drift, slip = self._seg
        ds = 0.5 * (d_left + d_right)
        dth = (d_right - d_left) / self.base
        true_ds = ds * (1.0 + s_t) * slip
        true_dth = (dth * (1.0 + s_r) + drift * abs(ds)) * slip
        tl = true_ds - 0.5 * self.base * true_dth
        tr = true_ds + 0.5 * self.base * true_dth
        p = self._pose
        sweep_motion(p.x, p.y, p.theta, tl, tr, self.base, self.radius, self._coll_boxes,
                     self._coll_circles, SWEEP_STEP, self._sweep)
        x, y, th, frac, blocked = self._sweep
        return true_ds, Pose(float(x), float(y), float(th)), float(frac), bool(blocked > 0.5)

    # --- LiDAR -----------------------------------------------------------------------

    def lidar_scan(self, stamp: float) -> Scan:
        lc = self.settings.hardware.lidar
        sim = self.settings.sim
        n = len(self._beam)
        p = self._pose
        ox, oy = p.transform_point(lc.mount_x, lc.mount_y)
        yaw0 = p.theta + math.radians(lc.mount_yaw_deg)
        rng = self.rng
        if self.noise:
            # The A1 starts each revolution at an arbitrary angle, with slight jitter.
            gauss = rng.standard_normal(2 * n)
            uni = rng.random(n + 1)
            local = self._beam + (uni[n] * 2.0 * math.pi / n + math.radians(0.05) * gauss[n:])
            np.mod(local, 2.0 * math.pi, out=local)
            local.sort()
        else:
            gauss = uni = self._empty
            local = self._beam.copy()
        cast_rays(ox, oy, lc.mount_z, local, yaw0, self._lidar_boxes, self._lidar_circles,
                  lc.range_max, self._r, self._cos, self._ref)
        r = self._r.copy()
        quality = np.empty(n, dtype=np.int64)
        lidar_returns(r, self._cos, self._ref, gauss[:n], uni, sim.lidar_range_sigma,
                      sim.lidar_dropout, lc.range_min, lc.range_max, quality)
        return Scan(stamp=float(stamp), angles=local, ranges=r, quality=quality,
                    range_min=lc.range_min, range_max=lc.range_max)

    # --- IMU -------------------------------------------------------------------------

    def magnetic_field(self, x: float, y: float, theta: float) -> np.ndarray:
        """True magnetic field in the body frame at a pose (uT), before sensor errors."""
        bx, by = EARTH_H_UT * math.cos(self.north), EARTH_H_UT * math.sin(self.north)
        peak = self.settings.sim.mag_disturbance_ut
        for sx, sy, k in self._steel:
            dx, dy = x - sx, y - sy
            d = math.hypot(dx, dy) + 1e-6
            # Induced field near steel: strong up close, gone in about a metre.
            a = peak * k / (1.0 + (d / 0.45) ** 3)
            bx += a * dx / d
            by += a * dy / d
        c, s = math.cos(theta), math.sin(theta)
        return np.array([c * bx + s * by, -s * bx + c * by, EARTH_Z_UT])

    def imu_arrays(self, n: int, omega: np.ndarray, accel_x: np.ndarray,
                   v: np.ndarray, theta: np.ndarray, xy: Optional[Tuple[float, float]] = None
                   ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """accel, gyro, mag (n x 3 each) for true yaw rate, forward accel, speed, heading."""
        sim = self.settings.sim
        x, y = xy if xy is not None else (self._pose.x, self._pose.y)
        h0 = self.magnetic_field(x, y, 0.0)
        # One draw for all nine channels keeps this cheap at 100 Hz.
        z = self.rng.standard_normal((n, 9)) if self.noise else self._empty2
        sig = np.array([math.radians(sim.gyro_noise_dps), sim.accel_noise, 0.15, 0.3])
        acc, gyro, mag = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        imu_fill(np.ascontiguousarray(omega, dtype=np.float64),
                 np.ascontiguousarray(accel_x, dtype=np.float64),
                 np.ascontiguousarray(v, dtype=np.float64),
                 np.ascontiguousarray(theta, dtype=np.float64), h0, z, sig,
                 self.gyro_bias, self.accel_bias, self.mag_hard_iron, acc, gyro, mag)
        return acc, gyro, mag

    def imu_sample(self, stamp: float) -> ImuSample:
        """One reading at the current pose and the rates of the most recent motion."""
        p = self._pose
        acc, gyro, mag = self.imu_arrays(
            1, np.array([self.angular_velocity]), np.array([self.linear_accel]),
            np.array([self.linear_velocity]), np.array([p.theta]))
        temp = 31.0 + (float(self.rng.normal(0.0, 0.05)) if self.noise else 0.0)
        return ImuSample(float(stamp), tuple(acc[0].tolist()), tuple(gyro[0].tolist()),
                         tuple(mag[0].tolist()), temp)

    # --- camera ----------------------------------------------------------------------

    def detections(self, stamp: float = 0.0) -> List[Detection]:
        """What the detector reports for the camera at the current pose (image pixels at
        hardware.camera width x height)."""
        self._frames += 1
        return self._detector.detect(self._pose, self.observation_rng(stamp), self.noise)

    @property
    def detector(self) -> DetectionModel:
        """The camera model (its candidates() are the ground truth of what is visible)."""
        return self._detector

    def observation_rng(self, stamp: float) -> np.random.Generator:
        """The detector noise stream of the next observation (see detections())."""
        p = self._pose
        bits = np.array([stamp, p.x, p.y, p.theta], dtype=np.float64).view(np.uint64)
        return np.random.default_rng([self.seed & 0xFFFFFFFF, 0x5EED, self._frames]
                                     + [int(b) for b in bits])

    def render_frame(self, width: Optional[int] = None, height: Optional[int] = None,
                     pose: Optional[Pose] = None) -> np.ndarray:
        """BGR uint8 first-person view (default size: hardware.camera width x height)
        from `pose` (default: the robot's); the scene is static, so a caller holding a
        pose may render without holding the world still."""
        if self._renderer is None:
            from drivers.sim.render import Renderer
            self._renderer = Renderer(self.scene, self.settings, self.intrinsics)
        w = self.intrinsics.width if width is None else width
        h = self.intrinsics.height if height is None else height
        return self._renderer.render(self._pose if pose is None else pose, w, h)
