"""A* and D* Lite against an independent scipy.sparse.csgraph Dijkstra on the same graph."""
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planning_reference import optimal_cost, path_cost
from runtime.planning.astar import AStar, astar
from runtime.planning.dstar_lite import DStarLite

# GRIP_HYPOTHESIS_EXAMPLES=2000 for a longer soak than the default CI run
SETTINGS = settings(max_examples=int(os.environ.get("GRIP_HYPOTHESIS_EXAMPLES", "60")),
                    deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def random_grid(seed, h, w, density, kind):
    """kind 0: continuous costs; 1: integer costs; 2: uniform (the most ties)."""
    rng = np.random.default_rng(seed)
    cost = 1.0 + [rng.random((h, w)) * 4, np.round(rng.random((h, w)) * 3, 0),
                  np.zeros((h, w))][kind]
    cost[rng.random((h, w)) < density] = np.inf
    return cost, rng


grids = st.tuples(st.integers(0, 2 ** 31 - 1), st.integers(1, 24), st.integers(1, 24),
                  st.floats(0.0, 0.45), st.integers(0, 2))


def assert_optimal(cost, start, goal, res):
    ref = optimal_cost(cost, start, goal)
    if math.isinf(ref):
        assert not res.reachable and res.path == [] and math.isinf(res.cost) and res.reason
        return
    assert res.reachable, res.reason
    assert res.path[0] == tuple(start) and res.path[-1] == tuple(goal)
    assert res.cost == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert path_cost(cost, res.path) == pytest.approx(ref, rel=1e-9, abs=1e-9)


@SETTINGS
@given(grids)
def test_astar_and_dstar_first_plan_are_optimal(g):
    seed, h, w, density, kind = g
    cost, rng = random_grid(seed, h, w, density, kind)
    start = tuple(int(v) for v in rng.integers(0, [h, w]))
    goal = tuple(int(v) for v in rng.integers(0, [h, w]))
    assert_optimal(cost, start, goal, astar(cost, start, goal))
    assert_optimal(cost, start, goal, DStarLite(cost).plan(start, goal))


@SETTINGS
@given(grids, st.integers(1, 6))
def test_dstar_repair_after_random_changes_equals_a_fresh_plan(g, rounds):
    seed, h, w, density, kind = g
    cost, rng = random_grid(seed, h, w, density, kind)
    start = tuple(int(v) for v in rng.integers(0, [h, w]))
    goal = tuple(int(v) for v in rng.integers(0, [h, w]))
    planner = DStarLite(cost)
    planner.plan(start, goal)
    for _ in range(rounds):
        k = int(rng.integers(1, 12))
        cells = np.stack([rng.integers(0, h, k), rng.integers(0, w, k)], axis=1)
        # insertions (inf), removals (back to free) and cost changes
        vals = np.where(rng.random(k) < 0.5, np.inf,
                        1.0 + (np.round(rng.random(k) * 3) if kind < 2 else 0.0))
        planner.update_cells(cells, vals)
        cost[cells[:, 0], cells[:, 1]] = vals
        if rng.random() < 0.6:  # the robot moved (anywhere, not just one cell)
            start = tuple(int(v) for v in rng.integers(0, [h, w]))
        repaired = planner.plan(start, goal)
        assert_optimal(cost, start, goal, repaired)
        fresh = DStarLite(cost).plan(start, goal)
        assert repaired.reachable == fresh.reachable
        if fresh.reachable:
            assert repaired.cost == pytest.approx(fresh.cost, rel=1e-9)
    assert np.array_equal(planner.cost, cost)


def test_repair_expands_far_fewer_vertices_than_planning_from_scratch():
    cost = np.ones((120, 120))
    cost[20:100, 60] = np.inf
    planner = DStarLite(cost)
    first = planner.plan((60, 5), (60, 115))
    assert first.reachable
    # the robot advances and an obstacle appears on the path just ahead of it
    at = first.path[10]
    planner.move_start(at)
    nxt = first.path[14]
    planner.update_cells([nxt], [np.inf])
    repaired = planner.plan(at, (60, 115))
    cost[nxt] = np.inf
    assert nxt not in repaired.path
    assert repaired.cost == pytest.approx(optimal_cost(cost, at, (60, 115)), rel=1e-9)
    assert repaired.expansions * 10 < first.expansions


def test_update_costs_diffs_a_whole_grid_and_restarts_on_a_new_shape():
    cost = np.ones((30, 30))
    p = DStarLite(cost)
    p.plan((0, 0), (29, 29))
    new = cost.copy()
    new[5:25, 15] = np.inf
    assert p.update_costs(new) == 20
    assert p.update_costs(new) == 0
    assert_optimal(new, (0, 0), (29, 29), p.plan((0, 0), (29, 29)))
    bigger = np.ones((40, 35))
    assert p.update_costs(bigger) == -1 and p.shape == (40, 35)
    assert_optimal(bigger, (1, 1), (39, 34), p.plan((1, 1), (39, 34)))
    # most of the map changed (relocalisation): a new search rather than a repair
    moved = bigger.copy()
    moved[::2, :] = 3.0
    moved[10:30, 20] = np.inf
    assert p.update_costs(moved) == -1
    assert_optimal(moved, (1, 1), (39, 34), p.plan((1, 1), (39, 34)))


def test_unreachable_goals_are_reported_with_the_reason():
    cost = np.ones((10, 10))
    cost[:, 5] = np.inf
    for res in (astar(cost, (0, 0), (9, 9)), DStarLite(cost).plan((0, 0), (9, 9))):
        assert not res.reachable and res.path == [] and math.isinf(res.cost)
        assert "not connected" in res.reason
    for res in (astar(cost, (0, 0), (3, 5)), DStarLite(cost).plan((0, 0), (3, 5))):
        assert not res and "impassable" in res.reason
    # the wall opens: the same D* Lite instance now finds the way
    p = DStarLite(cost)
    assert not p.plan((0, 0), (9, 9))
    p.update_cells([(4, 5)], [1.0])
    cost[4, 5] = 1.0
    assert_optimal(cost, (0, 0), (9, 9), p.plan((0, 0), (9, 9)))


def test_no_corner_cutting_between_two_blocked_cells():
    cost = np.ones((2, 2))
    cost[0, 1] = cost[1, 0] = np.inf
    assert not astar(cost, (0, 0), (1, 1)).reachable
    assert not DStarLite(cost).plan((0, 0), (1, 1)).reachable
    cost[1, 0] = 1.0  # one blocked side still forbids the diagonal: go around
    res = astar(cost, (0, 0), (1, 1))
    assert res.path == [(0, 0), (1, 0), (1, 1)] and res.cost == 2.0


def test_start_inside_an_impassable_cell_may_leave_it():
    cost = np.ones((5, 5))
    cost[2, 2] = np.inf
    for res in (astar(cost, (2, 2), (2, 4)), DStarLite(cost).plan((2, 2), (2, 4))):
        assert res.reachable and res.cost == 2.0


def test_start_equals_goal_and_reuse_across_shapes():
    cost = np.ones((4, 4))
    assert astar(cost, (1, 1), (1, 1)).path == [(1, 1)]
    assert DStarLite(cost).plan((1, 1), (1, 1)).cost == 0.0
    a = AStar()
    assert a.plan(np.ones((3, 3)), (0, 0), (2, 2)).cost == pytest.approx(2 * math.sqrt(2))
    assert a.plan(np.ones((3, 7)), (0, 0), (0, 6)).cost == 6.0


@pytest.mark.parametrize("bad,match", [
    (np.ones(5), "2-D"),
    (np.full((3, 3), 0.5), ">= 1.0"),
    (np.full((3, 3), np.nan), ">= 1.0"),
    (np.array([["a"]]), "real numbers"),
])
def test_bad_cost_grids_are_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        astar(bad, (0, 0), (0, 0))
    with pytest.raises(ValueError, match=match):
        DStarLite(bad)


def test_bad_cells_are_rejected():
    cost = np.ones((4, 4))
    with pytest.raises(ValueError, match="outside"):
        astar(cost, (0, 0), (4, 0))
    with pytest.raises(ValueError, match="pair"):
        DStarLite(cost).plan((0,), (1, 1))
    with pytest.raises(ValueError, match="integer"):
        astar(cost, (0.5, 0), (1, 1))
    p = DStarLite(cost)
    with pytest.raises(ValueError, match="outside"):
        p.update_cells([(9, 9)], [2.0])
    with pytest.raises(ValueError, match="multiplier"):
        p.update_cells([(1, 1)], [0.0])


def test_masked_cost_grids_and_updates_are_refused():
    from runtime.planning.astar import astar
    from runtime.planning.dstar_lite import DStarLite
    cost = np.ones((5, 5))
    masked = np.ma.array(cost, mask=np.zeros((5, 5), bool))
    masked.mask[2, :] = True      # a masked wall must not become free floor
    with pytest.raises(ValueError, match="masked"):
        DStarLite(masked)
    with pytest.raises(ValueError, match="masked"):
        astar(masked, (0, 0), (4, 4))
    d = DStarLite(cost)
    with pytest.raises(ValueError, match="new_costs is a masked array"):
        d.update_cells([[2, 2]], np.ma.array([np.inf], mask=[True]))
    assert d.cost[2, 2] == 1.0
