"""A goal that sits high is looked for from where the camera can frame it
(runtime/nav/view_height.py and its use in coverage and exploration)."""
from __future__ import annotations

import math

import numpy as np

from runtime.config import Settings
from runtime.nav.coverage import CameraCoverage, hfov_of
from runtime.nav.exploration import GAIN_RADIUS, Explorer
from runtime.nav.path_field import path_distance
from runtime.nav.view_height import CLOSE_WEIGHT, ring_kernel, view_weights
from runtime.types import Pose
from tests.test_nav_units import _box_room_grid


def test_a_goal_on_a_counter_is_framed_only_from_afar():
    s = Settings()
    ds, ws = view_weights("microwave", s, 4.0)
    w = np.interp([1.0, 1.5, 3.0], ds, ws)
    # 12 cm up, 49 deg of vertical field: a 0.9 m counter's top is out of view close by
    assert w[0] == CLOSE_WEIGHT and w[1] == CLOSE_WEIGHT and w[2] == 1.0
    ds, ws = view_weights("clock", s, 4.0)
    assert np.interp(3.0, ds, ws) == CLOSE_WEIGHT and np.interp(4.0, ds, ws) > CLOSE_WEIGHT
    # a cup may stand on a low table too: some close distances frame it
    ds, ws = view_weights("cup", s, 4.0)
    assert CLOSE_WEIGHT < np.interp(1.5, ds, ws) < 1.0
    assert view_weights("backpack", s, 4.0) is None       # on the floor: every distance
    assert view_weights("book", s, 4.0) is None           # flat: no distance frames it
    assert view_weights("unicorn", s, 4.0) is None        # no size known: as before


def _looked_after_one_frame(heights):
    s = Settings()
    g = _box_room_grid(s)          # a 4 x 3 m room, x -1..3, y -1..2
    hfov, _ = hfov_of(s)
    cov = CameraCoverage(g, hfov, 4.0, height_weights=heights)
    cov.record(Pose(-0.9, 0.5, 0.0), None)
    at = lambda x: float(cov.array()[g.world_to_cell(x, 0.5)])   # noqa: E731
    return cov, g, at(0.1), at(2.4)       # 1.0 m and 3.3 m ahead of the camera


def test_a_view_too_close_to_frame_a_high_goal_does_not_count():
    s = Settings()
    _, _, near, far = _looked_after_one_frame(None)
    assert near == 1.0 and 0.35 < far < 1.0             # range alone
    cov, g, near_h, far_h = _looked_after_one_frame(view_weights("microwave", s, 4.0))
    assert near_h == CLOSE_WEIGHT and far_h == far       # too close counts less
    # the turn ranking weighs the same way: ahead, only the far part counts
    plain = CameraCoverage(g, cov.hfov, 4.0)
    ahead = [0.0]
    assert 0.0 < cov.unlooked_by_heading(Pose(-0.9, 0.5, 0.0), ahead, None)[0] < \
        plain.unlooked_by_heading(Pose(-0.9, 0.5, 0.0), ahead, None)[0]


def test_the_explorer_stands_back_from_an_unseen_counter():
    s = Settings()
    g = _box_room_grid(s)
    dist = path_distance(g.traversability(), g.world_to_cell(1.0, 0.5), g.resolution)
    looked = np.full(g.shape, 2.0, np.float32)
    r0, c0 = g.world_to_cell(2.5, -0.9)
    r1, c1 = g.world_to_cell(2.9, 1.9)
    looked[r0:r1, c0:c1] = 0.0      # a strip along the +x wall nobody has looked at
    floor = Explorer("semantic").choose(g, looked, dist, (1.0, 0.5))
    assert floor is not None and floor.kind == "view"
    assert 2.5 - floor.xy[0] <= GAIN_RADIUS            # a floor goal: close to the strip
    high = Explorer("semantic")
    high.view_kernel = ring_kernel(view_weights("microwave", s, 4.0), g.resolution)
    view = high.choose(g, looked, dist, (1.0, 0.5))
    assert view is not None and view.kind == "view"
    assert 2.5 - view.xy[0] >= 2.0 - math.sqrt(2) * g.resolution   # stands back
