"""What a motion primitive may ask for, checked the same way by every Robot, and how a
robot marks a result whose gyro disagrees with its wheels.

SimRobot and HardwareRobot / Rp2040Link call check_primitive() before anything moves (or is
sent), so a primitive the simulator refuses is refused on the real robot too, with the same
Outcome.ERROR and the same detail. The firmware keeps its own, wider limits (fwconfig
max_distance_mm, max_angle_deg) as a second line of defence.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

from runtime.types import Outcome, Primitive, PrimitiveKind, PrimitiveResult


# The smallest moves the drive executes. Short of the target the motors' duty falls under
# their deadband: the wheels hum until the firmware's deadline (a TIMEOUT two seconds
# later) instead of finishing. Over the firmware in the loop (FirmwareSim + plant link,
# 24 tries each) that ended 7 of 24 forward moves of 5 mm, 2 of 6 mm, none of 7 or 8 mm,
# and 4 of 24 turns of 5 deg, none of 6 to 8 deg. The firmware refuses under 7 mm of
# wheel travel (fwconfig min_travel_mm); these keep a margin above it (an 8 deg turn is
# 8.4 mm on the 120 mm wheel base).
MIN_FORWARD_M = 0.008
MIN_ROTATION_DEG = 8.0


@dataclass(frozen=True)
class PrimitiveLimits:
    max_forward: float = 1.0          # m, |distance|
    max_rotation: float = math.pi     # rad, |angle|
    min_forward: float = MIN_FORWARD_M                     # m, |distance|
    min_rotation: float = math.radians(MIN_ROTATION_DEG)   # rad, |angle|

    @classmethod
    def from_nav(cls, nav: Any) -> "PrimitiveLimits":
        """From a NavConfig (max_forward_m, max_rotation_deg)."""
        return cls(float(nav.max_forward_m), math.radians(float(nav.max_rotation_deg)))


def check_primitive(p: Any, limits: PrimitiveLimits) -> Optional[str]:
    """None when `p` may be executed, else what is wrong and what was expected."""
    if not isinstance(p, Primitive) or not isinstance(p.kind, PrimitiveKind):
        return "expected a Primitive, got %r" % (p,)
    a = p.amount
    if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
        return "amount must be a finite number, got %r" % (a,)
    if p.kind is PrimitiveKind.FORWARD and not limits.min_forward <= abs(a) <= limits.max_forward:
        return "forward amount must be %g <= |d| <= %g m, got %g%s" % (
            limits.min_forward, limits.max_forward, a,
            _BELOW if abs(a) < limits.min_forward else "")
    if p.kind is PrimitiveKind.ROTATE and not limits.min_rotation <= abs(a) <= limits.max_rotation:
        return "rotate amount must be %g <= |angle| <= %g deg, got %g deg%s" % (
            math.degrees(limits.min_rotation), math.degrees(limits.max_rotation),
            math.degrees(a), _BELOW if abs(a) < limits.min_rotation else "")
    return None


_BELOW = " (below what the drive can execute: the motors would hum in their deadband)"


def rejected(p: Any, limits: PrimitiveLimits) -> Optional[PrimitiveResult]:
    """The ERROR result every Robot returns for a primitive check_primitive refuses."""
    err = check_primitive(p, limits)
    if err is None:
        return None
    return PrimitiveResult(p, Outcome.ERROR, detail="rejected: " + err)


# PrimitiveResult.detail markers of the IMU validation (HardwareRobot). A result whose gyro
# yaw disagrees with the wheels beyond nav.imu_tolerance_deg starts with IMU_DISAGREES
# (the navigation core reads it as a slip: trust the gyro for the heading); a primitive
# the IMU did not cover has imu_yaw = nan and IMU_UNAVAILABLE in its detail.
IMU_DISAGREES = "imu disagrees"
IMU_UNAVAILABLE = "imu unavailable"


def imu_disagrees(result: PrimitiveResult) -> bool:
    """True when the robot marked `result` as its gyro disagreeing with its wheels."""
    return result.detail.startswith(IMU_DISAGREES)
