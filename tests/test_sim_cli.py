"""grip sim scene / view / splits end to end (in process)."""
import json

import cv2
import pytest

from drivers.sim.generator import generate_scene
from runtime.cli import main


def test_scene_png_and_json(tmp_path, capsys):
    png, js = str(tmp_path / "s.png"), str(tmp_path / "s.json")
    assert main(["sim", "scene", "--seed", "3", "--png", png, "--json", js]) == 0
    img = cv2.imread(png)
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 200
    with open(js) as fh:
        assert json.load(fh) == generate_scene(3).to_dict()
    # Reading the JSON back gives the same scene.
    js2 = str(tmp_path / "again.json")
    assert main(["sim", "scene", "--scene", js, "--json", js2, "--png",
                 str(tmp_path / "g.png"), "--grid"]) == 0
    assert open(js).read() == open(js2).read()
    assert "wrote" in capsys.readouterr().out


def test_view_writes_the_camera_picture(tmp_path, capsys):
    scene = generate_scene(3)
    from drivers.sim.groundtruth import GroundTruth
    p = GroundTruth(scene).sample_start_poses(1, seed=0)[0]
    png = str(tmp_path / "v.png")
    assert main(["sim", "view", "--seed", "3", "--pose", "%f,%f,%f" % (p.x, p.y, p.theta),
                 "--png", png, "--width", "320", "--height", "240",
                 "--topdown", str(tmp_path / "t.png")]) == 0
    img = cv2.imread(png)
    assert img.shape == (240, 320, 3)
    assert cv2.imread(str(tmp_path / "t.png")) is not None
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["sim", "view", "--seed", "3", "--pose", "1,2", "--png", "x.png"], "expected X,Y,THETA"),
    (["sim", "view", "--seed", "3", "--pose", "a,b,c", "--png", "x.png"], "as numbers"),
    (["sim", "view", "--seed", "3", "--pose", "100,1,0", "--png", "x.png"], "outside"),
    (["sim", "scene", "--seed", "3"], "nothing to do"),
    (["sim", "scene", "--scene", "/nonexistent.json", "--json", "x.json"], "existing scene"),
])
def test_bad_input_is_reported(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    assert message in capsys.readouterr().err


def test_view_in_an_obstacle_warns_but_renders(tmp_path, capsys):
    scene = generate_scene(3)
    couch = scene.objects_with_label("couch")[0]
    png = str(tmp_path / "v.png")
    assert main(["sim", "view", "--seed", "3", "--pose", "%f,%f,0" % couch.position[:2],
                 "--png", png]) == 0
    assert "warning" in capsys.readouterr().err
    assert cv2.imread(png) is not None


def test_splits(capsys):
    assert main(["sim", "splits"]) == 0
    out = capsys.readouterr().out
    assert "train seeds    0 ..   74  (75 scenes)" in out and "(30 scenes)" in out
