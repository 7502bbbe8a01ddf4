"""A goal that sits high is looked for from where the camera can frame it: the distances
(runtime/nav/view_height.py), coverage's surface layer and the explorer's turns."""
from __future__ import annotations

import math

import numpy as np

from runtime.config import Settings
from runtime.nav.coverage import CameraCoverage, hfov_of
from runtime.nav.exploration import MIN_GAIN, Explorer
from runtime.nav.path_field import path_distance
from runtime.nav.view_height import SETBACK, view_weights
from runtime.types import Pose
from tests.test_nav_units import _box_room_grid


def test_a_goal_on_a_counter_is_framed_only_from_afar():
    s = Settings()
    ds, ws = view_weights("microwave", s, 4.0)
    w = np.interp([1.0, 1.5, 3.0], ds, ws)
    # 12 cm up, 49 deg of vertical field: a 0.9 m counter's top is out of view close by
    assert w[0] == 0.0 and w[1] == 0.0 and w[2] == 1.0
    ds, ws = view_weights("clock", s, 4.0)
    assert np.interp(3.0, ds, ws) == 0.0 and np.interp(4.0, ds, ws) > 0.0
    # a cup may stand on a low table too: some close distances frame it
    ds, ws = view_weights("cup", s, 4.0)
    assert 0.0 < np.interp(1.5, ds, ws) < 1.0
    assert view_weights("backpack", s, 4.0) is None       # on the floor: every distance
    assert view_weights("book", s, 4.0) is None           # flat: no distance frames it
    assert view_weights("unicorn", s, 4.0) is None        # no size known: as before


def _coverage(label):
    s = Settings()
    g = _box_room_grid(s)          # a 4 x 3 m room, x -1..3, y -1..2
    hfov, _ = hfov_of(s)
    return g, CameraCoverage(g, hfov, 4.0, surface_weights=view_weights(label, s, 4.0),
                             setback=SETBACK)


def _wall_cell(g):
    """An occupied cell of the +x wall, level with y = 0.5."""
    r, _ = g.world_to_cell(2.0, 0.5)
    cols = np.flatnonzero(g.occupied()[r])
    return r, int(cols.max())


def test_a_counter_front_is_looked_at_only_from_where_the_goal_is_framed():
    g, cov = _coverage("microwave")
    wall = _wall_cell(g)
    before = cov.array().copy()
    cov.record(Pose(2.0, 0.5, 0.0), None)               # about 1 m from the wall
    assert cov.surface[wall] == 0.0                      # too close to frame a counter top
    assert (cov.array() > before).any()                  # the floor is looked at as before
    cov.record(Pose(-0.5, 0.5, 0.0), None)              # about 3.5 m from it
    assert cov.surface[wall] >= 1.0
    _, plain = _coverage("backpack")
    plain.record(Pose(-0.5, 0.5, 0.0), None)
    assert not plain.surface.any()                       # a floor goal keeps no layer


def test_turns_value_surfaces_a_high_goal_can_be_framed_on():
    g, cov = _coverage("microwave")
    at = Pose(-0.5, 0.5, 0.0)
    (floor_e, surf_e), (_, surf_w) = cov.unlooked_split_by_heading(at, [0.0, math.pi], None)
    assert surf_e > 0.0          # the +x wall, 3.5 m away
    assert surf_w == 0.0         # the -x wall, 0.5 m away: too close to frame anything
    assert cov.unlooked_by_heading(at, [0.0], None) == [floor_e]
    cov.record(at, None)
    assert cov.unlooked_split_by_heading(at, [0.0], None)[0][1] == 0.0   # looked at now
    _, plain = _coverage("backpack")
    assert plain.unlooked_split_by_heading(at, [0.0], None)[0][1] == 0.0


def test_a_turn_to_unseen_surfaces_does_not_wait_like_a_leftover():
    s = Settings()
    g = _box_room_grid(s)
    dist = path_distance(g.traversability(), g.world_to_cell(0.0, 0.0), g.resolution)
    looked = np.full(g.shape, 2.0, np.float32)
    r0, c0 = g.world_to_cell(1.2, -0.9)
    r1, c1 = g.world_to_cell(2.9, 1.9)
    looked[r0:r1, c0:c1] = 0.0          # a large unseen area ahead: a main view exists
    ex = Explorer("semantic")
    leftover = [(math.pi / 2, 0.6 * MIN_GAIN, 1)]
    assert ex.choose(g, looked, dist, (0.0, 0.0), turns=leftover).kind == "view"
    surfaces = [(math.pi / 2, 0.0, 1, 1.0)]      # 2 m of counter front framed from here
    turn = ex.choose(g, looked, dist, (0.0, 0.0), turns=surfaces)
    assert turn.kind == "turn" and turn.turn == math.pi / 2
    assert ex.choose(g, looked, dist, (0.0, 0.0),
                     turns=[(math.pi / 2, 0.0, 1, 0.1)]).kind == "view"   # a sliver waits
