"""Views of a goal that can only be framed from afar (runtime/nav/ring_view.py and the
explorer, coverage and episode settings that use it)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.config import Settings
from runtime.nav.ring_view import RingViews, ring_outer

RES = 0.05


def test_a_ring_in_the_open_holds_its_area_and_a_wall_hides_what_lies_behind_it():
    rings = RingViews(RES, 1.6, ring_outer(1.6, 5.76))
    n = 121
    floor = np.ones((n, n))
    opaque = np.zeros((n, n), bool)
    c = n // 2
    (open_,) = rings.gains(floor, opaque, [c], [c])
    assert open_ == pytest.approx(5.76, rel=0.1)
    # a wall 0.5 m to the +x side: the half of the ring beyond it is not seen
    walled = opaque.copy()
    walled[:, c + 10] = True
    (half,) = rings.gains(floor, walled, [c], [c])
    assert 0.35 * open_ < half < 0.6 * open_
    # floor nearer than r_in is worth nothing however unlooked
    yy, xx = np.mgrid[:n, :n]
    near = (np.hypot(yy - c, xx - c) * RES <= 1.5).astype(float)
    assert rings.gains(near, opaque, [c], [c])[0] == 0.0
    # at the array's edge the outside counts as opaque, not as floor
    assert rings.gains(floor, opaque, [0], [c])[0] < 0.6 * open_


def test_bad_ring_radii_are_refused():
    with pytest.raises(ValueError, match="r_in < r_out"):
        RingViews(RES, 2.0, 1.5)


def _room_with_unseen_patch():
    """The 4 x 3 m box room (test_nav_units: x -1..3, y -1..2 in the map frame), looked
    at everywhere but a 1.0 x 1.2 m patch in its +x, +y corner."""
    from tests.test_nav_units import _box_room_grid
    from runtime.nav.path_field import path_distance
    s = Settings()
    g = _box_room_grid(s)
    dist = path_distance(g.traversability(), g.world_to_cell(0.0, 0.0), g.resolution)
    looked = np.full(g.shape, 2.0, np.float32)
    r0, c0 = g.world_to_cell(1.9, 0.7)
    r1, c1 = g.world_to_cell(2.9, 1.9)
    looked[r0:r1, c0:c1] = 0.0
    return g, dist, looked


def test_a_goal_seen_only_from_afar_is_looked_for_from_across_the_room():
    """With view_min, the view chosen for an unseen corner is one from which a camera
    that frames nothing nearer than view_min (a cup on a shelf there) covers most of
    it; the box gain's view stands too near for that."""
    from runtime.nav.coverage import CameraCoverage
    from runtime.nav.exploration import LEFTOVER_GAIN, Explorer
    from runtime.types import Pose
    g, dist, looked = _room_with_unseen_patch()
    cov = CameraCoverage(g, math.radians(62.0), 4.0, min_range=1.6)
    cov.looked = looked.copy()
    around = [-math.pi + k * math.pi / 3.0 for k in range(6)]

    def framed(view):   # m^2 of the patch the camera covers from there, turning round
        return sum(cov.unlooked_by_heading(Pose(view.xy[0], view.xy[1], 0.0), around, None))

    near = Explorer("semantic").choose(g, looked, dist, (0.0, 0.0))
    ex = Explorer("semantic", view_min=1.6)
    far = ex.choose(g, looked, dist, (0.0, 0.0))
    assert near is not None and far is not None and far.gain >= LEFTOVER_GAIN
    assert framed(far) >= 0.75 and framed(far) >= 2.0 * framed(near), (far.xy, near.xy)
    # its ring gain estimates what it frames (the patch is 1.2 m^2)
    assert far.gain == pytest.approx(framed(far), abs=0.3)
    # the goal's own utility, asked again for hysteresis, is the one it was chosen by
    assert ex.utility_of(g, looked, dist, far) == pytest.approx(far.utility)


def test_only_a_goal_on_furniture_is_looked_for_from_afar():
    """A bottle (on a support) gets coverage from ELEVATED_MIN_RANGE and ring views; a
    backpack (on the floor) the near ones; nav.views_from_afar off gives the near ones.
    A cup, boxed well only within 2.65 m, keeps a ring inside its look range."""
    from drivers.sim.simple_scenes import room_scene
    from drivers.sim.sim_robot import SimRobot
    from runtime.nav import NavEpisode
    from runtime.nav.target_memory import ELEVATED_MIN_RANGE
    from runtime.types import Pose
    scene = room_scene(depth=5.0, width=3.0, furniture=[], objects=[])

    def views(goal, on=True):
        s = Settings()
        s.nav.views_from_afar = on
        ep = NavEpisode(SimRobot(s, scene=scene, seed=3, start_pose=Pose(0.6, 1.5, 0.0)),
                        s, goal)
        return ep.coverage.min_range, ep.explorer.view_min, ep.look_range

    assert views("bottle")[:2] == (ELEVATED_MIN_RANGE, ELEVATED_MIN_RANGE)
    assert views("backpack")[:2] == (0.2, 0.0)
    assert views("bottle", on=False)[:2] == (0.2, 0.0)
    near, view_min, look = views("cup")
    assert near == view_min == pytest.approx(0.6 * look) and look < 3.0
