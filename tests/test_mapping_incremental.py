"""The incremental geometry layers give exactly what full recomputation gives.

Random rooms, random scan sequences (with decay, growth of the grid and detections mixed
in): after every scan the incremental grid and a reference grid (incremental=False,
today's whole-grid recomputation) must agree on occupancy, traversability, Reachable(o),
frontiers and the D* Lite plans (journal-fed against whole-grid diff).
"""
import math

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from mapping_scenes import box, cast
from runtime.config import MappingConfig
from runtime.mapping.grid import SemanticGrid
from runtime.mapping.scan_match import match_scan
from runtime.planning.grid_planner import GridPlanner
from runtime.types import ObjectObservation, Pose


def _world(rng):
    w, h = rng.uniform(2.0, 5.0), rng.uniform(2.0, 4.0)
    segs = box(-w / 2, -h / 2, w / 2, h / 2)
    for _ in range(int(rng.integers(0, 4))):
        x, y = rng.uniform(-w / 2 + 0.3, w / 2 - 0.6), rng.uniform(-h / 2 + 0.3, h / 2 - 0.6)
        segs += box(x, y, x + rng.uniform(0.1, 0.5), y + rng.uniform(0.1, 0.5))
    return segs, w, h


def _same_frontiers(a, b):
    assert len(a) == len(b)
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.cells, fb.cells)
        assert fa.centroid == fb.centroid and fa.centroid_cell == fb.centroid_cell


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), through_unknown=st.booleans(),
       band=st.sampled_from([0.0, 0.2]), decay=st.sampled_from([0.0, 5.0]),
       size=st.sampled_from([3.0, 8.0]))
def test_incremental_layers_match_full_recomputation(seed, through_unknown, band, decay,
                                                      size):
    rng = np.random.default_rng(seed)
    segs, w, h = _world(rng)
    cfg = MappingConfig(size=size, max_size=12.0, plan_through_unknown=through_unknown,
                        cost_falloff=band, decay_half_life_s=decay,
                        inflation_radius=float(rng.choice([0.0, 0.12, 0.3])))
    new, ref = SemanticGrid(cfg), SemanticGrid(cfg, incremental=False)
    pn, pr = GridPlanner("dstar"), GridPlanner("dstar", incremental=False)
    goal = (rng.uniform(-w / 2, w / 2), rng.uniform(-h / 2, h / 2))
    t = 0.0
    for k in range(int(rng.integers(3, 9))):
        p = Pose(rng.uniform(-w / 2 + 0.4, w / 2 - 0.4), rng.uniform(-h / 2 + 0.4, h / 2 - 0.4),
                 rng.uniform(-math.pi, math.pi))
        n = int(rng.choice([90, 360, 720]))
        t += float(rng.uniform(0.5, 4.0))
        scan = cast(segs, p.x, p.y, p.theta, n=n, range_max=float(rng.uniform(1.5, 8.0)),
                    stamp=t)
        for g in (new, ref):
            g.integrate_scan(scan, p)
            if rng.random() < 0.3:
                g.add_observation(ObjectObservation("cup", 0.7, (p.x, p.y, 0.5), 0.1, t))
        if rng.random() < 0.4:   # a bump mark (runtime/nav) updates only its box
            bx, by = rng.uniform(-w / 2, w / 2), rng.uniform(-h / 2, h / 2)
            br = float(rng.uniform(0.05, 0.3))
            for g in (new, ref):
                g.mark_blocked(bx, by, br, t)
                g.reassert_marks(t, 300.0)
        if decay and rng.random() < 0.3:
            new.decay(t + 1.0)
            ref.decay(t + 1.0)
        assert np.array_equal(new.logodds, ref.logodds)
        assert np.array_equal(new.traversability(), ref.traversability())
        assert new._geometry().n_occupied == int(ref.occupied().sum())
        assert np.array_equal(new._geometry().state, ref.state())
        robot = (p.x, p.y)
        assert new.reachable_cell(goal, 0.5, robot) == ref.reachable_cell(goal, 0.5, robot)
        _same_frontiers(new.frontiers(min_cells=1), ref.frontiers(min_cells=1))
        a, b = pn.plan(new, robot, goal), pr.plan(ref, robot, goal)
        assert (a.reachable, a.path, a.cost) == (b.reachable, b.path, b.cost)
        if k == 1:   # an unannounced write is picked up by a rebuild
            for g in (new, ref):
                g.logodds[0, 0] = 3.0
                g.version += 1


def test_the_journal_names_exactly_the_cells_that_changed_cost():
    segs, _, _ = _world(np.random.default_rng(3))
    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0))
    g.integrate_scan(cast(segs, 0.0, 0.0, 0.0), Pose())
    before = g.traversability().copy()
    token = g.cost_token()
    g.integrate_scan(cast(segs, 0.3, -0.2, 0.5), Pose(0.3, -0.2, 0.5))
    cells = g.cost_changes_since(token)
    after = g.traversability()
    assert np.array_equal(cells, np.argwhere(before != after))
    assert len(cells) > 0
    assert g.cost_changes_since((token[0] + 1, 0)) is None     # another epoch: unknown


