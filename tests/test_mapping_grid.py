"""SemanticGrid: ray casting, decay, inflation, frontiers, semantics, Reachable(o), growth."""
import math

import numpy as np
import pytest
from scipy import ndimage

from mapping_scenes import box, cast, room_with_furniture
from runtime.config import MappingConfig
from runtime.mapping.frontiers import FREE, OCCUPIED, UNKNOWN
from runtime.mapping.grid import SemanticGrid
from runtime.types import ObjectObservation, Pose, Scan


def cfg(**kw):
    base = dict(size=4.0, resolution=0.05, decay_half_life_s=0.0)
    base.update(kw)
    return MappingConfig(**base)


def one_beam(angle, rng, quality=40, stamp=0.0):
    return Scan(stamp, np.array([angle]), np.array([rng]), np.array([quality]))


def test_single_beam_marks_free_cells_and_the_hit():
    g = SemanticGrid(cfg(), footprint_radius=0.0)
    g.integrate_scan(one_beam(0.0, 1.0), Pose(0.025, 0.025, 0.0))  # robot at a cell centre
    r, c = g.world_to_cell(0.025, 0.025)
    row = g.logodds[r]
    # the hit is at x = 1.025 m, 20 cells ahead: free from the robot's cell up to it
    assert np.allclose(row[c:c + 20], g.cfg.l_free)
    assert row[c + 20] == pytest.approx(g.cfg.l_occ)
    assert np.count_nonzero(g.logodds) == 21
    assert np.all(row[c + 21:] == 0) and np.all(row[:c] == 0)
    assert np.count_nonzero(g.logodds[r + 1]) == 0 and np.count_nonzero(g.logodds[r - 1]) == 0


def supercover(x0, y0, x1, y1, ox, oy, res, steps=200000):
    """Cells a segment passes through, by dense sampling (independent of the kernel)."""
    t = np.linspace(0.0, 1.0, steps)
    cols = np.floor((x0 + t * (x1 - x0) - ox) / res).astype(int)
    rows = np.floor((y0 + t * (y1 - y0) - oy) / res).astype(int)
    return set(zip(rows.tolist(), cols.tolist()))


@pytest.mark.parametrize("angle", [0.3, 1.1, 2.0, -2.6, -0.77])
def test_oblique_beam_clears_exactly_the_cells_it_crosses(angle):
    g = SemanticGrid(cfg(), footprint_radius=0.0)
    p = Pose(0.013, -0.031, 0.2)
    rng = 1.37
    g.integrate_scan(one_beam(angle - 0.2, rng), p)
    ex, ey = p.x + rng * math.cos(angle), p.y + rng * math.sin(angle)
    cells = supercover(p.x, p.y, ex, ey, g.origin[0], g.origin[1], g.resolution)
    hit = g.world_to_cell(ex, ey)
    free = {tuple(x) for x in np.argwhere(g.logodds < 0).tolist()}
    occ = {tuple(x) for x in np.argwhere(g.logodds > 0).tolist()}
    assert occ == {hit}
    assert free == cells - {hit}


def test_return_beyond_range_max_clears_up_to_max_clear_range_and_marks_nothing():
    g = SemanticGrid(cfg(max_clear_range=1.0), footprint_radius=0.0)
    g.integrate_scan(Scan(0.0, np.array([math.pi / 2]), np.array([20.0]), np.array([30])),
                     Pose(0.025, 0.025, 0.0))
    r, c = g.world_to_cell(0.025, 0.025)
    assert not (g.logodds > 0).any()
    assert np.all(g.logodds[r:r + 20, c] < 0) and g.logodds[r + 21, c] == 0
    assert np.count_nonzero(g.logodds) == np.count_nonzero(g.logodds[:, c])


