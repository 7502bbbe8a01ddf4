"""Frame -> detections -> world observations, with the real detector and simulated frames."""
from __future__ import annotations

import math
import os
import threading

import numpy as np
import pytest

from runtime.config import Settings
from runtime.paths import MODELS_DIR
from runtime.perception.detector import Detector
from runtime.perception.pipeline import PerceptionPipeline
from runtime.types import Detection, Frame, Pose, Scan


def settings():
    s = Settings()
    s.perception.model_path = os.path.join(MODELS_DIR, "test_yolov8.onnx")
    s.perception.input_size = 320
    return s


def wall_scan(s, dist_from_lidar, n=720):
    """A flat wall dist metres ahead of the LiDAR (robot forward), in the LiDAR frame."""
    yaw = math.radians(s.hardware.lidar.mount_yaw_deg)
    angles = np.arange(n) * (2 * math.pi / n)
    robot = angles + yaw
    c = np.cos(robot)
    with np.errstate(divide="ignore"):
        r = np.where(c > 0.05, dist_from_lidar / c, np.inf)
    r[r > 12.0] = np.inf
    return Scan(2.0, angles, r, np.where(np.isfinite(r), 40, 0))


def test_image_frame_is_detected_and_localised():
    s = settings()
    pipe = PerceptionPipeline(s, Detector(s.perception))
    img = np.full((480, 640, 3), 60, np.uint8)
    img[190:290, 260:380] = (30, 20, 235)  # a red "backpack" around the optical axis
    out = pipe.process(Frame(5.0, img, seq=1), wall_scan(s, 1.5), Pose(0.0, 0.0, 0.0))
    assert [d.label for d in out.detections] == ["backpack"]
    (o,) = out.observations
    assert o.range_source == "lidar" and o.stamp == 5.0
    # the camera is 0.05 m ahead of the LiDAR: 1.45 m of depth to the face, 1.5 m ahead,
    # and the backpack's centre half its depth behind that
    from runtime.perception.object_sizes import prior
    assert o.position[0] == pytest.approx(1.5 + prior("backpack").half_depth, abs=1e-3)
    assert o.position[1] == pytest.approx(0.0, abs=0.01)


async def test_simulated_detections_skip_the_detector_and_run_off_loop():
    s = settings()
    pipe = PerceptionPipeline(s)  # no detector: the sim camera brings detections
    # 0.9 x 0.5 m at 2 m, standing on the floor (a box that reached lower would put the
    # tv under it: the localiser does not place such a box)
    det = Detection("tv", 0.8, (198.0, 137.0, 442.0, 272.0), 62)
    frame = Frame(1.0, None, seq=2, detections=(det,))
    seen = []
    real = pipe._localiser

    def spy(size):
        seen.append(threading.get_ident())
        return real(size)

    pipe._localiser = spy
    out = await pipe.process_async(frame, wall_scan(s, 2.0), Pose(1.0, 0.0, math.pi))
    assert out.detections == (det,)
    # the LiDAR face is a wall as wide as the box: a tv's long side, so its centre is half
    # the tv's mean depth (0.07-0.16 m) behind it (runtime/perception/footprint.py)
    assert out.observations[0].position[0] == pytest.approx(-1.0 - 0.5 * 0.115, abs=0.01)
    assert threading.get_ident() not in seen


def test_bad_frames_are_clear_errors_and_bad_boxes_are_skipped():
    s = settings()
    pipe = PerceptionPipeline(s)
    with pytest.raises(ValueError, match="neither an image nor detections"):
        pipe.process(Frame(0.0, None, seq=3), None, Pose())
    with pytest.raises(ValueError, match="no detector"):
        pipe.process(Frame(0.0, np.zeros((4, 4, 3), np.uint8), seq=4), None, Pose())
    bad = Detection("cup", 0.5, (10.0, 10.0, 5.0, 5.0))
    good = Detection("cup", 0.5, (300.0, 250.0, 340.0, 290.0))
    out = pipe.process(Frame(0.0, None, seq=5, detections=(bad, good)), None, Pose())
    assert len(out.detections) == 2 and len(out.observations) == 1
    assert out.observations[0].range_source in ("floor", "box")   # no scan: the camera alone


def test_simulated_detections_pass_the_same_confidence_threshold():
    """Issue 14: the sim camera's low-score false positives bypassed conf_threshold."""
    s = settings()
    s.perception.conf_threshold = 0.35
    pipe = PerceptionPipeline(s)
    weak = Detection("cup", 0.30, (100.0, 250.0, 140.0, 290.0), 41)
    edge = Detection("bowl", 0.35, (200.0, 250.0, 240.0, 290.0), 45)
    strong = Detection("tv", 0.80, (280.0, 130.0, 360.0, 250.0), 62)
    out = pipe.process(Frame(1.0, None, seq=6, detections=(weak, edge, strong)), None, Pose())
    # the detector's decode keeps scores strictly above the threshold: so does the sim path
    assert out.detections == (strong,)
    assert [o.label for o in out.observations] == ["tv"]
    s.perception.max_detections = 1
    more = Detection("chair", 0.9, (400.0, 200.0, 460.0, 300.0), 56)
    out = PerceptionPipeline(s).process(
        Frame(1.0, None, seq=7, detections=(strong, more)), None, Pose())
    assert out.detections == (more,)
