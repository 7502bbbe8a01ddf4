"""Rooms cut at doorways (runtime/nav/rooms.py) and the explorer's use of them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.config import Settings
from runtime.nav import rooms as R

RES = 0.05


def _two_rooms(opening_m: float, table: bool = False) -> np.ndarray:
    """Two 3 x 3 m rooms side by side (x 0..3 and 3.05..6.05), one wall between them
    with an opening of opening_m, a non-free margin around."""
    n = int(round(3.0 / RES))
    free = np.zeros((n + 4, 2 * n + 5), bool)
    free[2:2 + n, 2:2 + n] = True
    free[2:2 + n, 3 + n:3 + 2 * n] = True
    half = int(round(0.5 * opening_m / RES))
    mid = 2 + n // 2
    door = mid if not table else 2 + n // 4     # beside the table it would be blocked
    free[door - half:door + half, 2 + n] = True   # the opening in the wall column
    if table:   # a 0.8 m table bar across the left room, 0.8 m gaps either end
        free[mid - 8:mid + 8, 2 + 16:2 + n - 16] = False
    return free


def test_a_doorway_separates_two_rooms_a_wide_opening_does_not():
    door = R.segment(_two_rooms(0.9), RES)
    n = int(round(3.0 / RES))
    left, right = door[20, 20], door[20, n + 20]
    assert left >= 0 and right >= 0 and left != right
    assert door.max() == 1
    assert (door[_two_rooms(0.9)] >= 0).all()       # every free cell has its room
    wide = R.segment(_two_rooms(2.0), RES)
    assert wide.max() == 0 and wide[20, 20] == wide[20, n + 20] == 0


def test_furniture_splitting_a_room_leaves_it_one_room():
    """A table leaves two cores in the left room; they meet in both gaps beside it, a
    border longer than any doorway, so they are one room (the doorway still cuts)."""
    rooms = R.segment(_two_rooms(0.9, table=True), RES)
    n = int(round(3.0 / RES))
    assert rooms.max() == 1
    assert rooms[5, 30] == rooms[n - 2, 30] != rooms[20, n + 20]


def test_nothing_free_is_no_room():
    assert (R.segment(np.zeros((20, 20), bool), RES) == -1).all()


def test_a_room_is_looked_through_once_most_of_its_floor_was_seen():
    free = _two_rooms(0.9)
    rooms = R.segment(free, RES)
    n = int(round(3.0 / RES))
    looked = np.zeros(free.shape, np.float32)
    looked[:, :2 + n] = 3.0                          # the left room, seen well
    looked[2:2 + n // 3, n + 3:] = 1.0               # a third of the right one
    done, frac = R.looked_through(rooms, looked, RES)
    assert done[20, 20] and not done[20, n + 20]
    assert frac[rooms[20, 20]] == pytest.approx(1.0)          # capped at 1 per cell
    assert frac[rooms[20, n + 20]] < R.ROOM_DONE
    assert not done[~free].any()


@pytest.mark.parametrize("seed", [1000, 1003, 1006, 1008])
def test_the_simulated_apartments_are_cut_into_their_rooms(seed):
    """On the ground-truth map of val apartments: one segment per room, each almost
    wholly inside one room of the simulator."""
    from runtime.eval.oracle import oracle_grid
    from runtime.eval.runner import _scene_cache
    from runtime.types import Pose
    s = Settings()
    cache = _scene_cache(s)
    scene, gt = cache.scene(seed), cache.ground_truth(seed)
    g = oracle_grid(gt, Pose(0.0, 0.0, 0.0), s)      # map frame = world frame
    rooms = R.segment(g.free(), g.resolution)
    assert rooms.max() + 1 == len(scene.rooms)
    rows, cols = np.nonzero(rooms >= 0)
    pick = np.arange(0, rows.size, 7)
    truth = {}
    for r, c in zip(rows[pick], cols[pick]):
        x, y = g.cell_to_world(int(r), int(c))
        room = scene.room_at(x, y)
        truth.setdefault(int(rooms[r, c]), []).append(room.id if room else None)
    for seg, ids in truth.items():
        top = max(set(ids), key=ids.count)
        assert ids.count(top) >= 0.9 * len(ids), (seg, top)


def test_a_looked_through_rooms_patch_waits_while_a_view_elsewhere_remains():
    """The same unlooked patch is the explorer's choice while its room is not looked
    through, and waits for a farther patch once it is; with nothing else left it is
    chosen again (deferred, not dropped)."""
    from tests.test_nav_units import _box_room_grid
    from runtime.nav.exploration import Explorer
    from runtime.nav.path_field import path_distance
    s = Settings()
    g = _box_room_grid(s)                 # a 4 x 3 m room, x -1..3, y -1..2
    dist = path_distance(g.traversability(), g.world_to_cell(0.0, 0.0), g.resolution)
    looked = np.full(g.shape, 2.0, np.float32)

    def box(x0, x1, y0, y1):
        r0, c0 = g.world_to_cell(x0, y0)
        r1, c1 = g.world_to_cell(x1, y1)
        return slice(r0, r1), slice(c0, c1)

    looked[box(-0.9, 0.3, -0.9, 1.9)] = 0.0     # near the robot, 1.2 x 2.8 m
    looked[box(1.6, 2.9, -0.9, 1.9)] = 0.0      # far, 1.3 x 2.8 m
    ex = Explorer("semantic")
    first = ex.choose(g, looked, dist, (0.0, 0.0))
    assert first is not None and first.xy[0] < 1.0
    done = np.zeros(g.shape, bool)
    done[box(-1.0, 1.0, -1.0, 2.0)] = True      # the near part's "room" is looked through
    moved = ex.choose(g, looked, dist, (0.0, 0.0), done=done)
    assert moved is not None and moved.xy[0] > 1.0
    looked[box(1.6, 2.9, -0.9, 1.9)] = 2.0
    back = ex.choose(g, looked, dist, (0.0, 0.0), done=done)
    assert back is not None and back.xy[0] < 1.0


def _door_room_maps(leg: bool):
    """(grid, gain_map, frontier_map) of the box room (test_nav_units) mapped from
    (1, 1) by four scans whose beams through a gap in the +x wall end 3 m beyond it,
    with or without a chair leg 0.8 m away at 120 deg."""
    from tests.test_nav_units import box_scan
    from runtime.mapping.grid import SemanticGrid
    from runtime.nav.exploration import Explorer
    from runtime.nav.pose_tracker import PoseTracker
    from runtime.types import Pose, Scan
    s = Settings()
    g = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    mount = PoseTracker(s).mount
    lidar = Pose(1.0, 1.0, 0.0).compose(mount)
    base = box_scan(lidar)
    a = (np.asarray(base.angles) + lidar.theta + np.pi) % (2 * np.pi) - np.pi
    r = np.array(base.ranges, np.float64)
    r[np.abs(a) < np.radians(12.0)] += 3.0               # the gap, 2 m ahead
    if leg:
        r[np.abs(a - np.radians(120.0)) < np.radians(2.5)] = 0.8   # 7 cm wide
    scan = Scan(0.0, base.angles, r, np.full(r.size, 40))
    for _ in range(4):
        g.integrate_scan(scan, Pose().compose(mount))
    looked = np.full(g.shape, 2.0, np.float32)
    ex = Explorer("semantic")
    return g, ex.gain_map(g, looked).copy(), ex.frontier_map(g, looked).copy()


def test_open_frontier_counts_a_doorway_not_a_shadow_behind_a_chair_leg():
    """The explorer's open frontier (what keeps a view out of a looked-through room in
    play) is frontier onto a wide unknown: the doorway's makes one, the thin LiDAR
    shadow behind a chair leg none (nor any frontier: it is narrower than a speck)."""
    from runtime.nav.exploration import DOOR_FRONTIER
    g, total0, open0 = _door_room_maps(leg=False)
    g1, total1, open1 = _door_room_maps(leg=True)
    assert g.shape == g1.shape and g.origin == g1.origin
    # map frame = the robot's start at (1, 1) of the room: the gap's cells at x = 2,
    # the leg's shadow around 1.4 m out at 120 deg
    assert open1[g.world_to_cell(2.0, 0.0)] >= DOOR_FRONTIER
    at_leg = g.world_to_cell(1.4 * np.cos(np.radians(120.0)), 1.4 * np.sin(np.radians(120.0)))
    more, more_open = total1[at_leg] - total0[at_leg], open1[at_leg] - open0[at_leg]
    # the 7 cm shadow adds frontier only where it meets the unknown beyond the wall it
    # hides (a few cells), and all of that is open: too little to keep a view in play
    assert more <= more_open + 1e-6 and more_open < 0.5 * DOOR_FRONTIER, (more, more_open)


def test_a_room_is_wrong_for_the_goal_only_when_what_was_seen_there_argues_against_it():
    """In the box room (one room), a label whose KG room lift halves the goal's odds
    makes the room wrong; a label that goes with the goal, or nothing seen, does not."""
    from tests.test_nav_units import _box_room_grid
    from runtime.memory.layer import SymbolicLayer
    from runtime.nav.room_prior import RoomPrior
    s = Settings()
    g = _box_room_grid(s)
    rooms = R.segment(g.free(), g.resolution)
    assert rooms.max() == 0
    kg = SymbolicLayer.from_settings(s).kg
    odds = RoomPrior(kg, "toaster")
    labels = sorted((l for l in ("bed", "couch", "refrigerator", "oven", "sink", "toilet",
                                 "tv", "dining table") if l in kg), key=odds.log_lift)
    against, along = labels[0], labels[-1]
    assert odds.log_lift(against) < math.log(R.WRONG_ODDS) < 0.0 < odds.log_lift(along)
    inside = (1.5, 0.5)                              # map frame: the room is x -1..3
    assert R.wrong_rooms(rooms, g, [(against, inside, 1.0)], odds.log_lift).tolist() == [True]
    assert R.wrong_rooms(rooms, g, [(along, inside, 1.0)], odds.log_lift).tolist() == [False]
    assert R.wrong_rooms(rooms, g, [], odds.log_lift).tolist() == [False]
    # a weak sighting of the wrong label is not enough
    weak = 0.5 * math.log(R.WRONG_ODDS) / odds.log_lift(against)
    assert R.wrong_rooms(rooms, g, [(against, inside, weak)], odds.log_lift).tolist() == [False]
    # and only a wrong room is ever looked through when the odds are asked
    looked = np.full(g.shape, 2.0, np.float32)
    assert R.looked_through(rooms, looked, g.resolution, np.array([False]))[0].sum() == 0
    assert R.looked_through(rooms, looked, g.resolution, np.array([True]))[0].any()