def test_beams_without_return_clear_nothing_by_default():
    # inf and quality 0 are the RPLIDAR's distance 0: open space or a dropout, unknowable
    g = SemanticGrid(cfg(max_clear_range=1.0), footprint_radius=0.0)
    n = 360
    ang = np.linspace(-math.pi, math.pi, n, endpoint=False)
    rng = np.full(n, math.inf)
    rng[::2] = 0.5
    q = np.zeros(n, int)  # finite ranges with quality 0 are no return either
    assert g.integrate_scan(Scan(0.0, ang, rng, q), Pose(0.025, 0.025, 0.0)) == 0
    assert not g.logodds.any()


def test_short_beams_are_ignored_and_footprint_is_cleared():
    g = SemanticGrid(cfg(), footprint_radius=0.10)
    g.integrate_scan(one_beam(0.0, 0.05), Pose(0.0, 0.0, 0.0))
    assert not (g.logodds > 0).any()
    free = np.argwhere(g.logodds < 0)
    centres = np.array([g.cell_to_world(r, c) for r, c in free])
    assert len(free) > 0 and np.all(np.hypot(centres[:, 0], centres[:, 1]) <= 0.10 + 1e-9)


def test_a_cell_is_updated_once_per_scan_and_hits_win_over_clearing():
    g = SemanticGrid(cfg(), footprint_radius=0.0)
    n = 720
    ang = np.linspace(-math.pi, math.pi, n, endpoint=False)
    rng = np.full(n, 1.0)
    rng[0] = 0.4  # this beam's end cell is crossed by no other beam... except neighbours
    g.integrate_scan(Scan(0.0, ang, rng, np.full(n, 40)), Pose(0.0, 0.0, 0.0))
    assert g.logodds.min() == pytest.approx(g.cfg.l_free)   # never two clearings
    assert g.logodds.max() == pytest.approx(g.cfg.l_occ)    # never two hits
    hit = g.world_to_cell(0.4 * math.cos(ang[0]), 0.4 * math.sin(ang[0]))
    assert g.logodds[hit] == pytest.approx(g.cfg.l_occ)


def test_room_scans_build_walls_and_free_space():
    g = SemanticGrid(cfg(size=8.0))
    segs = room_with_furniture()
    for k in range(3):
        g.integrate_scan(cast(segs, 0.0, 0.0, 0.0, stamp=k), Pose(0.0, 0.0, 0.0))
    st = g.state()
    assert st[g.world_to_cell(0.0, 0.0)] == FREE
    assert st[g.world_to_cell(0.5, -1.0)] == FREE
    # wall points straight ahead / left / right of the robot are occupied
    for x, y in [(2.97, 0.0), (0.0, 1.98), (0.0, -1.98), (1.02, 1.0)]:
        assert st[g.world_to_cell(x, y)] == OCCUPIED, (x, y)
    # behind the cabinet nothing was seen
    assert st[g.world_to_cell(1.32, 1.12)] == UNKNOWN
    assert st[g.world_to_cell(3.5, 0.0)] == UNKNOWN


def test_decay_halves_log_odds_per_half_life_and_is_path_independent():
    g1 = SemanticGrid(cfg(decay_half_life_s=10.0))
    g2 = SemanticGrid(cfg(decay_half_life_s=10.0))
    segs = box(-1.5, -1.5, 1.5, 1.5)
    for g in (g1, g2):
        for k in range(4):
            g.integrate_scan(cast(segs, 0.0, 0.0, 0.0, stamp=0.0), Pose(0, 0, 0), stamp=0.0)
    before = g1.logodds.copy()
    g1.decay(10.0)
    assert np.allclose(g1.logodds, before * 0.5, atol=1e-6)
    g1.decay(17.0)
    g1.decay(30.0)
    g2.decay(30.0)
    assert np.allclose(g1.logodds, g2.logodds, atol=1e-6)
    assert np.allclose(g2.logodds, before * 0.125, atol=1e-6)