def test_the_truncated_likelihood_field_agrees_with_the_full_one():
    segs, w, h = _world(np.random.default_rng(5))
    cfg = MappingConfig(size=8.0, decay_half_life_s=0.0)
    new, ref = SemanticGrid(cfg), SemanticGrid(cfg, incremental=False)
    for k in range(4):
        p = Pose(0.1 * k, -0.05 * k, 0.3 * k)
        scan = cast(segs, p.x, p.y, p.theta)
        for g in (new, ref):
            g.integrate_scan(scan, p)
    scan = cast(segs, 0.22, 0.05, 0.4)
    prior = Pose(0.22 + 0.06, 0.05 - 0.04, 0.4 + 0.03)
    a, b = match_scan(new, scan, prior), match_scan(ref, scan, prior)
    full = ref._match_field[1]
    assert np.abs(new._geometry().field - full).max() < 4e-6
    assert a.ok and b.ok
    assert math.hypot(a.pose.x - b.pose.x, a.pose.y - b.pose.y) < 0.01
    assert abs(a.pose.theta - b.pose.theta) < math.radians(0.5)
    assert math.hypot(a.pose.x - 0.22, a.pose.y - 0.05) < 0.03


def test_frontier_centroids_are_each_regions_mean_and_nearest_member():
    segs, w, h = _world(np.random.default_rng(11))
    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0))
    for k in range(3):
        g.integrate_scan(cast(segs, 0.2 * k, 0.1, 0.7 * k, n=180, range_max=2.5),
                         Pose(0.2 * k, 0.1, 0.7 * k))
    regions = g.frontiers(min_cells=1)
    assert len(regions) > 3
    for r in regions:
        mean = r.cells.mean(axis=0)
        j = int(np.argmin(((r.cells - mean) ** 2).sum(axis=1)))
        assert r.centroid_cell == tuple(int(v) for v in r.cells[j])
        assert r.centroid == (g.origin[0] + (mean[1] + 0.5) * g.resolution,
                              g.origin[1] + (mean[0] + 0.5) * g.resolution)


def test_reachability_reused_while_the_robot_moves_inside_its_component():
    segs, w, h = _world(np.random.default_rng(21))
    cfg = MappingConfig(size=8.0, decay_half_life_s=0.0)
    new, ref = SemanticGrid(cfg), SemanticGrid(cfg, incremental=False)
    for k in range(4):
        p = Pose(0.1 * k - 0.2, 0.05 * k, 1.3 * k)
        for g in (new, ref):
            g.integrate_scan(cast(segs, p.x, p.y, p.theta, n=360), p)
    rng = np.random.default_rng(2)
    floods = 0
    for _ in range(40):   # no scans in between: passability holds, the robot wanders
        robot = (rng.uniform(-w / 2, w / 2), rng.uniform(-h / 2, h / 2))
        goal = (rng.uniform(-w / 2, w / 2), rng.uniform(-h / 2, h / 2))
        tag = new._geometry().reach_tag
        assert new.reachable_cell(goal, 0.4, robot) == ref.reachable_cell(goal, 0.4, robot)
        floods += new._geometry().reach_tag != tag
    assert floods < 40    # some queries reused the flood


def test_a_planner_behind_a_short_journal_falls_back_to_the_whole_grid_diff(monkeypatch):
    import runtime.mapping.layers as layers
    monkeypatch.setattr(layers, "JOURNAL_LENGTH", 2)
    segs, _, _ = _world(np.random.default_rng(8))
    cfg = MappingConfig(size=8.0, decay_half_life_s=0.0)
    new, ref = SemanticGrid(cfg), SemanticGrid(cfg, incremental=False)
    pn, pr = GridPlanner("dstar"), GridPlanner("dstar", incremental=False)
    poses = [Pose(0.3 * k - 0.6, 0.1 * k - 0.2, 0.9 * k) for k in range(6)]
    goal = (0.9, 0.5)
    for k, p in enumerate(poses):
        for g in (new, ref):
            g.integrate_scan(cast(segs, p.x, p.y, p.theta, n=360), p)
        new.traversability()          # a sync per scan: the journal overflows
        if k == 0:
            token = new.cost_token()
            pn.plan(new, (p.x, p.y), goal)
            pr.plan(ref, (p.x, p.y), goal)
    assert new.cost_changes_since(token) is None
    a, b = pn.plan(new, (p.x, p.y), goal), pr.plan(ref, (p.x, p.y), goal)
    assert (a.reachable, a.path, a.cost) == (b.reachable, b.path, b.cost)
