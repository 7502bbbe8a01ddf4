"""Typical heights of the COCO objects, for ranging a box the LiDAR does not see.

A pinhole camera sees an upright object of height H at horizontal distance d under the
vertical angle between its top and bottom rays: d = H / (slope_top - slope_bottom). The
table gives H in metres for each label as found in a home, and the relative spread of H
between instances, which becomes the range uncertainty of that estimate. Heights are of
the visible upright extent: a laptop is its open screen, a book stands on a shelf, a
dining table is its top above the floor. Flat things (keyboard, remote, fork) give poor
ranges and carry a large spread. Labels not listed use DEFAULT.
"""
from __future__ import annotations

from typing import Dict, Tuple

DEFAULT: Tuple[float, float] = (0.40, 0.60)

# label: (typical height m, relative spread)
TYPICAL_HEIGHT: Dict[str, Tuple[float, float]] = {
    "person": (1.65, 0.12), "bicycle": (1.00, 0.15), "car": (1.50, 0.15),
    "motorcycle": (1.10, 0.15), "bus": (3.00, 0.15), "truck": (3.00, 0.25),
    "bench": (0.85, 0.20), "bird": (0.20, 0.50), "cat": (0.28, 0.25), "dog": (0.50, 0.40),
    "horse": (1.60, 0.15), "sheep": (0.90, 0.20), "cow": (1.40, 0.15),
    "backpack": (0.45, 0.25), "umbrella": (0.90, 0.35), "handbag": (0.28, 0.35),
    "tie": (0.45, 0.20), "suitcase": (0.60, 0.25), "frisbee": (0.04, 1.00),
    "skis": (1.60, 0.20), "snowboard": (1.50, 0.15), "sports ball": (0.22, 0.25),
    "kite": (0.80, 0.40), "baseball bat": (0.85, 0.15), "baseball glove": (0.25, 0.25),
    "skateboard": (0.12, 0.50), "surfboard": (1.90, 0.20), "tennis racket": (0.68, 0.10),
    "bottle": (0.25, 0.30), "wine glass": (0.20, 0.20), "cup": (0.10, 0.25),
    "fork": (0.02, 1.00), "knife": (0.02, 1.00), "spoon": (0.02, 1.00), "bowl": (0.08, 0.35),
    "banana": (0.05, 0.60), "apple": (0.08, 0.20), "sandwich": (0.06, 0.50),
    "orange": (0.08, 0.20), "broccoli": (0.12, 0.40), "carrot": (0.04, 0.80),
    "hot dog": (0.05, 0.50), "pizza": (0.04, 0.80), "donut": (0.04, 0.40),
    "cake": (0.12, 0.40), "chair": (0.90, 0.15), "couch": (0.85, 0.15),
    "potted plant": (0.60, 0.50), "bed": (0.60, 0.30), "dining table": (0.75, 0.08),
    "toilet": (0.78, 0.10), "tv": (0.50, 0.35), "laptop": (0.22, 0.15),
    "mouse": (0.04, 0.30), "remote": (0.03, 0.60), "keyboard": (0.03, 0.60),
    "cell phone": (0.14, 0.30), "microwave": (0.30, 0.15), "oven": (0.60, 0.30),
    "toaster": (0.20, 0.20), "sink": (0.20, 0.50), "refrigerator": (1.75, 0.12),
    "book": (0.23, 0.25), "clock": (0.30, 0.40), "vase": (0.30, 0.40),
    "scissors": (0.18, 0.30), "teddy bear": (0.35, 0.40), "hair drier": (0.22, 0.25),
    "toothbrush": (0.19, 0.15),
}


def typical_height(label: str) -> Tuple[float, float]:
    """(height m, relative spread) for a label; DEFAULT when it is not in the table."""
    return TYPICAL_HEIGHT.get(label, DEFAULT)
