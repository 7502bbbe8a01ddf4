"""fit_box: a box's centre from LiDAR returns on its visible faces (runtime/perception/footprint.py).

Returns are ray-cast from the camera at the origin against the box's footprint, one beam
per degree (an RPLIDAR A1's spacing), so the faces seen are the ones a scanner would see.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.perception.footprint import fit_box

COUCH = ((1.7, 2.2), (0.9, 0.9))      # object_sizes.SIZES["couch"]: w along, d across


def corners(cx, cy, w, d, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return [(cx + sx * w / 2 * c - sy * d / 2 * s, cy + sx * w / 2 * s + sy * d / 2 * c)
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]


def cast(rects, step_deg=1.0, noise=0.0, seed=0):
    """The nearest hit per beam against closed polygons, as (x, y) points."""
    rng = np.random.default_rng(seed)
    out = []
    for a in np.radians(np.arange(-60.0, 60.0, step_deg)):
        dx, dy = math.cos(a), math.sin(a)
        best = math.inf
        for poly in rects:
            for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1]):
                ex, ey = x1 - x0, y1 - y0
                den = dx * ey - dy * ex
                if abs(den) < 1e-12:
                    continue
                t = (x0 * ey - y0 * ex) / den
                u = (x0 * dy - y0 * dx) / den
                if t > 0 and 0 <= u <= 1:
                    best = min(best, t)
        if math.isfinite(best):
            r = best + (rng.normal(0.0, noise) if noise else 0.0)
            out.append((r * dx, r * dy))
    return np.array(out)


@pytest.mark.parametrize("yaw_deg, faces", [(25.0, 2), (40.0, 2), (60.0, 2), (80.0, 1),
                                            (115.0, 1), (130.0, 2), (150.0, 2)])
def test_a_corner_view_places_the_centre_from_both_faces(yaw_deg, faces):
    """Seen corner-on, the lower-quartile depth plus a mean half depth was 0.4-0.6 m off;
    the two faces' lines fix the footprint (the short side at a grazing angle shows too
    few returns: the long side alone, longer than a short side can be, places it)."""
    box = corners(2.8, 0.1, 1.96, 0.9, math.radians(yaw_deg))
    fit = fit_box(cast([box], noise=0.01), COUCH)
    assert fit is not None and fit.faces == faces
    assert math.hypot(fit.x - 2.8, fit.y - 0.1) < 0.1
    assert fit.sd > 0.02


def test_the_long_side_square_on_is_half_the_short_side_deep():
    box = corners(2.5, 0.0, 2.0, 0.9, math.radians(90.0))   # long side across the ray
    fit = fit_box(cast([box]), COUCH)
    assert fit is not None and fit.faces == 1
    assert fit.x == pytest.approx(2.5, abs=0.03) and fit.y == pytest.approx(0.0, abs=0.05)


@pytest.mark.parametrize("yaw_deg", [0.0, 10.0, 170.0])
def test_a_face_no_longer_than_the_short_side_is_ambiguous(yaw_deg):
    """The couch end-on: its 0.9 m face may be the short side or a cut long one; told
    that the face is whole (both its ends jumps to something farther), the short side."""
    box = corners(3.0, 0.0, 2.0, 0.9, math.radians(yaw_deg))   # long axis along the ray
    pts = cast([box], noise=0.01)
    assert fit_box(pts, COUCH) is None
    fit = fit_box(pts, COUCH, whole=True)
    assert fit is not None and math.hypot(fit.x - 3.0, fit.y) < 0.15


def test_a_long_face_a_little_longer_than_the_short_side_is_the_long_side():
    """Issue 14: a couch's front seen 1.1 m long (the rest hidden) at 1.6 m was taken for
    possibly its 0.9 m side (the margin was 1.15 x 0.9 + 0.1 m) and placed at the box's
    middle; the ends are known to about a beam's spacing, so 1.1 m is the long side."""
    box = corners(2.05, 0.0, 2.0, 0.9, math.radians(90.0))
    pts = cast([box], noise=0.005)
    pts = pts[pts[:, 1] > -0.12]         # the right part hidden: 1.1 m of the face seen
    assert 1.07 < float(np.ptp(pts[:, 1])) < 1.13
    fit = fit_box(pts, COUCH)
    assert fit is not None and fit.faces == 1
    assert fit.x == pytest.approx(2.05, abs=0.05)


def test_a_face_square_on_ends_at_the_box_edges_where_the_lidar_sees_less_of_it():
    """Issue 14: a coffee table before a couch hides the right part of its front from the
    LiDAR; the centre was the middle of the returns, 0.4 m aside. The detection box's own
    edges are the face's ends too."""
    box = corners(2.7, 0.0, 1.96, 0.9, math.radians(90.0))
    pts = cast([box], noise=0.005)
    pts = pts[pts[:, 1] > -0.35]
    near_y = np.array([[2.25, 0.98], [2.25, -0.98]])            # the face's ends
    left, right = (math.atan2(p[1], p[0]) for p in near_y)
    fit = fit_box(pts, COUCH, (right, left))
    assert fit is not None and math.hypot(fit.x - 2.7, fit.y) < 0.06
    blind = fit_box(pts, COUCH)
    assert blind is not None and abs(blind.y) > 0.25


def test_a_thin_thing_in_front_does_not_pull_the_edges():
    box = corners(2.8, 0.0, 1.96, 0.9, math.radians(40.0))
    pts = cast([box], noise=0.005)
    # a table leg 1 m nearer than the faces at one bearing
    leg = pts[len(pts) // 2] * (1.0 - 1.0 / np.hypot(*pts[len(pts) // 2]))
    pts = np.vstack([pts[:len(pts) // 2], leg, pts[len(pts) // 2 + 1:]])
    fit = fit_box(pts, COUCH)
    assert fit is not None and math.hypot(fit.x - 2.8, fit.y) < 0.15


def test_too_few_or_too_close_together_returns_tell_nothing():
    assert fit_box(np.zeros((3, 2)) + [2.0, 0.0], COUCH) is None
    assert fit_box(np.array([[2.0, y] for y in np.linspace(0, 0.1, 8)]), COUCH) is None


BED = ((0.9, 1.8), (2.0, 2.0))        # object_sizes.SIZES["bed"]: w across, d along


@pytest.mark.parametrize("yaw_deg", [30.0, 45.0, 60.0])
def test_a_bed_seen_corner_on_is_centred_between_the_two_readings_of_its_corner(yaw_deg):
    """Issue 14's beds: 0.9-1.8 m wide and 2.0 m long, their two faces at a corner never
    tell which is the side and which the foot, so fit_box gave up and the near face plus
    a mean half depth at the box's bearing was 0.3-0.6 m off. The corner still fixes the
    centre between the two readings, with their spread in the sigma."""
    box = corners(2.9, 0.0, 2.0, 1.4, math.radians(yaw_deg))
    fit = fit_box(cast([box], noise=0.01), BED)
    assert fit is not None and fit.faces == 2
    err = math.hypot(fit.x - 2.9, fit.y)
    assert err < 0.3 and err < 2.0 * fit.sd
