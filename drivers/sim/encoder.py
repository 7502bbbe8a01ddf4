"""The Jetbot wheel encoder's resolution, taken from the one place it is configured.

The motor board counts ``ticks_per_rev`` ticks per wheel revolution (after x4 quadrature
decoding), set in the firmware's configuration (firmware/rp2040/fwconfig.py DEFAULTS),
reported in its HELLO and used by the firmware the HIL rig runs. SimRobot counts its
ticks with the same number, read from that file here, so the in-process simulation and
the firmware in the loop report comparable ticks and there is nothing to keep in sync.
"""
from __future__ import annotations

import importlib.util
import os
from typing import Any, Dict

from runtime.paths import FIRMWARE_DIR


def firmware_defaults(firmware_dir: str = FIRMWARE_DIR) -> Dict[str, Any]:
    """The firmware's fwconfig DEFAULTS (a plain dict; fwconfig.py is plain Python)."""
    path = os.path.join(firmware_dir, "fwconfig.py")
    spec = importlib.util.spec_from_file_location("grip_fwconfig", path)
    if spec is None or spec.loader is None or not os.path.isfile(path):
        raise ImportError("firmware configuration %s not found: the encoder resolution "
                          "(ticks_per_rev) is read from it" % path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return dict(mod.DEFAULTS)


def _ticks_per_rev() -> int:
    tpr = firmware_defaults().get("ticks_per_rev")
    if not isinstance(tpr, int) or tpr <= 0:
        raise ImportError("fwconfig ticks_per_rev: got %r, expected a positive integer "
                          "(encoder ticks per wheel revolution after x4 decoding)" % (tpr,))
    return tpr


# Counted encoder ticks per wheel revolution (after x4 decoding): 1400 on the Jetbot.
TICKS_PER_REV: int = _ticks_per_rev()
