"""How far back the camera must stand to see a goal that sits high (nav.surface_looks).

A camera 12 cm above the floor looks up at a counter or a wall: a microwave on a 0.9 m
counter fills enough of the 49 deg vertical field of view only from about 2.4 m, a wall
clock only from about 3.4 m, and close up the support's own top edge hides what stands on
it. The floor coverage the explorer chases is looked at from close by, so the robot passes
the places such a goal can be seen from facing along its path.

view_weights() gives, per planar distance, the share of the places a goal of this label
usually sits at (the tops of common home furniture, or the height a wall clock hangs at)
from which a camera at that distance would frame it: ViewCone.expects (the same 3-D test
that decides what a frame should have shown) applied to an object centred at each height,
standing SETBACK behind its support's near edge. Goals that stand on the floor get None.
coverage.py uses it to keep a second layer: the mapped surfaces (occupied cells: counter
fronts, shelves, walls) looked at from where the goal could be framed on them.
"""
from __future__ import annotations

import math
from typing import Any, Optional, Tuple

import numpy as np

from runtime.memory.evidence import ViewCone
from runtime.perception.object_sizes import SIZES, prior

# support tops in homes (m): coffee table, nightstand / TV stand, table / desk, dresser,
# kitchen counter, shelf
SUPPORT_TOPS = (0.45, 0.50, 0.75, 0.80, 0.90, 1.10)
WALL_CENTRES = (1.55, 1.70, 1.85)   # a wall clock's centre (m)
# where these usually stand: a TV on its stand, kitchen appliances on the counter
# (0.0: a teddy bear sits on the floor as often as on furniture)
USUAL_TOPS = {"tv": (0.50,), "microwave": (0.90,), "toaster": (0.90,), "sink": (0.90,),
              "teddy bear": (0.0,) + SUPPORT_TOPS}
MIN_WEIGHT = 0.3   # a goal no distance frames this well (a book lying flat): no layer
SETBACK = 0.20     # how far behind the support's near edge it stands, m
STEP = 0.05        # distance table resolution, m


def goal_centres(label: str) -> Tuple[float, ...]:
    """The heights (m) the goal's centre usually sits at; () for a floor-standing goal."""
    size = SIZES.get(label)
    if size is None:
        return ()
    h = prior(label).height
    if size.mount == "wall":
        return WALL_CENTRES
    if size.mount == "support":
        return tuple(t + 0.5 * h for t in USUAL_TOPS.get(label, SUPPORT_TOPS))
    return ()


def view_weights(label: str, settings: Any,
                 look_range: float) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """(distances, weights): the share of the goal's usual heights the camera frames from
    each planar distance up to look_range (np.interp between them); None when every
    distance serves (a floor-standing goal, or one lying so flat that no distance frames
    it)."""
    centres = goal_centres(label)
    if not centres:
        return None
    cam = settings.robot.camera
    hw = settings.hardware.camera
    vfov = 2.0 * math.atan(0.5 * hw.height / cam.fy)
    hfov = 2.0 * math.atan(0.5 * hw.width / cam.fx)
    cone = ViewCone(0.0, 0.0, 0.0, hfov, max(look_range, STEP), z=cam.z,
                    pitch=math.radians(cam.pitch_deg), vfov=vfov, focal=cam.fy,
                    support_edge=SETBACK, lidar_z=settings.hardware.lidar.mount_z)
    ds = np.arange(0.0, look_range + 0.5 * STEP, STEP)
    pos = np.array([(d, 0.0, z) for d in ds for z in centres], np.float64)
    seen = cone.expects(pos, [label] * len(pos)).reshape(len(ds), len(centres))
    w = seen.mean(axis=1).astype(np.float64)
    if w.max() < MIN_WEIGHT:
        return None
    return ds, w

