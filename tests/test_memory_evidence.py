"""3-D negative evidence: which objects a frame should have shown (issue 14: a target the
camera could not see up close counted as "in view, not detected" and was dropped)."""
import math

import numpy as np
import pytest

from runtime.config import Settings, MappingConfig
from runtime.mapping.grid import SemanticGrid
from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.evidence import ViewCone, view_for_frame
from runtime.types import ObjectObservation, Pose, Scan
from symbolic_fixtures import trigram_vocabulary

S = Settings()


def wall_scan(dist, n=720):
    """A wall `dist` m ahead of the LiDAR, in the LiDAR frame (zero angle backward)."""
    yaw = math.radians(S.hardware.lidar.mount_yaw_deg)
    angles = np.arange(n) * (2 * math.pi / n)
    c = np.cos(angles + yaw)
    with np.errstate(divide="ignore"):
        r = np.where(c > 0.05, dist / c, np.inf)
    r[r > 12.0] = np.inf
    return Scan(1.0, angles, r, np.where(np.isfinite(r), 40, 0))


def test_view_for_frame_places_the_camera_on_the_robot():
    v = view_for_frame(S, Pose(1.0, 2.0, math.pi / 2))
    assert v.x == pytest.approx(1.0) and v.y == pytest.approx(2.0 + S.robot.camera.x)
    assert v.theta == pytest.approx(math.pi / 2) and v.z == S.robot.camera.z
    assert v.fov == pytest.approx(2 * math.atan(320 / 530.0))
    assert v.vfov == pytest.approx(2 * math.atan(240 / 530.0))


def test_below_the_vertical_field_of_view_is_not_expected():
    """A backpack 0.3 m ahead is mostly below the 12 cm camera's view: not "unseen"."""
    v = view_for_frame(S, Pose())
    pos = [(0.35, 0.0, 0.225), (2.0, 0.0, 0.225), (2.0, 1.5, 0.225), (5.0, 0.0, 0.225)]
    assert v.expects(pos, ["backpack"] * 4).tolist() == [False, True, False, False]
    # the 2-D cone of before counted the close one as in view
    assert ViewCone(v.x, v.y, v.theta, v.fov, v.max_range).contains(0.35, 0.0)


def test_behind_a_table_top_is_not_expected_up_close():
    """A laptop on a coffee table (top 0.42 m): the table top hides it from close by."""
    v = view_for_frame(S, Pose())
    z = 0.42 + 0.11
    assert v.expects([(0.7, 0.0, z), (2.5, 0.0, z)], ["laptop", "laptop"]).tolist() == \
        [False, True]
    # the table's legs in the LiDAR just in front are its support: far away still seen
    v2 = view_for_frame(S, Pose(), scan=wall_scan(2.3))
    assert v2.expects([(2.5, 0.0, z)], ["laptop"]).tolist() == [True]


def test_occluded_by_the_lidar_or_the_grid_is_not_expected():
    pos = [(2.5, 0.0, 0.225)]
    assert view_for_frame(S, Pose()).expects(pos, ["backpack"]).tolist() == [True]
    assert view_for_frame(S, Pose(), scan=wall_scan(1.0)).expects(pos, ["backpack"]) \
        .tolist() == [False]
    grid = SemanticGrid(MappingConfig())
    r, c = grid.world_to_cell(1.2, 0.0)
    grid.logodds[r - 3:r + 4, c] = 3.0   # an occupied strip 1.2 m ahead
    v = view_for_frame(S, Pose(), grid=grid)
    assert v.expects(pos, ["backpack"]).tolist() == [False]
    assert v.expects([(1.0, 0.0, 0.225)], ["backpack"]).tolist() == [True]


def test_an_approached_target_keeps_its_confidence():
    """The issue's failure: approaching a backpack, the last frames cannot show it; with
    the 2-D cone each such frame multiplied its confidence by 0.6 until it was dropped."""
    g = SceneGraph(trigram_vocabulary(), SceneGraphParams(half_life_s=0.0))
    target = (2.0, 0.0, 0.225)
    g.update([ObjectObservation("backpack", 0.8, target, 0.1, 0.0)], 0.0,
             view_for_frame(S, Pose(0.0, 0.0, 0.0)))
    (n,) = g.nodes.values()
    for k, x in enumerate(np.arange(0.3, 1.85, 0.1)):
        pose = Pose(float(x), 0.0, 0.0)
        dist = 2.0 - x - S.robot.camera.x
        obs = [ObjectObservation("backpack", 0.8, target, 0.1, k + 1.0)] if dist > 0.3 else []
        g.update(obs, k + 1.0, view_for_frame(S, pose))
    assert g.confidence(n) >= S.planning.anchor_min_confidence and n.misses == 0
    # out of view and never detected again from afar, it does lose confidence
    for k in range(3):
        g.update([], 20.0 + k, view_for_frame(S, Pose(-1.0, 0.0, 0.0)))
    assert n.misses == 3
