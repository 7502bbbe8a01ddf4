"""No-return LiDAR beams (RPLIDAR distance 0): open space, or a dropout, a dark or grazing
surface, a wall closer than range_min. They may clear free space only as configured
(mapping.no_return_clear) and must never erase an obstacle."""
import math

import numpy as np
import pytest

from mapping_scenes import cast
from runtime.config import MappingConfig
from runtime.mapping.frontiers import OCCUPIED
from runtime.mapping.grid import SemanticGrid
from runtime.mapping.raycast import open_no_return_beams
from runtime.types import Pose, Scan

N = 1440  # beams per revolution, 0.25 deg apart like an RPLIDAR A1 in boost mode


def grid(**kw):
    base = dict(size=8.0, resolution=0.05, decay_half_life_s=0.0, no_return_clear=3.0,
                no_return_window_deg=5.0)
    base.update(kw)
    return SemanticGrid(MappingConfig(**base), footprint_radius=0.0)


def drop(scan, mask):
    """The RPLIDAR's dropout: distance 0 (inf in a Scan) and quality 0 on `mask`."""
    r = np.where(mask, np.inf, scan.ranges)
    q = np.where(mask, 0, scan.quality)
    return Scan(scan.stamp, scan.angles, r, q, scan.range_min, scan.range_max)


def centre_dist(g, x, y):
    rows, cols = np.indices(g.shape)
    cx = g.origin[0] + (cols + 0.5) * g.resolution
    cy = g.origin[1] + (rows + 0.5) * g.resolution
    return np.hypot(cx - x, cy - y)


def nearest_dist(g, x, y):
    """Distance from (x, y) to each cell's nearest point."""
    rows, cols = np.indices(g.shape)
    x0 = g.origin[0] + cols * g.resolution
    y0 = g.origin[1] + rows * g.resolution
    nx = np.maximum(np.maximum(x0 - x, x - (x0 + g.resolution)), 0.0)
    ny = np.maximum(np.maximum(y0 - y, y - (y0 + g.resolution)), 0.0)
    return np.hypot(nx, ny)


WALL = [((1.02, -3.0), (1.02, 3.0))]  # a long wall 1.02 m ahead, nothing else in range


def test_classification_of_no_return_runs():
    ang = np.linspace(-math.pi, math.pi, 360, endpoint=False)  # 1 deg apart
    closed = np.zeros(360, bool)
    closed[100:140] = True          # a wall
    closed[250] = True              # a lone return in open space
    out = open_no_return_beams(ang, closed, math.radians(5.0))
    assert out.dtype == np.uint8
    assert not out[closed].any()
    # no-return beams within 5 deg of a return may be dropouts in that surface
    for k in list(range(95, 100)) + list(range(140, 145)) + list(range(245, 256)):
        assert out[k] == 0, k
    assert out[94] == 1 and out[145] == 1 and out[244] == 1 and out[256] == 1
    # the run wraps around +-pi: beams at the seam are open on both sides
    assert out[0] == 1 and out[359] == 1
    # input order does not matter (a revolution starts anywhere; angles need not be sorted)
    perm = np.random.default_rng(3).permutation(360)
    assert np.array_equal(open_no_return_beams(ang[perm] + 2 * math.pi, closed[perm],
                                               math.radians(5.0)), out[perm])
    # a dropout inside a wall, even several beams wide, is not open space
    wall = np.ones(360, bool)
    wall[10:14] = False
    assert not open_no_return_beams(ang, wall, math.radians(5.0)).any()
    # a beam with no neighbour on one side within the window cannot be judged
    sparse = np.radians([0.0, 90.0, 180.0, 270.0])
    assert not open_no_return_beams(sparse, np.zeros(4, bool), math.radians(5.0)).any()


def test_dropout_in_a_wall_leaves_the_wall_and_clears_nothing_behind_it():
    g = grid()
    full = cast(WALL, 0.0, 0.0, 0.0, n=N)
    for k in range(3):
        g.integrate_scan(full, Pose())
    before = g.logodds.copy()
    wall_cell = g.world_to_cell(1.03, 0.01)
    assert g.state()[wall_cell] == OCCUPIED
    # a dark patch straight ahead: 13 beams (3 deg) of the wall return nothing
    mask = np.abs(full.angles) < math.radians(1.6)
    assert mask.sum() == 13
    g.integrate_scan(drop(full, mask), Pose())
    assert g.state()[wall_cell] == OCCUPIED
    assert g.logodds[wall_cell] >= before[wall_cell]
    behind = g.logodds[:, g.world_to_cell(1.1, 0.0)[1]:]
    assert not (behind < 0).any()

    # a fresh map sees the same dropout: nothing beyond the wall, hit or cleared
    g2 = grid()
    g2.integrate_scan(drop(full, mask), Pose())
    assert not (g2.logodds[:, g2.world_to_cell(1.06, 0.0)[1]:] != 0).any()


