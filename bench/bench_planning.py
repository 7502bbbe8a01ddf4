"""Planning benchmark: GRIP-R's numba A* and D* Lite against compiled and Python peers.

    python bench/bench_planning.py [--quick]

A 400 x 400 cluttered apartment (bench/apartment.py, 5 cm cells = 20 x 20 m) is inflated by
runtime.mapping.grid.SemanticGrid exactly as on the robot (lethal radius, soft band), and
every planner solves the same start/goal pairs in the same run:

- GRIP-R D* Lite (first plan, and repair after an obstacle appears on the path) and A*;
- libtcod A* (tcod.path.AStar, float32 node costs, diagonal 1.41: same model as ours
  except the corner rule and sqrt(2) ~ 1.41);
- pyastar2d (C++; its diagonal step costs the same as a straight one: a different,
  cheaper-to-search metric, reported for speed only);
- scikit-image MCP_Geometric (Dijkstra over the whole grid; edge cost = mean of the two
  cells times the step);
- networkx astar_path on a DiGraph with exactly our edge costs (graph build not timed);
- a plain Python D* Lite (bench/dstar_lite_py.py) on exactly our graph.

numba compile time is measured in fresh subprocesses: with an empty cache (compiles) and
again with the cache filled (loads), and reported separately from planning times.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from apartment import apartment  # noqa: E402
from dstar_lite_py import PyDStarLite  # noqa: E402

from runtime.config import MappingConfig  # noqa: E402
from runtime.mapping.grid import SemanticGrid  # noqa: E402
from runtime.planning.astar import AStar  # noqa: E402
from runtime.planning.dstar_lite import DStarLite  # noqa: E402


def best_of(fn, repeat):
    """(best seconds, last result)."""
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def grid_from_raster(occ):
    g = SemanticGrid(MappingConfig(size=occ.shape[0] * 0.05, decay_half_life_s=0.0),
                     origin=(0.0, 0.0))
    g.logodds[:] = np.where(occ, 4.0, -4.0).astype(np.float32)
    g.version += 1
    return g


def pick_pairs(cost, n, rng):
    free = np.argwhere(np.isfinite(cost) & (cost == 1.0))
    pairs = []
    while len(pairs) < n:
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if np.abs(a - b).sum() > 450:  # across the apartment (> ~16 m Manhattan)
            pairs.append((tuple(int(v) for v in a), tuple(int(v) for v in b)))
    return pairs


def path_cost(cost, path):
    tot = 0.0
    for (r0, c0), (r1, c1) in zip(path, path[1:]):
        tot += (math.sqrt(2.0) if (r0 != r1 and c0 != c1) else 1.0) * cost[r1, c1]
    return tot


def compile_times():
    """(compile-from-scratch s, load-from-cache s) for both planners, fresh processes."""
    code = ("import time, numpy as np; t=time.perf_counter();"
            "from runtime.planning.dstar_lite import DStarLite;"
            "from runtime.planning.astar import astar;"
            "c=np.ones((8,8)); DStarLite(c).plan((0,0),(7,7)); astar(c,(0,0),(7,7));"
            "print(time.perf_counter()-t)")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d, PYTHONPATH=os.path.dirname(HERE))
        runs = [float(subprocess.check_output([sys.executable, "-c", code], env=env))
                for _ in range(2)]
    return runs[0], runs[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer pairs and repeats")
    args = ap.parse_args()
    npairs, repeat = (2, 3) if args.quick else (5, 5)
    rng = np.random.default_rng(3)

    occ = apartment(400)
    grid = grid_from_raster(occ)
    cost = grid.traversability().copy()
    print("grid %d x %d, %.1f%% occupied, %.1f%% impassable after inflation"
          % (cost.shape + (100 * occ.mean(), 100 * np.isinf(cost).mean())))
    pairs = pick_pairs(cost, npairs, rng)

    # warm the kernels (compile time is reported separately)
    DStarLite(cost).plan(*pairs[0])
    AStar().plan(cost, *pairs[0])

    import pyastar2d
    import tcod.path
    from skimage.graph import MCP_Geometric

    w32 = cost.astype(np.float32)
    tcod_cost = np.where(np.isinf(cost), 0.0, cost).astype(np.float32)
    mcp_cost = cost.copy()

    rows = {k: [] for k in ("dstar", "dstar_alloc", "astar", "tcod", "pyastar2d", "mcp")}
    costs = {k: [] for k in rows}
    astar = AStar()
    for s, t in pairs:
        tm, res = best_of(lambda: DStarLite(cost).plan(s, t), repeat)
        rows["dstar_alloc"].append(tm)
        planners = [DStarLite(cost) for _ in range(repeat)]
        it = iter(planners)
        tm, res = best_of(lambda: next(it).plan(s, t), repeat)
        rows["dstar"].append(tm)
        costs["dstar"].append(res.cost)
        tm, res = best_of(lambda: astar.plan(cost, s, t), repeat)
        rows["astar"].append(tm)
        costs["astar"].append(res.cost)
        tm, p = best_of(lambda: tcod.path.AStar(tcod_cost, diagonal=1.41).get_path(*s, *t),
                        repeat)
        rows["tcod"].append(tm)
        costs["tcod"].append(path_cost(cost, [s] + list(p)))
        tm, p = best_of(lambda: pyastar2d.astar_path(w32, s, t, allow_diagonal=True), repeat)
        rows["pyastar2d"].append(tm)
        costs["pyastar2d"].append(path_cost(cost, [tuple(x) for x in p]))

        def mcp():
            m = MCP_Geometric(mcp_cost, fully_connected=True)
            m.find_costs([s], [t])
            return m.traceback(t)
        tm, p = best_of(mcp, max(1, repeat // 2))
        rows["mcp"].append(tm)
        costs["mcp"].append(path_cost(cost, [tuple(x) for x in p]))

    med = {k: statistics.median(v) for k, v in rows.items() if v}
    print("\nfirst plan, median over %d start/goal pairs (best of %d each):" % (npairs, repeat))
    fastest_peer = min(med["tcod"], med["pyastar2d"])
    for k, label in [("dstar", "GRIP-R D* Lite (planner allocated beforehand)"),
                     ("dstar_alloc", "GRIP-R D* Lite (incl. allocating the planner)"),
                     ("astar", "GRIP-R A* (numba)"), ("tcod", "libtcod A* (tcod.path.AStar)"),
                     ("pyastar2d", "pyastar2d (C++, Chebyshev step cost)"),
                     ("mcp", "scikit-image MCP_Geometric")]:
        c = statistics.median(costs[k]) if costs.get(k) else float("nan")
        print("  %-48s %8.2f ms   path cost %8.2f   x%.2f of fastest compiled peer"
              % (label, med[k] * 1e3, c, med[k] / fastest_peer))
    print("  D* Lite vs fastest compiled A* peer: %.2fx (target <= 2x)"
          % (med["dstar"] / fastest_peer))
    print("  per pair, D* Lite / pyastar2d: %s; D* Lite / libtcod: %s"
          % (", ".join("%.2f" % (d / p) for d, p in zip(rows["dstar"], rows["pyastar2d"])),
             ", ".join("%.2f" % (d / p) for d, p in zip(rows["dstar"], rows["tcod"]))))

    # networkx and the Python D* Lite on one pair (they take seconds)
    s, t = pairs[0]
    import networkx as nx
    t0 = time.perf_counter()
    G = nx.DiGraph()
    h, w = cost.shape
    for r in range(h):
        for c in range(w):
            if not math.isfinite(cost[r, c]):
                continue
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
                pr, pc = r + dr, c + dc
                if not (0 <= pr < h and 0 <= pc < w):
                    continue
                if dr and dc and not (math.isfinite(cost[r, pc]) and math.isfinite(cost[pr, c])):
                    continue
                step = math.sqrt(2) if dr and dc else 1.0
                G.add_edge((pr, pc), (r, c), weight=step * cost[r, c])
    build = time.perf_counter() - t0

    def octile(a, b):
        dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
        return max(dr, dc) - min(dr, dc) + math.sqrt(2) * min(dr, dc)
    t0 = time.perf_counter()
    p = nx.astar_path(G, s, t, heuristic=octile, weight="weight")
    nx_time = time.perf_counter() - t0
    t0 = time.perf_counter()
    py = PyDStarLite(cost, s, t)
    py.compute()
    py_path, py_cost = py.path()
    py_first = time.perf_counter() - t0
    ours = DStarLite(cost).plan(s, t)
    print("\none pair (%s -> %s):" % (s, t))
    print("  networkx astar_path      %9.1f ms (graph build %.1f s not timed)  cost %.2f  x%.0f "
          "of GRIP-R D* Lite" % (nx_time * 1e3, build, path_cost(cost, p),
                                nx_time / rows["dstar"][0]))
    print("  plain Python D* Lite     %9.1f ms  cost %.2f  x%.0f of GRIP-R D* Lite"
          % (py_first * 1e3, py_cost, py_first / rows["dstar"][0]))
    print("  GRIP-R D* Lite cost %.6f, A* cost %.6f" % (ours.cost, costs["astar"][0]))

    # repair: the robot drives along its path, then a 30 x 30 cm box appears on the path
    print("\nrepair after an obstacle appears on the path (median over pairs):")
    rep = {"near": [], "mid": []}
    scratch = {"near": [], "mid": []}
    scratch_alloc = {"near": [], "mid": []}
    fresh_exp = {"near": [], "mid": []}
    scratch_astar = {"near": [], "mid": []}
    expand = {"near": [], "mid": []}
    py_rep = None
    for s, t in pairs:
        base = DStarLite(cost).plan(s, t)
        for where in ("near", "mid"):
            k0 = 20 if where == "near" else len(base.path) // 2 - 20
            robot = base.path[20]
            block = base.path[k0 + 20]  # 1 m ahead of the robot, or mid-path
            g2 = grid_from_raster(occ)
            r, c = block
            g2.logodds[r - 3:r + 3, c - 3:c + 3] = 4.0
            g2.version += 1
            new_cost = g2.traversability()
            changed = np.argwhere(new_cost != cost)
            times = []
            for _ in range(repeat):
                pl = DStarLite(cost)
                pl.plan(s, t)
                t0 = time.perf_counter()
                pl.move_start(robot)
                pl.update_cells(changed, new_cost[changed[:, 0], changed[:, 1]])
                res = pl.plan(robot, t)
                times.append(time.perf_counter() - t0)
            rep[where].append(min(times))
            expand[where].append(res.expansions)
            fresh_alloc_t, fresh = best_of(lambda: DStarLite(new_cost).plan(robot, t), repeat)
            fresh_exp[where].append(fresh.expansions)
            scratch_alloc[where].append(fresh_alloc_t)
            fresh_planners = iter([DStarLite(new_cost) for _ in range(repeat)])
            fresh_t, _ = best_of(lambda: next(fresh_planners).plan(robot, t), repeat)
            scratch[where].append(fresh_t)
            a_t, _ = best_of(lambda: astar.plan(new_cost, robot, t), repeat)
            scratch_astar[where].append(a_t)
            assert res.reachable and abs(res.cost - fresh.cost) < 1e-6 * fresh.cost, \
                (res.cost, fresh.cost)
            if py_rep is None and where == "near":
                py = PyDStarLite(cost, s, t)
                py.compute()
                t0 = time.perf_counter()
                py.move_start(robot)
                for (rr, cc) in changed:
                    py.set_cost((int(rr), int(cc)), float(new_cost[rr, cc]))
                py.compute()
                py_rep = time.perf_counter() - t0
    for where, label in (("near", "box 1 m ahead of the robot"), ("mid", "box mid-path")):
        m = statistics.median(rep[where])
        f = statistics.median(scratch[where])
        a = statistics.median(scratch_astar[where])
        fa = statistics.median(scratch_alloc[where])
        print("  %-28s repair %7.3f ms (%5d expansions)  vs D* Lite from scratch %7.2f ms "
              "(x%.1f faster, target >= 10x; %.2f ms / x%.1f counting the planner's "
              "allocation)  vs A* from scratch %6.2f ms (x%.1f)"
              % (label, m * 1e3, statistics.median(expand[where]), f * 1e3, f / m, fa * 1e3,
                 fa / m, a * 1e3, a / m))
        ratios = [b / r for r, b in zip(rep[where], scratch[where])]
        print("  %-28s per pair: repair x%s faster than D* Lite from scratch (median of "
              "per-pair ratios x%.1f, %d of %d pairs >= 10x)"
              % ("", ", x".join("%.1f" % x for x in ratios), statistics.median(ratios),
                 sum(x >= 10 for x in ratios), len(ratios)))
        print("  %-28s expansions per pair, repair / fresh plan: %s"
              % ("", ", ".join("%d / %d" % ab for ab in zip(expand[where], fresh_exp[where]))))
    if py_rep is not None:
        print("  plain Python D* Lite repair (box 1 m ahead, first pair): %.1f ms"
              % (py_rep * 1e3))

    first, cached = compile_times()
    print("\nnumba: import + first plan in a fresh process: %.2f s with an empty cache "
          "(compiling), %.2f s with the cache filled (cache=True)" % (first, cached))


if __name__ == "__main__":
    main()
