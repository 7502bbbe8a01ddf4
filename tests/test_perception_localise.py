"""RGB-LiDAR target localisation against hand-computed geometry.

The scene is built in the robot frame: objects are vertical rectangles facing the camera;
the LiDAR scan is ray-cast against their footprints (and a wall behind), the detection box
is the projection of the rectangle through an independent pinhole model below.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings as hyp_settings, strategies as st

from runtime.config import Settings
from runtime.perception.localise import Localiser, localise
from runtime.perception.object_sizes import prior
from runtime.types import Detection, Pose, Scan


def settings(**cam):
    s = Settings()
    for k, v in cam.items():
        setattr(s.robot.camera, k, v)
    return s


def project(s, p):
    """Pixel (u, v) of robot-frame point p, computed from the camera config directly."""
    c = s.robot.camera
    d = np.array(p, float) - np.array([c.x, c.y, c.z])
    yaw, pitch = math.radians(c.yaw_deg), math.radians(c.pitch_deg)
    # undo yaw
    dx = math.cos(yaw) * d[0] + math.sin(yaw) * d[1]
    dy = -math.sin(yaw) * d[0] + math.cos(yaw) * d[1]
    fwd = dx * math.cos(pitch) - d[2] * math.sin(pitch)
    up = dx * math.sin(pitch) + d[2] * math.cos(pitch)
    return c.cx - c.fx * dy / fwd, c.cy - c.fy * up / fwd


def face(centre_xy, width, z0, z1, facing):
    """A vertical rectangle centred at centre_xy, normal pointing at angle `facing`."""
    tx, ty = -math.sin(facing), math.cos(facing)
    cx, cy = centre_xy
    a = (cx - tx * width / 2, cy - ty * width / 2)
    b = (cx + tx * width / 2, cy + ty * width / 2)
    return a, b, z0, z1


def box_of(s, rect, pad=0.0):
    a, b, z0, z1 = rect
    pts = [project(s, (p[0], p[1], z)) for p in (a, b) for z in (z0, z1)]
    us, vs = [q[0] for q in pts], [q[1] for q in pts]
    w = max(us) - min(us)
    return (min(us) - pad * w, min(vs), max(us) + pad * w, max(vs))


def scan_of(s, segments, n=720, stamp=1.0):
    """Ray-cast an RPLIDAR-like scan (LiDAR frame, CCW) against robot-frame segments."""
    lid = s.hardware.lidar
    ox, oy, yaw = lid.mount_x, lid.mount_y, math.radians(lid.mount_yaw_deg)
    angles = np.arange(n) * (2 * math.pi / n)
    ranges = np.full(n, np.inf)
    for i, a in enumerate(angles):
        dx, dy = math.cos(a + yaw), math.sin(a + yaw)
        for (p0, p1) in segments:
            ex, ey = p1[0] - p0[0], p1[1] - p0[1]
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            t = ((p0[0] - ox) * ey - (p0[1] - oy) * ex) / den
            u = ((p0[0] - ox) * dy - (p0[1] - oy) * dx) / den
            if t > 0 and 0 <= u <= 1 and t < ranges[i]:
                ranges[i] = t
    ranges[ranges > lid.range_max] = np.inf
    quality = np.where(np.isfinite(ranges), 47, 0)
    return Scan(stamp, angles, ranges, quality, lid.range_min, lid.range_max)


WALL = ((4.0, -3.0), (4.0, 3.0))


def half(label):
    """The object's centre lies this far behind the near face the LiDAR hits."""
    return prior(label).half_depth


def on_axis_object(s, dist, width=0.4, z1=0.45):
    c = s.robot.camera
    return face((c.x + dist, c.y), width, 0.0, z1, math.pi)


def test_on_axis_with_lidar_return():
    s = settings()
    rect = on_axis_object(s, 2.0)
    det = Detection("backpack", 0.9, box_of(s, rect), 24)
    scan = scan_of(s, [rect[:2], WALL])
    obs = localise(det, scan, Pose(), s)
    assert obs is not None and obs.range_source == "lidar"
    # hand computed: the face is 2.0 m ahead of the camera, which is 0.05 m ahead of centre,
    # and the centre half the backpack's depth behind the face
    assert obs.position[0] == pytest.approx(2.05 + half("backpack"), abs=1e-6)
    assert obs.position[1] == pytest.approx(0.0, abs=1e-6)
    # height of the box centre's ray at 2 m: z = 0.12 + 2 * (cy - vc) / fy
    vc = 0.5 * (det.box[1] + det.box[3])
    r = 2.0 + half("backpack")
    assert obs.position[2] == pytest.approx(0.12 + r * (240 - vc) / 530.0, abs=1e-6)
    assert obs.stamp == 1.0 and obs.label == "backpack" and obs.score == pytest.approx(0.9)
    # on axis: the range terms (LiDAR, half depth) and the bearing's lateral error
    hd = prior("backpack").half_depth_sd
    assert obs.sigma == pytest.approx(math.hypot(0.03 * r + hd, r * math.radians(1.5)),
                                      rel=1e-6)


def test_world_frame_follows_the_robot_pose():
    s = settings()
    rect = on_axis_object(s, 1.5)
    det = Detection("backpack", 0.9, box_of(s, rect), 24)
    obs = localise(det, scan_of(s, [rect[:2], WALL]), Pose(1.0, 2.0, math.pi / 2), s)
    # 1.55 m ahead of a robot at (1, 2) facing +y
    assert obs.position[0] == pytest.approx(1.0, abs=1e-6)
    assert obs.position[1] == pytest.approx(3.55 + half("backpack"), abs=1e-6)


def test_loose_box_background_beams_are_rejected():
    """A box twice as wide as the object lets wall beams into the window."""
    s = settings()
    rect = on_axis_object(s, 1.2, width=0.3)
    det = Detection("backpack", 0.8, box_of(s, rect, pad=0.5), 24)
    scan = scan_of(s, [rect[:2], WALL])
    obs = localise(det, scan, Pose(), s)
    assert obs.range_source == "lidar"
    assert obs.position[0] == pytest.approx(1.25 + half("backpack"), abs=1e-6)


def test_see_through_object_uses_nearest_cluster():
    """A chair: the scan plane cuts two legs, the wall shows between them."""
    s = settings()
    c = s.robot.camera
    d = 1.6
    legs = [((c.x + d, y - 0.02), (c.x + d, y + 0.02)) for y in (-0.2, 0.2)]
    rect = face((c.x + d, 0.0), 0.45, 0.0, 0.9, math.pi)
    det = Detection("chair", 0.7, box_of(s, rect), 56)
    scan = scan_of(s, legs + [WALL], n=2000)
    obs = localise(det, scan, Pose(), s)
    assert obs.range_source == "lidar"
    # two posts 0.4 m apart, filling the box, read as a side of the (square) chair: its
    # centre is half that spacing behind the legs' axes (0.02 m behind the faces hit)
    assert obs.position[0] == pytest.approx(c.x + d + 0.02 + 0.2, abs=0.01)


