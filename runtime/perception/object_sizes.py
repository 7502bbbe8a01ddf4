"""Object sizes: one table for the simulated apartment's objects and the localiser's priors.

SIZES gives, per COCO label found in a home, the smallest and largest instance (w along
the body's own axis, d across it, h up; metres), its shape and where it usually sits
(`support`: on furniture, `floor`, `wall`). drivers/sim/generator.py builds its objects
from this table (tests/test_perception_localise.py checks every generated object lies
within it), and the localiser's priors (prior()) read the same numbers, so the two cannot
drift apart. Labels not in SIZES fall back to TYPICAL_HEIGHT (height only, the rest of
COCO), then DEFAULT.

A prior is used to range a box without LiDAR (d = H / (slope_top - slope_bottom)), to
tell the object's LiDAR returns from an occluder's (a cluster far wider than the object
cannot be it), and to move a range on the object's near face back to its centre.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

Size3 = Tuple[float, float, float]


@dataclass(frozen=True)
class ObjectSize:
    lo: Size3
    hi: Size3
    shape: str = "box"
    mount: str = "support"

    def __post_init__(self) -> None:
        if any(a <= 0 or b < a for a, b in zip(self.lo, self.hi)):
            raise ValueError("ObjectSize: expected 0 < lo <= hi per axis, got %r %r"
                             % (self.lo, self.hi))


def _fixed(w: float, d: float, h: float, shape: str = "box",
           mount: str = "support") -> ObjectSize:
    return ObjectSize((w, d, h), (w, d, h), shape, mount)


SIZES: Dict[str, ObjectSize] = {
    # small things on furniture (generator: placed on a support's top)
    "cup": _fixed(0.08, 0.08, 0.10, "cylinder"), "bowl": _fixed(0.16, 0.16, 0.07, "cylinder"),
    "bottle": _fixed(0.07, 0.07, 0.26, "cylinder"),
    "wine glass": _fixed(0.07, 0.07, 0.18, "cylinder"),
    "fork": _fixed(0.03, 0.19, 0.02), "knife": _fixed(0.03, 0.22, 0.02),
    "spoon": _fixed(0.04, 0.17, 0.02), "banana": _fixed(0.19, 0.07, 0.05),
    "apple": _fixed(0.08, 0.08, 0.08, "cylinder"), "orange": _fixed(0.08, 0.08, 0.08, "cylinder"),
    "book": _fixed(0.16, 0.23, 0.035), "cell phone": _fixed(0.075, 0.15, 0.012),
    "remote": _fixed(0.05, 0.19, 0.025), "laptop": _fixed(0.34, 0.25, 0.22),
    "keyboard": _fixed(0.44, 0.14, 0.03), "mouse": _fixed(0.06, 0.10, 0.035),
    "vase": _fixed(0.13, 0.13, 0.26, "cylinder"), "scissors": _fixed(0.08, 0.20, 0.012),
    "toothbrush": _fixed(0.025, 0.025, 0.19, "cylinder"),
    "hair drier": _fixed(0.11, 0.25, 0.21), "microwave": _fixed(0.50, 0.38, 0.30),
    "toaster": _fixed(0.28, 0.18, 0.20), "sink": _fixed(0.50, 0.40, 0.08),
    # on furniture the small end, on the floor the large end of the range
    "teddy bear": ObjectSize((0.25, 0.20, 0.32), (0.30, 0.25, 0.38)),
    "clock": ObjectSize((0.14, 0.05, 0.14), (0.30, 0.07, 0.30), mount="wall"),
    "potted plant": ObjectSize((0.20, 0.20, 0.32), (0.45, 0.45, 1.10), "cylinder", "floor"),
    "tv": ObjectSize((0.55, 0.07, 0.40), (1.20, 0.16, 0.60)),
    # things on the floor
    "handbag": _fixed(0.30, 0.13, 0.26, mount="floor"),
    "backpack": _fixed(0.32, 0.20, 0.45, mount="floor"),
    "suitcase": _fixed(0.45, 0.26, 0.66, mount="floor"),
    "sports ball": _fixed(0.22, 0.22, 0.22, "cylinder", "floor"),
    "umbrella": _fixed(0.08, 0.08, 0.90, "cylinder", "floor"),
    "chair": ObjectSize((0.45, 0.45, 0.88), (0.70, 0.70, 0.90), "legs", "floor"),
    "refrigerator": _fixed(0.70, 0.70, 1.80, mount="floor"),
    "oven": _fixed(0.60, 0.60, 0.90, mount="floor"),
    "toilet": _fixed(0.40, 0.70, 0.75, mount="floor"),
    "dining table": ObjectSize((1.10, 0.80, 0.75), (1.50, 0.85, 0.75), "legs", "floor"),
    "couch": ObjectSize((1.70, 0.90, 0.85), (2.20, 0.90, 0.85), mount="floor"),
    "bed": ObjectSize((0.90, 2.00, 0.50), (1.80, 2.00, 0.50), mount="floor"),
}

DEFAULT: Tuple[float, float] = (0.40, 0.60)

# label: (typical height m, relative spread), for the COCO labels a home rarely holds
TYPICAL_HEIGHT: Dict[str, Tuple[float, float]] = {
    "person": (1.65, 0.12), "bicycle": (1.00, 0.15), "car": (1.50, 0.15),
    "motorcycle": (1.10, 0.15), "bus": (3.00, 0.15), "truck": (3.00, 0.25),
    "bench": (0.85, 0.20), "bird": (0.20, 0.50), "cat": (0.28, 0.25), "dog": (0.50, 0.40),
    "horse": (1.60, 0.15), "sheep": (0.90, 0.20), "cow": (1.40, 0.15),
    "tie": (0.45, 0.20), "frisbee": (0.04, 1.00),
    "skis": (1.60, 0.20), "snowboard": (1.50, 0.15), "kite": (0.80, 0.40),
    "baseball bat": (0.85, 0.15), "baseball glove": (0.25, 0.25),
    "skateboard": (0.12, 0.50), "surfboard": (1.90, 0.20), "tennis racket": (0.68, 0.10),
    "sandwich": (0.06, 0.50), "broccoli": (0.12, 0.40), "carrot": (0.04, 0.80),
    "hot dog": (0.05, 0.50), "pizza": (0.04, 0.80), "donut": (0.04, 0.40),
    "cake": (0.12, 0.40),
}

# Real instances vary more than the simulator's: a floor on every relative spread.
_MIN_REL_SPREAD = 0.08


@dataclass(frozen=True)
class Prior:
    """What the localiser assumes about an object of a label (metres)."""

    height: float         # typical visible height
    height_rel_sd: float  # relative spread of the height between instances
    width_max: float      # widest horizontal extent from any side (the footprint diagonal)
    width_min: float      # narrowest horizontal extent from any side
    width: float          # typical width of the face a camera sees
    width_rel_sd: float
    width_lo: float       # narrowest face a camera plausibly boxes (a tv's front, not its edge)
    half_depth: float     # expected distance from the near face to the centre along a ray
    half_depth_sd: float
    mount: str            # support, floor or wall
    known: bool           # False: a generic guess (no size table entry)
    label: str = ""
    shape: str = "box"
    length: float = 0.0   # the footprint's longest side (0: not known)


def _mid(a: float, b: float) -> float:
    return 0.5 * (a + b)


def prior(label: str) -> Prior:
    """The size prior of a label (SIZES, else TYPICAL_HEIGHT, else DEFAULT)."""
    s = SIZES.get(label)
    if s is None:
        h, rel = TYPICAL_HEIGHT.get(label, DEFAULT)
        return Prior(h, rel, 2.5 * h, 0.0, h, 0.6, 0.0, 0.25 * h, 0.25 * h, "floor", False,
                     label)
    w, d, h = (_mid(a, b) for a, b in zip(s.lo, s.hi))
    rel = max(_MIN_REL_SPREAD, (s.hi[2] - s.lo[2]) / (2.0 * h) if h > 0 else 1.0)
    diag = math.hypot(s.hi[0], s.hi[1])
    narrow = min(s.lo[0], s.lo[1])
    if s.shape == "cylinder":
        half, half_sd = 0.4 * w, 0.1 * w + 0.25 * (s.hi[0] - s.lo[0])
    else:
        # From a random side the face seen is w or d wide; the centre lies half the other
        # dimension behind it (0.5 d or 0.5 w). Mean and spread of the two.
        half = 0.25 * (w + d)
        half_sd = 0.25 * abs(w - d) + 0.25 * max(s.hi[0] - s.lo[0], s.hi[1] - s.lo[1])
    big, small = max(w, d), min(w, d)
    if big > 2.0 * small:   # a flat thing (a tv, a book) is seen by its wide face
        i = 0 if w >= d else 1
        face, face_rel = big, max(0.15, (s.hi[i] - s.lo[i]) / (2.0 * big))
        face_lo = s.lo[i]
    else:
        face = 0.55 * (w + d)
        face_rel = max(0.15, (big - small) / (w + d) + (s.hi[0] - s.lo[0]) / (2.0 * w))
        face_lo = narrow
    return Prior(h, rel, diag, narrow, face, face_rel, face_lo, half, half_sd, s.mount, True,
                 label, s.shape, max(s.hi[0], s.hi[1]))


def flat_half_depth(label: str, visible: float) -> Optional[Tuple[float, float]]:
    """(mean, sd) of the centre's distance behind the nearest point of a flat thing (a
    tv, a keyboard: its long side over twice its short one) whose visible width is
    `visible` metres: seen at an angle its long side runs away from the camera, by
    sqrt(L^2 - visible^2) for a length L, so the centre lies half of that (plus half its
    thickness) behind. None for a label that is not flat."""
    s = SIZES.get(label)
    if s is None or s.shape != "box":
        return None
    i = 0 if s.lo[0] + s.hi[0] >= s.lo[1] + s.hi[1] else 1
    thick = _mid(s.lo[1 - i], s.hi[1 - i])
    if _mid(s.lo[i], s.hi[i]) <= 2.0 * thick:
        return None
    run = [math.sqrt(max(n * n - visible * visible, 0.0)) for n in (s.lo[i], s.hi[i])]
    return 0.25 * (run[0] + run[1]) + 0.5 * thick, 0.25 * (run[1] - run[0]) + 0.03


def typical_height(label: str) -> Tuple[float, float]:
    """(height m, relative spread) for a label; DEFAULT when nothing is known."""
    p = prior(label)
    return p.height, p.height_rel_sd
