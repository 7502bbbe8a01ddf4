"""Ground truth: inflated occupancy, geodesic distances, primitive counts, start poses."""
import math

import numpy as np
import pytest

from drivers.sim.generator import generate_scene
from drivers.sim.groundtruth import GroundTruth
from drivers.sim.simple_scenes import room_scene, two_rooms_scene
from drivers.sim.world import SimWorld
from runtime.types import Pose

BALL = dict(name="sports ball", pos=(3.5, 1.5), size=(0.12, 0.12, 0.12), shape="cylinder")


def test_inflation_by_robot_radius():
    gt = GroundTruth(room_scene(depth=4.0, width=3.0), resolution=0.05, robot_radius=0.10)
    assert not gt.is_free(0.12, 1.5)     # 7 cm from the wall's face
    assert gt.is_free(0.17, 1.5)         # 12 cm
    assert not gt.is_free(-0.3, 1.5)     # outside the apartment
    assert gt.occupied[gt.cell(0.12, 1.5)] and not gt.occupied[gt.cell(2.0, 1.5)]
    assert gt.obstacle[gt.cell(0.0, 1.5)] and not gt.obstacle[gt.cell(0.12, 1.5)]


def test_geodesic_in_open_space_is_euclidean():
    gt = GroundTruth(room_scene(depth=4.0, width=3.0, objects=[BALL]))
    # Success region: within 1 m of the ball; from (0.5, 1.5) that is 2 m straight ahead.
    assert gt.distance(Pose(0.5, 1.5, 0.0), "sports ball", 1.0) == pytest.approx(2.0, abs=0.06)
    assert gt.distance(Pose(3.2, 1.5, 0.0), "sports ball", 1.0) == 0.0
    assert gt.goal_distance(3.2, 1.5, "sports ball") == pytest.approx(0.3)
    d = gt.distance(Pose(0.5, 0.4, 0.0), "sports ball", 1.0)
    assert d == pytest.approx(math.hypot(3.0, 1.1) - 1.0, rel=0.03)
    with pytest.raises(KeyError, match="not in scene"):
        gt.geodesic("toilet", 1.0)


def test_geodesic_goes_through_the_doorway():
    ball = dict(name="sports ball", pos=(4.5, 0.5), size=(0.12, 0.12, 0.12), shape="cylinder")
    scene = two_rooms_scene(depth=6.0, width=3.0, split=3.0, door=(2.4, 0.9), objects=[ball])
    gt = GroundTruth(scene)
    start = Pose(1.5, 0.5, 0.0)
    d = gt.distance(start, "sports ball", 1.0)
    straight = math.hypot(3.0, 0.0) - 1.0
    # Taut path: to the inflated door corner (2.85, 2.05), along the inflated jamb to
    # (3.15, 2.05), then straight to the 1 m disk around the ball.
    via_door = math.hypot(1.35, 1.55) + 0.3 + math.hypot(1.35, 1.55) - 1.0
    assert d > straight + 1.0
    assert via_door - 0.02 < d < via_door * 1.04
    closed = GroundTruth(two_rooms_scene(depth=6.0, width=3.0, split=3.0, door=None,
                                         objects=[ball]))
    # Without the door the robot's component (the bigger room is a tie: left wins or not)
    # cannot reach the other side.
    d_closed = closed.distance(start, "sports ball", 1.0)
    assert math.isinf(d_closed) or not closed.is_free(start.x, start.y)


def test_min_primitives_on_the_action_lattice():
    gt = GroundTruth(room_scene(depth=4.0, width=3.0, objects=[BALL]))
    assert gt.min_primitives(Pose(0.5, 1.5, 0.0), "sports ball", 1.0) == 20
    assert gt.min_primitives(Pose(0.5, 1.5, math.pi), "sports ball", 1.0) == 22
    assert gt.min_primitives(Pose(0.5, 1.5, math.pi / 2), "sports ball", 1.0) == 21
    assert gt.min_primitives(Pose(3.0, 1.5, 0.0), "sports ball", 1.0) == 0
    assert gt.min_primitives(Pose(-1.0, 1.5, 0.0), "sports ball", 1.0) == -1


def test_primitive_field_agrees_with_the_lattice_search():
    gt = GroundTruth(room_scene(depth=4.0, width=3.0, objects=[BALL]))
    field = gt.primitive_field("sports ball", 1.0)
    r, c = gt.cell(0.525, 1.525)
    x, y = gt.xs[r, c], gt.ys[r, c]
    for h in range(4):
        assert field[h, r, c] == gt.min_primitives(Pose(x, y, h * math.pi / 2),
                                                    "sports ball", 1.0)
    assert field[0, r, c] == 20 and field[2, r, c] == 22
    assert np.all(field[:, ~gt.free] == -1)
    with pytest.raises(ValueError, match="whole number"):
        gt.primitive_field("sports ball", 1.0, step=0.07)


def test_start_poses_are_reachable_deterministic_and_not_at_the_goal():
    scene = generate_scene(5)
    gt = GroundTruth(scene)
    label = scene.objects[0].label
    a = gt.sample_start_poses(20, seed=3, label=label, success_radius=1.0, min_distance=1.0)
    b = gt.sample_start_poses(20, seed=3, label=label, success_radius=1.0, min_distance=1.0)
    assert a == b and len(a) == 20
    world = SimWorld(scene, rng_seed=0, noise=False, pose=a[0])
    for p in a:
        assert gt.is_free(p.x, p.y)
        assert 1.0 < gt.distance(p, label, 1.0) < math.inf
        world.set_pose(p)          # outside every obstacle for the world's collision model
    aligned = gt.sample_start_poses(5, seed=1, axis_aligned=True)
    assert all(abs(p.theta / (math.pi / 2) - round(p.theta / (math.pi / 2))) < 1e-9
               for p in aligned)


def test_grid_matches_world_clearance():
    scene = generate_scene(9)
    gt = GroundTruth(scene, resolution=0.05, robot_radius=0.10)
    world = SimWorld(scene, rng_seed=0, noise=False)
    rng = np.random.default_rng(0)
    rows, cols = gt.shape
    for _ in range(300):
        r, c = int(rng.integers(rows)), int(rng.integers(cols))
        x, y = gt.xs[r, c], gt.ys[r, c]
        if gt.inside[r, c]:
            assert (world.clearance(x, y) >= 0.10) == (not gt.occupied[r, c])
