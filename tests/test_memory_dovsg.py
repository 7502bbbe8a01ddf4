"""DovSG: matching, adding, pruning, negative evidence, relations and grounding."""
import math

import numpy as np
import pytest

from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.evidence import ViewCone
from runtime.memory.query import parse_query
from runtime.memory.relations import compute_relations, rho
from runtime.types import ObjectObservation
from symbolic_fixtures import trigram_vocabulary

VOCAB = trigram_vocabulary()


def obs(label, x, y, z=0.4, score=0.8, sigma=0.1, stamp=0.0):
    return ObjectObservation(label, score, (x, y, z), sigma, stamp)


def graph(**kw):
    return SceneGraph(VOCAB, SceneGraphParams(**kw))


def test_sim_formula_by_hand():
    g = graph(match_lambda=0.5, match_epsilon=0.5)
    g.update([obs("cup", 1.0, 0.0)], 0.0)
    nid = next(iter(g.nodes))
    cos = float(VOCAB.embedding("cup") @ VOCAB.embedding("bowl"))
    s = g.similarity_matrix([obs("cup", 1.2, 0.0), obs("cup", 3.0, 0.0),
                             obs("bowl", 1.1, 0.0)], [nid])
    assert s[0, 0] == pytest.approx(0.5 * 1.0 + 0.5 * 1.0, abs=1e-6)   # same label, near
    assert s[0, 1] == pytest.approx(0.5 * 1.0 + 0.5 * 0.0, abs=1e-6)   # same label, far
    assert s[0, 2] == pytest.approx(0.5 * cos + 0.5 * 1.0, abs=1e-6)   # other label, near


def test_update_matches_adds_and_fuses_position():
    g = graph()
    r0 = g.update([obs("cup", 1.0, 0.0, sigma=0.2), obs("chair", 3.0, 1.0)], 0.0)
    assert len(r0.added) == 2 and not r0.matched
    cup = g.find("cup")[0]
    # the same cup seen again 0.2 m away with the same sigma: matched, averaged position
    r1 = g.update([obs("cup", 1.2, 0.0, sigma=0.2), obs("bowl", 1.1, 0.0)], 1.0)
    assert [m[0] for m in r1.matched] == [cup.id]
    assert len(r1.added) == 1 and g.nodes[r1.added[0]].label == "bowl"  # not merged
    assert cup.position[0] == pytest.approx(1.1)           # equal variances: the mean
    assert cup.variance == pytest.approx(0.02)             # 0.04 * 0.04 / 0.08
    assert cup.count == 2 and cup.first_seen == 0.0 and cup.last_seen == 1.0
    # noisy-or of two 0.8 sightings, the first decayed over 1 s of the 600 s half-life
    assert cup.confidence == pytest.approx(1 - (1 - 0.8 * 0.5 ** (1 / 600)) * 0.2)
    # a far detection of the same label is another instance
    r2 = g.update([obs("cup", 4.0, 4.0)], 2.0)
    assert r2.added and len(g.find("cup")) == 2
    assert "matched" in r1.explain() and "added" in r2.explain()


def test_one_to_one_matching_prefers_the_closest():
    g = graph()
    g.update([obs("chair", 0.0, 0.0), obs("chair", 0.6, 0.0)], 0.0)
    a, b = sorted(g.nodes)
    r = g.update([obs("chair", 0.45, 0.0), obs("chair", 0.1, 0.0)], 1.0)
    assert sorted((n, o) for n, o, _ in r.matched) == [(a, 1), (b, 0)]
    assert not r.added


def test_negative_evidence_and_pruning():
    g = graph(miss_factor=0.5, prune_confidence=0.1, half_life_s=0.0)
    g.update([obs("backpack", 2.0, 0.0, score=0.8)], 0.0)
    nid = next(iter(g.nodes))
    view = ViewCone(0.0, 0.0, 0.0, math.radians(60), 4.0)
    away = ViewCone(0.0, 0.0, math.pi, math.radians(60), 4.0)
    r = g.update([], 1.0, away)                    # looking elsewhere: no evidence against
    assert not r.missed and g.nodes[nid].confidence == pytest.approx(0.8)
    r = g.update([], 2.0, view)
    assert r.missed == [nid] and g.nodes[nid].confidence == pytest.approx(0.4)
    g.update([], 3.0, view)
    r = g.update([], 4.0, view)                    # 0.8 * 0.5^3 = 0.1 -> still kept
    assert nid in g.nodes
    r = g.update([], 5.0, view)
    assert r.pruned == [(nid, "backpack")] and not g.nodes
    # the place was looked at 4 times without a backpack, and where a backpack was seen the
    # sighting is not held against it
    assert g.evidence.negative("backpack", 2.0, 0.0) == 4
    assert g.evidence.negative("backpack", -2.0, 0.0) == 1   # the one look the other way
    assert g.evidence.negative("backpack", 0.0, 3.5) == 0    # never in view


