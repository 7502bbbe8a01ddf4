"""One call per camera frame: detections, then their world positions.

A Frame either carries detections (a simulated camera produces them directly) or an image
for the detector. Both kinds then pass the same gate (accept_detections: the
perception.conf_threshold and max_detections the real detector applies), so a simulator's
low-score false positives never reach the scene graph while the real ones would not.
Detection and localisation of a frame run together as one job in an executor, so the
event loop only hands the frame over and gets the result back.
"""
from __future__ import annotations

import asyncio
import logging
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

from runtime.perception.localise import Localiser
from runtime.types import Detection, Frame, ObjectObservation, Pose, Scan

log = logging.getLogger(__name__)


def accept_detections(detections: Sequence[Detection], perception: Any) -> List[Detection]:
    """The detections a frame keeps, whatever produced them: score above
    perception.conf_threshold (as the detector's decode), best first, at most
    perception.max_detections."""
    thr = float(perception.conf_threshold)
    kept = [d for d in detections if float(d.score) > thr]
    kept.sort(key=lambda d: -float(d.score))
    return kept[:int(perception.max_detections)]


@dataclass(frozen=True)
class FramePerception:
    """What one frame showed: its accepted detections and those placed in the world."""

    stamp: float
    detections: Tuple[Detection, ...]
    observations: Tuple[ObjectObservation, ...]


class PerceptionPipeline:
    """detector (or the frame's own detections) -> localise(), per frame.

    detector: a runtime.perception.detector.Detector, built at start by the caller so a bad
    model fails there; None when every frame brings its own detections (the sim camera).
    """

    def __init__(self, settings: Any, detector: Optional[Any] = None,
                 executor: Optional[Executor] = None) -> None:
        self.settings = settings
        self.detector = detector
        self.executor = executor
        self._localisers: Dict[Tuple[int, int], Localiser] = {}

    def _localiser(self, size: Tuple[int, int]) -> Localiser:
        loc = self._localisers.get(size)
        if loc is None:
            loc = Localiser(self.settings, image_size=size if size != (0, 0) else None)
            self._localisers[size] = loc
        return loc

    def process(self, frame: Frame, scan: Optional[Scan], pose: Pose) -> FramePerception:
        """Detect (unless the frame has detections) and localise, synchronously."""
        if frame.detections is not None:
            dets = list(frame.detections)
        elif frame.image is None:
            raise ValueError("perception: frame %d has neither an image nor detections"
                             % frame.seq)
        elif self.detector is None:
            raise ValueError("perception: frame %d has an image but no detector was given "
                             "(build Detector(settings.perception) at start)" % frame.seq)
        else:
            dets = self.detector.detect(frame.image)
        dets = accept_detections(dets, self.settings.perception)
        size = frame.size
        if size == (0, 0):  # detections without an image: the configured camera size
            cam = self.settings.hardware.camera
            size = (cam.width, cam.height)
        loc = self._localiser(size)
        obs = []
        for d in dets:
            try:
                o = loc.localise(d, scan, pose, stamp=frame.stamp, others=dets)
            except ValueError as exc:  # one malformed box must not drop the frame
                log.warning("perception: frame %d: skipping %s: %s", frame.seq, d.label, exc)
                continue
            if o is not None:
                obs.append(o)
        return FramePerception(frame.stamp, tuple(dets), tuple(obs))

    async def process_async(self, frame: Frame, scan: Optional[Scan],
                            pose: Pose) -> FramePerception:
        """process() in the executor (the loop's default one unless given)."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self.executor, self.process, frame, scan, pose)
