"""leg_points / fit_legs: a legged object's centre from the posts the LiDAR hits
(runtime/perception/legs.py). Returns are ray-cast from the camera at the origin, one
beam per degree, against round legs (5 cm, the simulator's chairs) and a wall behind."""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.perception.legs import fit_legs, leg_fits, leg_points

CHAIR = ((0.45, 0.70), (0.45, 0.70))   # object_sizes.SIZES["chair"]: w and d ranges
STEP = math.radians(1.0)


def legs_of(cx, cy, side, yaw, inset=0.0375):
    c, s = math.cos(yaw), math.sin(yaw)
    h = 0.5 * side - inset
    return [(cx + c * sx * h - s * sy * h, cy + s * sx * h + c * sy * h)
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]


def cast(posts, radius=0.025, wall=4.5, half_deg=30.0):
    """(bearing, range) of the nearest hit per beam: round posts, then a wall at x=wall."""
    rel, dist = [], []
    for a in np.radians(np.arange(-half_deg, half_deg, 1.0)):
        dx, dy = math.cos(a), math.sin(a)
        best = wall / dx
        for (px, py) in posts:
            t = px * dx + py * dy
            miss = (px - t * dx) ** 2 + (py - t * dy) ** 2
            if t > 0 and miss <= radius * radius:
                best = min(best, t - math.sqrt(radius * radius - miss))
        rel.append(a)
        dist.append(best)
    return np.array(rel), np.array(dist)


def box_edges(posts):
    b = [math.atan2(y, x) for x, y in posts]
    return min(b) - 0.5 * STEP, max(b) + 0.5 * STEP


def test_posts_are_the_thin_returns_nearer_than_both_neighbours():
    legs = legs_of(2.0, 0.0, 0.6, math.radians(25.0))
    rel, dist = cast(legs, radius=0.04)
    posts = leg_points(rel, dist, STEP)
    assert 3 <= len(posts) <= 4
    for p in posts:   # each found post is one of the legs, at its axis
        assert min(math.hypot(p[0] - x, p[1] - y) for x, y in legs) < 0.06
    # a flat face is no post
    rel, dist = cast([], wall=2.0)
    assert leg_points(rel, dist, STEP) == []


@pytest.mark.parametrize("yaw_deg", [20.0, 35.0, 60.0])
def test_a_chair_seen_corner_on_is_its_posts_diagonal_middle(yaw_deg):
    legs = legs_of(2.5, 0.1, 0.5, math.radians(yaw_deg))
    rel, dist = cast(legs, radius=0.04)
    posts = leg_points(rel, dist, STEP)
    right, left = box_edges(legs)
    fit = fit_legs(posts, CHAIR, right, left, STEP)
    assert fit is not None and fit.legs >= 3
    assert math.hypot(fit.x - 2.5, fit.y - 0.1) < 0.06


def test_other_things_legs_in_the_box_are_not_taken_for_the_chairs():
    """Issue 14's dining chairs: the table's and another chair's legs stand in front at
    their own depths; the depth groups took the nearest. Only the chair's own posts make
    a rectangle of a chair's size whose corners span the box."""
    legs = legs_of(2.6, 0.0, 0.5, math.radians(30.0))
    others = [(1.6, 0.12), (1.7, -0.12)]   # between the chair's legs' bearings
    rel, dist = cast(legs + others)
    posts = leg_points(rel, dist, STEP)
    right, left = box_edges(legs)
    fit = fit_legs(posts, CHAIR, right, left, STEP)
    assert fit is not None and math.hypot(fit.x - 2.6, fit.y) < 0.08


def test_two_posts_are_a_side_only_when_the_footprint_fills_the_box():
    """Two posts 0.5 m apart across the ray: a side of a chair whose other side lies
    behind, if the square they imply spans the box as the chair's silhouette does."""
    posts = [(2.0, -0.25), (2.0, 0.25)]
    half_box = math.atan2(0.25 + 0.0375, 2.0 - 0.0375)
    fit = fit_legs(posts, CHAIR, -half_box, half_box, STEP)
    assert fit is not None and fit.legs == 2
    assert fit.x == pytest.approx(2.25, abs=0.01) and fit.y == pytest.approx(0.0, abs=1e-9)
    # the same posts in a box twice as wide are not that chair's corners
    assert fit_legs(posts, CHAIR, -2 * half_box, 2 * half_box, STEP) is None


def test_posts_that_are_no_footprint_give_nothing():
    right, left = -0.2, 0.2
    assert fit_legs([(2.0, 0.0), (2.4, 0.1)], CHAIR, right, left, STEP) is None
    # three posts in a line are no three corners of one chair
    line = [(2.0, -0.3), (2.0, 0.0), (2.0, 0.3)]
    fit = fit_legs(line, CHAIR, right, left, STEP)
    assert fit is None or fit.legs < 3
    assert fit_legs([], CHAIR, right, left, STEP) is None


