"""Co-occurrence knowledge graph: weights, online updates, clustering, file format."""
import json
import os

import numpy as np
import pytest

from runtime.planning.cooccurrence import (CooccurrenceGraph, KnowledgeGraphError,
                                           UnknownLabelError, parse_labels_file,
                                           scene_label_sets)

SCENES = [
    ["cup", "sink", "refrigerator", "oven", "cup"],   # duplicates count once per scene
    ["cup", "dining table", "chair"],
    ["couch", "tv", "remote"],
    ["couch", "remote", "book"],
    ["bed", "book", "clock"],
    ["cup", "refrigerator", "oven"],
]


def test_weights_are_cofreq_over_max_cofreq_by_hand():
    g = CooccurrenceGraph.from_scenes(SCENES)
    assert g.num_scenes == 6
    # hand counts: cup&refrigerator: scenes 0 and 5; cup&oven 0,5; couch&remote 2,3
    assert g.co_freq("cup", "refrigerator") == 2
    assert g.co_freq("couch", "remote") == 2
    assert g.co_freq("cup", "chair") == 1
    assert g.co_freq("cup", "couch") == 0
    assert g.max_co_freq == 2
    assert g.weight("cup", "refrigerator") == 1.0
    assert g.weight("refrigerator", "cup") == 1.0
    assert g.weight("cup", "chair") == 0.5
    assert g.weight("book", "clock") == 0.5
    assert g.weight("cup", "couch") == 0.0
    assert g.scene_count("cup") == 3
    w = g.weights()
    assert np.allclose(w, w.T) and np.all(np.diag(w) == 0) and w.max() == 1.0
    assert "co_freq 2 / max co_freq 2 = 1.000" in g.explain_weight("cup", "oven")
    assert g.neighbours("oven") == [("cup", 1.0), ("refrigerator", 1.0), ("sink", 0.5)]


def test_observe_scene_updates_online_and_renormalises():
    g = CooccurrenceGraph.from_scenes(SCENES)
    g.observe_scene(["cup", "refrigerator", "backpack"])    # a new label grows the graph
    assert "backpack" in g and g.labels == sorted(g.labels)
    assert g.co_freq("cup", "refrigerator") == 3 and g.max_co_freq == 3
    assert g.weight("cup", "refrigerator") == 1.0
    assert g.weight("cup", "oven") == pytest.approx(2 / 3)
    assert g.weight("backpack", "cup") == pytest.approx(1 / 3)
    assert g.num_scenes == 7 and g.online_scenes == 1
    with pytest.raises(KnowledgeGraphError, match="non-empty label"):
        g.observe_scene(["cup", ""])


def test_unknown_label_suggests_close_ones():
    g = CooccurrenceGraph.from_scenes(SCENES)
    with pytest.raises(UnknownLabelError) as e:
        g.weight("refrigerater", "cup")
    assert "refrigerator" in str(e.value) and e.value.suggestions[0] == "refrigerator"


def _paper_modularity(w, membership):
    """Q = 1/2m sum_ij (w_ij - d_i d_j / 2m) delta(c_i, c_j), written from the paper."""
    d = w.sum(axis=1)
    two_m = w.sum()  # sum over ordered pairs = 2m
    same = membership[:, None] == membership[None, :]
    return float(((w - np.outer(d, d) / two_m) * same).sum() / two_m)


def test_modularity_matches_paper_formula_and_separates_rooms():
    g = CooccurrenceGraph.from_scenes(SCENES)
    c = g.clusters()
    member = np.array([c.cluster_of(l) for l in g.labels])
    assert (member >= 0).all()
    assert c.modularity == pytest.approx(_paper_modularity(g.weights(), member), abs=1e-12)
    assert c.modularity > 0.3
    kitchen = {"cup", "sink", "refrigerator", "oven", "dining table", "chair"}
    assert len({c.cluster_of(l) for l in kitchen}) == 1
    assert c.cluster_of("couch") != c.cluster_of("cup")
    assert "modularity Q" in c.explain()
    # another partition gives the paper's value as well (not just Louvain's own)
    alt = np.arange(len(g.labels)) % 2
    from networkx.algorithms.community import modularity
    parts = [{l for l, m in zip(g.labels, alt) if m == k} for k in (0, 1)]
    assert modularity(g.to_networkx(), parts, weight="weight") == pytest.approx(
        _paper_modularity(g.weights(), alt), abs=1e-12)


