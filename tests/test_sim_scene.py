"""Scene JSON format: round trips, atomic saves, and precise validation errors."""
import copy
import json
import os

import pytest

from drivers.sim.coco import COCO_ID
from drivers.sim.generator import generate_scene
from drivers.sim.scene import (FURNITURE_KINDS, Scene, SceneError, load_scene, save_scene)


@pytest.fixture(scope="module")
def doc():
    return generate_scene(4).to_dict()


def test_round_trip_is_exact(doc, tmp_path):
    scene = Scene.from_dict(doc)
    assert scene.to_dict() == doc
    path = str(tmp_path / "s.json")
    save_scene(scene, path)
    again = load_scene(path)
    assert again.to_json() == scene.to_json()
    assert [o.label for o in again.objects] == [o.label for o in scene.objects]
    # Atomic write leaves no temp files behind.
    assert os.listdir(str(tmp_path)) == ["s.json"]


def test_interface_fields(doc):
    scene = Scene.from_dict(doc)
    o = scene.objects[0]
    assert isinstance(o.id, str) and o.label in COCO_ID and len(o.position) == 3
    assert len(o.size) == 3 and isinstance(o.yaw, float)
    assert o.room in {r.id for r in scene.rooms}
    assert all(r.type and len(r.polygon) >= 3 for r in scene.rooms)
    for f in scene.furniture:
        assert f.kind in FURNITURE_KINDS and f.kind not in COCO_ID


def _bad(doc, path_expected, mutate):
    d = copy.deepcopy(doc)
    mutate(d)
    with pytest.raises(SceneError) as ei:
        Scene.from_dict(d)
    assert ei.value.path == path_expected, str(ei.value)
    return str(ei.value)


def test_bad_label_names_the_path_and_suggests(doc):
    msg = _bad(doc, "objects[2].label", lambda d: d["objects"][2].update(label="sofa"))
    assert "COCO" in msg and "'sofa'" in msg


def test_close_label_suggestion(doc):
    msg = _bad(doc, "objects[0].label", lambda d: d["objects"][0].update(label="tv monitor"))
    assert "e.g. 'tv'" in msg or "e.g." in msg


def test_furniture_cannot_pose_as_coco(doc):
    if not doc["furniture"]:
        pytest.skip("no furniture")
    msg = _bad(doc, "furniture[0].kind", lambda d: d["furniture"][0].update(kind="chair"))
    assert "COCO things belong in objects" in msg


def test_errors_name_their_json_path(doc):
    _bad(doc, "version", lambda d: d.update(version=2))
    _bad(doc, "format", lambda d: d.update(format="other"))
    _bad(doc, "rooms[1].type", lambda d: d["rooms"][1].update(type="garage"))
    _bad(doc, "objects[1].size[2]", lambda d: d["objects"][1]["size"].__setitem__(2, -1.0))
    _bad(doc, "objects[1].position[0]",
         lambda d: d["objects"][1]["position"].__setitem__(0, float("nan")))
    _bad(doc, "objects[0].room", lambda d: d["objects"][0].update(room="r99"))
    _bad(doc, "objects[0].support", lambda d: d["objects"][0].update(support="nope"))
    _bad(doc, "objects[3].shape", lambda d: d["objects"][3].update(shape="sphere"))
    _bad(doc, "walls[0].thickness", lambda d: d["walls"][0].update(thickness=0))
    _bad(doc, "doorways[0].rooms[1]", lambda d: d["doorways"][0].update(rooms=["r0", "x"]))
    _bad(doc, "objects[0].colour", lambda d: d["objects"][0].update(colour="red"))
    _bad(doc, "outline", lambda d: d.update(outline=[[0, 0], [1, 1]]))


def test_missing_key(doc):
    def drop(d):
        del d["objects"][0]["position"]
    msg = _bad(doc, "objects[0].position", drop)
    assert "missing" in msg


def test_duplicate_ids_and_support_cycles(doc):
    _bad(doc, "objects[1].id", lambda d: d["objects"][1].update(id=d["objects"][0]["id"]))

    def cycle(d):
        a, b = d["objects"][0], d["objects"][1]
        a["support"], b["support"] = b["id"], a["id"]
    msg = _bad(doc, "objects[0].support", cycle)
    assert "cycle" in msg


def test_body_through_floor_and_outside_room(doc):
    _bad(doc, "objects[0].position[2]", lambda d: d["objects"][0]["position"].__setitem__(2, 0.0))
    _bad(doc, "objects[0].position",
         lambda d: d["objects"][0]["position"].__setitem__(0, 1000.0))


def test_load_errors(tmp_path):
    with pytest.raises(SceneError, match="an existing scene file"):
        load_scene(str(tmp_path / "missing.json"))
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(SceneError, match="valid JSON"):
        load_scene(str(p))
    p.write_text(json.dumps([1, 2]))
    with pytest.raises(SceneError, match="an object with keys"):
        load_scene(str(p))