def test_a_receding_pair_of_posts_is_a_side_with_the_chair_beside_it():
    """Two posts one behind the other (a chair's side seen along it): the other side is
    beside the pair, not behind it; of the two footprints, the one the box holds."""
    legs = legs_of(2.5, 0.0, 0.5, math.radians(80.0))
    near_pair = sorted(legs, key=lambda q: q[1])[:2]      # the right-hand side's posts
    right, left = box_edges(legs)
    fit = fit_legs(near_pair, CHAIR, right - 0.5 * STEP, left + 0.5 * STEP, STEP)
    assert fit is not None and fit.legs == 2
    assert math.hypot(fit.x - 2.5, fit.y) < 0.08


def test_a_post_seen_past_a_nearer_leg_is_a_post():
    """Issue 14: a chair behind another chair shows a leg right beside the nearer chair's
    leg; with one neighbour nearer it was no post, so the chair behind was ranged from
    whatever else its box held. With the other side clearly background it is one; a
    surface's end seen past the leg (its next return only a little farther) is not."""
    near_leg = [(1.0, -0.02)]
    far_leg = [(2.0, 0.02)]          # bearing next to the near leg's, seen past it
    rel, dist = cast(near_leg + far_leg, radius=0.02, wall=4.0)
    posts = leg_points(rel, dist, STEP)
    assert any(abs(math.hypot(*p) - 2.0) < 0.05 for p in posts)
    # a wall's end at 2 m seen past the leg, with something just behind it: no post
    rel, dist = cast(near_leg, radius=0.02, wall=4.0)
    end = (rel > math.atan2(0.0, 1.0)) & (rel < math.radians(8.0))
    dist = np.where(end, np.where(rel < math.radians(3.5), 2.0, 2.15), dist)
    posts = leg_points(rel, dist, STEP)
    assert not any(abs(math.hypot(*p) - 2.0) < 0.05 for p in posts)


def test_three_posts_whose_fourth_corner_the_beams_see_through_are_not_a_chair():
    """Issue 14's dining chairs (val seed 1002): a table leg in front and two posts of
    the chair behind make a right-angled corner of a chair's size, nearer than the
    chair's own three posts, so it ranked first; the beams at its fourth corner go on
    to the wall, so it is nobody's."""
    def at(r, deg):
        return (r * math.cos(math.radians(deg)), r * math.sin(math.radians(deg)))
    own = [at(2.67, -4.2), at(2.71, 3.9), at(3.11, 3.0)]
    table_leg = at(2.23, -3.2)
    rel, dist = cast(own + [table_leg], wall=4.5)
    posts = leg_points(rel, dist, STEP)
    assert len(posts) == 4
    right, left = math.radians(-4.5), math.radians(4.5)
    centre = 0.5 * (np.array(own[0]) + np.array(own[2]))
    fits = list(leg_fits(posts, CHAIR, right, left, STEP, (rel, dist)))
    assert fits and fits[0].legs == 3
    assert math.hypot(fits[0].x - centre[0], fits[0].y - centre[1]) < 0.05
    # without the scan to look through, the nearer false corner ranks first
    blind = next(leg_fits(posts, CHAIR, right, left, STEP))
    assert math.hypot(blind.x - centre[0], blind.y - centre[1]) > 0.15


def test_a_pair_s_footprint_may_go_on_past_a_box_edge_something_nearer_hides():
    """Issue 14: a chair behind another one is boxed only where it shows, so the box
    stops short of its silhouette where the nearer chair hides it, and the footprint its
    two visible posts imply did not fill the box. Past an edge with a return well in
    front of the footprint just beyond it, the footprint may go on (and must reach it)."""
    posts = [(2.0, -0.25), (2.0, 0.25)]
    half_box = math.atan2(0.25 + 0.0375, 2.0 - 0.0375)
    right, left = -half_box, 0.4 * half_box            # the left part hidden
    assert fit_legs(posts, CHAIR, right, left, STEP) is None
    rel = np.array([left + 0.5 * STEP, left + 1.5 * STEP, -half_box, half_box])
    dist = np.array([1.2, 1.2, 2.0, 2.0])               # a nearer chair's leg past the edge
    fit = next(leg_fits(posts, CHAIR, right, left, STEP, (rel, dist)), None)
    assert fit is not None and fit.x == pytest.approx(2.25, abs=0.01)
    # a return past it no nearer than the footprint does not open the edge
    far = np.array([2.1, 2.1, 2.0, 2.0])
    assert next(leg_fits(posts, CHAIR, right, left, STEP, (rel, far)), None) is None
