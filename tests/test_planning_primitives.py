"""path_to_primitives: axis-aligned forward / 90 deg primitives that follow a cell path."""
import math

import numpy as np
import pytest

from runtime.config import MappingConfig
from runtime.mapping.grid import SemanticGrid
from runtime.planning.astar import astar
from runtime.planning.primitives import execute, path_to_primitives
from runtime.types import Pose, PrimitiveKind


def kinds(prims):
    return ["F" if p.kind is PrimitiveKind.FORWARD else ("L" if p.amount > 0 else "R")
            for p in prims]


def cell_world(cell, res=0.05):
    return ((cell[1] + 0.5) * res, (cell[0] + 0.5) * res)


def test_straight_path_is_forward_steps():
    path = [(10, c) for c in range(10, 31)]  # 20 cells = 1.0 m along +x
    start = Pose(*cell_world((10, 10)), 0.0)
    prims = path_to_primitives(path, start, 0.05)
    assert kinds(prims) == ["F"] * 10
    assert all(p.amount == pytest.approx(0.10) for p in prims)
    end = execute(start, prims)[-1]
    assert (end.x, end.y) == pytest.approx(cell_world((10, 30)))


def test_l_shaped_path_turns_left_once():
    path = [(10, c) for c in range(10, 21)] + [(r, 20) for r in range(11, 21)]
    start = Pose(*cell_world((10, 10)), 0.0)
    prims = path_to_primitives(path, start, 0.05)
    assert kinds(prims) == ["F"] * 5 + ["L"] + ["F"] * 5
    assert prims[5].amount == pytest.approx(math.pi / 2)


def test_goal_behind_the_robot_turns_around_with_two_quarter_turns():
    path = [(10, c) for c in range(20, 9, -1)]
    start = Pose(*cell_world((10, 20)), 0.0)
    prims = path_to_primitives(path, start, 0.05)
    assert kinds(prims) == ["L", "L"] + ["F"] * 5
    end = execute(start, prims)[-1]
    assert (end.x, end.y) == pytest.approx(cell_world((10, 10)))


def test_diagonal_paths_become_a_staircase_that_ends_near_the_goal():
    cost = np.ones((60, 60))
    res = astar(cost, (5, 5), (45, 38))
    start = Pose(*cell_world((5, 5)), 0.0)
    prims = path_to_primitives(res.path, start, 0.05)
    poses = execute(start, prims)
    gx, gy = cell_world((45, 38))
    assert math.hypot(poses[-1].x - gx, poses[-1].y - gy) <= 0.10 / math.sqrt(2) + 1e-9
    # every primitive is one of the two kinds, turns are exactly +-90 deg
    assert set(kinds(prims)) <= {"F", "L", "R"}
    assert all(abs(p.amount) == pytest.approx(math.pi / 2) for p in prims
               if p.kind is PrimitiveKind.ROTATE)


def test_staircase_stays_on_traversable_cells_around_obstacles():
    g = SemanticGrid(MappingConfig(size=4.0, inflation_radius=0.10, cost_scale=0.0))
    g.logodds[:] = -2.0
    g.logodds[20:60, 40:44] = 3.0  # a cabinet between robot and goal
    cost = g.traversability()
    s, t = (30, 20), (50, 65)
    plan = astar(cost, s, t)
    assert plan.reachable
    start = Pose(*g.cell_to_world(*s), 0.0)
    prims = path_to_primitives(plan.path, start, g)
    poses = execute(start, prims)
    for a, b in zip(poses, poses[1:]):
        for f in np.linspace(0, 1, 9):
            x, y = a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)
            assert math.isfinite(cost[g.world_to_cell(x, y)]), (x, y)
    gx, gy = g.cell_to_world(*t)
    assert math.hypot(poses[-1].x - gx, poses[-1].y - gy) <= 0.075


def test_lattice_follows_the_robots_own_heading():
    theta = math.radians(30)
    start = Pose(0.025, 0.025, theta)
    # a straight path of cells along the 30 deg heading
    pts = [(0.025 + d * math.cos(theta), 0.025 + d * math.sin(theta))
           for d in np.arange(0, 1.0, 0.02)]
    path = []
    for x, y in pts:
        c = (int(math.floor(y / 0.05)), int(math.floor(x / 0.05)))
        if not path or path[-1] != c:
            if path and max(abs(c[0] - path[-1][0]), abs(c[1] - path[-1][1])) > 1:
                path.append((path[-1][0], c[1]))
            path.append(c)
    prims = path_to_primitives(path, start, 0.05)
    assert kinds(prims).count("F") >= 8 and kinds(prims)[:8] == ["F"] * 8


def test_empty_and_single_cell_paths_need_no_motion():
    assert path_to_primitives([], Pose(), 0.05) == []
    assert path_to_primitives([(3, 3)], Pose(0.175, 0.175, 0.0), 0.05) == []