def test_off_axis_with_lidar_return_and_offset_lidar():
    s = settings()
    s.hardware.lidar.mount_x = -0.03
    s.hardware.lidar.mount_y = 0.02
    c = s.robot.camera
    bearing, dist = math.radians(20.0), 1.5
    centre = (c.x + dist * math.cos(bearing), c.y + dist * math.sin(bearing))
    rect = face(centre, 0.4, 0.0, 0.5, bearing + math.pi)
    det = Detection("suitcase", 0.9, box_of(s, rect), 28)
    obs = localise(det, scan_of(s, [rect[:2], WALL], n=1440), Pose(), s)
    assert obs.range_source == "lidar"
    behind = (centre[0] + half("suitcase") * math.cos(bearing),
              centre[1] + half("suitcase") * math.sin(bearing))
    assert obs.position[0] == pytest.approx(behind[0], abs=2e-3)
    assert obs.position[1] == pytest.approx(behind[1], abs=2e-3)
    # the same object straight ahead is placed with a smaller sigma
    rect0 = on_axis_object(s, dist, width=0.4, z1=0.5)
    det0 = Detection("suitcase", 0.9, box_of(s, rect0), 28)
    obs0 = localise(det0, scan_of(s, [rect0[:2], WALL], n=1440), Pose(), s)
    assert obs.sigma > obs0.sigma


def test_sigma_grows_with_range():
    s = settings()
    sig = []
    for d in (0.8, 1.6, 3.2):
        rect = on_axis_object(s, d)
        det = Detection("backpack", 0.9, box_of(s, rect), 24)
        sig.append(localise(det, scan_of(s, [rect[:2], WALL]), Pose(), s).sigma)
    assert sig[0] < sig[1] < sig[2]


def test_object_above_the_scan_plane_falls_back_to_box_height():
    """A tv (0.5 m tall, the table's typical height) standing on a table at 2.5 m."""
    s = settings()
    s.perception.max_sigma = 10.0   # this test reads the fallback itself
    c = s.robot.camera
    rect = face((c.x + 2.5, 0.0), 0.8, 0.6, 1.1, math.pi)
    det = Detection("tv", 0.9, box_of(s, rect), 62)
    # the LiDAR sees only the wall behind, whose range the box's height rules out
    obs = localise(det, scan_of(s, [WALL]), Pose(), s)
    assert obs.range_source == "box"
    # hand computed: near face = H / (slope_top - slope_bottom) = 0.5 / ((0.98 - 0.48) / 2.5),
    # the centre half the tv's depth behind it
    r = 2.5 + half("tv")
    assert obs.position[0] == pytest.approx(c.x + r, abs=1e-6)
    assert obs.position[1] == pytest.approx(0.0, abs=1e-6)
    assert obs.position[2] == pytest.approx(0.12 + r * 0.73 / 2.5, abs=1e-6)
    # the fallback is much less certain than a LiDAR range, and honest about it
    assert obs.sigma > 0.3
    # less sure than perception.max_sigma, it is not reported at all
    s.perception.max_sigma = 0.9 * obs.sigma
    assert localise(det, scan_of(s, [WALL]), Pose(), s) is None


def test_table_top_hiding_the_lower_part_does_not_range_too_far():
    """Issue 14: a laptop on a coffee table (top 0.42 m) seen from the 12 cm camera: the
    table's near edge hides its lower part, so the box is short and the height fallback
    read 0.55-0.78 m too far."""
    s = settings()
    c = s.robot.camera
    face_d, edge_d, top = 3.0, 2.7, 0.42      # the laptop's face, the table's near edge
    centre = c.x + face_d + 0.125              # laptop 0.25 m deep
    u1, v_top = project(s, (c.x + face_d, 0.17, top + 0.22))
    u2, _ = project(s, (c.x + face_d, -0.17, top + 0.22))
    _, v_bot = project(s, (c.x + edge_d, 0.0, top))   # the visible part ends at the edge
    det = Detection("laptop", 0.8, (u1, v_top, u2, v_bot), 63)
    # before: H / span with the hidden part counted as missing height
    old = 0.22 / ((v_bot - v_top) / 530.0)
    assert old - (face_d + 0.125) > 0.4
    # with the LiDAR on the table's leg under it: the support's edge height sets the top
    leg = ((c.x + edge_d + 0.02, -0.04), (c.x + edge_d + 0.02, 0.0))
    obs = localise(det, scan_of(s, [leg, WALL], n=1440), Pose(), s)
    assert obs.range_source == "support"
    assert abs(obs.position[0] - centre) < 0.1 and abs(obs.position[0] - centre) < obs.sigma
    # without a usable return: the width bounds the height's upper-bound range
    obs = localise(det, scan_of(s, [WALL]), Pose(), s)
    assert obs.range_source == "box"
    assert abs(obs.position[0] - centre) < 0.25 and abs(obs.position[0] - centre) < 2 * obs.sigma


def test_tall_object_through_a_doorway_is_not_ranged_on_the_jambs():
    """Issue 14: a refrigerator behind a 0.3 m gap between door jambs 2 m away was placed
    1.4-2.4 m off: the jambs' beams on both sides of the box centre formed one cluster."""
    s = settings()
    c = s.robot.camera
    rect = face((c.x + 3.5, 0.0), 0.7, 0.0, 1.8, math.pi)
    det = Detection("refrigerator", 0.9, box_of(s, rect), 72)
    jambs = [((c.x + 2.0, 0.15), (c.x + 2.0, 1.5)), ((c.x + 2.0, -1.5), (c.x + 2.0, -0.15))]
    obs = localise(det, scan_of(s, [rect[:2]] + jambs + [WALL], n=2880), Pose(), s)
    centre = c.x + 3.5 + 0.35
    assert obs.range_source == "lidar"
    assert obs.position[0] == pytest.approx(centre, abs=0.05)


def test_off_axis_without_lidar_uses_box_and_bearing():
    s = settings()
    c = s.robot.camera
    bearing, dist = math.radians(-15.0), 2.0
    centre = (c.x + dist * math.cos(bearing), c.y + dist * math.sin(bearing))
    rect = face(centre, 0.32, 0.0, 0.45, bearing + math.pi)  # a backpack on the floor
    det = Detection("backpack", 0.6, box_of(s, rect), 24)
    obs = localise(det, None, Pose(), s, stamp=7.5)
    assert obs.range_source in ("floor", "box") and obs.stamp == 7.5
    assert math.atan2(obs.position[1] - c.y, obs.position[0] - c.x) == \
        pytest.approx(bearing, abs=1e-3)
    rng = math.hypot(obs.position[0] - c.x, obs.position[1] - c.y)
    assert rng == pytest.approx(dist + half("backpack"), abs=0.06)
    assert obs.sigma > 0.05


def test_pitched_and_yawed_camera():
    s = settings(pitch_deg=12.0, yaw_deg=10.0, z=0.3)
    c = s.robot.camera
    bearing, dist = math.radians(10.0), 1.8
    centre = (c.x + dist * math.cos(bearing), c.y + dist * math.sin(bearing))
    rect = face(centre, 0.5, 0.0, 0.6, bearing + math.pi)
    det = Detection("suitcase", 0.9, box_of(s, rect), 28)
    obs = localise(det, scan_of(s, [rect[:2], WALL], n=1440), Pose(), s)
    assert obs.range_source == "lidar"
    behind = (centre[0] + half("suitcase") * math.cos(bearing),
              centre[1] + half("suitcase") * math.sin(bearing))
    assert obs.position[0] == pytest.approx(behind[0], abs=3e-3)
    assert obs.position[1] == pytest.approx(behind[1], abs=3e-3)