def test_wide_dark_surface_already_mapped_is_not_erased():
    # 40 deg of the wall return nothing (dark furniture): the beams in its middle look like
    # open space, but the walk stops at the wall the map already holds
    g = grid()
    full = cast(WALL, 0.0, 0.0, 0.0, n=N)
    for k in range(3):
        g.integrate_scan(full, Pose())
    before = g.logodds.copy()
    mask = np.abs(full.angles) < math.radians(20.0)
    dark = drop(full, mask)
    assert open_no_return_beams(dark.angles, ~mask & np.isfinite(dark.ranges),
                                math.radians(5.0))[mask].sum() > 100
    for k in range(5):
        g.integrate_scan(dark, Pose())
    wall_cells = [g.world_to_cell(1.03, y) for y in np.linspace(-0.3, 0.3, 13)]
    for rc in wall_cells:
        assert g.logodds[rc] >= before[rc] > 0, rc
    assert not (g.logodds[:, g.world_to_cell(1.06, 0.0)[1]:] < 0).any()


def test_run_of_no_return_beams_in_open_space_clears_as_configured():
    g = grid(no_return_clear=1.5)
    # nothing in range behind the robot: beams from 90 to 270 deg return nothing
    scan = cast(WALL, 0.0, 0.0, 0.0, n=N)
    assert np.isinf(scan.ranges[np.abs(scan.angles) > math.radians(90.0)]).all()
    g.integrate_scan(scan, Pose())
    assert g.shape == (160, 160)  # no growth: the masks below fit every grid here
    d = centre_dist(g, 0.0, 0.0)
    cols = np.indices(g.shape)[1]
    back = cols < g.world_to_cell(-0.3, 0.0)[1]     # well inside the open half-plane
    # along the open beams: free out to no_return_clear, untouched beyond it
    ring = back & (d > 0.3) & (d < 1.4)
    assert (g.logodds[ring] == pytest.approx(g.cfg.l_free))
    assert not g.logodds[back & (d > 1.5 + g.resolution)].any()
    # never within range_min: the cells there could hold a wall touching the robot (only
    # no-return beams reach the cells at x < 0; the wall's beams all point forward)
    left_half = cols < g.world_to_cell(-0.01, 0.0)[1]
    near = nearest_dist(g, 0.0, 0.0) < 0.15 - 1e-9
    assert not g.logodds[left_half & near].any()
    assert (g.logodds[left_half & ~near & (d < 0.3)] < 0).all()
    # disabled (the default): the open half-plane stays unknown
    g0 = grid(no_return_clear=0.0)
    g0.integrate_scan(scan, Pose())
    assert not g0.logodds[back].any()
    # no_return_clear is capped by the LiDAR's range_max
    g3 = grid(no_return_clear=40.0)
    short = Scan(0.0, scan.angles, scan.ranges, scan.quality, 0.15, 1.0)
    g3.integrate_scan(short, Pose())
    assert g3.shape == g.shape and g3.origin == g.origin
    assert (g3.logodds[back & (d < 0.9)] < 0).any()
    assert not g3.logodds[back & (d > 1.0 + g3.resolution)].any()


def test_wall_closer_than_range_min_is_not_cleared():
    # the robot drives up to the wall: at 10 cm it is inside range_min and reads 0
    g = grid()
    for k in range(3):
        g.integrate_scan(cast(WALL, 0.0, 0.0, 0.0, n=N), Pose())
    # the wall cells straight ahead (further out, the beams at 48+ deg that do return
    # cross wall cells before their hit cells, as any grazing return does)
    wall = [g.world_to_cell(1.03, y) for y in (-0.04, 0.0, 0.04)]
    before = g.logodds.copy()
    close = cast(WALL, 0.92, 0.0, 0.0, n=N)
    assert close.ranges.min() == pytest.approx(0.10)
    tooclose = drop(close, close.ranges < close.range_min)
    # +-48 deg of the wall read as no return, a run wide enough to pass for open space
    inside = np.abs(close.angles) < math.radians(48.0)
    assert np.isinf(tooclose.ranges[inside]).all()
    assert open_no_return_beams(tooclose.angles, np.isfinite(tooclose.ranges),
                                math.radians(5.0))[np.abs(close.angles) < 0.7].all()
    g.integrate_scan(tooclose, Pose(0.92, 0.0, 0.0))
    for rc in wall:
        assert g.state()[rc] == OCCUPIED
        assert g.logodds[rc] == pytest.approx(before[rc])
    assert not (g.logodds[:, g.world_to_cell(1.06, 0.0)[1]:] < before[:, g.world_to_cell(
        1.06, 0.0)[1]:]).any()
    # a map that never saw the wall: what the no-return beams add (against the same scan
    # with no_return_clear = 0) lies wholly beyond range_min, so not in the wall's cells
    g2, off = grid(), grid(no_return_clear=0.0)
    g2.integrate_scan(tooclose, Pose(0.92, 0.0, 0.0))
    off.integrate_scan(tooclose, Pose(0.92, 0.0, 0.0))
    for rc in wall:
        assert g2.logodds[rc] == 0.0
    added = g2.logodds != off.logodds
    assert added.sum() > 1000  # the open space behind the robot was cleared
    assert nearest_dist(g2, 0.92, 0.0)[added].min() >= 0.15 - 1e-9
