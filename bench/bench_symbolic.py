"""Symbolic-layer benchmark: relay optimisation, DovSG update, relations, KG build.

    python bench/bench_symbolic.py [--quick]

Peers, measured in the same run on the same data:
  relay top-k   networkx.all_simple_paths (cutoff = relays + 1) scored and sorted, and a
                plain-Python exhaustive DFS; results are checked equal before timing counts
  relations     a vectorised numpy implementation of the same on-top-of / next-to rules
  sim()         numpy with a BLAS matmul for the embedding term
  DovSG update  absolute per-frame times (no peer library does this update)
"""
from __future__ import annotations

import argparse
import heapq
import math
import os
import random
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from runtime.memory.dovsg import SceneGraph, SceneGraphParams  # noqa: E402
from runtime.memory.evidence import ViewCone  # noqa: E402
from runtime.memory.relations import compute_relations  # noqa: E402
from runtime.paths import MODELS_DIR  # noqa: E402
from runtime.planning.cooccurrence import CooccurrenceGraph  # noqa: E402
from runtime.planning.relay import RelayPlanner  # noqa: E402
from runtime.types import ObjectObservation  # noqa: E402


def best_of(fn, repeat=5, number=1):
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            out = fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best, out


def ms(t):
    return "%.3f ms" % (t * 1e3)


# --- relay peers -----------------------------------------------------------------------

def nx_topk(kg, start, goal, relays, k):
    import networkx as nx
    g = kg.to_networkx()
    found = []
    for path in nx.all_simple_paths(g, start, goal, cutoff=relays + 1):
        s = sum(g[a][b]["weight"] for a, b in zip(path[:-1], path[1:]))
        found.append((-round(s, 9), len(path), tuple(path[1:-1])))
    found.sort()
    return [(-s, r) for s, _, r in found[:k]]


def python_dfs_topk(kg, start, goal, relays, k):
    w = kg.weights()
    n = len(kg)
    s, g = kg.index(start), kg.index(goal)
    nbrs = [[j for j in range(n) if w[i, j] > 0] for i in range(n)]
    heap = []  # (score, -len, path) min-heap of the best k
    path = []
    used = [False] * n
    used[s] = used[g] = True

    def visit(u, acc):
        if w[u, g] > 0:
            item = (round(acc + w[u, g], 9), -len(path), tuple(-x for x in path))
            if len(heap) < k:
                heapq.heappush(heap, item)
            elif item > heap[0]:
                heapq.heapreplace(heap, item)
        if len(path) == relays:
            return
        for v in nbrs[u]:
            if not used[v]:
                used[v] = True
                path.append(v)
                visit(v, acc + w[u, v])
                path.pop()
                used[v] = False

    visit(s, 0.0)
    best = sorted(heap, reverse=True)
    return [(sc, tuple(kg.labels[-x] for x in p)) for sc, _, p in best]


def random_kg(n, density, seed):
    rng = random.Random(seed)
    g = CooccurrenceGraph(["o%02d" % i for i in range(n)])
    for i in range(n):
        g._co[i, i] = 100
        for j in range(i + 1, n):
            if rng.random() < density:
                g._co[i, j] = g._co[j, i] = rng.randint(1, 100)
    g.num_scenes = 100
    return g


