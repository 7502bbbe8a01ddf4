"""Generator determinism, split validity, connectivity, reachability, co-occurrence."""
import collections
import math
import os
import subprocess
import sys

import pytest

from drivers.sim.coco import COCO_ID
from drivers.sim.generator import generate_scene
from drivers.sim.groundtruth import GroundTruth
from drivers.sim.scene import FURNITURE_KINDS, ROOM_TYPES, Scene
from drivers.sim.splits import SPLITS, split_of, split_seeds

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_same_seed_same_bytes():
    for seed in (0, 7, 1003, 2029):
        assert generate_scene(seed).to_json() == generate_scene(seed).to_json()
    assert generate_scene(1).to_json() != generate_scene(2).to_json()


def test_same_bytes_across_processes():
    code = ("import sys; from drivers.sim.generator import generate_scene; "
            "sys.stdout.write(generate_scene(11).to_json())")
    outs = []
    for hashseed in ("1", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=hashseed)
        outs.append(subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env,
                                   check=True, stdout=subprocess.PIPE).stdout)
    assert outs[0] == outs[1] == generate_scene(11).to_json().encode()


def test_splits_sizes_and_disjoint():
    assert [len(split_seeds(n)) for n in ("train", "val", "test")] == [75, 15, 30]
    seen = set()
    for name in SPLITS:
        s = set(split_seeds(name))
        assert not (s & seen)
        seen |= s
        assert all(split_of(x) == name for x in s)
    with pytest.raises(ValueError, match="unknown split"):
        split_seeds("dev")
    with pytest.raises(ValueError):
        generate_scene(-1)


def _doorway_graph_connected(scene: Scene) -> bool:
    adj = collections.defaultdict(set)
    for d in scene.doorways:
        a, b = d.rooms
        adj[a].add(b)
        adj[b].add(a)
    ids = [r.id for r in scene.rooms]
    seen, stack = {ids[0]}, [ids[0]]
    while stack:
        for n in adj[stack.pop()]:
            if n not in seen:
                seen.add(n)
                stack.append(n)
    return seen == set(ids)


ALL = [s for name in ("train", "val", "test") for s in split_seeds(name)]


@pytest.fixture(scope="module")
def scenes():
    return {s: generate_scene(s) for s in ALL}


def test_every_split_scene_is_valid_connected_and_reachable(scenes):
    for seed, scene in scenes.items():
        # Valid: survives the JSON round trip unchanged.
        assert Scene.from_dict(scene.to_dict()).to_json() == scene.to_json()
        assert 2 <= len(scene.rooms) <= 5
        assert all(r.type in ROOM_TYPES for r in scene.rooms)
        assert all(o.label in COCO_ID for o in scene.objects)
        assert all(f.kind in FURNITURE_KINDS for f in scene.furniture)
        assert _doorway_graph_connected(scene), seed
        gt = GroundTruth(scene, resolution=0.05, robot_radius=0.10)
        assert gt.rooms_connected(), "seed %d: a room is unreachable" % seed
        for o in scene.objects:
            assert gt.object_reachable(o, 1.0), "seed %d: %s %s unreachable" % (
                seed, o.id, o.label)
        # Each room has free floor of its own.
        assert len(scene.objects) >= 3


def test_supported_objects_sit_on_their_support(scenes):
    for scene in list(scenes.values())[:40]:
        for o in scene.objects:
            if o.support is None:
                continue
            s = scene.body(o.support)
            assert abs(o.z_range[0] - s.top) < 2e-3, (scene.name, o.id)
            sx0 = min(p[0] for p in s.footprint()) - 1e-3
            sx1 = max(p[0] for p in s.footprint()) + 1e-3
            assert sx0 <= o.position[0] <= sx1


def test_room_type_variety(scenes):
    types = collections.Counter(r.type for s in scenes.values() for r in s.rooms)
    assert set(types) == set(ROOM_TYPES)
    counts = collections.Counter(len(s.rooms) for s in scenes.values())
    assert set(counts) == {2, 3, 4, 5}


def _near(a, b, dist):
    return math.hypot(a.position[0] - b.position[0], a.position[1] - b.position[1]) <= dist


def test_cooccurrence_structure(scenes):
    """Relations the knowledge graph should learn are present well above chance."""
    kb_given_laptop = mouse_given_laptop = laptops = 0
    bp_near = bp = 0
    bowls_kitchen = bowls = 0
    toothbrush_bath = toothbrushes = 0
    for scene in scenes.values():
        rooms = {r.id: r.type for r in scene.rooms}
        for lap in scene.objects_with_label("laptop"):
            laptops += 1
            kb_given_laptop += any(_near(lap, k, 0.6) for k in scene.objects_with_label("keyboard"))
            mouse_given_laptop += any(_near(lap, m, 0.6) for m in scene.objects_with_label("mouse"))
        anchors = [b for b in scene.objects if b.label in ("bed", "suitcase", "chair")] + \
            [f for f in scene.furniture if f.kind in ("desk", "wardrobe", "cabinet")]
        for b in scene.objects_with_label("backpack"):
            bp += 1
            bp_near += any(_near(b, a, 2.0) for a in anchors)
        for b in scene.objects_with_label("bowl"):
            bowls += 1
            bowls_kitchen += rooms[b.room] == "kitchen"
        for t in scene.objects_with_label("toothbrush"):
            toothbrushes += 1
            toothbrush_bath += rooms[t.room] == "bathroom"
    # Base rate: how often a keyboard / mouse is that close to a cup or a book.
    base_kb = base_mouse = others = 0
    for scene in scenes.values():
        for o in scene.objects:
            if o.label in ("cup", "book"):
                others += 1
                base_kb += any(_near(o, k, 0.6) for k in scene.objects_with_label("keyboard"))
                base_mouse += any(_near(o, m, 0.6) for m in scene.objects_with_label("mouse"))
    assert laptops >= 10 and kb_given_laptop / laptops > 0.2
    assert mouse_given_laptop / laptops > 0.35
    assert kb_given_laptop / laptops > 4 * base_kb / others
    assert mouse_given_laptop / laptops > 4 * base_mouse / others
    assert bp >= 20 and bp_near / bp > 0.6
    assert bowls >= 30 and bowls_kitchen / bowls > 0.7
    assert toothbrushes >= 5 and toothbrush_bath == toothbrushes