def test_no_return_no_fallback_and_max_range():
    s = settings()
    s.perception.box_fallback = False
    rect = face((s.robot.camera.x + 2.5, 0.0), 0.8, 0.6, 1.1, math.pi)
    det = Detection("tv", 0.9, box_of(s, rect), 62)
    assert localise(det, scan_of(s, [WALL]), Pose(), s) is None
    s2 = settings()
    far = on_axis_object(s2, 5.0)
    det = Detection("backpack", 0.9, box_of(s2, far), 24)
    assert localise(det, scan_of(s2, [far[:2]]), Pose(), s2) is None  # beyond max_range 4 m


def test_image_size_scales_intrinsics():
    s = settings()
    rect = on_axis_object(s, 2.0)
    x1, y1, x2, y2 = box_of(s, rect)
    det = Detection("backpack", 0.9, (x1 / 2, y1 / 2, x2 / 2, y2 / 2), 24)
    scan = scan_of(s, [rect[:2], WALL])
    obs = Localiser(s, image_size=(320, 240)).localise(det, scan, Pose())
    assert obs.position[0] == pytest.approx(2.05 + half("backpack"), abs=1e-6)


@pytest.mark.parametrize("box", [(10, 10, 5, 20), (0, 0, 0, 0), (1, 2, float("nan"), 4),
                                 ("a", 1, 2, 3)])
def test_malformed_box_is_a_clear_error(box):
    s = settings()
    with pytest.raises(ValueError, match="box"):
        localise(Detection("cup", 0.5, box), None, Pose(), s)


def test_occluder_at_the_box_edge_is_not_the_object():
    """A nearer pole overlapping only the box's left edge does not set the range."""
    s = settings()
    c = s.robot.camera
    rect = on_axis_object(s, 2.0, width=0.5)
    det = Detection("backpack", 0.9, box_of(s, rect), 24)
    # a pole 1 m ahead, at the bearing of the box's left quarter
    left_bearing = math.atan2(0.21, 2.0)
    py = c.y + 1.0 * math.tan(left_bearing)
    pole = ((c.x + 1.0, py - 0.01), (c.x + 1.0, py + 0.01))
    scan = scan_of(s, [rect[:2], pole, WALL], n=2880)
    obs = localise(det, scan, Pose(), s)
    assert obs.range_source == "lidar"
    assert obs.position[0] == pytest.approx(c.x + 2.0 + half("backpack"), abs=1e-6)


@hyp_settings(max_examples=50, deadline=None)
@given(x=st.floats(-20, 20), y=st.floats(-20, 20), th=st.floats(-math.pi, math.pi),
       bearing_deg=st.floats(-25, 25), dist=st.floats(0.5, 3.5))
def test_world_position_is_the_robot_frame_position_moved_by_the_pose(x, y, th,
                                                                     bearing_deg, dist):
    s = settings()
    c = s.robot.camera
    b = math.radians(bearing_deg)
    centre = (c.x + dist * math.cos(b), c.y + dist * math.sin(b))
    rect = face(centre, 0.4, 0.0, 0.5, b + math.pi)
    det = Detection("suitcase", 0.9, box_of(s, rect), 28)
    scan = scan_of(s, [rect[:2]], n=1440)
    here = localise(det, scan, Pose(), s)
    there = localise(det, scan, Pose(x, y, th), s)
    assert here is not None and there is not None
    wx, wy = Pose(x, y, th).transform_point(here.position[0], here.position[1])
    assert there.position[0] == pytest.approx(wx, abs=1e-9)
    assert there.position[1] == pytest.approx(wy, abs=1e-9)
    assert there.sigma == here.sigma and there.position[2] == here.position[2]
    # and the robot-frame position is the centre behind the face the LiDAR hit
    behind = (centre[0] + half("suitcase") * math.cos(b), centre[1] + half("suitcase") * math.sin(b))
    assert math.hypot(here.position[0] - behind[0], here.position[1] - behind[1]) < 5e-3


def test_a_surface_seen_between_chair_legs_is_not_the_chair():
    """A chair whose thin legs the beams miss, a cabinet face just behind it: the LiDAR
    shows one wide run of adjacent returns, which no leg makes. Before, the chair was
    ranged on the cabinet (0.4 m too far); now on its box (floor line and height)."""
    s = settings()
    c = s.robot.camera
    d = 2.0
    rect = face((c.x + d, 0.0), 0.45, 0.0, 0.88, math.pi)
    det = Detection("chair", 0.8, box_of(s, rect), 56)
    cabinet = ((c.x + 2.2, -0.6), (c.x + 2.2, 0.6))
    obs = localise(det, scan_of(s, [cabinet, WALL], n=1440), Pose(), s)
    assert obs.range_source in ("floor", "box")
    assert obs.position[0] == pytest.approx(c.x + d + half("chair"), abs=0.1)


def test_a_single_leg_off_the_box_middle_is_another_things():
    """A chair 2.5 m away whose own legs the beams miss; a table leg 1.5 m away under
    the box's left quarter. A legged object's legs stand at its corners (a pair spanning
    the box, or one leg at its middle seen corner-on): the lone leg is not the chair's."""
    s = settings()
    c = s.robot.camera
    d = 2.5
    rect = face((c.x + d, 0.0), 0.5, 0.0, 0.9, math.pi)
    det = Detection("chair", 0.8, box_of(s, rect), 56)
    y = 1.5 * math.tan(math.atan2(0.15, d))
    leg = ((c.x + 1.5, y - 0.02), (c.x + 1.5, y + 0.02))
    obs = localise(det, scan_of(s, [leg, WALL], n=1440), Pose(), s)
    assert obs.range_source in ("floor", "box")
    assert obs.position[0] == pytest.approx(c.x + d + half("chair"), abs=0.15)
    # the same leg at the box's middle may be the chair's nearest corner: it ranges it
    leg_mid = ((c.x + 2.3, -0.02), (c.x + 2.3, 0.02))
    obs = localise(det, scan_of(s, [leg_mid, WALL], n=1440), Pose(), s)
    assert obs.range_source == "lidar"


def test_camera_ranges_that_agree_are_fused_and_that_disagree_take_the_surer():
    from runtime.perception.localise import _Estimate, _fuse_camera
    floor, box = _Estimate(2.0, 0.4, "floor"), _Estimate(2.2, 0.2, "box")
    f = _fuse_camera([floor, box])
    # inverse-variance weights 1/0.16 and 1/0.04: (12.5 + 55) / 31.25
    assert f.rng == pytest.approx(2.16, abs=1e-9)
    assert f.sd == pytest.approx(math.sqrt(1.0 / 31.25), abs=1e-9)
    assert f.sd < box.sd and f.source == "box"   # the better of the two names it
    # far apart, the surer holds, and its sd carries the disagreement
    far = _Estimate(3.5, 0.2, "box")
    f = _fuse_camera([floor, far])
    assert f.rng == 3.5 and f.source == "box"
    assert f.sd == pytest.approx(math.hypot(0.2, 0.75), abs=1e-9)
    assert _fuse_camera([far]) is far


