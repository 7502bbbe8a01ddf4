"""How many evaluation episodes can the simulated camera solve at all?

    python bench/bench_detectability.py [--split val] [--episodes 60] [--seed 0] [--spacing 0.25]
                                        [--config FILE] [--json FILE] [--records RUN_DIR ...]
                                        [--vantage]

For every episode `grip eval` would draw (same split, count and sampling seed), the
noise-free detection model (drivers/sim/detection_model.py `candidates`) is asked from
every reachable free cell on a `--spacing` lattice at 8 headings whether an instance of the
target label would give a box at all, and with what quality (the per-frame detection
probability is (1 - cam_miss_rate) x quality under the realistic preset). An episode whose
target no reachable pose can see is unsolvable for any policy on this camera; the share of
detectable episodes is an upper bound on the success rate, and the best quality tells how
many frames a policy needs there. --config takes a grip config file (robot.camera: how
a camera mounted otherwise would do; the episodes do not depend on it). Reported per target label and overall; with --records
(`grip eval --out` directories of the same split and episode count), each variant's SR and
SPL over all episodes and over the detectable ones. --vantage adds, per variant, how many
of its failures on detectable episodes passed a vantage point: a position on the recorded
trajectory (every third) from which the camera, at one of the 8 headings, could box the
target. A failure that passed none is an exploration miss (the robot never came where the
goal can be seen); one that did missed it there (it faced elsewhere, or the detector did).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import defaultdict
from typing import Dict, List, Tuple

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.sim.noise import apply_noise_preset  # noqa: E402
from drivers.sim.splits import split_seeds  # noqa: E402
from drivers.sim.world import SimWorld  # noqa: E402
from runtime.config import Settings, load_settings  # noqa: E402
from runtime.eval.episodes import SceneCache, generate_episodes  # noqa: E402
from runtime.types import Pose  # noqa: E402

HEADINGS = 8


def _poses_at(x: float, y: float) -> List[Pose]:
    """The HEADINGS camera headings every lattice or trajectory position is tried at."""
    return [Pose(x, y, -math.pi + k * 2 * math.pi / HEADINGS) for k in range(HEADINGS)]


def best_views(world: SimWorld, gt, spacing: float) -> Dict[str, Tuple[float, float]]:
    """label -> (best quality from anywhere, best quality within 2 m of an instance)."""
    det = world.detector
    step = max(1, int(round(spacing / gt.resolution)))
    rows, cols = np.nonzero(gt.free)
    keep = (rows % step == 0) & (cols % step == 0)
    out: Dict[str, List[float]] = defaultdict(lambda: [0.0, 0.0])
    for r, c in zip(rows[keep].tolist(), cols[keep].tolist()):
        x, y = float(gt.xs[r, c]), float(gt.ys[r, c])
        for pose in _poses_at(x, y):
            for i, _box, _vis, q in det.candidates(pose):
                o = det.objects[i]
                b = out[o.label]
                b[0] = max(b[0], q)
                if math.hypot(o.position[0] - x, o.position[1] - y) <= 2.0:
                    b[1] = max(b[1], q)
    return {k: (v[0], v[1]) for k, v in out.items()}


def sees_from(world: SimWorld, label: str, x: float, y: float) -> bool:
    det = world.detector
    return any(det.objects[i].label == label
               for pose in _poses_at(x, y) for i, _b, _v, _q in det.candidates(pose))


def passed_vantage(world: SimWorld, rec: dict) -> bool:
    """Did a position (every third of the record's trajectory) let the camera, at some
    heading, box an instance of the record's target?"""
    return any(sees_from(world, rec["target"], float(x), float(y))
               for x, y in rec["trajectory"][::3])


def _pct(recs: List[dict], key: str) -> float:
    return 100.0 * sum(float(r[key]) for r in recs) / max(1, len(recs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", default="val")
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0,
                    help="episode sampling seed, as grip eval --seed")
    ap.add_argument("--spacing", type=float, default=0.25)
    ap.add_argument("--config", default=None, help="grip config file (default: built-in "
                    "settings, not $GRIP_CONFIG)")
    ap.add_argument("--json", default="")
    ap.add_argument("--records", nargs="*", default=[],
                    help="grip eval output directories to split by detectability")
    ap.add_argument("--vantage", action="store_true",
                    help="with --records: did each failure on a detectable episode pass a "
                    "place the target can be seen from?")
    a = ap.parse_args(argv)
    s = apply_noise_preset(load_settings(a.config) if a.config else Settings(), "realistic")
    seeds = split_seeds(a.split)
    cache = SceneCache(s)
    eps = generate_episodes(seeds, a.episodes, s, base_seed=a.seed, cache=cache)
    t0 = time.perf_counter()
    views: Dict[int, Dict[str, Tuple[float, float]]] = {}
    worlds: Dict[int, SimWorld] = {}
    for seed in sorted({e.seed for e in eps}):
        gt = cache.ground_truth(seed)
        world = worlds[seed] = SimWorld(gt.scene, rng_seed=seed, noise=False, settings=s)
        views[seed] = best_views(world, gt, a.spacing)
        print("  seed %d done (%.0f s)" % (seed, time.perf_counter() - t0), file=sys.stderr)
    miss = s.sim.cam_miss_rate
    per_label: Dict[str, List[int]] = defaultdict(lambda: [0, 0, 0])
    rows = []
    for e in eps:
        q_any, q_near = views[e.seed].get(e.target, (0.0, 0.0))
        p = per_label[e.target]
        p[0] += 1
        p[1] += q_any > 0
        p[2] += q_near > 0
        rows.append({"episode": e.episode_id, "target": e.target, "best_quality": round(q_any, 3),
                     "best_quality_within_2m": round(q_near, 3),
                     "p_detect_per_frame": round((1 - miss) * q_any, 3)})
    n = len(eps)
    det_any = sum(r["best_quality"] > 0 for r in rows)
    print("| target | episodes | detectable from somewhere | from within 2 m |")
    print("|---|---|---|---|")
    for t in sorted(per_label):
        p = per_label[t]
        print("| %s | %d | %d | %d |" % (t, p[0], p[1], p[2]))
    print("\n%d of %d episodes (%.1f %%) have a target the noise-free camera can box from "
          "some reachable pose (an upper bound on SR for this camera); %.0f s"
          % (det_any, n, 100.0 * det_any / n, time.perf_counter() - t0))
    detectable = {r["episode"] for r in rows if r["best_quality"] > 0}
    for d in a.records:
        by_var: Dict[str, List[dict]] = defaultdict(list)
        with open(os.path.join(d, "episodes.jsonl")) as f:
            for line in f:
                rec = json.loads(line)
                by_var[rec["variant"]].append(rec)
        for v, recs in sorted(by_var.items()):
            sub = [r for r in recs if r["episode_id"] in detectable]
            print("%s %s: all %d episodes SR %.1f SPL %.1f; detectable %d: SR %.1f SPL %.1f"
                  % (d, v, len(recs), _pct(recs, "success"), _pct(recs, "spl"), len(sub),
                     _pct(sub, "success"), _pct(sub, "spl")))
            if a.vantage:
                failed = [r for r in sub if not r["success"]]
                never = sorted(r["episode_id"] for r in failed
                               if not passed_vantage(worlds[r["seed"]], r))
                print("  %d failures on detectable episodes; %d passed a vantage point, "
                      "%d never did: %s" % (len(failed), len(failed) - len(never), len(never),
                                            ", ".join(never)))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"split": a.split, "episodes": n, "detectable": det_any, "rows": rows},
                      f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
