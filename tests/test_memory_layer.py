"""SymbolicLayer wiring from the settings: shipped KG and vocabulary, tolerant startup."""
import dataclasses

from runtime.config import Settings
from runtime.memory.layer import SymbolicLayer
from runtime.types import ObjectObservation


def _settings(sg_path=None, **planning):
    s = Settings()
    s = dataclasses.replace(s, planning=dataclasses.replace(s.planning, **planning))
    if sg_path is not None:
        s = dataclasses.replace(s, memory=dataclasses.replace(s.memory, path=sg_path))
    return s


def test_defaults_load_the_shipped_graph_and_vocabulary():
    SymbolicLayer.warmup()
    layer = SymbolicLayer.from_settings(_settings())
    assert layer.kg.provenance["split"] == "train" and "backpack" in layer.kg
    chains = layer.chains("backpack", "bed")
    assert chains and chains[0].goal == "backpack" and len(chains) == layer.planner.top_k
    assert layer.vocab.similarity("couch", "couch") > 0.99
    assert layer.save() is False                     # no memory.path: memory only


def test_missing_kg_and_bad_scene_graph_do_not_stop_startup(tmp_path):
    bad = tmp_path / "sg.json"
    bad.write_text("{broken")
    layer = SymbolicLayer.from_settings(_settings(kg_path=str(tmp_path / "none.json"),
                                                  sg_path=str(bad)))
    assert len(layer.kg) > 0 and layer.kg.num_scenes == 0
    assert layer.chains("backpack") == []
    layer.observe([ObjectObservation("cup", 0.9, (1.0, 0.0, 0.8), 0.1, 0.0)], 0.0)
    assert layer.save() is False and bad.read_text() == "{broken"


def test_scene_graph_survives_a_restart(tmp_path):
    path = str(tmp_path / "sg.json")
    a = SymbolicLayer.from_settings(_settings(sg_path=path))
    a.observe([ObjectObservation("bed", 0.9, (1.0, 1.0, 0.3), 0.1, 0.0)], 0.0)
    assert a.save()
    b = SymbolicLayer.from_settings(_settings(sg_path=path))
    assert [n.label for n in b.graph.nodes.values()] == ["bed"]
    rep = b.validate(["bed"], (0.0, 0.0), goal="backpack")
    assert rep.decisions[0].ok and rep.decisions[0].grounded
    b.learn_scene(["bed", "backpack"])
    assert b.kg.online_scenes == 1


def test_learn_from_graph_counts_a_room_as_a_scene():
    layer = SymbolicLayer.from_settings(_settings())
    before = layer.kg.co_freq("bed", "backpack")
    layer.graph.add_region("b1", "bedroom", [(0, 0), (3, 0), (3, 3), (0, 3)])
    layer.observe([ObjectObservation("bed", 0.9, (1.0, 1.0, 0.3), 0.1, 0.0),
                   ObjectObservation("backpack", 0.9, (1.5, 1.0, 0.2), 0.1, 0.0),
                   ObjectObservation("tv", 0.9, (5.0, 1.0, 0.8), 0.1, 0.0)], 0.0)
    assert layer.learn_from_graph("b1") == ["backpack", "bed"]
    assert layer.kg.co_freq("bed", "backpack") == before + 1
    assert layer.kg.online_scenes == 1
    import pytest
    with pytest.raises(ValueError, match="region 'k9'"):
        layer.learn_from_graph("k9")