def test_occluded_places_are_not_negative_evidence():
    g = graph()
    g.update([obs("tv", 3.0, 0.0)], 0.0)
    wall = ViewCone(0.0, 0.0, 0.0, math.radians(60), 4.0,
                    bearings=np.linspace(-0.6, 0.6, 13), ranges=np.full(13, 1.0))
    r = g.update([], 1.0, wall)
    assert not r.missed
    assert g.evidence.negative("tv", 3.0, 0.0) == 0 and g.evidence.negative("tv", 0.8, 0.0) == 1


def test_stale_nodes_decay_with_half_life_and_are_pruned():
    g = graph(half_life_s=10.0, prune_confidence=0.1)
    g.update([obs("vase", 1.0, 1.0, score=0.8)], 0.0)
    n = next(iter(g.nodes.values()))
    assert g.confidence(n, 10.0) == pytest.approx(0.4)
    r = g.update([], 25.0)
    assert n.id in g.nodes                      # 0.8 / 2^2.5 = 0.141
    r = g.update([], 31.0)
    assert r.pruned == [(n.id, "vase")]


def test_rho_hand_computed():
    # cup 0.35 m above the table's centre, 0.1 m aside: on-top-of with
    # rho = exp(-(0.1^2 + 0.35^2) / sigma^2) * (0.35 / sqrt(0.1^2 + 0.35^2))
    pos = np.array([[0.0, 0.1, 0.75], [0.0, 0.0, 0.40], [0.8, 0.0, 0.45]])
    rel, aff = compute_relations(pos, on_top_radius=0.45, next_to_radius=1.0, sigma=0.5)
    d2 = 0.1 ** 2 + 0.35 ** 2
    assert rel[0, 1] == 1 and rel[1, 0] == 0
    assert aff[0, 1] == pytest.approx(math.exp(-d2 / 0.25) * 0.35 / math.sqrt(d2))
    assert aff[0, 1] == pytest.approx(rho(pos[0], pos[1], 0.5, 0.35 / math.sqrt(d2)))
    # table and chair: next-to both ways, cos = horizontal / distance
    h, dz = 0.8, 0.05
    want = math.exp(-(h * h + dz * dz) / 0.25) * h / math.hypot(h, dz)
    assert rel[1, 2] == rel[2, 1] == 2 and aff[1, 2] == pytest.approx(want)
    # the cup is on the table, not next to it; it is next to the chair
    assert rel[0, 2] == 2


def test_each_object_has_one_support():
    # a cup above a table and (further away) above a low stool: the table is the support
    pos = np.array([[0.0, 0.0, 0.8], [0.05, 0.0, 0.4], [0.4, 0.0, 0.2]])
    rel, _ = compute_relations(pos, 0.45, 1.0, 1.0)
    assert rel[0, 1] == 1 and rel[0, 2] != 1


def test_query_parsing():
    q = parse_query("Find the cup on the table")
    assert (q.target, q.relation, q.reference, q.target_is_subject) == \
        ("cup", "on-top-of", "table", True)
    q = parse_query("the cat under the dining table")
    assert (q.target, q.relation, q.reference, q.target_is_subject) == \
        ("cat", "on-top-of", "dining table", False)
    assert parse_query("backpack next to the bed").relation == "next-to"
    q = parse_query("the cup in the kitchen")
    assert (q.target, q.relation, q.reference) == ("cup", "in-room", "kitchen")
    assert parse_query("dining table").relation is None
    with pytest.raises(ValueError, match="expected a description"):
        parse_query("  ")


def _two_cups():
    g = graph(ground_alpha=0.6, sigma=1.0)
    g.update([obs("cup", 0.0, 0.0, z=0.8, score=0.9),          # on the table
              obs("dining table", 0.05, 0.0, z=0.38, score=0.9),
              obs("cup", 3.0, 0.0, z=0.05, score=0.9),          # on the floor by a chair
              obs("chair", 3.5, 0.0, z=0.45)], 0.0)
    return g


def test_grounding_prefers_the_related_instance():
    g = _two_cups()
    table_cup = [n for n in g.find("cup") if n.position[2] > 0.5][0]
    floor_cup = [n for n in g.find("cup") if n.position[2] < 0.5][0]
    got = g.ground("the cup on the table")
    assert got.node.id == table_cup.id
    # by hand: cup (0, 0, 0.8) on table (0.05, 0, 0.38), sigma 1
    d2 = 0.05 ** 2 + 0.42 ** 2
    rho_hand = math.exp(-d2) * 0.42 / math.sqrt(d2)
    e = [x for x in g.edges() if x.src == table_cup.id and x.relation == "on-top-of"][0]
    assert e.rho == pytest.approx(rho_hand) and got.relation_term == pytest.approx(rho_hand)
    assert got.score == pytest.approx(0.6 * 1.0 + 0.4 * rho_hand, abs=1e-6)
    # the floor cup has no on-top-of edge to a table: its Score is the label term alone
    assert dict((a[0], a[2]) for a in got.alternatives)[floor_cup.id] == \
        pytest.approx(0.6 * 1.0, abs=1e-6)
    assert "on-top-of" in got.explain(0.6)
    near = g.ground("the cup next to the chair")
    assert near.node.id == floor_cup.id
    assert g.ground("the table").node.label == "dining table"   # synonym through vocabulary
    plain = g.ground("cup")
    assert plain.node.label == "cup" and plain.relation_term == 0.0