def test_object_on_a_support_with_its_top_above_the_image_is_placed_on_the_support():
    """A tv on a stand close up: its top leaves the image, so neither the height prior
    nor the support's top-edge range applies, and it got no estimate at all (65 of the
    bench's 105 confirmed detections without one). The stand's front edge and the tallest
    plausible tv above the image's top ray bound where it stands."""
    s = settings()
    c = s.robot.camera
    edge, tv_face, stand_top, tv_h = 1.6, 1.85, 0.45, 0.55
    centre = c.x + tv_face + 0.04                       # the tv is 0.08 m deep
    u1, _ = project(s, (c.x + tv_face, 0.45, stand_top + tv_h))
    u2, _ = project(s, (c.x + tv_face, -0.45, stand_top + tv_h))
    _, v_bot = project(s, (c.x + edge, 0.0, stand_top))  # the stand's edge hides the rest
    det = Detection("tv", 0.9, (u1, 0.0, u2, v_bot), 62)
    stand = ((c.x + edge, -0.5), (c.x + edge, 0.5))
    obs = localise(det, scan_of(s, [stand, WALL], n=1440), Pose(), s)
    assert obs is not None and obs.range_source == "support"
    assert c.x + edge < obs.position[0] < c.x + edge + 1.0
    assert abs(obs.position[0] - centre) < 2.0 * obs.sigma
    assert abs(obs.position[0] - centre) < 0.3


def test_a_close_tv_with_its_top_above_the_image_stands_no_deeper_than_furniture():
    """Issue 14's close-up tvs: 1.2 m from a stand's edge, the tv 0.2 m behind it, its top
    above the image. The tallest plausible tv meets the image's top ray 1.2 m behind the
    edge, and the middle of the two put it 0.4 m too far; what it stands on is no deeper
    than a furniture top (0.8 m), which bounds it first."""
    s = settings()
    c = s.robot.camera
    edge, tv_face, stand_top, tv_h = 1.2, 1.4, 0.5, 0.6
    centre = c.x + tv_face + 0.04
    u1, _ = project(s, (c.x + tv_face, 0.45, stand_top + tv_h))
    u2, _ = project(s, (c.x + tv_face, -0.45, stand_top + tv_h))
    _, v_bot = project(s, (c.x + edge, 0.0, stand_top))
    det = Detection("tv", 0.9, (u1, 0.0, u2, v_bot), 62)
    stand = ((c.x + edge, -0.7), (c.x + edge, 0.7))
    obs = localise(det, scan_of(s, [stand, WALL], n=1440), Pose(), s)
    assert obs is not None and obs.range_source == "support"
    assert abs(obs.position[0] - centre) < 0.25
    assert abs(obs.position[0] - centre) < 2.0 * obs.sigma


def tv_on_stand(s, edge, tv_face, stand_top=0.5, tv_h=0.6, tv_w=0.9, tv_d=0.08):
    """The box of a tv (width tv_w, facing the camera) whose face is tv_face ahead on a
    stand whose front edge, edge ahead, hides its lower part, the scan of the stand's
    front, and the tv's centre (robot x)."""
    c = s.robot.camera
    u1, v_top = project(s, (c.x + tv_face, 0.5 * tv_w, stand_top + tv_h))
    u2, _ = project(s, (c.x + tv_face, -0.5 * tv_w, stand_top + tv_h))
    _, v_bot = project(s, (c.x + edge, 0.0, stand_top))
    det = Detection("tv", 0.9, (u1, v_top, u2, v_bot), 62)
    stand = ((c.x + edge, -0.7), (c.x + edge, 0.7))
    return det, scan_of(s, [stand, WALL], n=1440), c.x + tv_face + 0.5 * tv_d


def test_a_tall_tv_whose_height_range_falls_short_of_its_stand_is_placed_on_it():
    """Issue 14's tvs without an estimate (12 of 13 in the bench): a 0.6 m tv 3 m away on
    its stand, the typical one 0.5 m. Its height range fell 0.3 m short of the stand's
    edge, the stand was taken for something else, and the box alone was less sure than
    max_sigma. What an object stands on is in front of it: within a sigma of the edge
    the height prior is what errs, and the edge bounds the range."""
    s = settings()
    det, scan, centre = tv_on_stand(s, edge=3.0, tv_face=3.21)
    obs = localise(det, scan, Pose(), s)
    assert obs is not None and obs.range_source == "support"
    assert abs(obs.position[0] - centre) < 0.3
    assert abs(obs.position[0] - centre) < 2.0 * obs.sigma