def test_unrefreshed_obstacle_fades_to_unknown_while_refreshed_walls_stay():
    g = SemanticGrid(cfg(decay_half_life_s=5.0, size=6.0))
    room = box(-1.98, -1.98, 1.98, 1.98)
    chair = box(0.82, -0.18, 1.02, 0.18)
    for t in range(3):
        g.integrate_scan(cast(room + chair, 0, 0, 0, stamp=t), Pose(0, 0, 0))
    chair_cell = g.world_to_cell(0.82, 0.01)
    assert g.state()[chair_cell] == OCCUPIED
    # the chair is carried out of view behind a screen: its cell is no longer observed
    screen = box(0.52, -0.52, 0.57, 0.52)
    for t in range(3, 40):
        g.integrate_scan(cast(room + screen, 0, 0, 0, stamp=t), Pose(0, 0, 0))
        g.decay(float(t))
    assert g.state()[chair_cell] == UNKNOWN
    assert g.state()[g.world_to_cell(-1.98, 0.01)] == OCCUPIED


def test_rebase_moves_a_saved_grid_onto_a_restarted_clock(tmp_path):
    """A grid saved at t = 3000 s of the old process and loaded by one whose clock restarted
    at 0: without the rebase its cells look 50 min newer than the new clock and do not fade
    until it catches up; after it they fade from the moment of the restart."""
    c = cfg(decay_half_life_s=10.0)
    g = SemanticGrid(c, labels=["tv"])
    g.integrate_scan(cast(box(-1.5, -1.5, 1.5, 1.5), 0.0, 0.0, 0.0, stamp=3000.0),
                     Pose(0, 0, 0), stamp=3000.0)
    g.save(str(tmp_path / "grid.npz"))
    stale = SemanticGrid.load(str(tmp_path / "grid.npz"), c)
    before = stale.logodds.copy()
    stale.decay(10.0)
    assert np.array_equal(stale.logodds, before)      # the bug: nothing faded
    g2 = SemanticGrid.load(str(tmp_path / "grid.npz"), c)
    assert g2.rebase(0.0) == -3000.0 and g2.last_stamp == 0.0
    g2.decay(10.0)
    assert np.allclose(g2.logodds, before * 0.5, atol=1e-6)
    with pytest.raises(ValueError, match="finite"):
        g2.rebase(float("nan"))


def test_decay_disabled_with_zero_half_life():
    g = SemanticGrid(cfg(decay_half_life_s=0.0))
    g.integrate_scan(one_beam(0.0, 1.0), Pose(0, 0, 0))
    before = g.logodds.copy()
    g.decay(1e6)
    assert np.array_equal(before, g.logodds)


def test_inflation_and_soft_band_follow_the_documented_cost():
    c = cfg(inflation_radius=0.12, cost_falloff=0.20, cost_scale=3.0, plan_through_unknown=True,
            unknown_cost=1.0)
    g = SemanticGrid(c)
    g.logodds[:] = -2.0            # everything known free
    g.logodds[40, 40] = 3.0        # one obstacle
    g.logodds[10, 10] = 3.0
    cost = g.traversability()
    occ = g.occupied()
    d = ndimage.distance_transform_edt(~occ) * c.resolution
    lethal = d <= c.inflation_radius
    assert np.all(np.isinf(cost[lethal])) and np.all(np.isfinite(cost[~lethal]))
    band = ~lethal & (d < c.inflation_radius + c.cost_falloff)
    expect = 1.0 + 3.0 * (1.0 - (d - c.inflation_radius) / c.cost_falloff)
    assert np.allclose(cost[band], expect[band])
    assert np.all(cost[~lethal & ~band] == 1.0)
    # a 12 cm radius at 5 cm cells: the two orthogonal neighbours at 10 cm are lethal,
    # the diagonal ones at 7.1 cm too, and the ones at 15 cm are not
    assert np.isinf(cost[40, 42]) and np.isinf(cost[41, 41]) and np.isfinite(cost[40, 43])


