"""Shared messages between the devices (through a Robot) and the navigation core.

Conventions (docs/architecture.md, "Cross-cutting rules"): SI units, world frame x forward
at start, y left, theta counter-clockwise. Every stamp is in seconds on the Robot's injected clock.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose:
    """A planar pose: position in metres, heading in radians (CCW from +x)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def compose(self, delta: "Pose") -> "Pose":
        """This pose followed by `delta` expressed in this pose's frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose(self.x + c * delta.x - s * delta.y,
                    self.y + s * delta.x + c * delta.y,
                    wrap_angle(self.theta + delta.theta))

    def inverse(self) -> "Pose":
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.theta))

    def relative_to(self, other: "Pose") -> "Pose":
        """This pose expressed in `other`'s frame (other^-1 * self)."""
        return other.inverse().compose(self)

    def transform_point(self, px: float, py: float) -> Tuple[float, float]:
        """A point given in this pose's frame, in the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return self.x + c * px - s * py, self.y + s * px + c * py

    def distance_to(self, other: "Pose") -> float:
        return math.hypot(self.x - other.x, self.y - other.y)


@dataclass(frozen=True)
class Scan:
    """One full 360 degree LiDAR revolution, in the LiDAR's own frame.

    angles: radians, CCW-positive (the RPLIDAR reports clockwise degrees; its driver
    converts). ranges: metres; ``math.inf`` marks a beam with no return within
    ``range_max`` (the RPLIDAR's zero distance). quality: 0..63 per beam (0 = no return).
    """

    stamp: float
    angles: np.ndarray
    ranges: np.ndarray
    quality: np.ndarray
    range_min: float = 0.15
    range_max: float = 12.0

    def __post_init__(self) -> None:
        n = len(self.angles)
        if len(self.ranges) != n or len(self.quality) != n:
            raise ValueError("Scan arrays differ in length: angles %d, ranges %d, quality %d"
                             % (n, len(self.ranges), len(self.quality)))

    @property
    def valid(self) -> np.ndarray:
        """Mask of beams with a usable return."""
        r = self.ranges
        return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)


@dataclass(frozen=True)
class ImuSample:
    """One IMU reading in the robot body frame (x forward, y left, z up).

    accel: m/s^2 (reads +9.81 on z at rest); gyro: rad/s; mag: microtesla or None when
    the magnetometer has no fresh sample; temperature: degrees Celsius.
    """

    stamp: float
    accel: Tuple[float, float, float]
    gyro: Tuple[float, float, float]
    mag: Optional[Tuple[float, float, float]] = None
    temperature: float = float("nan")


@dataclass(frozen=True)
class Detection:
    """A detector output in the original image's pixels (x1, y1, x2, y2)."""

    label: str
    score: float
    box: Tuple[float, float, float, float]
    class_id: int = -1

    @property
    def center(self) -> Tuple[float, float]:
        x1, y1, x2, y2 = self.box
        return (0.5 * (x1 + x2), 0.5 * (y1 + y2))


@dataclass(frozen=True)
class Frame:
    """A camera image (H x W x 3, uint8, BGR) and its stamp.

    ``detections`` is set only by a simulated camera model that produces detections
    directly; ``None`` means the core runs its detector on ``image``.
    """

    stamp: float
    image: Optional[np.ndarray]
    seq: int = 0
    detections: Optional[Tuple[Detection, ...]] = None

    @property
    def size(self) -> Tuple[int, int]:
        """(width, height) in pixels, (0, 0) when there is no image."""
        if self.image is None:
            return (0, 0)
        return (int(self.image.shape[1]), int(self.image.shape[0]))


@dataclass(frozen=True)
class ObjectObservation:
    """A detection localised in the world frame (perception's output)."""

    label: str
    score: float
    position: Tuple[float, float, float]
    sigma: float
    stamp: float
    box: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    range_source: str = "lidar"  # "lidar" or "box" (size/typical-height fallback)


class PrimitiveKind(str, enum.Enum):
    FORWARD = "forward"
    ROTATE = "rotate"


@dataclass(frozen=True)
class Primitive:
    """A discrete motion: forward `amount` metres, or rotate `amount` radians (CCW > 0)."""

    kind: PrimitiveKind
    amount: float

    @staticmethod
    def forward(distance: float = 0.10) -> "Primitive":
        return Primitive(PrimitiveKind.FORWARD, float(distance))

    @staticmethod
    def rotate(angle: float) -> "Primitive":
        return Primitive(PrimitiveKind.ROTATE, float(angle))

    def __str__(self) -> str:
        if self.kind is PrimitiveKind.FORWARD:
            return "forward %.3f m" % self.amount
        return "rotate %+.1f deg" % math.degrees(self.amount)


class Outcome(str, enum.Enum):
    DONE = "done"            # completed as commanded
    BLOCKED = "blocked"      # an obstacle or collision stopped it
    STALLED = "stalled"      # a wheel did not turn (encoder)
    TIMEOUT = "timeout"      # no completion in time
    ABORTED = "aborted"      # stopped by STOP, the watchdog or shutdown
    ERROR = "error"          # link or device failure, or a rejected command


@dataclass(frozen=True)
class PrimitiveResult:
    """What executing a Primitive did, as measured by the robot.

    odom: displacement measured by the wheel encoders, in the pose frame at the start of
    the primitive. imu_yaw: heading change integrated from the gyro over the primitive
    (nan when no IMU). ticks: encoder ticks (left, right).
    """

    primitive: Primitive
    outcome: Outcome
    odom: Pose = field(default_factory=Pose)
    imu_yaw: float = float("nan")
    duration: float = 0.0
    ticks: Tuple[int, int] = (0, 0)
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.outcome is Outcome.DONE
