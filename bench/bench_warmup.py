"""Warm-up benchmark: cold and cached `grip warmup`, and the planners' speed in CPU time.

    python bench/bench_warmup.py [--sim] [--repeat N]

Runs `python -m runtime warmup --json` (this interpreter, so run it once per Python) in
two fresh processes sharing an empty NUMBA_CACHE_DIR: the first compiles every kernel,
the second loads them; prints per kernel the wall seconds of both and the processes' CPU
seconds. Then times D* Lite's first plan, A* and a D* Lite repair on the bench apartment
(bench/apartment.py, 4 start/goal pairs, best of N) in CPU time (time.process_time): on a
machine shared with other jobs wall time mostly measures the neighbours, CPU time the
kernels.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
sys.path.insert(0, ROOT)


def _warmup_run(cache: str, sim: bool):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=ROOT)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.check_output([sys.executable, "-m", "runtime", "--log-level", "WARNING",
                                   "warmup", "--json"] + (["--sim"] if sim else []), env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return json.loads(out), wall, cpu


def _cpu_best(fn, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t)
    return best, out


def planner_speed(repeat: int):
    from bench_planning import apartment, grid_from_raster, pick_pairs
    from runtime.planning.astar import AStar
    from runtime.planning.dstar_lite import DStarLite
    occ = apartment(400)
    cost = grid_from_raster(occ).traversability().copy()
    pairs = pick_pairs(cost, 4, np.random.default_rng(3))
    DStarLite(cost).plan(*pairs[0])
    AStar().plan(cost, *pairs[0])
    first, astar, repair = [], [], []
    a = AStar()
    for s, t in pairs:
        planners = iter([DStarLite(cost) for _ in range(repeat)])
        first.append(_cpu_best(lambda: next(planners).plan(s, t), repeat)[0])
        astar.append(_cpu_best(lambda: a.plan(cost, s, t), repeat)[0])
        base = DStarLite(cost).plan(s, t)
        g2 = grid_from_raster(occ)
        r, c = base.path[40]                         # a box 2 m along the path
        g2.logodds[r - 3:r + 3, c - 3:c + 3] = 4.0
        g2.version += 1
        new = g2.traversability()
        changed = np.argwhere(new != cost)
        best = float("inf")
        for _ in range(repeat):
            p = DStarLite(cost)
            p.plan(s, t)
            t0 = time.process_time()
            p.move_start(base.path[20])
            p.update_cells(changed, new[changed[:, 0], changed[:, 1]])
            p.plan(base.path[20], t)
            best = min(best, time.process_time() - t0)
        repair.append(best)
    return tuple(statistics.median(x) * 1e3 for x in (first, astar, repair))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", action="store_true", help="the simulator's kernels too")
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    import numba
    print("Python %s, numba %s, load average %.1f" % (sys.version.split()[0], numba.__version__,
                                                      os.getloadavg()[0]))
    with tempfile.TemporaryDirectory() as cache:
        cold, cold_wall, cold_cpu = _warmup_run(cache, args.sim)
        warm, warm_wall, warm_cpu = _warmup_run(cache, args.sim)
    print("\n%-26s %10s %10s" % ("kernel", "cold s", "cached s"))
    for c, w in zip(cold["kernels"], warm["kernels"]):
        print("%-26s %10.2f %10.2f" % (c["name"], c["seconds"], w["seconds"]))
    print("process total: cold %.1f s wall / %.1f s CPU, cached %.1f s wall / %.1f s CPU"
          % (cold_wall, cold_cpu, warm_wall, warm_cpu))
    d, a, r = planner_speed(args.repeat)
    print("\nplanners, CPU ms (median of 4 pairs, best of %d): D* Lite first plan %.2f, "
          "A* %.2f, D* Lite repair %.3f" % (args.repeat, d, a, r))


if __name__ == "__main__":
    main()