def test_unknown_cells_are_impassable_unless_planning_through_unknown():
    g = SemanticGrid(cfg(cost_scale=0.0))
    g.logodds[:, :40] = -2.0
    cost = g.traversability()
    assert np.all(cost[:, :40] == 1.0) and np.all(np.isinf(cost[:, 40:]))
    g2 = SemanticGrid(cfg(cost_scale=0.0, plan_through_unknown=True, unknown_cost=4.0))
    g2.logodds[:, :40] = -2.0
    assert np.all(g2.traversability()[:, 40:] == 4.0)


def hand_map():
    """20 x 20 cells: a free 10 x 12 block (rows 5..14, cols 4..15) in unknown space, its
    left side against a wall (col 3), and a separate free 3 x 3 patch at rows 1..3."""
    g = SemanticGrid(cfg(size=1.0))
    g.logodds[:] = 0.0
    g.logodds[5:15, 4:16] = -2.0
    g.logodds[4:16, 3] = 3.0
    g.logodds[1:4, 16:19] = -2.0
    return g


def test_frontiers_on_a_hand_made_map():
    g = hand_map()
    regions = g.frontiers(min_cells=1)
    expect = set()
    for r in range(5, 15):
        for c in range(4, 16):
            nb = [(r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)]
            if any(g.state()[p] == UNKNOWN for p in nb):
                expect.add((r, c))
    big = regions[0]
    assert {tuple(x) for x in big.cells.tolist()} == expect
    assert len(regions) == 2
    small = regions[1]
    assert small.size == 8 and (2, 17) not in {tuple(x) for x in small.cells.tolist()}
    mean_rc = np.array(sorted(expect), float).mean(axis=0)
    assert big.centroid == pytest.approx((g.origin[0] + (mean_rc[1] + 0.5) * g.resolution,
                                          g.origin[1] + (mean_rc[0] + 0.5) * g.resolution))
    # top and bottom rows (12 each) and the right column between them (8); the left side
    # faces the wall, not unknown space
    assert big.size == len(expect) == 12 + 12 + 8
    assert tuple(big.centroid_cell) in expect
    assert len(g.frontiers(min_cells=9)) == 1


def test_semantic_layers_fuse_decay_and_form_the_multi_hot_map():
    g = SemanticGrid(cfg(decay_half_life_s=10.0), labels=["tv"])
    obs = ObjectObservation("backpack", 0.6, (0.5, -0.5, 0.2), 0.10, 0.0)
    n = g.add_observation(obs)
    cells = g.label_cells("backpack", 0.5)
    assert n == len(cells) > 0
    centres = np.array([g.cell_to_world(r, c) for r, c in cells])
    assert np.all(np.hypot(centres[:, 0] - 0.5, centres[:, 1] + 0.5) <= 0.10 + 1e-9)
    r, c = g.world_to_cell(0.5, -0.5)
    assert g.semantic_layer("backpack")[r, c] == pytest.approx(0.6)
    g.add_observation(obs)
    assert g.semantic_layer("backpack")[r, c] == pytest.approx(1 - 0.4 * 0.4)
    g.decay(10.0)
    assert g.semantic_layer("backpack")[r, c] == pytest.approx(0.84 / 2, rel=1e-5)
    m = g.multi_hot(0.3)
    assert m.shape == g.shape + (4,) and g.labels == ["tv", "backpack"]
    assert m[r, c, 3] and not m[r, c, 2]
    assert len(g.label_cells("sofa")) == 0