def bench_relay(quick):
    print("== relay optimisation (exact top-k simple chains) ==")
    kg = CooccurrenceGraph.load(os.path.join(MODELS_DIR, "cooccurrence.json"))
    t0 = time.perf_counter()
    RelayPlanner(kg, 1, 1).chains("backpack", "bed")
    print("first call (numba compile or cache load): %s" % ms(time.perf_counter() - t0))
    # (name, graph, start, goal, max relays, k, peers: 2 = networkx + python, 1 = python)
    cases = [("shipped KG %d labels" % len(kg), kg, "bed", "backpack", 3, 5, 2)]
    rk = random_kg(80, 0.15, 1)
    cases.append(("random 80 labels, density 0.15", rk, rk.labels[0], rk.labels[1], 3, 5, 2))
    if not quick:
        cases.append(("random 80 labels, density 0.15", rk, rk.labels[0], rk.labels[1], 5, 5,
                      1))
        cases.append(("shipped KG %d labels" % len(kg), kg, "bed", "backpack", 6, 5, 0))
        cases.append(("shipped KG %d labels" % len(kg), kg, "bed", "backpack", 8, 5, 0))
    rows = []
    for name, g, s, goal, h, k, peers in cases:
        planner = RelayPlanner(g, h, k)
        t_ours, chains = best_of(lambda: planner.chains(goal, s), 5)
        expanded = planner.last_expanded
        ours = [(round(c.score, 9), c.relays) for c in chains]
        line = "%-34s relays<=%d top-%d: ours %s (%d nodes expanded)" % (
            name, h, k, ms(t_ours), expanded)
        if peers == 0:
            line += "; exhaustive peers infeasible (~%.0e simple paths)" % float(
                (len(g) - 2) ** h)
        if peers >= 1:
            t_py, py = best_of(lambda: python_dfs_topk(g, s, goal, h, k), 1 if h > 3 else 3)
            assert [r for _, r in py] == [r for _, r in ours], (name, py, ours)
            line += ", python DFS %s (x%.0f)" % (ms(t_py), t_py / t_ours)
        if peers >= 2:
            t_nx, nxr = best_of(lambda: nx_topk(g, s, goal, h, k), 1)
            assert [r for _, r in nxr] == [r for _, r in ours], (name, nxr, ours)
            line += ", networkx all_simple_paths %s (x%.0f)" % (ms(t_nx), t_nx / t_ours)
        print(line)
        rows.append(line)
    return rows


# --- relations -----------------------------------------------------------------------

def numpy_relations(pos, on_top_radius, next_to_radius, sigma, min_dz=0.05, max_dz=1.5):
    n = len(pos)
    d = pos[:, None, :] - pos[None, :, :]
    h = np.hypot(d[..., 0], d[..., 1])
    dz = d[..., 2]
    d2 = h * h + dz * dz
    with np.errstate(divide="ignore", invalid="ignore"):
        r_on = np.exp(-d2 / sigma ** 2) * np.where(d2 > 0, dz / np.sqrt(d2), 0.0)
        cand = (h <= on_top_radius) & (dz >= min_dz) & (dz <= max_dz)
        np.fill_diagonal(cand, False)
        r_on = np.where(cand, r_on, 0.0)
        sup = np.where(cand.any(axis=1), np.argmax(r_on, axis=1), -1)
        rel = np.zeros((n, n), np.int8)
        aff = np.zeros((n, n))
        idx = np.nonzero(sup >= 0)[0]
        rel[idx, sup[idx]] = 1
        aff[idx, sup[idx]] = r_on[idx, sup[idx]]
        on = (rel == 1) | (rel.T == 1)
        nt = (h <= next_to_radius) & ~on
        np.fill_diagonal(nt, False)
        c = np.where(d2 > 0, h / np.sqrt(d2), 1.0)
        r_nt = np.exp(-d2 / sigma ** 2) * c
    rel[nt] = 2
    aff[nt] = r_nt[nt]
    return rel, aff


def bench_relations(quick):
    print("== DovSG relations (rho for every pair) ==")
    rows = []
    rng = np.random.default_rng(0)
    for n in ((50, 200) if quick else (50, 200, 500)):
        pos = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n),
                               rng.uniform(0, 1.2, n)])
        t_nb, (r1, a1) = best_of(lambda: compute_relations(pos, 0.45, 1.0, 1.0), 5)
        t_np, (r2, a2) = best_of(lambda: numpy_relations(pos, 0.45, 1.0, 1.0), 5)
        assert (r1 == r2).all() and np.allclose(a1, a2)
        line = "%4d nodes: numba kernel %s, numpy vectorised %s (x%.1f)" % (
            n, ms(t_nb), ms(t_np), t_np / t_nb)
        print(line)
        rows.append(line)
    return rows


def bench_matching(quick):
    print("== DovSG matching score sim() (nodes x 10 detections, 384-d embeddings) ==")
    from runtime.memory.matching import similarity
    rng = np.random.default_rng(3)
    rows = []
    for n in ((50, 200) if quick else (50, 200, 500)):
        f = rng.normal(size=(n, 384))
        f /= np.linalg.norm(f, axis=1, keepdims=True)
        p = rng.uniform(0, 10, (n, 3))
        fo, po = f[:10].copy(), p[:10] + 0.1

        def with_numpy():
            dist = np.linalg.norm(p[:, None, :] - po[None, :, :], axis=2)
            return 0.5 * (f @ fo.T) + 0.5 * (dist < 0.5), dist
        t_nb, (s1, _) = best_of(lambda: similarity(f, p, fo, po, 0.5, 0.5), 7, 20)
        t_np, (s2, _) = best_of(with_numpy, 7, 20)
        assert np.allclose(s1, s2)
        line = "%4d nodes: numba kernel %s, numpy (BLAS matmul) %s (x%.1f)" % (
            n, ms(t_nb), ms(t_np), t_np / t_nb)
        print(line)
        rows.append(line)
    return rows


