"""Dev benchmark of the navigation loop: NavEpisode on SimRobot over val-split scenes.

    python bench/bench_nav_step.py [--seeds 1000-1014] [--per-seed 1] [--variant K=V ...]
                                   [--max-steps 500] [--json FILE]

One episode per (seed, k): the target is drawn from the scene's objects and the start from
GroundTruth.sample_start_poses (both seeded), realistic noise. Success = declared AND the
true pose within nav.success_radius of an instance (GroundTruth.goal_distance); SPL uses
GroundTruth.distance (geodesic to the success region) against the true path driven; SAE =
success x min_primitives / max(min_primitives, primitives). Prints per-episode lines, the
means, and the per-step wall time split (perception, mapping, planning, symbolic) with how
it grows with episode length. The real harness is runtime/eval (`grip eval`); this is the
loop's own quick ruler. Never run it on the test split for tuning.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import random
import sys
import time

import numpy as np


def _seeds(text: str):
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


async def one(seed: int, k: int, overrides, max_steps: int):
    from drivers.sim.generator import generate_scene
    from drivers.sim.groundtruth import GroundTruth
    from drivers.sim.sim_robot import SimRobot
    from runtime.config import Settings
    from runtime.nav import NavEpisode

    s = Settings()
    s.nav.max_steps = max_steps
    for key, val in overrides:
        sec, name = key.split(".")
        cur = getattr(getattr(s, sec), name)
        setattr(getattr(s, sec), name, type(cur)(val) if not isinstance(cur, bool)
                else val.lower() in ("1", "true", "yes"))
    scene = generate_scene(seed)
    gt = GroundTruth(scene, s.mapping.resolution, s.robot.radius, s.sim.robot_height)
    rng = random.Random(seed * 100 + k)
    labels = sorted({o.label for o in scene.objects
                     if gt.object_reachable(o, s.nav.success_radius)})
    label = rng.choice(labels)
    start = gt.sample_start_poses(1, seed * 100 + k, label=label,
                                  success_radius=s.nav.success_radius, min_distance=1.0)[0]
    robot = SimRobot(s, scene=scene, seed=seed * 100 + k, start_pose=start)
    await robot.start()
    path = [0.0]
    orig = robot.execute

    async def execute(p):
        a = robot.world.pose
        r = await orig(p)
        path[0] += a.distance_to(robot.world.pose)
        return r
    robot.execute = execute
    ep = NavEpisode(robot, s, label)
    t = time.perf_counter()
    res = await ep.run()
    wall = time.perf_counter() - t
    await robot.close()
    w = robot.world.pose
    d = gt.goal_distance(w.x, w.y, label)
    success = bool(res.declared_success and d <= s.nav.success_radius)
    geo = gt.distance(start, label, s.nav.success_radius)
    spl = success * geo / max(geo, path[0], 1e-9)
    mp = gt.min_primitives(start, label, s.nav.success_radius, s.nav.forward_step)
    sae = success * mp / max(mp, res.primitives, 1) if mp > 0 else float(success)
    return {"seed": seed, "k": k, "goal": label, "success": success, "spl": spl, "sae": sae,
            "geodesic": geo, "path": path[0], "primitives": res.primitives,
            "min_primitives": mp, "end": res.end_reason, "dist": d, "chain": res.chain,
            "steps": res.steps, "wall": wall, "wall_s": res.wall_s,
            "min_relays": None, "slips": res.slips, "bumps": res.bumps}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1000-1014")
    ap.add_argument("--per-seed", type=int, default=1)
    ap.add_argument("--variant", action="append", default=[], help="section.key=value")
    ap.add_argument("--max-steps", type=int, default=500)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    seeds = _seeds(a.seeds)
    if any(2000 <= s < 2030 for s in seeds):
        sys.stderr.write("bench_nav_step: refusing the test split (seeds 2000-2029)\n")
        return 2
    overrides = [tuple(v.split("=", 1)) for v in a.variant]
    rows = []
    for seed in seeds:
        for k in range(a.per_seed):
            r = asyncio.run(one(seed, k, overrides, a.max_steps))
            rows.append(r)
            print("%d/%d %-14s %-9s ok=%d spl=%.2f sae=%.2f geo=%.1f path=%.1f prims=%d "
                  "end=%s d=%.2f chain=%s wall=%.0fs" % (
                      r["seed"], r["k"], r["goal"], "", r["success"], r["spl"], r["sae"],
                      r["geodesic"], r["path"], r["primitives"], r["end"], r["dist"],
                      ",".join(r["chain"]), r["wall"]), flush=True)
    n = len(rows)
    sr = sum(r["success"] for r in rows) / n
    spl = sum(r["spl"] for r in rows) / n
    sae = sum(r["sae"] for r in rows) / n
    print("episodes %d  SR %.3f  SPL %.3f  SAE %.3f  variant %s" % (n, sr, spl, sae,
                                                                    a.variant or "default"))
    steps = sum(r["steps"] for r in rows)
    for part in ("perception", "mapping", "planning", "symbolic"):
        tot = sum(r["wall_s"].get(part, 0.0) for r in rows)
        print("  %-10s %.1f ms / step" % (part, 1000.0 * tot / max(steps, 1)))
    short = [r for r in rows if r["steps"] < 150]
    long_ = [r for r in rows if r["steps"] >= 150]
    for name, grp in (("episodes < 150 steps", short), ("episodes >= 150 steps", long_)):
        st = sum(r["steps"] for r in grp)
        if st:
            tot = sum(sum(r["wall_s"].get(p, 0.0) for p in ("perception", "mapping",
                                                             "planning", "symbolic"))
                      for r in grp)
            print("  %s: %.1f ms / step over %d episodes" % (name, 1000 * tot / st, len(grp)))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
