"""Camera model: projection, range, occlusion, noise rates, and frames that match boxes."""
import math

import numpy as np
import pytest

from drivers.sim.simple_scenes import room_scene, two_rooms_scene
from drivers.sim.world import SimWorld
from runtime.config import Settings
from runtime.types import Pose

SUITCASE = dict(name="suitcase", pos=(3.0, 1.5), size=(0.45, 0.26, 0.66), yaw=math.pi / 2)


def _world(scene, pose, noise=False, settings=None, seed=1):
    return SimWorld(scene, rng_seed=seed, noise=noise, settings=settings or Settings(),
                    pose=pose)


def test_box_is_the_projected_3d_box():
    scene = room_scene(depth=6.0, width=3.0, objects=[SUITCASE])
    dets = _world(scene, Pose(1.0, 1.5, 0.0)).detections()
    assert [d.label for d in dets] == ["suitcase"]
    x1, y1, x2, y2 = dets[0].box
    # Camera 5 cm ahead of the centre at 12 cm height; near face at x = 2.87 m.
    near = 2.87 - 1.05
    far = 3.13 - 1.05
    assert x1 == pytest.approx(320 - 530 * 0.225 / near, abs=1e-6)
    assert x2 == pytest.approx(320 + 530 * 0.225 / near, abs=1e-6)
    assert y1 == pytest.approx(240 - 530 * (0.66 - 0.12) / near, abs=1e-6)
    assert y2 == pytest.approx(240 + 530 * 0.12 / near, abs=1e-6)
    assert far > near
    assert dets[0].class_id == 28 and 0.9 < dets[0].score <= 0.99


def test_out_of_view_and_out_of_range_are_not_detected():
    scene = room_scene(depth=6.0, width=3.0, objects=[SUITCASE])
    assert _world(scene, Pose(1.0, 1.5, math.pi)).detections() == []        # behind
    assert _world(scene, Pose(1.0, 1.5, math.pi / 2)).detections() == []    # beside
    s = Settings()
    s.robot.camera.max_range = 1.5
    assert _world(scene, Pose(1.0, 1.5, 0.0), settings=s).detections() == []


def test_wall_hides_an_object_and_a_doorway_reveals_it():
    ball = dict(name="sports ball", pos=(4.0, 1.5), size=(0.22, 0.22, 0.22), shape="cylinder")
    closed = two_rooms_scene(depth=6.0, width=3.0, split=3.0, door=None, objects=[ball])
    pose = Pose(1.5, 1.5, 0.0)
    assert _world(closed, pose).detections() == []
    open_ = two_rooms_scene(depth=6.0, width=3.0, split=3.0, door=(1.5, 0.9), objects=[ball])
    assert [d.label for d in _world(open_, pose).detections()] == ["sports ball"]
    # Off the doorway's line of sight the wall hides it again.
    assert _world(open_, Pose(1.5, 0.4, 0.35)).detections() == []


def test_big_object_occludes_a_small_one_behind_it():
    couch = dict(name="couch", pos=(2.5, 1.5), size=(0.9, 2.0, 0.85))
    ball = dict(name="sports ball", pos=(3.5, 1.5), size=(0.22, 0.22, 0.22), shape="cylinder")
    scene = room_scene(depth=6.0, width=3.0, objects=[couch, ball])
    labels = [d.label for d in _world(scene, Pose(1.0, 1.5, 0.0)).detections()]
    assert labels == ["couch"]


def test_miss_false_positive_and_confusion_rates():
    scene = room_scene(depth=6.0, width=3.0, objects=[SUITCASE])
    s = Settings()
    s.sim.cam_miss_rate = 0.5
    s.sim.cam_false_positive_rate = 0.0
    s.sim.cam_confusion_rate = 0.0
    w = _world(scene, Pose(1.0, 1.5, 0.0), noise=True, settings=s)
    hits = sum(len(w.detections()) for _ in range(400))
    assert 0.4 < hits / 400 < 0.6
    s2 = Settings()
    s2.sim.cam_miss_rate = 0.0
    s2.sim.cam_false_positive_rate = 2.0
    s2.sim.cam_confusion_rate = 1.0
    w2 = _world(scene, Pose(1.0, 1.5, 0.0), noise=True, settings=s2)
    n_fp, labels = 0, set()
    for _ in range(300):
        dets = w2.detections()
        true = [d for d in dets if d.score > 0.6]
        labels |= {d.label for d in true}
        n_fp += len(dets) - len(true)
    assert labels and labels <= {"backpack"}          # suitcase's look-alike
    assert 1.6 < n_fp / 300 < 2.4
    for d in w2.detections():
        x1, y1, x2, y2 = d.box
        assert 0 <= x1 < x2 <= 640 and 0 <= y1 < y2 <= 480


def test_rendered_frame_agrees_with_the_boxes():
    scene = room_scene(depth=6.0, width=3.0, objects=[SUITCASE])
    empty = room_scene(depth=6.0, width=3.0)
    pose = Pose(1.0, 1.3, 0.15)
    w = _world(scene, pose)
    img = w.render_frame(640, 480)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    bg = _world(empty, pose).render_frame(640, 480)
    mask = np.any(img != bg, axis=2)
    ys, xs = np.nonzero(mask)
    (det,) = w.detections()
    x1, y1, x2, y2 = det.box
    # Every pixel of the object lies in its box, and the drawn object fills the box.
    assert xs.min() >= math.floor(x1) - 1 and xs.max() <= math.ceil(x2) + 1
    assert ys.min() >= math.floor(y1) - 1 and ys.max() <= math.ceil(y2) + 1
    assert xs.min() <= x1 + 3 and xs.max() >= x2 - 3 and ys.min() <= y1 + 3
    # A half-size frame scales the same picture.
    small = w.render_frame(320, 240)
    assert small.shape == (240, 320, 3)
    with pytest.raises(ValueError, match="frame size"):
        w.render_frame(0, 10)


def test_detector_noise_is_drawn_per_observation_not_per_scene():
    """Issue 14: `grip sim view --seed 2003` built a world per pose seeded by the scene
    seed, so the first draw was the same at every pose and the object was missed at all."""
    scene = room_scene(depth=6.0, width=3.0, objects=[SUITCASE])
    s = Settings()
    s.sim.cam_miss_rate = 0.5
    s.sim.cam_false_positive_rate = 0.0
    s.sim.cam_confusion_rate = 0.0
    poses = [Pose(0.8 + 0.02 * k, 1.5 + 0.01 * (k % 5), 0.002 * k) for k in range(40)]
    hits = [len(_world(scene, p, noise=True, settings=s, seed=2003).detections())
            for p in poses]
    assert 8 <= sum(hits) <= 32, hits          # about half, not all or none
    # reproducible: the same seed, pose and stamp give the same observation
    a = _world(scene, poses[3], noise=True, settings=s, seed=7)
    b = _world(scene, poses[3], noise=True, settings=s, seed=7)
    assert [a.detections(0.5) for _ in range(5)] == [b.detections(0.5) for _ in range(5)]
    # and successive frames at one pose are independent draws
    w = _world(scene, poses[0], noise=True, settings=s, seed=7)
    assert 0 < sum(len(w.detections(0.1 * k)) for k in range(40)) < 40
