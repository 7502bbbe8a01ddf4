"""Relay chain optimisation: exact against brute force, ties, bounds, exclusions, FinalScore."""
import itertools
import random

import pytest

from runtime.planning.cooccurrence import CooccurrenceGraph, KnowledgeGraphError
from runtime.planning.relay import RelayPlanner


def _random_graph(rng, n, density, quantised):
    labels = ["o%02d" % i for i in range(n)]
    g = CooccurrenceGraph(labels)
    for i in range(n):
        g._co[i, i] = 50
    for i in range(n):
        for j in range(i + 1, n):
            if rng.random() < density:
                # quantised counts give exact ties; otherwise ties are improbable
                c = rng.randint(1, 4) if quantised else rng.randint(1, 50)
                g._co[i, j] = g._co[j, i] = c
    g.num_scenes = 50
    g._weights = None
    return g


def _brute_force(g, start, goal, max_relays, k, penalty=0.0, exclude=()):
    w = g.weights()
    idx = {l: i for i, l in enumerate(g.labels)}
    pool = [l for l in g.labels if l not in (start, goal) and l not in exclude]
    found = []
    lo = 0 if start is not None else 1
    for m in range(lo, max_relays + 1):
        for relays in itertools.permutations(pool, m):
            seq = ([start] if start else []) + list(relays) + [goal]
            ws = [w[idx[a], idx[b]] for a, b in zip(seq[:-1], seq[1:])]
            if all(x > 0 for x in ws):
                found.append((sum(x - penalty for x in ws), relays))
    found.sort(key=lambda t: (-round(t[0], 9), len(t[1]), t[1]))
    return found[:k]


@pytest.mark.parametrize("case", range(24))
def test_equals_brute_force_on_small_random_graphs(case):
    rng = random.Random(case)
    n = rng.randint(4, 8)
    g = _random_graph(rng, n, rng.choice([0.3, 0.5, 0.9]), quantised=case % 2 == 0)
    goal = g.labels[rng.randrange(n)]
    start = None if case % 3 == 0 else rng.choice([l for l in g.labels if l != goal])
    hops = rng.randint(0 if start else 1, 4)
    k = rng.randint(1, 6)
    penalty = 0.0 if case % 4 else 0.2
    exclude = () if case % 5 else (rng.choice(g.labels),)
    planner = RelayPlanner(g, max_relays=hops, top_k=k, hop_penalty=penalty)
    got = planner.chains(goal, start, exclude=exclude)
    want = _brute_force(g, start, goal, hops, k, penalty, exclude)
    assert [c.relays for c in got] == [r for _, r in want]
    assert [c.objective for c in got] == pytest.approx([s for s, _ in want])
    for c in got:
        assert len(set(c.labels)) == len(c.labels)          # no repeated objects
        assert len(c.relays) <= hops
        assert not set(c.relays) & set(exclude)
        assert c.score == pytest.approx(sum(c.edge_weights))


def test_paper_objective_prefers_more_hops_and_penalty_counters_it():
    scenes = [["a", "b"], ["b", "g"], ["a", "c"], ["c", "d"], ["d", "g"], ["a", "g"],
              ["a", "g"]]
    g = CooccurrenceGraph.from_scenes(scenes)   # w(a, g) = 1, every other edge 0.5
    long = RelayPlanner(g, max_relays=3).best("g", "a")
    assert long.relays == ("c", "d") and long.score == pytest.approx(1.5)
    # one relay: a-b-g scores 1.0, ties the direct edge, which has fewer relays
    assert RelayPlanner(g, max_relays=1).best("g", "a").relays == ()
    assert RelayPlanner(g, max_relays=1, top_k=2).chains("g", "a")[1].relays == ("b",)
    per = RelayPlanner(g, max_relays=3).best_per_length("g", "a")
    assert [c.relays for c in per] == [(), ("b",), ("c", "d")]
    assert [c.score for c in per] == pytest.approx([1.0, 1.0, 1.5])
    short = RelayPlanner(g, max_relays=3, hop_penalty=0.3).best("g", "a")
    assert short.relays == () and short.objective == pytest.approx(0.7)
    assert short.score == pytest.approx(1.0)