# --- DovSG update ----------------------------------------------------------------------

class _HashVocab:
    """Label embeddings for the benchmark: deterministic random unit vectors, 384-d."""

    def __init__(self, labels):
        rng = np.random.default_rng(1)
        self.vec = {l: v / np.linalg.norm(v) for l, v in
                    zip(labels, rng.normal(size=(len(labels), 384)))}
        self.labels = list(labels)

    def embedding(self, label):
        return self.vec[label]

    def similarity(self, a, b):
        return float(self.vec[a] @ self.vec[b])


def bench_update(quick):
    print("== DovSG per-frame update (10 detections and a view cone) ==")
    labels = [ln.strip() for ln in open(os.path.join(MODELS_DIR, "coco.names")) if ln.strip()]
    vocab = _HashVocab(labels)
    rows = []
    for n in ((50, 200) if quick else (50, 200, 400)):
        rng = np.random.default_rng(2)
        g = SceneGraph(vocab, SceneGraphParams(half_life_s=0.0, prune_confidence=0.0))
        objs = [(labels[int(rng.integers(80))], rng.uniform(0, 10), rng.uniform(0, 8),
                 rng.uniform(0, 1.2)) for _ in range(n)]
        g.update([ObjectObservation(l, 0.9, (x, y, z), 0.1, 0.0) for l, x, y, z in objs], 0.0)
        frames = []
        for f in range(20):
            pick = rng.choice(n, 10, replace=False)
            obs = [ObjectObservation(objs[i][0], 0.8, (objs[i][1] + rng.normal(0, 0.05),
                                                      objs[i][2] + rng.normal(0, 0.05),
                                                      objs[i][3]), 0.1, 1.0 + f)
                   for i in pick]
            view = ViewCone(rng.uniform(0, 10), rng.uniform(0, 8), rng.uniform(-3, 3),
                            math.radians(62), 4.0)
            frames.append((obs, 1.0 + f, view))
        times, rtimes = [], []
        for obs, t, view in frames:
            t0 = time.perf_counter()
            g.update(obs, t, view)
            t1 = time.perf_counter()
            g.relations()
            times.append(t1 - t0)
            rtimes.append(time.perf_counter() - t1)
        times.sort()
        rtimes.sort()
        t_ground, _ = best_of(lambda: g.ground("the cup on the dining table"), 5)

        def listing():
            g._edges = None
            return g.edges()
        t_edges, edges = best_of(listing, 5)
        line = ("%4d nodes: update median %s (p90 %s), relations %s, relational grounding "
                "%s, edge list (%d Edge objects) %s"
                % (len(g.nodes), ms(times[len(times) // 2]), ms(times[int(0.9 * len(times))]),
                   ms(rtimes[len(rtimes) // 2]), ms(t_ground), len(edges), ms(t_edges)))
        print(line)
        rows.append(line)
    return rows


def bench_kg(quick):
    print("== knowledge graph build and clustering ==")
    from drivers.sim.generator import generate_scene
    from drivers.sim.splits import split_seeds
    from runtime.planning.cooccurrence import typed_label_sets
    seeds = split_seeds("train")[: 20 if quick else None]
    t0 = time.perf_counter()
    typed = [t for s in seeds for t in typed_label_sets(generate_scene(s))]
    t_gen = time.perf_counter() - t0
    t_build, g = best_of(lambda: CooccurrenceGraph.from_scenes([l for _, l in typed]), 3)
    def clus():
        g._clustering = None
        return g.clusters()
    t_cl, c = best_of(clus, 3)
    line = ("%d scenes (%d rooms): generate %s, count co-occurrences %s, Louvain + Q %s "
            "(Q = %.3f, %d clusters)" % (len(seeds), len(typed), ms(t_gen), ms(t_build),
                                          ms(t_cl), c.modularity, len(c.communities)))
    print(line)
    return [line]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller cases")
    args = ap.parse_args()
    bench_relay(args.quick)
    bench_relations(args.quick)
    bench_matching(args.quick)
    bench_update(args.quick)
    bench_kg(args.quick)


if __name__ == "__main__":
    main()
