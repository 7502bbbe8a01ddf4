"""PoseTracker: the robot's pose in the map frame (the pose at start is the origin).

Per primitive: predict from the encoder odometry of the PrimitiveResult; validate the
heading with the gyro yaw integrated over the primitive: when the two disagree by more
than nav.imu_tolerance_deg the wheels slipped (or a wheel was held), so the gyro's heading
is trusted and the estimate is marked as a slip; otherwise the two headings are fused by
their variances. Then correct by matching the next scan against the grid
(runtime/mapping/scan_match.py), in a search window sized by the current uncertainty.

Uncertainty is a figure per pose: sigma_xy (m) and sigma_theta (rad), grown by each
primitive (more after a slip or a bump) and reset to the matcher's resolution after an
accepted match. It is what the stop rule allows for and what the trace reports.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

from runtime.mapping.scan_match import MatchResult, match_scan
from runtime.types import Outcome, Pose, PrimitiveKind, PrimitiveResult, Scan, wrap_angle

# Odometry error model (1 sigma): encoders count commanded wheel travel, so the floor's
# error shows in them: ~3 % of travel and ~2 deg per 90 deg turn; the gyro's error is its
# bias over the primitive plus white noise.
ODOM_TRANS_FRAC = 0.03
ODOM_ROT_FRAC = math.radians(2.0) / (0.5 * math.pi)
GYRO_SIGMA = math.radians(0.6)
SLIP_SIGMA_XY = 0.05        # a slip or bump leaves the travel unknown by about this much
MATCHED_SIGMA_XY = 0.02     # after an accepted scan match
MATCHED_SIGMA_TH = math.radians(0.5)
MAX_SIGMA_XY = 1.0


@dataclass(frozen=True)
class PoseEstimate:
    """The pose and how far to trust it, with what happened to it this step."""

    pose: Pose
    sigma_xy: float
    sigma_theta: float
    stamp: float = 0.0
    slip: bool = False          # gyro and encoders disagreed beyond the tolerance
    matched: bool = False       # a scan match corrected it
    match_score: float = 0.0
    detail: str = ""

    @property
    def quality(self) -> float:
        """0..1: 1 for a fresh match, falling as sigma_xy grows towards 0.5 m."""
        return max(0.0, 1.0 - self.sigma_xy / 0.5)


class PoseTracker:
    def __init__(self, settings: Any, start: Optional[Pose] = None) -> None:
        self.settings = settings
        self.tolerance = math.radians(settings.nav.imu_tolerance_deg)
        lidar = settings.hardware.lidar
        self.mount = Pose(lidar.mount_x, lidar.mount_y, math.radians(lidar.mount_yaw_deg))
        self.scan_matching = bool(settings.mapping.scan_matching)
        self.estimate = PoseEstimate(start or Pose(), 0.0, 0.0)
        self.slips = 0
        self.matches = 0
        self.rejected_matches = 0

    @property
    def pose(self) -> Pose:
        return self.estimate.pose

    def lidar_pose(self, pose: Optional[Pose] = None) -> Pose:
        """The LiDAR's pose in the map for a robot pose (mount offset applied)."""
        return (pose or self.pose).compose(self.mount)

    def predict(self, result: PrimitiveResult, stamp: float = 0.0) -> PoseEstimate:
        """Dead reckoning over one primitive, heading validated by the gyro."""
        odom = result.odom
        est = self.estimate
        ds = math.hypot(odom.x, odom.y)
        dth = odom.theta
        gyro = result.imu_yaw
        slip = False
        detail = ""
        sth2 = (ODOM_ROT_FRAC * abs(dth)) ** 2 + (0.01 * ds) ** 2
        if gyro is not None and math.isfinite(gyro):
            diff = wrap_angle(gyro - dth)
            if abs(diff) > self.tolerance:
                slip = True
                detail = ("slip: gyro %+.1f deg vs encoders %+.1f deg; heading from the gyro"
                          % (math.degrees(gyro), math.degrees(dth)))
                dth = gyro
                sth2 = GYRO_SIGMA ** 2
            else:  # inverse-variance fusion of the two heading changes
                s_o = max(sth2, 1e-8)
                s_g = GYRO_SIGMA ** 2
                dth = dth + wrap_angle(gyro - dth) * s_o / (s_o + s_g)
                sth2 = s_o * s_g / (s_o + s_g)
        odom_th = odom.theta
        if slip and result.primitive.kind is PrimitiveKind.ROTATE:
            # the wheels' travel is not what moved the body: only the rotation is known
            odom = Pose(0.0, 0.0, dth)
            odom_th = dth
        # odom is in the start frame; turn it by half the heading the gyro corrected
        mid = est.pose.theta + 0.5 * wrap_angle(dth - odom_th)
        x = est.pose.x + math.cos(mid) * odom.x - math.sin(mid) * odom.y
        y = est.pose.y + math.sin(mid) * odom.x + math.cos(mid) * odom.y
        sxy = math.hypot(est.sigma_xy, ODOM_TRANS_FRAC * ds + abs(math.sin(est.sigma_theta)) * ds)
        if slip or result.outcome in (Outcome.BLOCKED, Outcome.STALLED):
            sxy = math.hypot(sxy, SLIP_SIGMA_XY)
        if slip:
            self.slips += 1
        self.estimate = PoseEstimate(Pose(x, y, wrap_angle(est.pose.theta + dth)),
                                     min(sxy, MAX_SIGMA_XY),
                                     min(math.hypot(est.sigma_theta, math.sqrt(sth2)), math.pi),
                                     stamp, slip, False, 0.0, detail)
        return self.estimate

    def correct(self, grid: Any, scan: Scan) -> PoseEstimate:
        """Scan-match `scan` (taken at the current pose) against `grid`; keep the
        prediction when the matcher rejects the match."""
        est = self.estimate
        if not self.scan_matching:
            return est
        cfg = grid.cfg
        wxy = min(max(3.0 * est.sigma_xy, 0.10), max(cfg.match_window_xy, 0.10) * 2.0)
        wth = min(max(3.0 * est.sigma_theta, math.radians(4.0)),
                  math.radians(max(cfg.match_window_deg, 4.0)) * 2.0)
        m: MatchResult = match_scan(grid, scan, self.lidar_pose(est.pose), window_xy=wxy,
                                    window_theta=wth)
        if not m.ok:
            self.rejected_matches += 1
            self.estimate = PoseEstimate(est.pose, est.sigma_xy, est.sigma_theta, est.stamp,
                                         est.slip, False, m.score,
                                         (est.detail + "; " if est.detail else "")
                                         + "match rejected: " + m.reason)
            return self.estimate
        self.matches += 1
        pose = m.pose.compose(self.mount.inverse())
        self.estimate = PoseEstimate(pose, MATCHED_SIGMA_XY, MATCHED_SIGMA_TH, est.stamp,
                                     est.slip, True, m.score, est.detail)
        return self.estimate
