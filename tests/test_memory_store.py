"""Scene-graph persistence: versioned JSON, atomic writes, bad files never overwritten."""
import json
import os

import numpy as np
import pytest

from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.evidence import ViewCone
from runtime.memory.store import SceneGraphFileError, SceneGraphStore
from runtime.types import ObjectObservation
from symbolic_fixtures import trigram_vocabulary

VOCAB = trigram_vocabulary()


def _graph():
    g = SceneGraph(VOCAB, SceneGraphParams(half_life_s=100.0))
    g.add_region("k", "kitchen", [(-2, -2), (2, -2), (2, 2), (-2, 2)])
    g.update([ObjectObservation("cup", 0.9, (0.0, 0.0, 0.8), 0.1, 0.0),
              ObjectObservation("dining table", 0.9, (0.0, 0.05, 0.4), 0.1, 0.0)], 0.0,
             ViewCone(-1.0, 0.0, 0.0, 1.0, 3.0))
    g.update([ObjectObservation("cup", 0.7, (0.1, 0.0, 0.8), 0.1, 1.0)], 1.0,
             ViewCone(-1.0, 0.0, 0.0, 1.0, 3.0))
    return g


def test_roundtrip_preserves_everything(tmp_path):
    g = _graph()
    store = SceneGraphStore(str(tmp_path / "sg" / "graph.json"))
    store.save(g)
    h = store.load(VOCAB)
    assert sorted(h.nodes) == sorted(g.nodes) and h.next_id == g.next_id
    for i in g.nodes:
        a, b = g.nodes[i], h.nodes[i]
        assert a.label == b.label and np.allclose(a.position, b.position)
        assert np.allclose(a.embedding, b.embedding) and a.count == b.count
        assert g.confidence(a) == pytest.approx(h.confidence(b))
    assert [(e.src, e.relation, e.dst) for e in h.edges()] == \
        [(e.src, e.relation, e.dst) for e in g.edges()]
    assert h.evidence.to_dict() == g.evidence.to_dict()
    assert h.evidence.negative("backpack", 0.5, 0.0) == g.evidence.negative("backpack", 0.5, 0.0)
    assert h.evidence.looked(0.5, 0.0) == 2
    assert h.params.half_life_s == 100.0
    assert h.ground("the cup on the table").node.label == "cup"
    assert not [f for f in os.listdir(tmp_path / "sg") if f.endswith(".tmp")]
    d = json.load(open(store.path))
    assert d["format"] == "grip-dovsg" and d["version"] == 1 and d["edges"]


@pytest.mark.parametrize("content,match", [
    ('{"format": "grip-dovsg", "version": 1, "nod', "not valid JSON"),
    ('[1, 2]', "format"),
    ('{"format": "grip-dovsg", "version": 7}', "version 7 is newer"),
    ('{"format": "grip-dovsg", "version": 1, "stamp": 0}', "missing field"),
])
def test_bad_files_raise_and_are_never_overwritten(tmp_path, content, match):
    path = tmp_path / "graph.json"
    path.write_text(content)
    store = SceneGraphStore(str(path))
    with pytest.raises(SceneGraphFileError, match=match):
        store.load(VOCAB)
    g, note = store.load_or_new(VOCAB)
    assert not g.nodes and "memory only" in note
    with pytest.raises(SceneGraphFileError, match="not saving"):
        store.save(_graph())
    assert path.read_text() == content            # nothing lost
    with pytest.raises(SceneGraphFileError, match="still there"):
        store.unblock()
    os.rename(str(path), str(path) + ".bad")
    store.unblock()
    store.save(_graph())
    assert store.load(VOCAB).nodes


def test_malformed_node_is_named(tmp_path):
    d = _graph().to_dict()
    d["nodes"][0]["position"] = [0.0, "x"]
    path = tmp_path / "g.json"
    path.write_text(json.dumps(d))
    with pytest.raises(SceneGraphFileError, match=r"malformed content: nodes\[0\]: could not"):
        SceneGraphStore(str(path)).load(VOCAB)


def test_missing_file_starts_fresh(tmp_path):
    store = SceneGraphStore(str(tmp_path / "none.json"))
    g, note = store.load_or_new(VOCAB)
    assert not g.nodes and "new" in note
    store.save(g)
    assert store.load(VOCAB).next_id == 1