@pytest.mark.parametrize("kwargs,match", [
    (dict(path_cells=[(0, 0), (0, 2)]), "not 8-neighbours"),
    (dict(path_cells=[(0, 0), "x"]), "pair"),
    (dict(rotate_step=math.pi / 4), "not supported"),
    (dict(forward_step=0.0), "forward_step"),
    (dict(grid=-1.0), "resolution"),
    (dict(start_pose=Pose(math.nan, 0, 0)), "start pose"),
])
def test_bad_inputs_are_rejected(kwargs, match):
    args = dict(path_cells=[(0, 0), (0, 1), (0, 2)], start_pose=Pose(0.025, 0.025, 0.0),
                grid=0.05)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        path_to_primitives(**args)


@pytest.mark.parametrize("seed", range(12))
def test_executed_route_never_enters_an_impassable_cell(seed):
    """Snapping a path to the 10 cm lattice could cut 7 cm into the inflated zone; the
    lattice search must not (random furniture, random start heading)."""
    rng = np.random.default_rng(seed)
    g = SemanticGrid(MappingConfig(size=4.0, inflation_radius=0.12, cost_scale=0.0))
    g.logodds[:] = -2.0
    for _ in range(6):
        r, c = rng.integers(5, 70, 2)
        h, w = rng.integers(2, 15, 2)
        g.logodds[r:r + h, c:c + w] = 3.0
    cost = g.traversability()
    free = np.argwhere(np.isfinite(cost))
    s = tuple(int(v) for v in free[rng.integers(len(free))])
    t = tuple(int(v) for v in free[rng.integers(len(free))])
    plan = astar(cost, s, t)
    if not plan.reachable:
        pytest.skip("random scene has no path")
    start = Pose(*g.cell_to_world(*s), float(rng.choice([0.0, math.pi / 2, -2.0, 0.3])))
    poses = execute(start, path_to_primitives(plan.path, start, g))
    for a, b in zip(poses, poses[1:]):
        for f in np.linspace(0, 1, 9):
            cell = g.world_to_cell(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y))
            assert g.in_bounds(cell) and math.isfinite(cost[cell])


def test_a_gap_the_lattice_cannot_follow_still_makes_safe_progress(caplog):
    g = SemanticGrid(MappingConfig(size=4.0, inflation_radius=0.0, cost_scale=0.0))
    g.logodds[:] = 3.0
    g.logodds[35:45, 10:20] = -2.0      # the room the robot is in
    g.logodds[20:30, 60:70] = -2.0      # the goal room
    r, c = 40, 20                       # joined by a one-cell staircase crack
    while c < 60:
        g.logodds[r, c] = -2.0
        c += 1
        g.logodds[r, c] = -2.0
        if r > 25:
            r -= 1
            g.logodds[r, c] = -2.0
    cost = g.traversability()
    s, t = (40, 12), (25, 65)
    plan = astar(cost, s, t)
    assert plan.reachable
    start = Pose(*g.cell_to_world(*s), 0.0)
    poses = execute(start, path_to_primitives(plan.path, start, g))
    assert "no lattice route" in caplog.text
    assert len(poses) > 1  # it moves
    for p in poses[1:]:
        assert math.isfinite(cost[g.world_to_cell(p.x, p.y)])
    gx, gy = g.cell_to_world(*t)
    assert math.hypot(poses[-1].x - gx, poses[-1].y - gy) < math.hypot(start.x - gx,
                                                                        start.y - gy)


def test_a_cut_off_route_never_drives_back_along_a_path_that_first_leads_away():
    # The path leaves the robot's room eastwards through a one-cell staircase crack the
    # lattice cannot follow, then runs west along a corridor to a goal north-west of the
    # robot. The room's corner nearest that goal lies behind the robot along the path:
    # driving there and replanning forward again was a see-saw.
    g = SemanticGrid(MappingConfig(size=4.0, inflation_radius=0.0, cost_scale=0.0))
    g.logodds[:] = 3.0
    g.logodds[35:45, 26:40] = -2.0      # the robot's room
    g.logodds[18:24, 5:70] = -2.0       # the corridor to the goal
    r, c = 40, 39                       # the crack, from the room's east side up to it
    while r > 23:
        c += 1
        g.logodds[r, c] = -2.0
        r -= 1
        g.logodds[r, c] = -2.0
    cost = g.traversability()
    s, t = (40, 37), (20, 8)
    plan = astar(cost, s, t)
    assert plan.reachable
    path = [tuple(p) for p in plan.path]
    start = Pose(*g.cell_to_world(*s), 0.0)
    poses = execute(start, path_to_primitives(plan.path, start, g))

    def along(p):  # index of the path cell nearest a pose
        cell = g.world_to_cell(p.x, p.y)
        return min(range(len(path)), key=lambda k: (path[k][0] - cell[0]) ** 2 +
                   (path[k][1] - cell[1]) ** 2)
    # forward along the path, or not at all (the caller then creeps along it)
    assert len(poses) == 1 or along(poses[-1]) > along(start)
    assert len(poses) > 1  # here the lattice can get nearer the crack
    for p in poses[1:]:
        assert math.isfinite(cost[g.world_to_cell(p.x, p.y)])