def test_reachable_finds_a_free_cell_near_the_anchor_connected_to_the_robot():
    c = cfg(size=4.0, inflation_radius=0.10, cost_scale=0.0)
    g = SemanticGrid(c)
    g.logodds[:] = -2.0
    # a closed box (a cupboard) whose inside is free but sealed off
    g.logodds[50:71, 50] = 3.0
    g.logodds[50:71, 70] = 3.0
    g.logodds[50, 50:71] = 3.0
    g.logodds[70, 50:71] = 3.0
    robot = g.cell_to_world(20, 20)
    inside = g.cell_to_world(60, 60)
    assert not g.reachable(inside, 0.3, robot)
    cell = g.reachable_cell(inside, 0.8, robot)  # 0.8 m reaches past the box wall
    assert cell is not None
    x, y = g.cell_to_world(*cell)
    assert math.hypot(x - inside[0], y - inside[1]) <= 0.8
    assert g.traversability()[cell] < math.inf and g.free()[cell]
    from runtime.planning.astar import astar
    assert astar(g.traversability(), (20, 20), cell).reachable
    # an anchor in the open is reachable at its own cell
    assert g.reachable_cell(g.cell_to_world(30, 25), 0.05, robot) == (30, 25)
    # outside the grid: nothing
    assert g.reachable_cell((50.0, 50.0), 0.5, robot) is None


def test_grid_grows_without_losing_what_it_mapped():
    g = SemanticGrid(cfg(size=2.0))
    g.integrate_scan(cast(box(-0.8, -0.8, 0.8, 0.8), 0, 0, 0), Pose(0, 0, 0))
    g.add_observation(ObjectObservation("chair", 0.9, (0.3, 0.3, 0.0), 0.05, 0.0))
    world = [(x, y) for x in np.linspace(-0.9, 0.9, 13) for y in np.linspace(-0.9, 0.9, 13)]
    before = [g.logodds[g.world_to_cell(x, y)] for x, y in world]
    chair = g.label_cells("chair").shape[0]
    gv = g.geometry_version
    g.integrate_scan(cast(box(2.0, 2.0, 6.0, 5.0), 4.0, 3.5, 0.0), Pose(4.0, 3.5, 0.0))
    assert g.geometry_version > gv and g.contains(4.0, 3.5) and g.contains(6.0, 5.0)
    after = [g.logodds[g.world_to_cell(x, y)] for x, y in world]
    assert np.array_equal(before, after)
    assert g.label_cells("chair").shape[0] == chair
    assert g.shape[0] * g.resolution <= g.cfg.max_size


def test_growth_stops_at_max_size():
    g = SemanticGrid(cfg(size=2.0, max_size=3.0))
    g.integrate_scan(one_beam(0.0, 10.0), Pose(0, 0, 0))
    assert max(g.shape) * g.resolution <= 3.0 + 1e-9


def test_bad_inputs_are_rejected_with_clear_errors():
    g = SemanticGrid(cfg())
    with pytest.raises(ValueError, match="NaN"):
        g.integrate_scan(one_beam(0.0, float("nan")), Pose(0, 0, 0))
    with pytest.raises(ValueError, match="lidar pose"):
        g.integrate_scan(one_beam(0.0, 1.0), Pose(float("inf"), 0, 0))
    with pytest.raises(TypeError, match="Scan"):
        g.integrate_scan([1, 2, 3], Pose(0, 0, 0))
    with pytest.raises(ValueError, match="score"):
        g.add_observation(ObjectObservation("tv", 1.5, (0, 0, 0), 0.1, 0.0))
    with pytest.raises(ValueError, match="label"):
        g.add_observation(ObjectObservation("", 0.5, (0, 0, 0), 0.1, 0.0))
    with pytest.raises(ValueError, match="position"):
        g.add_observation(ObjectObservation("tv", 0.5, (math.nan, 0, 0), 0.1, 0.0))
    with pytest.raises(ValueError, match="epsilon"):
        g.reachable_cell((0, 0), -1.0, (0, 0))


def test_save_and_load_round_trip(tmp_path):
    g = SemanticGrid(cfg())
    g.integrate_scan(cast(box(-1, -1, 1, 1), 0, 0, 0), Pose(0, 0, 0))
    g.add_observation(ObjectObservation("tv", 0.7, (0.2, 0.1, 0.0), 0.1, 0.0))
    p = tmp_path / "grid.npz"
    g.save(str(p))
    h = SemanticGrid.load(str(p), g.cfg)
    assert np.array_equal(g.logodds, h.logodds) and h.origin == g.origin
    assert h.labels == ["tv"] and np.array_equal(h.label_cells("tv"), g.label_cells("tv"))
    assert not any(n.startswith(".grid-") for n in __import__("os").listdir(tmp_path))
    with pytest.raises(ValueError, match="resolution"):
        SemanticGrid.load(str(p), cfg(resolution=0.1))


