"""Correlative scan matcher: recovers a known offset, falls back to the prior when poor."""
import math

import pytest

from mapping_scenes import box, cast, room_with_furniture
from runtime.config import MappingConfig
from runtime.mapping.grid import SemanticGrid
from runtime.mapping.scan_match import match_scan
from runtime.types import Pose


@pytest.fixture(scope="module")
def mapped_room():
    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0))
    segs = room_with_furniture()
    for k, (x, y, th) in enumerate([(0, 0, 0), (0.4, 0.3, 0.5), (-0.5, 0.2, -1.0),
                                    (0.2, -0.6, 2.0)]):
        g.integrate_scan(cast(segs, x, y, th, stamp=k), Pose(x, y, th))
    return g, segs


@pytest.mark.parametrize("truth,offset", [
    ((0.31, -0.12, 0.4), (0.12, -0.08, math.radians(5))),
    ((-0.83, 0.47, -2.2), (-0.15, 0.10, math.radians(-7))),
    ((1.4, -0.9, 3.0), (0.05, 0.18, math.radians(3))),
])
def test_recovers_a_known_offset(mapped_room, truth, offset):
    g, segs = mapped_room
    scan = cast(segs, *truth, stamp=10.0)
    prior = Pose(truth[0] + offset[0], truth[1] + offset[1], truth[2] + offset[2])
    res = match_scan(g, scan, prior)
    assert res.ok, res.reason
    assert res.score > res.prior_score
    assert math.hypot(res.pose.x - truth[0], res.pose.y - truth[1]) < 0.02
    assert abs(math.remainder(res.pose.theta - truth[2], 2 * math.pi)) < math.radians(0.6)


def test_prior_kept_when_it_is_already_right(mapped_room):
    g, segs = mapped_room
    res = match_scan(g, cast(segs, 0.1, 0.1, 0.2), Pose(0.1, 0.1, 0.2))
    assert res.ok
    assert math.hypot(res.pose.x - 0.1, res.pose.y - 0.1) < 0.015


def test_falls_back_to_the_prior_when_the_scan_does_not_fit(mapped_room):
    g, _ = mapped_room
    other = cast(box(-0.7, -0.4, 0.9, 0.6), 0.0, 0.0, 0.0)  # a closet, not this room
    prior = Pose(0.0, 0.0, 0.0)
    res = match_scan(g, other, prior)
    assert not res.ok and res.pose == prior and "below" in res.reason


def test_falls_back_with_too_few_returns_or_an_empty_map(mapped_room):
    g, segs = mapped_room
    sparse = cast(segs, 0, 0, 0, n=10)
    res = match_scan(g, sparse, Pose(0.0, 0.0, 0.0))
    assert not res.ok and "returns" in res.reason
    empty = SemanticGrid(MappingConfig(size=8.0))
    res = match_scan(empty, cast(segs, 0, 0, 0), Pose(0.2, 0.0, 0.0))
    assert not res.ok and res.pose == Pose(0.2, 0.0, 0.0) and "structure" in res.reason


def test_rejects_bad_arguments(mapped_room):
    g, segs = mapped_room
    with pytest.raises(ValueError, match="prior pose"):
        match_scan(g, cast(segs, 0, 0, 0), Pose(math.nan, 0, 0))
    with pytest.raises(ValueError, match="sigma"):
        match_scan(g, cast(segs, 0, 0, 0), Pose(0, 0, 0), sigma=0.0)


def test_a_featureless_corridor_is_reported_ambiguous():
    walls = [((-30.0, -0.42), (30.0, -0.42)), ((-30.0, 0.43), (30.0, 0.43))]
    g = SemanticGrid(MappingConfig(size=30.0, decay_half_life_s=0.0))
    for k in range(3):
        g.integrate_scan(cast(walls, 0.0, 0.0, 0.0, stamp=k), Pose(0.0, 0.0, 0.0))
    prior = Pose(0.4, 0.05, 0.03)
    res = match_scan(g, cast(walls, 0.3, 0.0, 0.0), prior)
    assert not res.ok and res.pose == prior and "ambiguous" in res.reason


@pytest.mark.parametrize("window", [math.inf, math.nan, 1e4, -0.1])
def test_window_xy_must_be_finite_and_bounded(mapped_room, window):
    g, segs = mapped_room
    with pytest.raises(ValueError, match="window_xy"):
        match_scan(g, cast(segs, 0, 0, 0), Pose(0, 0, 0), window_xy=window)


@pytest.mark.parametrize("window", [math.inf, 4.0])
def test_window_theta_must_be_finite_and_bounded(mapped_room, window):
    g, segs = mapped_room
    with pytest.raises(ValueError, match="window_theta"):
        match_scan(g, cast(segs, 0, 0, 0), Pose(0, 0, 0), window_theta=window)


def _round_room(radius=1.6, sides=180):
    a = [2 * math.pi * k / sides for k in range(sides + 1)]
    return [((radius * math.cos(a[k]), radius * math.sin(a[k])),
             (radius * math.cos(a[k + 1]), radius * math.sin(a[k + 1]))) for k in range(sides)]


@pytest.mark.parametrize("incremental", [True, False])
def test_a_round_room_does_not_pin_the_heading(incremental):
    """Every heading fits a round room equally: the match must say it is ambiguous, and
    never answer a heading outside the window it searched."""
    walls = _round_room()
    g = SemanticGrid(MappingConfig(size=6.0, decay_half_life_s=0.0), incremental=incremental)
    for k in range(3):
        g.integrate_scan(cast(walls, 0.0, 0.0, 0.0, stamp=k), Pose(0.0, 0.0, 0.0))
    window = math.radians(4.0)
    prior = Pose(0.0, 0.0, 0.3)
    res = match_scan(g, cast(walls, 0.0, 0.0, 0.3), prior, window_theta=window)
    assert abs(res.pose.theta - prior.theta) <= window + 1e-9
    assert not res.ok and "heading" in res.reason


@pytest.mark.parametrize("incremental", [True, False])
def test_the_fine_pass_stays_inside_the_heading_window(mapped_room, incremental):
    """Asked not to turn at all (window_theta 0), the matcher keeps the prior's heading
    even though the true one is 0.8 deg away."""
    _, segs = mapped_room
    g = SemanticGrid(MappingConfig(size=8.0, decay_half_life_s=0.0), incremental=incremental)
    for k in range(3):
        g.integrate_scan(cast(segs, 0.0, 0.0, 0.0, stamp=k), Pose(0.0, 0.0, 0.0))
    prior = Pose(0.0, 0.0, math.radians(0.8))
    res = match_scan(g, cast(segs, 0.0, 0.0, 0.0), prior, window_theta=0.0)
    assert res.pose.theta == pytest.approx(prior.theta, abs=1e-12)