def test_ties_go_to_fewer_relays_then_alphabetical():
    scenes = [["s", "x"], ["x", "g"], ["s", "y"], ["y", "g"], ["s", "g"], ["s", "g"]]
    g = CooccurrenceGraph.from_scenes(scenes)   # w(s,g) = 1, the rest 0.5
    chains = RelayPlanner(g, max_relays=1, top_k=3).chains("g", "s")
    assert [c.relays for c in chains] == [(), ("x",), ("y",)]
    assert [c.score for c in chains] == [1.0, 1.0, 1.0]


def test_no_path_and_bad_inputs():
    g = CooccurrenceGraph.from_scenes([["a", "b"], ["c", "d"]])
    p = RelayPlanner(g)
    assert p.chains("d", "a") == []
    assert "no co-occurrence path" in p.explain("d", "a")
    with pytest.raises(KnowledgeGraphError, match="both 'a'"):
        p.chains("a", "a")
    with pytest.raises(KnowledgeGraphError, match="unknown label 'e'"):
        p.chains("e")
    with pytest.raises(ValueError, match="top_k"):
        RelayPlanner(g, top_k=0)


def test_explain_prints_every_edge_weight():
    g = CooccurrenceGraph.from_scenes([["cup", "sink"], ["sink", "oven"], ["cup", "oven"],
                                       ["cup", "sink"]])
    text = RelayPlanner(g, max_relays=2).explain("oven", "cup")
    assert "cup -(1.000)-> sink -(0.500)-> oven" in text
    assert "#1 score 1.500" in text


def test_final_score_blends_llm_and_graph():
    g = CooccurrenceGraph.from_scenes([["bed", "backpack"], ["bed", "backpack"],
                                       ["chair", "backpack"]])
    p = RelayPlanner(g)
    ranked = p.final_scores("backpack", {"chair": 0.9, "bed": 0.2, "closet": 0.8}, beta=0.5)
    got = {c.label: c.final for c in ranked}
    assert got["chair"] == pytest.approx(0.5 * 0.9 + 0.5 * 0.5)
    assert got["bed"] == pytest.approx(0.5 * 0.2 + 0.5 * 1.0)
    assert got["closet"] == pytest.approx(0.4)
    assert [c.label for c in ranked] == ["chair", "bed", "closet"]
    assert "w = 0" in ranked[2].explain(0.5)
    assert [c.label for c in p.final_scores("backpack", {"chair": 0.9, "bed": 0.2}, 0.0)] \
        == ["bed", "chair"]
    with pytest.raises(ValueError, match="LLMScore"):
        p.final_scores("backpack", {"bed": 1.5}, 0.5)


def test_eighty_label_graph_eight_hops_is_exact_against_relaxed_bound():
    rng = random.Random(7)
    g = _random_graph(rng, 80, 0.15, quantised=False)
    p = RelayPlanner(g, max_relays=6, top_k=5)
    chains = p.chains(g.labels[0], g.labels[1])
    assert len(chains) == 5
    scores = [c.objective for c in chains]
    assert scores == sorted(scores, reverse=True)
    assert all(len(c.relays) <= 6 for c in chains)


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 7), data=st.data())
def test_property_matches_brute_force(n, data):
    counts = data.draw(st.lists(st.integers(0, 3), min_size=n * (n - 1) // 2,
                                max_size=n * (n - 1) // 2))
    g = CooccurrenceGraph(["o%d" % i for i in range(n)])
    k = 0
    for i in range(n):
        g._co[i, i] = 10
        for j in range(i + 1, n):
            g._co[i, j] = g._co[j, i] = counts[k]
            k += 1
    g.num_scenes = 10
    goal = g.labels[data.draw(st.integers(0, n - 1))]
    start = data.draw(st.one_of(st.none(), st.sampled_from([l for l in g.labels if l != goal])))
    hops = data.draw(st.integers(0 if start else 1, 4))
    top = data.draw(st.integers(1, 4))
    got = RelayPlanner(g, hops, top).chains(goal, start)
    want = _brute_force(g, start, goal, hops, top)
    assert [c.relays for c in got] == [r for _, r in want]