def test_bump_marks_are_saved_with_the_grid(tmp_path):
    """A restarted service resumes the map; the obstacle only a bump found must still be
    re-asserted after every scan, or the first scans over it erase it."""
    g = SemanticGrid(cfg())
    g.integrate_scan(cast(box(-1.5, -1.5, 1.5, 1.5), 0, 0, 0), Pose(0, 0, 0), stamp=50.0)
    g.mark_blocked(0.5, 0.0, 0.05, 40.0)
    p = tmp_path / "grid.npz"
    g.save(str(p))
    h = SemanticGrid.load(str(p), g.cfg)
    assert h.blocked_marks == g.blocked_marks == [(0.5, 0.0, 0.05, 40.0)]
    cell = h.world_to_cell(0.5, 0.0)
    for k in range(5):   # beams pass over the low obstacle and call it free
        h.integrate_scan(cast(box(-1.5, -1.5, 1.5, 1.5), 0, 0, 0), Pose(0, 0, 0), stamp=51.0)
        assert h.reassert_marks(51.0, 300.0) == 1
    assert h.occupied()[cell]
    assert h.rebase(0.0) == -51.0 and h.blocked_marks == [(0.5, 0.0, 0.05, -11.0)]
    # a file without marks (written before they were saved) loads with none
    with np.load(str(p)) as z:
        old = {k: z[k] for k in z.files if k != "blocked"}
    np.savez(str(tmp_path / "old.npz"), **old)
    assert SemanticGrid.load(str(tmp_path / "old.npz"), g.cfg).blocked_marks == []
    # a garbled one is refused, naming what is wrong
    np.savez(str(tmp_path / "bad.npz"), blocked=np.array([[0.5, 0.0, -1.0, 40.0]]), **old)
    with pytest.raises(ValueError, match="blocked marks"):
        SemanticGrid.load(str(tmp_path / "bad.npz"), g.cfg)


def test_float_quality_is_not_truncated_to_no_return():
    g = SemanticGrid(MappingConfig(size=4.0))
    s = Scan(0.0, np.array([0.0, 0.5]), np.array([1.0, 1.0]), np.array([0.5, 30.0]))
    with pytest.raises(ValueError, match="quality must be whole numbers.*0.5 at beam 0"):
        g.integrate_scan(s, Pose())
    assert not g.logodds.any()    # nothing written
    whole = Scan(0.0, np.array([0.0, 0.5]), np.array([1.0, 1.0]), np.array([47.0, 30.0]))
    assert g.integrate_scan(whole, Pose()) > 0   # whole floats are fine


def test_masked_scan_arrays_are_refused_not_unmasked():
    g = SemanticGrid(MappingConfig(size=4.0))
    r = np.ma.array([1.0, 0.7], mask=[False, True])
    with pytest.raises(ValueError, match="ranges is a masked array"):
        g.integrate_scan(Scan(0.0, np.array([0.0, 0.5]), r, np.array([30, 30])), Pose())
    assert not g.logodds.any()


def test_negative_integer_quality_is_refused_not_taken_for_a_return():
    # The kernel treats any non-zero quality as a return (a hit at the range) while the
    # grid's growth and the incremental layers' dirty box count only quality > 0: a
    # negative quality must be an error, not a hit outside what the layers update.
    g = SemanticGrid(MappingConfig(size=4.0))
    s = Scan(0.0, np.array([0.0, 0.5]), np.array([1.0, 1.5]), np.array([30, -1]))
    with pytest.raises(ValueError, match="quality must be whole numbers.*-1.* at beam 1"):
        g.integrate_scan(s, Pose())
    assert not g.logodds.any()    # nothing written
