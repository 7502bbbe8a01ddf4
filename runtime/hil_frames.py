"""HIL frames labelled by the simulated detector, for a desktop without YOLOv8 weights.

Over the HIL rig the camera's frames come through the real driver and its pipe as images
only (Frame.detections None: run the detector). Without the ONNX model there is nothing
to run, so `grip run --backend sim` and `grip hil --target` label each frame with what
the simulated detector sees in the world at that moment (the detections SimRobot's
frames carry). Composition-root code: it reaches the rig through HardwareRobot.rig; with
a model installed it is not used and the detector runs on the pipe's images.
"""
from __future__ import annotations

import dataclasses
import logging
import os
from typing import Any, Optional

from runtime.robot import RobotProxy
from runtime.types import Frame

log = logging.getLogger(__name__)


def needs_labels(settings: Any) -> bool:
    from runtime.paths import resolve
    return settings.hardware.backend == "sim" and \
        not os.path.exists(resolve(settings.perception.model_path))


class SimLabelledFrames(RobotProxy):
    def __init__(self, inner: Any) -> None:
        super().__init__(inner)
        self.labelled = 0

    @property
    def rig(self) -> Any:
        return getattr(self.inner, "rig", None)

    @property
    def started(self) -> bool:
        return bool(getattr(self.inner, "started", True))

    @property
    def link(self) -> Any:
        return getattr(self.inner, "link", None)

    async def start(self) -> None:
        await self.inner.start()
        log.warning("no detector model: HIL frames are labelled by the simulated detector")

    async def next_frame(self, timeout: Optional[float] = None,
                         since: Optional[float] = None) -> Frame:
        frame = await self.inner.next_frame(timeout, since)
        rig = self.rig
        if frame.detections is not None or rig is None or rig.world is None:
            return frame
        with rig.lock:
            dets = tuple(rig.world.detections(frame.stamp))
        self.labelled += 1
        return dataclasses.replace(frame, detections=dets)

    def health(self) -> dict:
        out = dict(self.inner.health())
        out["frames_labelled_by_sim"] = self.labelled
        return out
