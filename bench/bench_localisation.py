"""Localisation and scene-graph evidence against the simulator's ground truth.

    python bench/bench_localisation.py [--split val] [--poses 40] [--presets clean,realistic]
                                       [--approaches 6] [--config FILE] [--json FILE]

The true robot pose is given, so only perception and memory are judged:

1. Localisation: from `--poses` reachable poses per scene (drivers/sim/groundtruth.py
   sample_start_poses), every accepted detection (runtime/perception/pipeline.py
   accept_detections, the same gate as the real detector) that belongs to a true object of
   its label (its box lies mostly inside that object's projected 3-D box) is localised
   with the LiDAR scan of the same pose; its planar error to the true object centre is
   split by object type (small on furniture, large floor-standing, wall-mounted), range
   band (planar camera-to-centre distance), whether the object is in another room than
   the robot (seen through a doorway), and noise preset. Confirmed detections within 4 m
   that the localiser declined to place are counted apart (no_estimate): the error
   statistics leave them out, so the count says what a lower p95 cost. `--worst N`
   logs the N largest errors (label, range source, true and estimated range).
2. DovSG calibration: at each pose the robot turns on the spot (8 headings, 2 frames
   each: repeated views from one place, the correlated case) and a scene graph per pose
   fuses the observations; every node that belongs to a true object reports its true
   planar error against its sigma (share within 2 sigma).
3. Wrongly dropped targets: approaches from 2.0-3.5 m straight toward an object the
   robot can see; every 0.15 m a frame updates the graph with its view
   (runtime/memory/evidence.py view_for_frame). An approach counts as wrongly dropped
   when, after the target was grounded (confidence >= planning.anchor_min_confidence),
   its confidence fell below that while the noise-free camera could not see it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import defaultdict
from typing import Dict, List, Optional, Tuple

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.sim.camera_model import camera_pose  # noqa: E402
from drivers.sim.generator import generate_scene  # noqa: E402
from drivers.sim.noise import apply_noise_preset  # noqa: E402
from drivers.sim.splits import split_seeds  # noqa: E402
from drivers.sim.world import SimWorld  # noqa: E402
from runtime.config import Settings, load_settings  # noqa: E402
from runtime.memory.dovsg import SceneGraph, SceneGraphParams  # noqa: E402
from runtime.memory.evidence import view_for_frame  # noqa: E402
from runtime.perception.localise import Localiser  # noqa: E402
from runtime.perception.pipeline import accept_detections  # noqa: E402
from runtime.perception.vocabulary import Vocabulary  # noqa: E402
from runtime.types import Pose  # noqa: E402

BANDS = ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 99.0))
WALL_LABELS = ("clock",)


def kind_of(obj) -> str:
    if obj.label in WALL_LABELS and obj.support is None:
        return "wall-mounted"
    return "small on furniture" if obj.support is not None else "large floor-standing"


def band_of(d: float) -> str:
    for lo, hi in BANDS:
        if lo <= d < hi:
            return "%g-%g m" % (lo, hi) if hi < 99 else ">%g m" % lo
    return "?"


def truth(world: SimWorld, pose: Pose):
    """The noise-free candidates at a pose: (object index, visible-part box), and the
    camera position."""
    _, t = camera_pose(world.settings, pose)
    return [(i, box) for i, box, _, _ in world.detector.candidates(pose)], t


def owner_of(det, objects, cands) -> Optional[int]:
    """The true object a detection belongs to: its label, the best overlap (IoU >= 0.3)
    with that object's visible-part box."""
    x1, y1, x2, y2 = det.box
    best, best_iou = None, 0.3
    for i, b in cands:
        if objects[i].label != det.label:
            continue
        iw = min(x2, b[2]) - max(x1, b[0])
        ih = min(y2, b[3]) - max(y1, b[1])
        inter = max(iw, 0.0) * max(ih, 0.0)
        union = (x2 - x1) * (y2 - y1) + (b[2] - b[0]) * (b[3] - b[1]) - inter
        iou = inter / union if union > 0 else 0.0
        if iou > best_iou:
            best, best_iou = i, iou
    return best


def stats(errs: List[float]) -> Dict[str, float]:
    a = np.asarray(errs, dtype=np.float64)
    if not a.size:
        return {"n": 0}
    return {"n": int(a.size), "median": round(float(np.median(a)), 3),
            "p95": round(float(np.percentile(a, 95)), 3),
            "over_1m": round(float(np.mean(a > 1.0)), 4)}


def _settings(config: Optional[str]) -> Settings:
    return load_settings(config) if config else Settings()


