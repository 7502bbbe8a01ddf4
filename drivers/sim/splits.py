"""Fixed scene splits by seed range (mirroring the paper's AI2-THOR 75 / 15 / 30 split).

    train  seeds    0 ..   74   (75 apartments)
    val    seeds 1000 .. 1014   (15 apartments)
    test   seeds 2000 .. 2029   (30 apartments)

The ranges are far apart so a split can grow without ever sharing a seed with another.
Never tune on "test". A seed always yields the same apartment (generator.generate_scene).
"""
from __future__ import annotations

from typing import Dict, List

SPLITS: Dict[str, range] = {
    "train": range(0, 75),
    "val": range(1000, 1015),
    "test": range(2000, 2030),
}


def split_seeds(name: str) -> List[int]:
    """The scene seeds of a split ("train", "val" or "test")."""
    if name not in SPLITS:
        raise ValueError("unknown split %r; expected one of %s" % (name, ", ".join(SPLITS)))
    return list(SPLITS[name])


def split_of(seed: int) -> str:
    """The split a seed belongs to, or "" for a seed outside every split."""
    for name, r in SPLITS.items():
        if seed in r:
            return name
    return ""
