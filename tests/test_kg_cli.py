"""grip kg build / explain / show, end to end through the CLI entry point."""

import pytest

from runtime.cli import main
from runtime.planning.cooccurrence import CooccurrenceGraph


@pytest.fixture
def labels_kg(tmp_path, capsys):
    scenes = tmp_path / "scenes.txt"
    scenes.write_text("bed, backpack, book\nbed, backpack\nchair, laptop, backpack\n"
                      "couch, tv, remote\ncouch, remote, book\n")
    out = tmp_path / "kg.json"
    assert main(["kg", "build", "--labels-file", str(scenes), "--out", str(out)]) == 0
    return out


def test_build_from_labels_file(labels_kg, capsys):
    g = CooccurrenceGraph.load(str(labels_kg))
    assert g.num_scenes == 5 and g.co_freq("bed", "backpack") == 2
    assert g.provenance["source"] == "labels file"
    assert "modularity Q" in capsys.readouterr().out


def test_explain_prints_ranked_chains_with_weights(labels_kg, capsys):
    assert main(["kg", "explain", "backpack", "--from", "remote", "--kg", str(labels_kg),
                 "--top", "2"]) == 0
    out = capsys.readouterr().out
    assert "Relay chains from remote to backpack" in out
    assert "#1 score" in out and "#2 score" in out and "#3" not in out
    assert "#1 score 3.000, 3 relays: remote -(1.000)-> couch -(0.500)-> book -(0.500)-> bed "\
           "-(1.000)-> backpack" in out


def test_explain_resolves_everyday_words_and_suggests(labels_kg, capsys):
    assert main(["kg", "explain", "rucksack", "--from", "sofa", "--kg", str(labels_kg)]) == 0
    assert "from couch to backpack" in capsys.readouterr().out
    assert main(["kg", "explain", "bakpak", "--kg", str(labels_kg)]) in (0, 1)
    assert main(["kg", "explain", "refrigerator", "--kg", str(labels_kg)]) == 1
    err = capsys.readouterr().err
    assert "unknown object 'refrigerator'" in err
    assert main(["kg", "explain", "tvv", "--kg", str(labels_kg)]) == 1
    assert "did you mean: 'tv'" in capsys.readouterr().err


def test_build_from_scene_files_and_seeds(tmp_path, capsys):
    from drivers.sim.generator import generate_scene
    from drivers.sim.scene import save_scene
    paths = []
    for seed in (3, 4):
        p = tmp_path / ("s%d.json" % seed)
        save_scene(generate_scene(seed), str(p))
        paths.append(str(p))
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["kg", "build", "--scenes"] + paths + ["--out", str(a)]) == 0
    assert main(["kg", "build", "--seeds", "3-4", "--out", str(b)]) == 0
    ga, gb = CooccurrenceGraph.load(str(a)), CooccurrenceGraph.load(str(b))
    assert ga.labels == gb.labels and (ga.weights() == gb.weights()).all()
    assert gb.provenance["seeds"] == [3, 4] and gb.provenance["unit"] == "room"
    assert main(["kg", "show", "--kg", str(b)]) == 0
    assert "clusters, modularity Q" in capsys.readouterr().out


def test_build_errors_are_clear(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["kg", "build", "--scenes", str(bad), "--out", str(tmp_path / "o.json")]) == 1
    assert "--scenes %s" % bad in capsys.readouterr().err
    assert main(["kg", "build", "--seeds", "9-3", "--out", str(tmp_path / "o.json")]) == 1
    assert "--seeds: got '9-3'" in capsys.readouterr().err
    assert main(["kg", "explain", "cup", "--kg", str(tmp_path / "none.json")]) == 1
    assert "no such knowledge-graph file" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


def test_scene_prints_a_saved_graph_and_grounds(tmp_path, capsys):
    from runtime.memory.dovsg import SceneGraph
    from runtime.memory.layer import load_vocabulary
    from runtime.memory.store import SceneGraphStore
    from runtime.config import Settings
    from runtime.types import ObjectObservation
    g = SceneGraph(load_vocabulary(Settings()))
    g.update([ObjectObservation("cup", 0.9, (0.0, 0.0, 0.8), 0.1, 0.0),
              ObjectObservation("dining table", 0.9, (0.05, 0.0, 0.38), 0.1, 0.0),
              ObjectObservation("cup", 0.9, (3.0, 0.0, 0.05), 0.1, 0.0)], 0.0)
    path = str(tmp_path / "sg.json")
    SceneGraphStore(path).save(g)
    assert main(["kg", "scene", path, "--ground", "the mug on the table"]) == 0
    out = capsys.readouterr().out
    assert "3 nodes" in out and "on-top-of" in out
    assert "-> #1 cup" in out
    (tmp_path / "bad.json").write_text("{")
    assert main(["kg", "scene", str(tmp_path / "bad.json")]) == 1
    assert "not valid JSON" in capsys.readouterr().err