def localisation(seeds, presets, n_poses, log, n_worst: int = 0,
                 config: Optional[str] = None) -> Dict[str, dict]:
    out: Dict[str, dict] = {}
    vocab = Vocabulary.load()
    for preset in presets:
        s = apply_noise_preset(_settings(config), preset)
        loc = Localiser(s)
        errs: Dict[Tuple[str, str], List[float]] = defaultdict(list)
        within4: List[float] = []
        doorway: List[float] = []
        sources: Dict[str, List[float]] = defaultdict(list)
        labels: Dict[str, List[float]] = defaultdict(list)
        no_est: Dict[str, int] = defaultdict(int)
        worst: List[tuple] = []
        nodes_err, nodes_sig = [], []
        t0 = time.perf_counter()
        for seed in seeds:
            scene = generate_scene(seed)
            world = SimWorld(scene, rng_seed=seed, noise=s.sim.noise, settings=s)
            poses = world.ground_truth().sample_start_poses(n_poses, seed=seed + 17)
            objs = world.detector.objects
            stamp = 0.0
            for pose in poses:
                graph = SceneGraph(vocab, SceneGraphParams(half_life_s=0.0))
                for k in range(16):
                    p = Pose(pose.x, pose.y, pose.theta + (k // 2) * (2 * math.pi / 8))
                    world.set_pose(p, check=False)
                    stamp += 0.2
                    scan = world.lidar_scan(stamp)
                    dets = accept_detections(world.detections(stamp), s.perception)
                    cands, cam = truth(world, p)
                    robot_room = scene.room_at(p.x, p.y)
                    obs = []
                    for d in dets:
                        o = loc.localise(d, scan, p, stamp, others=dets)
                        if o is not None:
                            obs.append(o)
                        i = owner_of(d, objs, cands)
                        if i is None or k % 2:
                            continue   # a false positive, or the repeat frame
                        ob = objs[i]
                        rng_true = math.hypot(ob.position[0] - cam[0], ob.position[1] - cam[1])
                        if o is None:
                            # a confirmed detection the localiser declined to place:
                            # counted, so the error statistics cannot hide hard cases
                            if rng_true <= 4.0:
                                no_est[ob.label] += 1
                            continue
                        e = math.hypot(o.position[0] - ob.position[0],
                                       o.position[1] - ob.position[1])
                        errs[(kind_of(ob), band_of(rng_true))].append(e)
                        if rng_true <= 4.0:
                            within4.append(e)
                            sources[o.range_source].append(e)
                            labels[ob.label].append(e)
                            room = scene.room_at(ob.position[0], ob.position[1])
                            through = robot_room is not None and room is not None and \
                                room.id != robot_room.id
                            if through:
                                doorway.append(e)
                            est_r = math.hypot(o.position[0] - cam[0], o.position[1] - cam[1])
                            worst.append((e, ob.label, o.range_source, through, seed,
                                          round(rng_true, 2), round(est_r, 2),
                                          round(o.sigma, 2)))
                    graph.update(obs, stamp, view_for_frame(s, p, scan=scan))
                for n in graph.nodes.values():
                    cands = [o for o in objs if o.label == n.label]
                    if not cands:
                        continue
                    e = min(math.hypot(n.position[0] - o.position[0],
                                       n.position[1] - o.position[1]) for o in cands)
                    if e > 1.5:
                        continue   # a node of a false positive: not a localisation
                    nodes_err.append(e)
                    nodes_sig.append(math.sqrt(n.variance))
            log("  %s seed %d done (%.0f s)" % (preset, seed, time.perf_counter() - t0))
        ne, ns = np.asarray(nodes_err), np.asarray(nodes_sig)
        n_none = sum(no_est.values())
        worst.sort(key=lambda w: -w[0])
        for w in worst[:n_worst]:
            log("  worst %s: %.2f m %s via %s%s (seed %d, true range %.2f, estimated %.2f, "
                "sigma %.2f)" % ((preset, w[0], w[1], w[2], ", doorway" if w[3] else "")
                                 + w[4:]))
        out[preset] = {
            "within_4m": stats(within4),
            # confirmed detections within 4 m that got no position (not in within_4m)
            "no_estimate": {"n": n_none,
                            "share": round(n_none / max(1, n_none + len(within4)), 4),
                            "by_label": dict(sorted(no_est.items()))},
            "by_label": {k: stats(v) for k, v in sorted(labels.items())},
            "through_doorway": stats(doorway),
            "by_source": {k: stats(v) for k, v in sorted(sources.items())},
            "by_kind_band": {"%s / %s" % k: stats(v) for k, v in sorted(errs.items())},
            "dovsg": {"nodes": int(ne.size),
                      "within_2sigma": round(float(np.mean(ne <= 2 * ns)), 4) if ne.size else None,
                      "median_err": round(float(np.median(ne)), 3) if ne.size else None,
                      "median_sigma": round(float(np.median(ns)), 3) if ns.size else None},
        }
    return out


def approaches(seeds, presets, per_scene, log,
               config: Optional[str] = None) -> Dict[str, dict]:
    out: Dict[str, dict] = {}
    vocab = Vocabulary.load()
    for preset in presets:
        s = apply_noise_preset(_settings(config), preset)
        thr = s.planning.anchor_min_confidence
        loc = Localiser(s)
        n_app = n_drop = n_drop_any = 0
        for seed in seeds:
            scene = generate_scene(seed)
            world = SimWorld(scene, rng_seed=seed, noise=s.sim.noise, settings=s)
            clean = SimWorld(scene, rng_seed=seed, noise=False, settings=s)
            gt = world.ground_truth()
            rng = np.random.default_rng(seed)
            objs = world.detector.objects
            done, tries = 0, 0
            stamp = 0.0
            while done < per_scene and tries < 60 * per_scene:
                tries += 1
                i = int(rng.integers(len(objs)))
                ob = objs[i]
                ang = rng.uniform(-math.pi, math.pi)
                dist = rng.uniform(2.0, 3.5)
                sx, sy = ob.position[0] + dist * math.cos(ang), ob.position[1] + dist * math.sin(ang)
                if not gt.is_free(sx, sy):
                    continue
                heading = math.atan2(ob.position[1] - sy, ob.position[0] - sx)
                start = Pose(sx, sy, heading)
                if not _sees(clean, start, i):
                    continue
                graph = SceneGraph(vocab, SceneGraphParams(half_life_s=0.0))
                grounded = dropped = False
                x, y = sx, sy
                while True:
                    pose = Pose(x, y, heading)
                    world.set_pose(pose, check=False)
                    stamp += 0.5
                    scan = world.lidar_scan(stamp)
                    dets = accept_detections(world.detections(stamp), s.perception)
                    obs = [o for o in (loc.localise(d, scan, pose, stamp, others=dets) for d in dets)
                           if o is not None]
                    graph.update(obs, stamp, view_for_frame(s, pose, scan=scan))
                    conf = _target_conf(graph, ob)
                    if conf >= thr:
                        grounded = True
                    elif grounded and not _sees(clean, pose, i):
                        dropped = True
                        break
                    nx, ny = x + 0.15 * math.cos(heading), y + 0.15 * math.sin(heading)
                    if world.clearance(nx, ny) < world.radius or \
                            math.hypot(nx - ob.position[0], ny - ob.position[1]) < 0.3:
                        break
                    x, y = nx, ny
                if grounded:
                    n_app += 1
                    n_drop += dropped
                    done += 1
            log("  approaches %s seed %d: %d" % (preset, seed, done))
        out[preset] = {"approaches": n_app, "wrongly_dropped": n_drop,
                       "rate": round(n_drop / n_app, 4) if n_app else None}
    return out


def _sees(clean: SimWorld, pose: Pose, i: int) -> bool:
    """Whether the noise-free camera at `pose` could detect object i."""
    return any(j == i for j, _, _, _ in clean.detector.candidates(pose))


def _target_conf(graph: SceneGraph, ob) -> float:
    best = 0.0
    for n in graph.nodes.values():
        if n.label == ob.label and math.hypot(n.position[0] - ob.position[0],
                                              n.position[1] - ob.position[1]) < 1.0:
            best = max(best, graph.confidence(n))
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="val")
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--presets", default="clean,realistic")
    ap.add_argument("--approaches", type=int, default=6, help="approaches per scene")
    ap.add_argument("--scenes", type=int, default=0, help="first N scenes only (0: all)")
    ap.add_argument("--config", default=None, help="grip config file (default: built-in "
                    "settings), e.g. another camera mount: [robot.camera] pitch_deg = -20.0")
    ap.add_argument("--json", default="")
    ap.add_argument("--worst", type=int, default=0,
                    help="log the N largest errors within 4 m (label, range source, ranges)")
    a = ap.parse_args(argv)
    seeds = split_seeds(a.split)
    if a.scenes:
        seeds = seeds[:a.scenes]
    presets = [p for p in a.presets.split(",") if p]

    def log(msg):
        sys.stderr.write(msg + "\n")
    t0 = time.perf_counter()
    res = {"split": a.split, "scenes": len(seeds), "poses": a.poses,
           "localisation": localisation(seeds, presets, a.poses, log, a.worst, a.config)}
    if a.approaches:
        res["approaches"] = approaches(seeds, presets, a.approaches, log, a.config)
    res["seconds"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(res, indent=1)
    sys.stdout.write(text + "\n")
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
