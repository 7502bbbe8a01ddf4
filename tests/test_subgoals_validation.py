"""Subgoal validation: grounding, Reachable on a grid, redundancy; every decision explained."""
import math

import numpy as np
import pytest

from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.evidence import ViewCone
from runtime.planning.subgoals import SubgoalValidator
from runtime.types import ObjectObservation
from symbolic_fixtures import GridOracle, trigram_vocabulary

VOCAB = trigram_vocabulary()


def _world():
    """A 6 x 4 m flat (0.1 m cells) split by a wall at x = 3 m; the robot is at (1, 2).

    The bed stands in a sealed pocket on the left side, the couch beyond the wall."""
    occ = np.zeros((40, 60), bool)
    occ[:, 30] = True                           # wall, no door
    occ[25:36, 40:52] = False
    occ[5:16, 5] = occ[5:16, 15] = True         # a pocket around (1.0, 1.0) ..
    occ[5, 5:16] = occ[15, 5:16] = True
    g = SceneGraph(VOCAB, SceneGraphParams(half_life_s=0.0))
    g.update([ObjectObservation("chair", 0.9, (2.0, 3.0, 0.45), 0.1, 0.0),
              ObjectObservation("bed", 0.9, (1.0, 1.0, 0.3), 0.1, 0.0),
              ObjectObservation("couch", 0.9, (4.5, 3.0, 0.4), 0.1, 0.0),
              ObjectObservation("tv", 0.2, (2.5, 0.5, 0.8), 0.1, 0.0)], 0.0)
    return g, GridOracle(occ, 0.1)


def test_unreachable_anchor_is_rejected_at_the_spatial_stage():
    g, grid = _world()
    v = SubgoalValidator(g, grid, VOCAB, min_confidence=0.3, epsilon=0.3)
    rep = v.validate(["chair", "couch", "bed"], robot_xy=(1.0, 2.0), goal="backpack")
    got = {d.anchor: (d.status, d.stage) for d in rep.decisions}
    assert got == {"chair": ("accepted", "passed"), "couch": ("rejected", "spatial"),
                   "bed": ("rejected", "spatial")}
    assert rep.labels == ["chair"]
    assert grid.queries[0] == ((2.0, 3.0), 0.3, (1.0, 2.0))   # the Protocol's arguments
    assert "no free cell within 0.30 m" in rep.explain()
    # a wider epsilon reaches the bed from outside its pocket
    rep = SubgoalValidator(g, grid, VOCAB, epsilon=0.8).validate(["bed"], (1.0, 2.0))
    assert rep.decisions[0].ok and rep.decisions[0].reachable


def test_second_instance_is_tried_when_the_first_is_unreachable():
    g, grid = _world()
    g.update([ObjectObservation("couch", 0.5, (2.0, 1.8, 0.4), 0.1, 1.0)], 1.0)
    d = SubgoalValidator(g, grid, VOCAB, epsilon=0.3).validate(["couch"], (1.0, 2.0)) \
        .decisions[0]
    assert d.ok and d.position[0] == pytest.approx(2.0) and "after 1 unreachable" in d.reason


def test_grounding_stage_low_confidence_unknown_and_expected():
    g, grid = _world()
    v = SubgoalValidator(g, grid, VOCAB, min_confidence=0.3)
    rep = v.validate(["tv", "refrigerator", "flux capacitor"], (1.0, 2.0),
                     expected={"refrigerator"})
    tv, fridge, bogus = rep.decisions
    assert (tv.status, tv.stage) == ("rejected", "grounding") and "0.20 < 0.30" in tv.reason
    assert fridge.ok and fridge.expected and not fridge.grounded and fridge.reachable is None
    assert (bogus.status, bogus.stage, bogus.label) == ("rejected", "grounding", None)
    rep = v.validate(["oven"], (1.0, 2.0), expected={"refrigerator"})
    assert rep.decisions[0].stage == "grounding" and "not expected" in rep.decisions[0].reason


def test_faded_by_negative_evidence_is_not_trusted():
    g = SceneGraph(VOCAB, SceneGraphParams(half_life_s=0.0, miss_factor=0.5))
    g.update([ObjectObservation("backpack", 0.8, (2.0, 0.0, 0.2), 0.1, 0.0)], 0.0)
    view = ViewCone(0.0, 0.0, 0.0, math.radians(60), 4.0)
    for t in (1.0, 2.0):
        g.update([], t, view)
    d = SubgoalValidator(g, None, VOCAB, min_confidence=0.3).validate(["backpack"], (0, 0)) \
        .decisions[0]
    assert not d.ok and "missed 2 times" in d.reason


def test_redundant_anchors_are_filtered():
    g, grid = _world()
    g.update([ObjectObservation("chair", 0.9, (2.0, 2.5, 0.45), 0.1, 0.0)], 0.0)
    v = SubgoalValidator(g, grid, VOCAB, redundancy_similarity=0.9)
    # "seat" is a synonym of chair, "chair" twice, and "dining table" vs goal "table"
    rep = v.validate(["chair", "seat", "chair", "dining table"], (1.0, 2.0), goal="table")
    st = [(d.anchor, d.status, d.stage) for d in rep.decisions]
    assert st[0] == ("chair", "accepted", "passed")
    assert st[1] == ("seat", "rejected", "redundancy")
    assert st[2] == ("chair", "rejected", "redundancy")
    assert st[3] == ("dining table", "rejected", "redundancy")
    assert "equivalent to the goal dining table" in rep.decisions[3].reason
    assert "same scene-graph node #1 as chair" in rep.decisions[1].reason
    # unseen anchors have no node: label similarity decides (fridge is a refrigerator)
    rep = v.validate(["refrigerator", "fridge", "oven"], (1.0, 2.0))
    assert [d.status for d in rep.decisions] == ["accepted", "rejected", "accepted"]
    assert "equivalent to earlier anchor refrigerator (similarity 1.00" in \
        rep.decisions[1].reason


def test_without_a_grid_grounded_anchors_pass_unverified():
    g, _ = _world()
    d = SubgoalValidator(g, None, VOCAB).validate(["couch"], (1.0, 2.0)).decisions[0]
    assert d.ok and d.reachable is None and "no grid" in d.reason
