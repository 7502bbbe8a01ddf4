"""The room prior (runtime/nav/room_prior.py): labels seen in a room weigh its unexplored
floor for the goal, walls bound a room, and the explorer defers a wrong room's floor."""
from __future__ import annotations

import math

import numpy as np

from runtime.config import Settings
from runtime.mapping.grid import SemanticGrid
from runtime.memory.layer import SymbolicLayer
from runtime.nav.exploration import MIN_GAIN, Explorer
from runtime.nav.path_field import path_distance
from runtime.nav.room_prior import RoomPrior, coarse_occupied, lift, visible_from


def _two_rooms():
    """Room A x 0..3, room B x 5..8 (y 0..3), joined by a corridor x 3..5, y 2.2..3.0.
    Cells are written as a LiDAR would have left them (free inside, occupied walls)."""
    s = Settings()
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius, origin=(-1.0, -1.0))

    def put(x0, x1, y0, y1, value):
        r0, c0 = g.world_to_cell(x0, y0)
        r1, c1 = g.world_to_cell(x1, y1)
        g.logodds[r0:r1 + 1, c0:c1 + 1] = value

    put(-0.12, 8.12, -0.12, 3.12, 4.0)
    put(0.0, 3.0, 0.0, 3.0, -4.0)
    put(5.0, 8.0, 0.0, 3.0, -4.0)
    put(3.0, 5.0, 2.2, 3.0, -4.0)
    g.version += 1
    return s, g


def test_lift_is_the_smoothed_room_co_occurrence_ratio():
    kg = SymbolicLayer.from_settings(Settings()).kg
    n = kg.num_scenes
    expected = kg.scene_count("bed") * kg.scene_count("toaster") / n
    assert math.isclose(lift(kg, "bed", "toaster"),
                        (kg.co_freq("bed", "toaster") + 1) / (expected + 1))
    # toasters share rooms with refrigerators and not with beds
    assert lift(kg, "refrigerator", "toaster") > 1.5 > 0.6 > lift(kg, "bed", "toaster")
    assert lift(kg, "no such thing", "toaster") == 1.0


def test_rays_stop_at_walls_and_leave_their_own_footprint():
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True                      # a wall down column 10
    occ[4:7, 4:7] = True                   # the object's own footprint
    vis = visible_from(occ, (0.0, 0.0), 0.2, (1.1, 1.1), max_range=6.0)
    assert vis[:, 7:10].any() and not vis[:, 11:].any()
    assert not vis[occ].any()
    # a ray that cannot leave an object bigger than SKIP_M reaches nothing
    occ[:, :10] = True
    assert not visible_from(occ, (0.0, 0.0), 0.2, (1.1, 1.1)).any()


def test_a_label_weighs_its_own_room_and_not_the_one_behind_the_wall():
    s, g = _two_rooms()
    kg = SymbolicLayer.from_settings(s).kg
    prior = RoomPrior(kg, "toaster")
    assert prior.weight(g, []) is None
    w = prior.weight(g, [("bed", (1.0, 1.0), 1.0)])
    at = lambda x, y: float(w[g.world_to_cell(x, y)])
    assert at(2.0, 1.5) < 0.6 and at(0.5, 2.5) < 0.6        # room A: a bedroom
    assert at(6.5, 0.5) == 1.0 and at(7.5, 1.0) == 1.0      # room B: nothing said
    # a label that makes the goal likely does not raise the weight (LOG_MAX = 0: raising
    # it made the likely room's leftovers swept first, measured worse), nor does it undo
    # the bed next door
    w = prior.weight(g, [("bed", (1.0, 1.0), 1.0), ("refrigerator", (7.0, 1.0), 1.0)])
    assert float(w[g.world_to_cell(6.0, 1.0)]) == 1.0 and at(2.0, 1.5) < 0.6
    # confidence scales the evidence
    weak = prior.weight(g, [("bed", (1.0, 1.0), 0.3)])
    assert at(2.0, 1.5) < float(weak[g.world_to_cell(2.0, 1.5)]) < 1.0
    assert w.shape == g.shape


def test_the_explorer_defers_the_floor_of_a_room_that_looks_wrong_for_the_goal():
    s, g = _two_rooms()
    kg = SymbolicLayer.from_settings(s).kg
    dist = path_distance(g.traversability(), g.world_to_cell(2.0, 1.5), g.resolution)
    looked = np.zeros(g.shape, np.float32)
    ex = Explorer("semantic")
    plain = ex.choose(g, looked, dist, (2.0, 1.5))
    assert plain is not None and plain.xy[0] < 3.0       # the nearer room first
    w = RoomPrior(kg, "toaster").weight(g, [("bed", (1.0, 1.0), 1.0)])
    weighed = ex.choose(g, looked, dist, (2.0, 1.5), weight=w)
    assert weighed is not None and weighed.xy[0] > 3.5 and weighed.gain >= MIN_GAIN
    # deferred, not ruled out: once room B is looked at, room A's floor is chosen again
    looked[:, g.world_to_cell(3.0, 0.0)[1]:] = 2.0
    again = ex.choose(g, looked, dist, (2.0, 1.5), weight=w)
    assert again is not None and again.xy[0] < 3.0


def test_coarse_cells_keep_one_cell_walls():
    occ = np.zeros((9, 9), bool)
    occ[:, 5] = True
    c = coarse_occupied(occ, 4)
    assert c.shape == (3, 3) and c[:, 1].all() and not c[:, 0].any()
