"""GridPlanner: config-selected planner over a live SemanticGrid."""
import math

import pytest

from planning_reference import optimal_cost
from runtime.config import MappingConfig, PlanningConfig
from runtime.mapping.grid import SemanticGrid
from runtime.planning.grid_planner import GridPlanner


def open_grid():
    g = SemanticGrid(MappingConfig(size=3.0, cost_scale=0.0))
    g.logodds[:] = -2.0
    return g


@pytest.mark.parametrize("kind", ["dstar", "astar"])
def test_plans_follow_the_map_as_it_changes(kind):
    g = open_grid()
    planner = GridPlanner(PlanningConfig(planner=kind))
    a, b = (-1.0, 0.0), (1.0, 0.0)
    first = planner.plan(g, a, b)
    assert first.reachable and first.cost == pytest.approx(40.0)
    g.logodds[10:50, 29:31] = 3.0  # a wall appears across the straight line
    g.version += 1
    second = planner.plan(g, a, b)
    s, t = g.world_to_cell(*a), g.world_to_cell(*b)
    assert second.cost == pytest.approx(optimal_cost(g.traversability(), s, t), rel=1e-9)
    assert second.cost > first.cost


def test_grid_growth_restarts_dstar_with_shifted_cells():
    g = open_grid()
    planner = GridPlanner(PlanningConfig(planner="dstar"))
    planner.plan(g, (-1.0, 0.0), (1.0, 0.0))
    g.ensure_contains(-3.0, -3.0, 3.0, 3.0)
    g.logodds[g.free() | (g.logodds == 0)] = -2.0
    g.version += 1
    res = planner.plan(g, (-1.0, 0.0), (2.5, 2.5))
    assert res.reachable
    s, t = g.world_to_cell(-1.0, 0.0), g.world_to_cell(2.5, 2.5)
    assert res.path[0] == s and res.path[-1] == t


def test_points_outside_the_grid_and_bad_planner_names():
    g = open_grid()
    res = GridPlanner(PlanningConfig()).plan(g, (0.0, 0.0), (40.0, 0.0))
    assert not res.reachable and "outside" in res.reason
    with pytest.raises(ValueError, match="dstar"):
        GridPlanner("dijkstra")


def test_exploration_step_from_scans_to_primitives():
    """Scans -> grid -> frontier -> reachable -> plan -> primitives, in a furnished room."""
    from mapping_scenes import cast, room_with_furniture
    from runtime.planning.primitives import execute, path_to_primitives
    from runtime.types import Pose

    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0))
    segs = room_with_furniture()
    robot = Pose(-0.4, 0.3, 0.0)
    for k in range(3):
        g.integrate_scan(cast(segs, robot.x, robot.y, robot.theta, stamp=k), robot)
    regions = g.frontiers()
    assert regions, "the furniture casts shadows: there must be frontiers"
    planner = GridPlanner(PlanningConfig(planner="dstar"))
    start = g.world_to_cell(robot.x, robot.y)
    reachable = [r for r in regions
                 if g.reachable_cell(g.cell_to_world(*r.centroid_cell), 0.3,
                                     (robot.x, robot.y)) is not None]
    assert reachable
    target = g.reachable_cell(g.cell_to_world(*reachable[0].centroid_cell), 0.3,
                              (robot.x, robot.y))
    res = planner.plan_cells(g, start, target)
    assert res.reachable, res.reason
    prims = path_to_primitives(res.path, robot, g)
    end = execute(robot, prims)[-1]
    tx, ty = g.cell_to_world(*target)
    # the nearest usable lattice node: within 7.1 cm in the open, a step near obstacles
    assert math.hypot(end.x - tx, end.y - ty) <= 0.10


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (math.inf, 0.0), (0.0, -math.inf)])
@pytest.mark.parametrize("kind", ["dstar", "astar"])
def test_non_finite_world_points_get_a_plan_result_like_out_of_bounds(bad, kind):
    g = open_grid()
    planner = GridPlanner(PlanningConfig(planner=kind))
    for start, goal in ((bad, (1.0, 0.0)), ((-1.0, 0.0), bad)):
        res = planner.plan(g, start, goal)
        assert not res.reachable and res.path == [] and "not finite" in res.reason
    outside = planner.plan(g, (-1.0, 0.0), (50.0, 0.0))
    assert not outside.reachable and "outside" in outside.reason


def test_a_point_that_is_not_two_numbers_is_a_clear_error():
    g = open_grid()
    with pytest.raises(ValueError, match="goal point must be"):
        GridPlanner(PlanningConfig(planner="dstar")).plan(g, (0.0, 0.0), "north")


def test_the_journal_fed_planner_plans_like_the_diffing_one_across_goals_and_scans():
    """Alternating goals (each a restart) and map changes between plans: the journal-fed
    D* Lite and the whole-grid-diff one return the same paths."""
    import numpy as np
    from mapping_scenes import box, cast
    from runtime.types import Pose
    segs = box(-1.9, -1.4, 1.9, 1.4) + box(-0.3, -0.5, 0.2, 0.4)
    cfg = MappingConfig(size=5.0, decay_half_life_s=0.0)
    grids = [SemanticGrid(cfg), SemanticGrid(cfg, incremental=False)]
    planners = [GridPlanner("dstar"), GridPlanner("dstar", incremental=False)]
    rng = np.random.default_rng(4)
    goals = [(1.5, 1.0), (-1.5, -1.0), (1.2, -0.8)]
    for k in range(9):
        p = Pose(rng.uniform(-1.5, -0.8), rng.uniform(-1.0, 1.0), rng.uniform(-3, 3))
        for g in grids:
            g.integrate_scan(cast(segs, p.x, p.y, p.theta, n=360), p)
        a, b = (pl.plan(g, (p.x, p.y), goals[k % 3]) for pl, g in zip(planners, grids))
        assert (a.reachable, a.path, a.cost) == (b.reachable, b.path, b.cost)
        # and both are optimal (an independent scipy reference, after goal restarts that
        # reset only the box of once-passable cells)
        g = grids[0]
        s, t = g.world_to_cell(p.x, p.y), g.world_to_cell(*goals[k % 3])
        want = optimal_cost(g.traversability(), s, t)
        assert a.cost == pytest.approx(want, rel=1e-9) if math.isfinite(want) \
            else not a.reachable
