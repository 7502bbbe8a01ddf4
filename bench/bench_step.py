"""One navigation step's mapping and planning, old (full recomputation) against new
(incremental), on the same scan sequence at 20 m, 40 m and 60 m grids.

    nice -n 10 python bench/bench_step.py [--steps 150] [--scenes 2003,2011] [--sizes 20,40,60]
                                          [--modes old,new] [--repeat 1] [--at-truth]

A step is what the navigation loop does between two primitives, less the detector's
inference: scan match (against the map so far, prior = truth plus odometry-like noise),
integrate the scan at the matched pose, traversability, Reachable(o) for a target
(an object of the scene), frontier extraction and a D* Lite plan to the reachable cell
(or the largest frontier). The scans come from the simulated apartment (drivers/sim,
test-split scenes) along a random walk of 10 cm moves and 30 deg turns; the grid is centred
on the start, so its size, not the apartment, is what changes between rows.

"old" is today's full recomputation (SemanticGrid(..., incremental=False) and
GridPlanner(..., incremental=False): every query rebuilds the whole-grid distance
transform, likelihood field, cost grid and flood; the planner diffs the whole cost grid).
"new" maintains them in the region the scan changed. Both modes see the same scans and
priors; rows are interleaved (repeat, scene, size, mode) so a change of the machine's
load spreads over all of them. Scan-match accuracy (error of the matched pose against the
true LiDAR pose) is reported per mode too. Per-operation and "step" times are wall clock;
"cpu" is the process's own CPU time for the step (time.process_time), which the sharing
of the machine does not inflate: see the load lines. With --at-truth both modes
integrate at the true pose, build the same map, and their plans are compared per step.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from typing import Dict, List, Tuple

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.sim.generator import generate_scene  # noqa: E402
from drivers.sim.world import SimWorld  # noqa: E402
from runtime.config import MappingConfig, Settings  # noqa: E402
from runtime.mapping.grid import SemanticGrid  # noqa: E402
from runtime.mapping.scan_match import match_scan  # noqa: E402
from runtime.planning.grid_planner import GridPlanner  # noqa: E402
from runtime.types import Pose, Scan  # noqa: E402

OPS = ("match", "integrate", "traversability", "reachable", "frontiers", "plan")


def scan_sequence(seed: int, steps: int, rng_seed: int = 0
                  ) -> Tuple[List[Scan], List[Pose], List[Pose], Tuple[float, float]]:
    """(scans, true LiDAR poses, noisy priors, target xy) along a random walk."""
    settings = Settings()
    world = SimWorld(generate_scene(seed), rng_seed=rng_seed, noise=True, settings=settings)
    lc = settings.hardware.lidar
    base = settings.robot.wheel_base
    rng = np.random.default_rng(rng_seed + 1)
    scans, truth, priors = [], [], []
    target = world.scene.objects[0].position
    for k in range(steps):
        p = world.pose
        lx, ly = p.transform_point(lc.mount_x, lc.mount_y)
        lp = Pose(lx, ly, p.theta + math.radians(lc.mount_yaw_deg))
        scans.append(world.lidar_scan(float(k)))
        truth.append(lp)
        priors.append(Pose(lp.x + rng.normal(0, 0.03), lp.y + rng.normal(0, 0.03),
                           lp.theta + math.radians(rng.normal(0, 1.5))))
        if rng.random() < 0.7:
            _, _, blocked = world.move_wheels(0.10, 0.10)
            if not blocked:
                continue
        turn = math.radians(30.0) * (1 if rng.random() < 0.5 else -1)
        world.move_wheels(-0.5 * base * turn, 0.5 * base * turn)
    return scans, truth, priors, (float(target[0]), float(target[1]))


def make(size: float, start: Pose, incremental: bool):
    cfg = MappingConfig(size=size, max_size=60.0)
    origin = (start.x - 0.5 * size, start.y - 0.5 * size)
    try:
        g = SemanticGrid(cfg, origin=origin, incremental=incremental)
        p = GridPlanner("dstar", incremental=incremental)
    except TypeError:  # a tree from before the incremental path: only "old" exists
        g, p = SemanticGrid(cfg, origin=origin), GridPlanner("dstar")
    return g, p


def run(scans, truth, priors, target, size, incremental, at_truth=False):
    g, planner = make(size, truth[0], incremental)
    times: Dict[str, List[float]] = {k: [] for k in OPS + ("step", "cpu")}
    err, oks, paths = [], 0, []
    for k, (scan, lp, prior) in enumerate(zip(scans, truth, priors)):
        c0 = time.process_time()
        t0 = time.perf_counter()
        if k == 0:
            pose, ok = lp, False   # the first scan defines the map frame
        else:
            m = match_scan(g, scan, prior)
            pose, ok = m.pose, m.ok
        t1 = time.perf_counter()
        matched = pose
        if at_truth:
            pose = lp
        g.integrate_scan(scan, pose)
        t2 = time.perf_counter()
        g.traversability()
        t3 = time.perf_counter()
        cell = g.reachable_cell(target, 0.5, (pose.x, pose.y))
        t4 = time.perf_counter()
        fr = g.frontiers()
        t5 = time.perf_counter()
        here = g.world_to_cell(pose.x, pose.y)
        goal = cell if cell is not None else (fr[0].centroid_cell if fr else None)
        if goal is None and k == 0:
            goal = here   # allocate the planner with the map (step 0), not mid-run
        res = planner.plan_cells(g, here, goal) if goal else None
        t6 = time.perf_counter()
        times["cpu"].append(time.process_time() - c0)
        for name, a, b in zip(OPS, (t0, t1, t2, t3, t4, t5), (t1, t2, t3, t4, t5, t6)):
            times[name].append(b - a)
        times["step"].append(t6 - t0)
        if k > 0:
            err.append(math.hypot(matched.x - lp.x, matched.y - lp.y))
            oks += ok
        paths.append(None if res is None else (res.reachable, round(res.cost, 9)))
    return times, err, oks, paths


def pct(v: List[float], q: float) -> float:
    return float(np.percentile(np.asarray(v) * 1e3, q))


def load() -> str:
    try:
        a = os.getloadavg()
        return "load average %.2f %.2f %.2f on %d CPUs" % (a[0], a[1], a[2], os.cpu_count())
    except OSError:
        return "load average unavailable"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--scenes", default="2003,2011")
    ap.add_argument("--sizes", default="20,40,60")
    ap.add_argument("--modes", default="old,new")
    ap.add_argument("--repeat", type=int, default=1, help="runs per (scene, size, mode)")
    ap.add_argument("--warm", type=int, default=12, help="untimed warm-up steps")
    ap.add_argument("--at-truth", action="store_true",
                    help="integrate at the true pose (not the matched one), so both modes "
                    "build the same map and their plans can be compared step by step")
    a = ap.parse_args()
    if a.steps < 2 or a.repeat < 1:
        ap.error("--steps must be >= 2 and --repeat >= 1")
    sizes = [float(s) for s in a.sizes.split(",")]
    modes = a.modes.split(",")
    seqs = {int(s): scan_sequence(int(s), a.steps) for s in a.scenes.split(",")}
    # compile every kernel on a short run first (numba cache may be cold)
    for m in modes:
        sc, tr, pr, tg = next(iter(seqs.values()))
        run(sc[:a.warm], tr[:a.warm], pr[:a.warm], tg, 20.0, m == "new")
    print(load())
    print("%d steps x %d scenes x %d repeats per row (ms; step excludes detector inference;"
          " step 0 builds the map's layers and the planner's arrays and is not in the"
          " other columns)" % (a.steps, len(seqs), a.repeat))
    hdr = ("size", "mode") + tuple("%s med" % o for o in OPS) + ("step 0", "step med",
                                                                  "step p99", "cpu med",
                                                                  "cpu p99",
                                                                  "match err med", "ok")
    print(" | ".join(hdr))
    summary = {}
    acc = {(z, m): ({k: [] for k in OPS + ("step", "cpu")}, [], [0], [])
           for z in sizes for m in modes}
    # rows interleaved (repeat, scene, size, mode), so a change in the machine's load
    # spreads over every row instead of landing on one
    for _ in range(a.repeat):
        for seed, (sc, tr, pr, tg) in seqs.items():
            for size in sizes:
                for m in modes:
                    allt, errs, oks, first = acc[(size, m)]
                    t, e, ok, paths = run(sc, tr, pr, tg, size, m == "new", a.at_truth)
                    for k in t:
                        allt[k] += t[k][1:]
                    first.append(t["step"][0])
                    errs += e
                    oks[0] += ok
                    summary[(seed, size, m)] = paths
    for size in sizes:
        for m in modes:
            allt, errs, oks, first = acc[(size, m)]
            row = ["%g m" % size, m] + ["%.2f" % pct(allt[o], 50) for o in OPS]
            row += ["%.1f" % pct(first, 50)]
            row += ["%.2f" % pct(allt["step"], 50), "%.2f" % pct(allt["step"], 99),
                    "%.2f" % pct(allt["cpu"], 50), "%.2f" % pct(allt["cpu"], 99),
                    "%.2f cm" % (100 * statistics.median(errs)),
                    "%d/%d" % (oks[0], len(errs))]
            print(" | ".join(row))
    if "old" in modes and "new" in modes and a.at_truth:
        same = all(summary[(s, z, "old")] == summary[(s, z, "new")]
                   for s in seqs for z in sizes)
        print("plans (reachable, cost) identical old vs new on every step: %s" % same)
    print(load())


if __name__ == "__main__":
    main()
