"""Subgoal validation and grounding with the real SemanticGrid and the shipped vocabulary."""
import pytest

from runtime.config import MappingConfig
from runtime.mapping.grid import SemanticGrid
from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.perception.vocabulary import Vocabulary
from runtime.planning.subgoals import SubgoalValidator
from runtime.types import ObjectObservation


@pytest.fixture(scope="module")
def vocab():
    return Vocabulary.load()        # models/coco.names + models/label_embeddings.npz


def _grid():
    """6 x 4 m, 5 cm cells, all known free; a doorless wall at x = 3 m; a closed box
    around (1, 1) holding the bed."""
    g = SemanticGrid(MappingConfig(size=6.0), origin=(0.0, 0.0))
    g.logodds[:, :] = -4.0
    g.logodds[80:, :] = 4.0                         # y >= 4 m: outside the flat
    g.logodds[:, 60] = 4.0                          # the wall at x = 3.0 m
    g.logodds[10:31, 10] = g.logodds[10:31, 30] = 4.0
    g.logodds[10, 10:31] = g.logodds[30, 10:31] = 4.0
    g.version += 1                                  # cells edited directly
    return g


def _graph(vocab):
    sg = SceneGraph(vocab, SceneGraphParams(half_life_s=0.0))
    sg.update([ObjectObservation("chair", 0.9, (2.0, 3.0, 0.45), 0.1, 0.0),
               ObjectObservation("bed", 0.9, (1.0, 1.0, 0.3), 0.1, 0.0),
               ObjectObservation("couch", 0.9, (4.5, 3.0, 0.4), 0.1, 0.0)], 0.0)
    return sg


def test_reachable_through_the_real_grid(vocab):
    grid = _grid()
    assert grid.reachable((2.0, 3.0), 0.3, (1.0, 2.0))
    v = SubgoalValidator(_graph(vocab), grid, vocab, min_confidence=0.3, epsilon=0.3)
    rep = v.validate(["chair", "sofa", "bed"], robot_xy=(1.0, 2.0), goal="backpack")
    assert [(d.label, d.status, d.stage) for d in rep.decisions] == [
        ("chair", "accepted", "passed"), ("couch", "rejected", "spatial"),
        ("bed", "rejected", "spatial")]


def test_redundancy_with_minilm_similarity(vocab):
    v = SubgoalValidator(_graph(vocab), _grid(), vocab, redundancy_similarity=0.9)
    rep = v.validate(["refrigerator", "fridge", "oven"], (1.0, 2.0))
    assert [d.status for d in rep.decisions] == ["accepted", "rejected", "accepted"]
    assert vocab.similarity("refrigerator", "oven") < 0.9


def test_relational_grounding_with_minilm(vocab):
    sg = SceneGraph(vocab, SceneGraphParams(ground_alpha=0.6))
    sg.update([ObjectObservation("cup", 0.9, (0.0, 0.0, 0.8), 0.1, 0.0),
               ObjectObservation("dining table", 0.9, (0.05, 0.0, 0.38), 0.1, 0.0),
               ObjectObservation("cup", 0.9, (3.0, 0.0, 0.05), 0.1, 0.0),
               ObjectObservation("chair", 0.9, (3.5, 0.0, 0.45), 0.1, 0.0)], 0.0)
    on_table = sg.ground("the mug on the table")
    assert on_table.node.label == "cup" and on_table.node.position[2] > 0.5
    by_chair = sg.ground("the cup next to the chair")
    assert by_chair.node.label == "cup" and by_chair.node.position[2] < 0.5
