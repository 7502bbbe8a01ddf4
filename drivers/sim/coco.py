"""The 80 COCO class names in YOLOv8 order (class id = index).

The simulated camera reports exactly these strings, so a Detection from the sim is
indistinguishable from one decoded from the ONNX model's output. They come from the one
shipped list, models/coco.names (runtime.labels), which the detector and vocabulary read too.
"""
from __future__ import annotations

from typing import Dict, Tuple

from runtime.labels import coco_names

COCO_NAMES: Tuple[str, ...] = coco_names()

COCO_ID: Dict[str, int] = {name: i for i, name in enumerate(COCO_NAMES)}