def test_a_tv_seen_from_the_side_on_its_stand_is_centred_behind_its_near_end():
    """Issue 14's tv tail: a 1 m wide tv 3 m away on a 1.3 m stand, both turned 65
    degrees from facing the camera: its box is a 0.4 m sliver and its top edge the near
    end's. The centre was put the mean half depth (0.25 m) behind that end, 0.25 m
    short; seen this narrow, the tv runs away from the camera by most of its length."""
    s = settings()
    c = s.robot.camera
    cx, yaw = c.x + 3.1, math.radians(65.0)
    ax, ay = math.sin(yaw), math.cos(yaw)       # the long axis (0 deg: across the view)

    def rect(length, depth):
        return [(cx + sl * length / 2 * ax - sd * depth / 2 * ay,
                 sl * length / 2 * ay + sd * depth / 2 * ax)
                for sl, sd in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    tv, stand = rect(1.0, 0.08), rect(1.3, 0.42)
    sides = [(stand[i], stand[(i + 1) % 4]) for i in range(4)]
    scan = scan_of(s, sides + [WALL], n=1440)
    # the stand's top edge on the box's middle ray hides the tv's lower part
    rel, dist = Localiser(s)._returns(scan, 0.0)
    edge = float(dist[np.argmin(np.abs(rel))])
    us = [project(s, (x, y, 1.0))[0] for x, y in tv]
    v_top = min(project(s, (x, y, 1.0))[1] for x, y in tv)
    _, v_bot = project(s, (c.x + edge, 0.0, 0.5))
    det = Detection("tv", 0.9, (min(us), v_top, max(us), v_bot), 62)
    obs = localise(det, scan, Pose(), s)
    assert obs is not None and obs.range_source == "support"
    err = math.hypot(obs.position[0] - cx, obs.position[1])
    assert err < 0.15 and err < 2.0 * obs.sigma


def couch_footprint(s, cx, cy, yaw, w=1.96, d=0.9, h=0.85):
    """A couch's footprint corners (robot frame) and its unclipped projected box."""
    cs, sn = math.cos(yaw), math.sin(yaw)
    foot = [(cx + sx * w / 2 * cs - sy * d / 2 * sn, cy + sx * w / 2 * sn + sy * d / 2 * cs)
            for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    pix = [project(s, (x, y, z)) for x, y in foot for z in (0.0, h)]
    us, vs = [p[0] for p in pix], [p[1] for p in pix]
    return foot, (min(us), min(vs), max(us), max(vs))


def couch_error(s, det, foot, cx, cy, extra=()):
    """Planar error and sigma of the couch placed from the LiDAR on its footprint."""
    sides = [(foot[i], foot[(i + 1) % 4]) for i in range(4)]
    obs = localise(det, scan_of(s, sides + list(extra) + [WALL], n=360), Pose(), s)
    assert obs.range_source == "lidar"
    return math.hypot(obs.position[0] - cx, obs.position[1] - cy), obs.sigma


def couch_seen_at(dx, dy, yaw_deg):
    """Planar error and sigma of a couch whose centre is (dx, dy) ahead of the camera."""
    s = settings()
    cx, cy = s.robot.camera.x + dx, dy
    foot, box = couch_footprint(s, cx, cy, math.radians(yaw_deg))
    return couch_error(s, Detection("couch", 0.9, box, 57), foot, cx, cy)

def test_a_couch_seen_corner_on_is_centred_from_both_faces():
    """Issue 14's couch: corner-on, the near face's lower-quartile depth plus the mean half
    depth put the centre 0.2 m off here (0.2-0.6 m in the bench); the L of its two visible
    faces places it."""
    err, sigma = couch_seen_at(2.8, 0.1, 40.0)
    assert err < 0.12 and err < sigma


def test_a_couch_cut_by_the_image_border_is_fitted_with_the_returns_past_it():
    """Close up a couch runs out of the image: the box's middle is not its centre's
    bearing. The LiDAR sees past the border, so the face's returns are followed there
    (up to the footprint's diagonal) before the L is fitted."""
    s = settings()
    c = s.robot.camera
    cx, cy = c.x + 2.0, 0.9
    foot, (u1, v1, u2, v2) = couch_footprint(s, cx, cy, math.radians(110.0))
    assert u1 < 0 < u2 < s.hardware.camera.width    # the left part is out of the image
    det = Detection("couch", 0.9, (0.0, v1, u2, v2), 57)
    err, sigma = couch_error(s, det, foot, cx, cy)
    assert err < 0.15 and err < sigma


def test_a_box_narrower_than_the_beam_spacing_is_ranged_on_its_support():
    """A bottle (7 cm) 3 m away spans about one beam: the window caught fewer than
    min_beams returns, so the counter it stands on went unused and the box fallback read
    it from its height and width alone."""
    s = settings()
    c = s.robot.camera
    edge, top, face_d = 2.8, 0.9, 3.0
    u1, v_top = project(s, (c.x + face_d, 0.035, top + 0.26))
    u2, _ = project(s, (c.x + face_d, -0.035, top + 0.26))
    _, v_bot = project(s, (c.x + edge, 0.0, top))
    det = Detection("bottle", 0.8, (u1, v_top, u2, v_bot), 40)
    counter = ((c.x + edge, -1.0), (c.x + edge, 1.0))
    obs = localise(det, scan_of(s, [counter, WALL], n=360), Pose(), s)
    assert obs.range_source == "support"
    centre = c.x + face_d + half("bottle")
    assert abs(obs.position[0] - centre) < 0.2 and abs(obs.position[0] - centre) < 2 * obs.sigma


def test_a_chair_among_other_legs_is_placed_from_its_own_posts():
    """Issue 14's dining chairs: seen corner-on, the chair's near leg alone is nearest and
    its other posts stand at other depths, with another chair's legs in front; the depth
    groups ranged the nearest leg plus a mean half depth. Three of its posts in a
    right-angled corner of a chair's size place it."""
    s = settings()
    c = s.robot.camera
    cx, cy, yaw, side = c.x + 2.6, 0.0, math.radians(30.0), 0.5
    h = 0.5 * side - 0.0375
    cs, sn = math.cos(yaw), math.sin(yaw)
    legs = [(cx + cs * sx * h - sn * sy * h, cy + sn * sx * h + cs * sy * h)
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    segs = [sg for x, y in legs + [(c.x + 1.6, 0.12), (c.x + 1.7, -0.12)]
            for sg in thin_post(x, y, 0.025)]
    corners = [(cx + cs * sx * side / 2 - sn * sy * side / 2,
                cy + sn * sx * side / 2 + cs * sy * side / 2)
               for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    pix = [project(s, (x, y, z)) for x, y in corners for z in (0.0, 0.88)]
    us, vs = [p[0] for p in pix], [p[1] for p in pix]
    det = Detection("chair", 0.8, (min(us), min(vs), max(us), max(vs)), 56)
    obs = localise(det, scan_of(s, segs + [WALL], n=360), Pose(), s)
    assert obs.range_source == "lidar"
    assert math.hypot(obs.position[0] - cx, obs.position[1] - cy) < 0.1


def bottle_on_table(s, face_d, edge, top=0.75, top_cut=False):
    """The box of a bottle (7 cm, 0.26 m) whose face is face_d ahead on a table whose near
    edge, edge ahead, hides its lower part; top_cut: the box starts at the image top."""
    c = s.robot.camera
    u1, v_top = project(s, (c.x + face_d, 0.035, top + 0.26))
    u2, _ = project(s, (c.x + face_d, -0.035, top + 0.26))
    _, v_bot = project(s, (c.x + edge, 0.0, top))
    return Detection("bottle", 0.8, (u1, 0.0 if top_cut else v_top, u2, v_bot), 40)


def placed_on_counter(s, det, face_d, edge):
    """With a solid counter under it instead, the support agrees and places the bottle."""
    c = s.robot.camera
    counter = ((c.x + edge, -1.0), (c.x + edge, 1.0))
    obs = localise(det, scan_of(s, [counter, WALL], n=720), Pose(), s)
    assert obs is not None and obs.range_source == "support"
    assert abs(obs.position[0] - (c.x + face_d + half("bottle"))) < 0.15


def thin_post(x, y, r=0.02):
    """Two faces of a thin square post (a table leg) the LiDAR sees from -x."""
    return [((x - r, y - r), (x - r, y + r)), ((x - r, y - r), (x + r, y - r))]


def assert_bottle_on_support(obs, face_x):
    """Ranged on what it stands on, within 0.15 m of its centre and 2 sigma of it."""
    assert obs is not None and obs.range_source == "support"
    err = abs(obs.position[0] - (face_x + half("bottle")))
    assert err < 0.15 and err < 2.0 * obs.sigma


def test_a_bottle_on_a_table_the_beams_pass_under_stands_on_the_legs_beside_it():
    """Issue 14's small things on coffee tables and desks: the beams pass under the table
    top, so nothing in the bottle's narrow box span carried it (the wall behind was
    rejected) and the box's width alone ranged it, 0.3-0.7 m short in the bench. The
    table's legs, thin posts either side of the box, are what it stands on: the nearest
    pair that agrees ranges the table's near edge."""
    s = settings()
    c = s.robot.camera
    edge, face_d, top = 2.5, 2.7, 0.42
    det = bottle_on_table(s, face_d=face_d, edge=edge, top=top)

    legs = [sg for x in (edge + 0.04, edge + 0.46) for y in (-0.45, 0.45)
            for sg in thin_post(c.x + x, y)]
    assert_bottle_on_support(localise(det, scan_of(s, legs + [WALL], n=720), Pose(), s),
                             c.x + face_d)


def test_a_bottle_at_the_front_of_a_desk_against_a_wall_stands_on_its_legs():
    """Issue 14's desks: the beams pass under a desk against a wall, and the wall in the
    bottle's box span, 0.6 m behind the desk's front, looked like its support: the
    height range put the bottle at the wall (0.5-0.6 m too far, sigma 0.2). A range at
    the surface itself, not behind an edge, may be of a wall behind a table: the desk's
    front legs, the thin posts in front of it, range it when the box agrees better."""
    s = settings()
    c = s.robot.camera
    edge, face_d, top, wall = 2.0, 2.05, 0.75, 2.65
    det = bottle_on_table(s, face_d=face_d, edge=edge, top=top)

    legs = [sg for y in (-0.5, 0.5) for sg in thin_post(c.x + edge + 0.04, y)]
    back = ((c.x + wall, -3.0), (c.x + wall, 3.0))
    assert_bottle_on_support(localise(det, scan_of(s, legs + [back], n=720), Pose(), s),
                             c.x + face_d)


def test_a_support_range_that_conflicts_with_the_box_gives_no_estimate():
    """A bottle on a table the beams pass under (its legs elsewhere), a footstool 1.2 m
    away below the line of sight: the stool looked like the bottle's support and placed
    it 0.75 m short. The box's own range disagrees by more than twice its sigma: no
    position is reported rather than a wrong one (the bench counts such detections)."""
    s = settings()
    c = s.robot.camera
    det = bottle_on_table(s, face_d=2.3, edge=2.2)
    stool = ((c.x + 1.2, -0.2), (c.x + 1.2, 0.2))
    assert localise(det, scan_of(s, [stool, WALL], n=720), Pose(), s) is None
    # the table's own edge under it (a solid counter) agrees with the box: placed
    placed_on_counter(s, det, face_d=2.3, edge=2.2)


def test_a_support_range_far_off_the_width_range_gives_no_estimate_when_the_top_is_cut():
    """A bottle 1.8 m away on a table the beams pass under, its top above the image, a
    cabinet 2.9 m away: placed on the cabinet it was 1.1 m too far (issue 14's doorway
    tail). With the top cut the box's width is the only cross-check; three of its sigmas
    off, no position is reported."""
    s = settings()
    c = s.robot.camera
    det = bottle_on_table(s, face_d=1.8, edge=1.7, top_cut=True)
    cabinet = ((c.x + 2.9, -1.0), (c.x + 2.9, 1.0))
    assert localise(det, scan_of(s, [cabinet, WALL], n=720), Pose(), s) is None
    placed_on_counter(s, det, face_d=1.8, edge=1.7)


def test_a_support_too_far_for_the_box_to_fit_under_the_object_is_not_its_support():
    """Issue 14's worst small thing: a laptop 1.2 m away on a coffee table the beams pass
    under, its box cut by the image's top and right border, a cabinet 2.6 m away under
    it. Placed on the cabinet it was 1.6 m too far: at that range the box would span
    0.4 m of height, more than a laptop has. No cue is left: no estimate."""
    s = settings()
    c = s.robot.camera
    face_d, edge, top = 1.2, 1.05, 0.42
    u1, _ = project(s, (c.x + face_d, 0.17, top + 0.22))
    _, v_bot = project(s, (c.x + edge, 0.0, top))
    det = Detection("laptop", 0.8, (u1, 0.0, s.hardware.camera.width, v_bot), 63)
    cabinet = ((c.x + 2.6, -2.5), (c.x + 2.6, 1.0))
    assert localise(det, scan_of(s, [cabinet, WALL], n=720), Pose(), s) is None


def test_a_sliver_seen_past_a_door_jamb_is_less_sure_and_beyond_max_sigma_not_placed():
    """Issue 14's doorway tail: a couch 3.7 m away seen through a door, its visible part a
    0.6 m sliver beside the jamb, was placed 1.1 m off with sigma 0.65 m: its centre may lie
    up to half the unseen length toward the jamb. The sigma says so, and an estimate less
    sure than perception.max_sigma is not reported."""
    s = settings()
    c = s.robot.camera
    d = 3.6
    # the couch's end face seen square-on right of a jamb 1.5 m away at the box's left edge
    rect = face((c.x + d, -0.3), 0.6, 0.0, 0.85, math.pi)
    det = Detection("couch", 0.9, box_of(s, rect), 57)
    jamb = ((c.x + 1.5, 0.0), (c.x + 1.5, 0.6))
    scan = scan_of(s, [rect[:2], jamb, WALL], n=1440)
    open_view = scan_of(s, [rect[:2], WALL], n=1440)
    hidden, clear = localise(det, scan, Pose(), s), localise(det, open_view, Pose(), s)
    assert hidden is not None and clear is not None
    # half of the 1.6 m unseen of a 2.2 m couch, as a uniform spread's sd, on top (and,
    # the face's width cut by the jamb, which side is seen is no longer known either)
    extra = (2.2 - 0.6) / (2.0 * math.sqrt(3.0))
    assert hidden.sigma >= 0.95 * math.hypot(clear.sigma, extra)
    s.perception.max_sigma = 0.5 * (clear.sigma + hidden.sigma)
    assert localise(det, scan, Pose(), s) is None
    assert localise(det, open_view, Pose(), s) is not None


def test_a_couch_face_split_by_something_in_front_is_fitted_whole():
    """A 0.24 m wide thing 1.2 m away in front of a corner-on couch splits its returns
    into pieces too short to tell its sides (0.3 m off before); the face is followed
    past it."""
    s = settings()
    c = s.robot.camera
    cx, cy = c.x + 2.8, 0.1
    foot, box = couch_footprint(s, cx, cy, math.radians(40.0))
    det = Detection("couch", 0.9, box, 57)
    b = math.radians(2.0)
    pole = ((c.x + 1.2 * math.cos(b) - 0.05, 1.2 * math.sin(b) - 0.12),
            (c.x + 1.2 * math.cos(b) - 0.05, 1.2 * math.sin(b) + 0.12))
    err, sigma = couch_error(s, det, foot, cx, cy, [pole])
    assert err < 0.12 and err < sigma


def test_a_floor_thing_boxed_below_a_small_object_is_not_its_support():
    """Issue 14's last doorway case: a cup on a desk 3.5 m away (the beams pass under the
    desk), a backpack 2.1 m away below the line of sight. The LiDAR's surface under the
    cup was the backpack's, so the cup was placed on it, 1.1 m short with sigma 0.15.
    The frame's backpack detection, boxed wholly below the cup with its floor line at that
    surface, says what was hit: the backpack does not carry the cup."""
    s = settings()
    c = s.robot.camera
    cup_d, desk_top = 3.5, 0.75
    u1, v_top = project(s, (c.x + cup_d, 0.04, desk_top + 0.10))
    u2, v_bot = project(s, (c.x + cup_d, -0.04, desk_top))
    cup = Detection("cup", 0.6, (u1, v_top, u2, v_bot), 41)
    bag_d = 2.1
    bag_rect = face((c.x + bag_d, 0.0), 0.32, 0.0, 0.45, math.pi)
    bag = Detection("backpack", 0.8, box_of(s, bag_rect), 24)
    scan = scan_of(s, [((c.x + bag_d, -0.16), (c.x + bag_d, 0.16)), WALL], n=360)
    centre = c.x + cup_d + half("cup")
    alone = localise(cup, scan, Pose(), s)
    assert alone is not None and alone.range_source == "support"
    assert centre - alone.position[0] > 0.8   # the failure: placed on the backpack
    obs = localise(cup, scan, Pose(), s, others=[bag, cup])
    assert obs is None or (obs.range_source != "support" and
                           abs(obs.position[0] - centre) < 2.0 * obs.sigma)
    # the backpack is not above the cup: a floor thing beside it changes nothing
    beside = Detection("backpack", 0.8, (u2 + 40.0, v_bot + 10.0, u2 + 60.0, v_bot + 30.0), 24)
    same = localise(cup, scan, Pose(), s, others=[beside])
    assert same is not None and same.position == alone.position


def test_a_box_with_nothing_in_front_trusts_its_height_over_a_disagreeing_floor_line():
    """Both camera-only ranges are upper bounds under occlusion; when they disagree the
    surer held. From a 12 cm camera the floor line moves 0.1 m per pixel at 3 m, so a
    bottom edge 12 px low (harsh box noise) put a backpack 1.1 m short on the floor line.
    When the LiDAR shows nothing in the box's span in front of its near face, nothing at
    the scan plane hides part of the box: the height range holds (the floor line's
    disagreement is its noise). With something in front the old rule stays."""
    s = settings()
    c = s.robot.camera
    rect = face((c.x + 3.0, 0.0), 0.32, 0.0, 0.45, math.pi)
    x1, y1, x2, y2 = box_of(s, rect)
    det = Detection("backpack", 0.8, (x1, y1, x2, y2 + 12.0), 24)   # bottom 12 px low
    centre = c.x + 3.0 + half("backpack")
    far_wall = ((7.0, -3.0), (7.0, 3.0))
    obs = localise(det, scan_of(s, [far_wall], n=360), Pose(), s)
    assert obs is not None and obs.range_source == "box"
    err = abs(obs.position[0] - centre)
    assert err < 0.45 and err < 2.0 * obs.sigma
    # a post 1.5 m ahead in the box's span (one return: no object of its own) may hide
    # part of the box: the surer cue holds, less surely
    post = ((c.x + 1.5, -0.008), (c.x + 1.5, 0.008))
    other = localise(det, scan_of(s, [post, far_wall], n=360), Pose(), s)
    assert other is not None and other.range_source == "floor"
    assert other.sigma > obs.sigma


def chair_scene(s, cx, cy, yaw_deg, side=0.5, extra_posts=()):
    """A chair's four round legs (and other posts) as short segments, its detection box
    the projection of its footprint's corners up to 0.88 m, clipped to the image."""
    yaw = math.radians(yaw_deg)
    h = 0.5 * side - 0.0375
    cs, sn = math.cos(yaw), math.sin(yaw)
    legs = [(cx + cs * sx * h - sn * sy * h, cy + sn * sx * h + cs * sy * h)
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]

    def post(x, y, r=0.025):
        return [((x - r, y - r), (x - r, y + r)), ((x - r, y - r), (x + r, y - r)),
                ((x - r, y + r), (x + r, y + r))]
    segs = [sg for x, y in legs + list(extra_posts) for sg in post(x, y)]
    corners = [(cx + cs * sx * side / 2 - sn * sy * side / 2,
                cy + sn * sx * side / 2 + cs * sy * side / 2)
               for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    pix = [project(s, (x, y, z)) for x, y in corners for z in (0.0, 0.88)]
    us, vs = [p[0] for p in pix], [p[1] for p in pix]
    w, hgt = s.hardware.camera.width, s.hardware.camera.height
    box = (max(0.0, min(us)), max(0.0, min(vs)), min(float(w), max(us)), min(float(hgt), max(vs)))
    return Detection("chair", 0.8, box, 56), segs


def test_a_chair_cut_by_the_image_border_is_placed_from_its_posts_past_it():
    """Issue 14: a chair the image's edge cuts shows the camera part of itself, but the
    LiDAR sees all its legs; only those inside the box were sought, so two posts made a
    side of a footprint that could not fill the (cut) box and the depth groups ranged the
    nearest leg. Past a cut edge its posts are sought too, and the footprint must reach
    the edge, not stop at it."""
    s = settings()
    c = s.robot.camera
    b = math.radians(-32.0)   # the centre past the image's right edge
    cx, cy = c.x + 1.6 * math.cos(b), c.y + 1.6 * math.sin(b)
    det, segs = chair_scene(s, cx, cy, 25.0)
    assert det.box[2] >= s.hardware.camera.width - 1.0   # cut on the right
    obs = localise(det, scan_of(s, segs + [WALL, ((-3.0, -3.5), (4.0, -3.5))], n=360),
                   Pose(), s)
    assert obs is not None and obs.range_source == "lidar"
    assert math.hypot(obs.position[0] - cx, obs.position[1] - cy) < 0.06   # was 0.30


def test_a_thing_in_front_of_an_object_the_lidar_barely_sees_is_not_the_object():
    """Issue 14: an oven's dark front returned two beams, a chair's leg in front of it
    three; no group spanned half the box, and the widest part (the chair's back leg,
    behind its front one) ranged it 1 m short. Of partial groups, one the box's own
    range agrees with places it."""
    s = settings()
    c = s.robot.camera
    d = 2.6
    oven = face((c.x + d, c.y), 0.6, 0.0, 0.9, math.pi)
    det = Detection("oven", 0.8, box_of(s, oven), 69)
    legs = [face((c.x + 1.0, c.y - 0.06), 0.05, 0.0, 0.45, math.pi),   # a chair's front
            face((c.x + 1.6, c.y + 0.05), 0.05, 0.0, 0.45, math.pi)]   # and back leg
    scan = scan_of(s, [oven[:2]] + [g[:2] for g in legs] + [WALL], n=360)
    # the dark front returns only its two beams nearest the right edge
    lid = s.hardware.lidar
    ang = scan.angles + math.radians(lid.mount_yaw_deg)
    hits = np.isfinite(scan.ranges) & (np.abs(scan.ranges * np.cos(ang) - d) < 0.05)
    keep = np.flatnonzero(hits)[np.argsort(scan.ranges[hits] * np.sin(ang[hits]))][:2]
    drop = hits.copy()
    drop[keep] = False
    scan.ranges[drop] = np.inf
    scan.quality[drop] = 0
    obs = localise(det, scan, Pose(), s)
    assert obs is not None
    centre = c.x + d + half("oven")
    assert abs(obs.position[0] - centre) < 0.15   # was 1.0 (the leg + a half depth)


def test_a_box_bottom_too_low_for_its_height_does_not_bound_the_lidar_face():
    """Issue 14: an oven's box, loose at the bottom (merged with a chair's in front),
    put its floor line 0.9 m short of its height range; the nearer of the two bounded
    the LiDAR face, so the oven's own face was taken for background (on val a chair's
    leg in front then ranged it, 0.7 m short; here the camera's range, 0.2 m off).
    Camera ranges that disagree beyond their noise bound the face by the looser."""
    s = settings()
    c = s.robot.camera
    d = 2.4
    oven = face((c.x + d, c.y), 0.6, 0.0, 0.9, math.pi)
    x1, y1, x2, y2 = box_of(s, oven)
    det = Detection("oven", 0.8, (x1, y1, x2, y2 + 18.0), 69)
    legs = [face((c.x + 1.4, c.y + 0.08), 0.05, 0.0, 0.45, math.pi)]
    scan = scan_of(s, [oven[:2]] + [g[:2] for g in legs] + [WALL], n=360)
    obs = localise(det, scan, Pose(), s)
    assert obs is not None
    assert abs(obs.position[0] - (c.x + d + half("oven"))) < 0.1


def test_a_couch_seen_end_on_is_ranged_on_its_end():
    """Issue 14: a couch end-on shows its 0.9 m end; the nearest group had to fill a box
    at least 0.6 of the couch's narrowest front (1.7 m) wide, so the end was taken for
    something in front and the box's height ranged it. A couch or a bed on the floor
    is seen end-on too: its depth is the narrowest it shows."""
    err, sigma = couch_seen_at(2.6, 0.05, 2.0)
    assert err < 0.3 and err < 2.0 * sigma


def test_of_pairs_of_posts_read_as_a_side_the_camera_range_picks():
    """Issue 14 (val seed 1000, the returns as recorded): a chair among a table's and
    another chair's legs shows two of its own posts; another pair a side's length apart
    also fills its box, ranked first, and was taken (0.47 m off). Of pairs, the one the
    box's floor line agrees with."""
    s = settings()
    c = s.robot.camera
    det = Detection("chair", 0.8, (83.65, 0.0, 243.70, 288.55), 56)   # top cut
    b0 = math.radians(16.113)                                         # the box's bearing
    seen = [(-13.9, 2.29), (-13.0, 3.05), (-12.0, 2.65), (-11.0, 3.1), (-10.0, 3.08),
            (-9.0, 3.08), (-7.9, 3.07), (-6.9, 3.06), (-5.8, 1.5), (-4.7, 2.09),
            (-3.7, 2.27), (-2.8, 2.98), (-1.8, 3.02), (-0.6, 3.01), (0.2, 3.02),
            (1.2, 3.06), (2.3, 3.02), (3.3, 3.01), (4.3, 3.03), (5.4, 2.06), (6.6, 1.72),
            (8.3, 3.06), (9.3, 3.1), (10.4, 3.08), (11.4, 3.08), (12.5, 3.12), (13.5, 2.32)]
    lid = s.hardware.lidar
    pts = [(c.x + d * math.cos(b0 + math.radians(a)), c.y + d * math.sin(b0 + math.radians(a)))
           for a, d in seen]
    angles = np.array([math.atan2(y - lid.mount_y, x - lid.mount_x)
                       - math.radians(lid.mount_yaw_deg) for x, y in pts]) % (2 * math.pi)
    ranges = np.array([math.hypot(x - lid.mount_x, y - lid.mount_y) for x, y in pts])
    scan = Scan(1.0, angles, ranges, np.full(len(pts), 47), lid.range_min, lid.range_max)
    truth = (c.x + 1.896 * math.cos(b0 + math.radians(0.37)),
             c.y + 1.896 * math.sin(b0 + math.radians(0.37)))
    obs = localise(det, scan, Pose(), s)
    assert obs is not None and obs.range_source == "lidar"
    assert math.hypot(obs.position[0] - truth[0], obs.position[1] - truth[1]) < 0.15


def test_a_couch_boxed_only_in_part_is_fitted_with_its_face_past_the_box():
    """Issue 14: a coffee table's top hides most of a couch from the camera, not from the
    LiDAR; the box holds 0.6 m of the couch's 2 m front, too short to tell the side, so
    the centre was put at the box's middle, 0.77 m aside. When the face within the box
    tells nothing, it is followed past the box's own edges too."""
    s = settings()
    c = s.robot.camera
    cx, cy = c.x + 2.9, -0.6
    foot, _ = couch_footprint(s, cx, cy, math.radians(90.0))   # its front square-on
    front = face((cx - 0.45, 0.1), 0.6, 0.0, 0.85, math.pi)    # the part the camera sees
    det = Detection("couch", 0.9, box_of(s, front), 57)
    err, sigma = couch_error(s, det, foot, cx, cy)
    assert err < 0.15 and err < sigma


def test_a_box_whose_range_would_put_its_bottom_under_the_floor_is_not_placed():
    """A tv hypothesis in a held-out episode sat 0.75 m below the floor: a small low box
    labelled tv, ranged by the tv's height prior to where the box's bottom ray runs under
    the floor. Every visible point of an object is above the floor, so its near face is no
    farther than where the bottom ray meets the floor: such a range is not reported, and
    a box whose range keeps its bottom above the floor is."""
    s = settings()
    c = s.robot.camera
    loc = Localiser(s)
    # things 0.1 m and 0.2 m tall, 0.5 m and 0.8 m away, boxed as a tv: the tv's height
    # prior ranged them to 2.8 m (centre 0.26 m under the floor) and 2.3 m
    for dist, height in ((0.5, 0.1), (0.8, 0.2)):
        low = face((c.x + dist, 0.0), 0.5, 0.0, height, math.pi)
        det = Detection("tv", 0.7, box_of(s, low), 62)
        assert prior("tv").height / (height / dist) > 2.0 * dist
        assert loc.localise(det, None, Pose()) is None
    # a backpack on the floor whose box fits its size is placed, above the floor
    bag = on_axis_object(s, 1.2, width=0.32, z1=0.45)
    obs = loc.localise(Detection("backpack", 0.7, box_of(s, bag), 24), None, Pose())
    assert obs is not None and obs.position[2] > 0.0
    # a real tv on a stand, its bottom below the camera, is placed as before
    tv = face((c.x + 2.0, 0.0), 0.9, 0.05, 0.6, math.pi)
    obs = loc.localise(Detection("tv", 0.9, box_of(s, tv), 62), None, Pose())
    assert obs is not None and obs.position[0] == pytest.approx(2.05 + half("tv"), abs=0.25)


def test_a_wall_clock_seen_obliquely_from_below_hangs_on_the_wall_behind_its_box():
    """Pitched up 20 deg, the camera sees wall clocks: 41 % of their estimates were more
    than 1 m off, placed on a chair or stool in front. The wall under the box is what a
    wall-hung thing is on; seen obliquely from below its box spans more than the clock's
    0.30 m at the wall's range (the near end of the top edge sits higher), so the height
    prior's top ray missed the wall and the nearer surface carried it instead."""
    s = settings(pitch_deg=-20.0)
    c = s.robot.camera
    wall_x = c.x + 3.0
    facing = math.pi - math.radians(55.0)          # seen 55 deg off square
    centre = (wall_x - 0.025 * math.cos(facing), 0.6)
    clock = face(centre, 0.30, 1.55, 1.85, facing)
    det = Detection("clock", 0.8, box_of(s, clock), 74)
    stool = ((c.x + 0.8, 0.55), (c.x + 0.8, 0.75))   # low, in front, under the box
    wall = ((wall_x, -3.0), (wall_x, 3.0))
    obs = localise(det, scan_of(s, [stool, wall]), Pose(), s)
    assert obs is not None
    err = math.hypot(obs.position[0] - centre[0], obs.position[1] - centre[1])
    assert err < 0.3, (obs.position, centre, obs.range_source)