def test_grounding_in_room_and_min_confidence():
    g = _two_cups()
    g.add_region("k1", "kitchen", [(-1, -1), (1, -1), (1, 1), (-1, 1)])
    g.add_region("l1", "living room", [(1, -1), (5, -1), (5, 1), (1, 1)])
    got = g.ground("the cup in the living room")
    assert got.node.position[0] == pytest.approx(3.0) and got.via.relation == "in-room"
    assert g.ground("cup", min_confidence=0.95) is None
    assert graph().ground("cup") is None


def test_bad_observations_are_rejected_clearly():
    g = graph()
    with pytest.raises(ValueError, match="observation 0 \\(cup\\).*position"):
        g.update([obs("cup", float("nan"), 0.0)], 0.0)
    with pytest.raises(ValueError, match="sigma"):
        g.update([obs("cup", 0.0, 0.0, sigma=0.0)], 0.0)
    assert not g.nodes
    with pytest.raises(ValueError, match="observation 1 \\(flux capacitor\\): no embedding"):
        g.update([obs("cup", 0.0, 0.0), obs("flux capacitor", 1.0, 0.0)], 0.0)
    assert not g.nodes                                  # all or nothing
    with pytest.raises(TypeError, match="embedding"):
        SceneGraph(object())


def test_summary_and_explain_are_printable():
    g = _two_cups()
    s = g.summary()
    assert len(s["nodes"]) == 4 and s["relations"]
    text = g.explain()
    assert "on-top-of" in text and "next-to" in text and "4 nodes" in text


def test_repeated_views_from_one_place_do_not_shrink_sigma():
    """Issue 14: correlated errors fused as independent reported 0.08 m for a node 0.62 m
    off. Twenty frames from one spot, each with the same 0.45 m bias (within the match
    epsilon, so a better view can still match), are worth one."""
    g = graph(half_life_s=0.0)
    here = ViewCone(0.0, 0.0, 0.0, math.radians(60), 4.0)
    for k in range(20):
        g.update([obs("tv", 3.0 + 0.45, 0.0, sigma=0.3, stamp=0.1 * k)], 0.1 * k, here)
    (n,) = g.nodes.values()
    assert n.count == 20
    err = abs(n.position[0] - 3.0)
    assert math.sqrt(n.variance) >= 0.29 and err <= 2.2 * math.sqrt(n.variance)
    # another viewpoint (90 deg round the node) is independent: the sigma shrinks
    side = ViewCone(3.45, -2.5, math.pi / 2, math.radians(60), 4.0)
    g.update([obs("tv", 3.45, 0.1, sigma=0.3, stamp=3.0)], 3.0, side)
    assert math.sqrt(n.variance) == pytest.approx(0.3 / math.sqrt(2), rel=1e-6)
    # a better view (close, LiDAR-ranged: small sigma) corrects the node
    near = ViewCone(2.0, 0.0, 0.0, math.radians(60), 4.0)
    g.update([obs("tv", 3.0, 0.0, sigma=0.05, stamp=4.0)], 4.0, near)
    assert abs(n.position[0] - 3.0) < 0.05 and abs(n.position[1]) < 0.05
    # the viewpoints survive a save and load
    g2 = SceneGraph.from_dict(g.to_dict(), VOCAB)
    assert g2.nodes[n.id].view_sigma == n.view_sigma


def test_rebase_moves_a_saved_graph_onto_a_restarted_clock():
    """A graph saved at t = 3000 s of the old process, loaded by one whose clock restarted:
    without the rebase a node seen now (t = 20) would look 50 min older than the saved ones
    and decay below them."""
    g = graph(half_life_s=120.0)
    g.update([obs("backpack", 1.0, 0.0)], 3000.0)
    g.rebase(0.0)
    assert g.stamp == 0.0
    n = g.find("backpack")[0]
    assert n.last_seen == n.first_seen == n.conf_stamp == 0.0
    g.update([obs("cup", 3.0, 0.0)], 20.0)
    old, new = g.find("backpack")[0], g.find("cup")[0]
    assert g.confidence(new) > g.confidence(old) > 0.5 * old.confidence
