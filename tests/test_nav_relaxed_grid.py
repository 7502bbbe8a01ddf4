"""RelaxedGrid: the escape cells around an inflated pose reach the incremental planner.

The val episode s1010-cell_phone-03 gave up with reachable views left ("no executable plan
for 25 decisions"): the path field found paths from the robot's inflated pose, D* Lite
("not connected to start") did not, because it was only told the grid's changes and kept
the escape window of the pose it was built at.
"""
import numpy as np
import pytest

from planning_reference import optimal_cost
from runtime.config import MappingConfig, PlanningConfig
from runtime.mapping.grid import SemanticGrid
from runtime.nav.path_field import path_distance
from runtime.nav.relaxed_grid import ESCAPE_COST, RelaxedGrid
from runtime.planning.grid_planner import GridPlanner

FREE = (-1.0, -1.0)
INFLATED = (0.0, 0.26)     # 4 cm below the wall: every neighbour is inflated too
GOAL = (1.0, -1.0)


def walled():
    g = SemanticGrid(MappingConfig(size=3.0, cost_scale=0.0))
    g.logodds[:] = -2.0
    r, _ = g.world_to_cell(0.0, 0.3)
    g.logodds[r:r + 2, 10:50] = 3.0   # a wall along y = 0.3
    g.version += 1
    return g


def plan_from(planner, pg, xy, goal):
    pg.robot_xy = xy
    return planner.plan_cells(pg, pg.world_to_cell(*xy), goal)


def agrees_with_field(pg, xy, goal, res):
    cost = pg.traversability()
    start = pg.world_to_cell(*xy)
    assert res.reachable, res.reason
    assert res.cost == pytest.approx(optimal_cost(cost, start, goal), rel=1e-9)
    field = path_distance(cost, start, pg.resolution)
    assert res.cost * pg.resolution == pytest.approx(field[goal], rel=1e-9)


def test_an_inflated_pose_reached_after_a_plan_can_still_plan():
    g = walled()
    pg = RelaxedGrid(g)
    assert not np.isfinite(g.traversability()[g.world_to_cell(*INFLATED)])
    planner = GridPlanner(PlanningConfig(planner="dstar"))
    goal = g.world_to_cell(*GOAL)
    assert plan_from(planner, pg, FREE, goal).reachable
    built = planner._dstar
    res = plan_from(planner, pg, INFLATED, goal)
    assert planner._dstar is built, "the robot moved: a repair, not a rebuild"
    agrees_with_field(pg, INFLATED, goal, res)


def test_escape_cells_are_withdrawn_once_the_robot_is_out():
    g = walled()
    pg = RelaxedGrid(g)
    planner = GridPlanner(PlanningConfig(planner="dstar"))
    # a goal inside the band, next to the inflated pose: passable only while the robot
    # stands there
    goal = g.world_to_cell(0.05, 0.26)
    pg.robot_xy = INFLATED
    assert pg.traversability()[goal] == ESCAPE_COST
    assert plan_from(planner, pg, INFLATED, goal).reachable
    res = plan_from(planner, pg, FREE, goal)
    assert not res.reachable, "D* Lite kept the escape window of a pose the robot left"
    # and back near it, a goal in the open agrees with the path field again
    agrees_with_field(pg, INFLATED, g.world_to_cell(*GOAL),
                      plan_from(planner, pg, INFLATED, g.world_to_cell(*GOAL)))


def test_changes_are_the_grids_when_nothing_is_relaxed():
    g = walled()
    pg = RelaxedGrid(g)
    pg.robot_xy = FREE
    token = pg.cost_token()
    assert token[1] is None
    g.mark_blocked(-1.0, 1.0, 0.1, 0.0)   # an announced change: in the journal
    mine, theirs = pg.cost_changes_since(token), g.cost_changes_since(token[0])
    assert theirs is not None and theirs.shape[0] > 0
    assert np.array_equal(mine, theirs)
    # from an inflated pose the window is added, row-major and without repeats
    pg.robot_xy = INFLATED
    cells = pg.cost_changes_since(token)
    flat = cells[:, 0] * g.shape[1] + cells[:, 1]
    assert np.all(np.diff(flat) > 0)
    assert tuple(g.world_to_cell(*INFLATED)) in set(map(tuple, cells.tolist()))


def test_a_passable_pocket_the_inflation_closes_in_is_escaped():
    """Between chair legs the robot's own cell can be passable while every way out is
    inflated (val s1000-keyboard-01 gave up there with 307 primitives left): the
    escape window opens for such a pocket too, and stays shut where a way out exists."""
    import math
    g = SemanticGrid(MappingConfig(size=3.0, cost_scale=0.0))
    g.logodds[:] = -2.0
    for k in range(8):                  # eight legs on a 0.2 m circle round the robot
        a = k * math.pi / 4
        g.logodds[g.world_to_cell(0.2 * math.cos(a), 0.2 * math.sin(a))] = 3.0
    g.version += 1
    cost = g.traversability()
    here = g.world_to_cell(0.0, 0.0)
    assert np.isfinite(cost[here])
    assert np.isfinite(path_distance(cost, here, g.resolution)).sum() < 10   # a pocket
    pg = RelaxedGrid(g)
    pg.robot_xy = (0.0, 0.0)
    out = path_distance(pg.traversability(), here, g.resolution)
    assert np.isfinite(out[g.world_to_cell(1.0, 1.0)])
    assert pg.cost_token()[1] is not None
    # occupied cells stay impassable; away from the legs nothing is relaxed
    assert not np.isfinite(pg.traversability()[g.world_to_cell(0.2, 0.0)])
    pg.robot_xy = (1.0, 1.0)
    assert pg.traversability() is g.traversability() or np.array_equal(
        pg.traversability(), g.traversability())
    assert pg.cost_token()[1] is None