def test_clustering_is_deterministic():
    a = CooccurrenceGraph.from_scenes(SCENES).clusters()
    b = CooccurrenceGraph.from_scenes(list(reversed(SCENES))).clusters()
    assert a == b


def test_save_load_roundtrip(tmp_path):
    g = CooccurrenceGraph.from_scenes(SCENES, provenance={"source": "test", "seeds": [1, 2]})
    g.observe_scene(["cup", "sink"])
    path = str(tmp_path / "kg.json")
    g.save(path)
    h = CooccurrenceGraph.load(path)
    assert h.labels == g.labels and h.num_scenes == g.num_scenes
    assert np.array_equal(h.weights(), g.weights())
    assert h.provenance["seeds"] == [1, 2] and h.online_scenes == 1
    d = json.load(open(path))
    assert d["format"] == "grip-cooccurrence" and d["version"] == 1
    assert d["clustering"]["modularity"] == pytest.approx(g.clusters().modularity)
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.update(version=99), "newer GRIP-R"),
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d["pairs"].append(["cup", "ghost", 1]), "labels listed"),
    (lambda d: d["pairs"].append(["couch", "cup", 7]), r"pairs\[\d+\].*count in \[1, 2\]"),
    (lambda d: d["label_counts"].update(cup=-1), r"label_counts\['cup'\]"),
    (lambda d: d.update(labels="cup"), "labels"),
])
def test_bad_files_are_rejected_with_the_reason(tmp_path, mutate, match):
    d = CooccurrenceGraph.from_scenes(SCENES).to_dict()
    mutate(d)
    p = tmp_path / "kg.json"
    p.write_text(json.dumps(d))
    with pytest.raises(KnowledgeGraphError, match=match):
        CooccurrenceGraph.load(str(p))


def test_corrupt_and_missing_files(tmp_path):
    p = tmp_path / "kg.json"
    p.write_text('{"format": "grip-cooc')
    with pytest.raises(KnowledgeGraphError, match="not valid JSON"):
        CooccurrenceGraph.load(str(p))
    with pytest.raises(KnowledgeGraphError, match="grip kg build"):
        CooccurrenceGraph.load(str(tmp_path / "missing.json"))


def test_labels_file(tmp_path):
    p = tmp_path / "scenes.txt"
    p.write_text("# kitchen\ncup, sink ,oven\n\ncouch,tv\n")
    assert parse_labels_file(str(p)) == [["cup", "sink", "oven"], ["couch", "tv"]]
    p.write_text("cup,,sink\n")
    with pytest.raises(KnowledgeGraphError, match=":1: empty label"):
        parse_labels_file(str(p))


class _Obj:
    def __init__(self, label, room):
        self.label, self.room = label, room


class _Scene:
    def __init__(self, objs):
        self.objects = [_Obj(l, r) for l, r in objs]


def test_scene_label_sets_per_room_and_vocabulary_filter():
    s = _Scene([("cup", "k"), ("oven", "k"), ("couch", "l"), ("counter", "k"), ("cup", "k")])
    assert scene_label_sets(s) == [["counter", "cup", "oven"], ["couch"]]
    assert scene_label_sets(s, vocabulary={"cup", "oven", "couch"}) == [["cup", "oven"],
                                                                        ["couch"]]
    assert scene_label_sets(s, unit="apartment") == [["couch", "counter", "cup", "oven"]]
    with pytest.raises(KnowledgeGraphError, match="unit"):
        scene_label_sets(s, unit="floor")
