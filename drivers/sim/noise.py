"""Noise presets of the simulated apartment: clean, realistic, harsh (`sim.noise_preset`).

A preset sets every sim.* noise field at once, so an evaluation names one axis value
instead of a dozen knobs. realistic is the defaults of SimConfig; clean turns every noise
source off; harsh scales them up. drivers/sim/README.md describes what each one models.
"""
from __future__ import annotations

import copy
from typing import Any, Dict, Optional

PRESETS = ("clean", "realistic", "harsh")

# Fields scaled by the harsh preset, and their factors against the realistic defaults.
_HARSH: Dict[str, float] = {
    "forward_sigma": 2.0, "rotate_sigma_deg": 2.0, "slip_prob": 2.5,
    "lidar_range_sigma": 2.0, "lidar_dropout": 3.0, "gyro_noise_dps": 2.0,
    "accel_noise": 2.0, "cam_miss_rate": 2.0, "cam_false_positive_rate": 3.0,
    "cam_confusion_rate": 2.0, "cam_far_miss": 2.0, "cam_box_jitter": 2.0,
}


def apply_noise_preset(settings: Any, name: Optional[str] = None) -> Any:
    """A copy of `settings` with the sim noise fields of preset `name` (default: the
    settings' own sim.noise_preset). Raises ValueError for an unknown name."""
    from runtime.config import SimConfig
    name = settings.sim.noise_preset if name is None else name
    if name not in PRESETS:
        raise ValueError("noise preset %r: expected one of %s" % (name, ", ".join(PRESETS)))
    out = copy.deepcopy(settings)
    sim = out.sim
    sim.noise_preset = name
    sim.noise = name != "clean"
    if name == "harsh":
        base = SimConfig()
        for key, factor in _HARSH.items():
            setattr(sim, key, min(getattr(base, key) * factor, 1.0)
                    if key.endswith(("_prob", "_rate", "dropout", "far_miss")) and
                    key != "cam_false_positive_rate" else getattr(base, key) * factor)
    return out
