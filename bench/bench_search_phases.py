"""Where a traced evaluation run's primitives and path went: searching or approaching.

    python bench/bench_search_phases.py RUN_DIR [--variant full] [--episodes ID,ID,...]

RUN_DIR is a `grip eval --trace --out` directory (its traces must still exist). For every
successful episode of the variant it reports the primitive of the first sighting of the
goal (target memory's first hit), the first primitive after which the camera, at its
true pose and heading, could box an instance of the goal (the noise-free detection model,
drivers/sim/detection_model.py `candidates`, as bench_detectability.py), the first after
which it could have from some heading of the 8 (every second pose), and the path driven
before and after the first sighting against the geodesic. A sighting that comes long after
the camera could first box the goal is a detection or a heading miss; one that comes as
soon as it could is a search that reached the goal late. With --episodes, failures are
listed too.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.bench_detectability import sees_from  # noqa: E402
from drivers.sim.noise import apply_noise_preset  # noqa: E402
from drivers.sim.world import SimWorld  # noqa: E402
from runtime.config import Settings  # noqa: E402
from runtime.eval.episodes import SceneCache  # noqa: E402
from runtime.types import Pose  # noqa: E402


def _trace(run_dir: str, rec: dict) -> list:
    path = rec.get("trace") or ""
    if not os.path.exists(path):   # moved with the run directory
        path = os.path.join(run_dir, "traces", os.path.basename(path))
    if not os.path.exists(path):
        raise SystemExit("no trace for %s (run grip eval with --trace and keep its traces)"
                         % rec["episode_id"])
    with open(path) as f:
        return [json.loads(line) for line in f]


def phases(world: SimWorld, rec: dict, events: list) -> dict:
    """First sighting, first boxable pose (own heading, any heading) and path split."""
    det = world.detector
    sx, sy, st = rec["start"]
    c, s = math.cos(st), math.sin(st)

    def true_pose(p) -> Pose:   # map frame (the start pose) to the apartment's
        return Pose(sx + c * p[0] - s * p[1], sy + s * p[0] + c * p[1], st + p[2])

    def boxes(pose: Pose) -> bool:
        return any(det.objects[i].label == rec["target"] for i, _b, _v, _q in
                   det.candidates(pose))

    poses = [(0, (0.0, 0.0, 0.0))] + [(e["step"], e["pose"]) for e in events
                                      if e["event"] == "primitive"]
    first = next((e["step"] for e in events if e["event"] == "goal_memory" and e["hit"]),
                 None)
    true = [(k, true_pose(p)) for k, p in poses]
    own = next((k for k, t in true if boxes(t)), None)
    # bench_detectability's 8 headings at the pose's true position
    anyh = next((k for k, t in true[::2] if sees_from(world, rec["target"], t.x, t.y)), None)
    walked = [0.0]
    for (_, a), (_, b) in zip(poses, poses[1:]):
        walked.append(walked[-1] + math.hypot(b[0] - a[0], b[1] - a[1]))
    k = len(walked) - 1 if first is None else min(first, len(walked) - 1)
    return {"episode": rec["episode_id"], "success": bool(rec["success"]),
            "first_sighting": first, "first_boxable": own, "first_boxable_any": anyh,
            "primitives": rec["primitives"], "search_m": walked[k],
            "after_m": walked[-1] - walked[k], "geodesic_m": rec["geodesic"],
            "spl": rec["spl"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--variant", default="full")
    ap.add_argument("--episodes", default="", help="comma-separated episode ids (default: "
                    "every success)")
    a = ap.parse_args(argv)
    only = set(filter(None, a.episodes.split(",")))
    with open(os.path.join(a.run_dir, "episodes.jsonl")) as f:
        recs = [r for r in map(json.loads, f) if r["variant"] == a.variant and
                (r["episode_id"] in only if only else r["success"])]
    s = apply_noise_preset(Settings(), "realistic")
    cache = SceneCache(s)
    worlds = {}
    rows = []
    print("| episode | ok | first sighting | first boxable (own heading / any) | primitives "
          "| search m | after m | geodesic m |")
    print("|---|---|---|---|---|---|---|---|")
    for r in recs:
        if r["seed"] not in worlds:
            worlds[r["seed"]] = SimWorld(cache.ground_truth(r["seed"]).scene,
                                         rng_seed=r["seed"], noise=False, settings=s)
        p = phases(worlds[r["seed"]], r, _trace(a.run_dir, r))
        rows.append(p)
        print("| %s | %s | %s | %s / %s | %d | %.1f | %.1f | %.1f |"
              % (p["episode"], "yes" if p["success"] else "no", p["first_sighting"],
                 p["first_boxable"], p["first_boxable_any"], p["primitives"], p["search_m"],
                 p["after_m"], p["geodesic_m"]))
    ok = [p for p in rows if p["success"] and p["first_sighting"] is not None]
    if ok:
        prompt = sum(1 for p in ok if p["first_boxable"] is not None and
                     p["first_sighting"] - p["first_boxable"] <= 10)
        print("\n%d successes: search %.0f m, after the first sighting %.0f m, geodesic "
              "%.0f m (path / geodesic %.2f); %d sighted the goal within 10 primitives of "
              "the first pose that could box it"
              % (len(ok), sum(p["search_m"] for p in ok), sum(p["after_m"] for p in ok),
                 sum(p["geodesic_m"] for p in ok),
                 sum(p["search_m"] + p["after_m"] for p in ok) /
                 max(1e-9, sum(p["geodesic_m"] for p in ok)), prompt))
    return 0


if __name__ == "__main__":
    sys.exit(main())
