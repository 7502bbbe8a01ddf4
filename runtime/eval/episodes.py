"""Episodes drawn reproducibly from a split: (scene seed, start pose, target label).

For every scene seed the candidate targets are the labels with at least one instance whose
success disc (``nav.success_radius`` around its centre) touches reachable free space
(GroundTruth.object_reachable). N episodes are dealt round-robin over the distinct targets
of the split (balanced over targets), each target cycling over the scenes that hold it; a
start pose is sampled (seeded) among reachable cells whose geodesic distance to the
target's success region is at least MIN_GEODESIC_M, so no episode is won at the start.

Everything is derived from the scene seeds, N and one base seed through crc32 (not
Python's salted hash()), so the same arguments give the same episodes in every process.
"""
from __future__ import annotations

import logging
import math
import zlib
from dataclasses import asdict, dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from runtime.config import Settings

log = logging.getLogger(__name__)

MIN_GEODESIC_M = 2.0          # brief: geodesic >= 2 m to the nearest success cell
# The paper's real-robot table (Sec. "From Simulation to Reality"): five targets, 15 trials.
PAPER_TABLE_TARGETS = ("laptop", "tv", "refrigerator", "sports ball", "backpack")
PAPER_TABLE_TRIALS = 15


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run: what the harness hands to a runner (all plain data)."""
    episode_id: str                    # stable name, e.g. "s1003-tv-02"
    seed: int                          # scene seed (drivers/sim/generator.py)
    target: str                        # COCO label to find
    start: Tuple[float, float, float]  # true start pose (x, y, theta), world frame
    world_seed: int                    # SimWorld noise stream of this episode
    geodesic: float                    # l_i (m): shortest path to the success region
    min_primitives: int                # l_i (primitives): fewest forward/rotate-90 actions

    def to_dict(self) -> dict:
        d = asdict(self)
        d["start"] = list(self.start)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "EpisodeSpec":
        return cls(str(d["episode_id"]), int(d["seed"]), str(d["target"]),
                   tuple(float(v) for v in d["start"]), int(d["world_seed"]),  # type: ignore
                   float(d["geodesic"]), int(d["min_primitives"]))


def derive_seed(*parts: object) -> int:
    """A 31-bit seed from any printable parts, identical in every process."""
    return zlib.crc32("/".join(str(p) for p in parts).encode("utf-8")) & 0x7FFFFFFF


def parse_seeds(text: str) -> List[int]:
    """A split name (train, val, test), a range "5000-5019" (inclusive) or a comma list
    "3,7,12" (ranges allowed inside: "1000-1004,1010")."""
    from drivers.sim.splits import SPLITS, split_seeds
    t = str(text).strip()
    if t in SPLITS:
        return split_seeds(t)
    out: List[int] = []
    for part in t.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise ValueError("--split: got %r, expected train, val, test, a range such as "
                             "5000-5019 or a comma list of seeds" % text) from None
    if not out or min(out) < 0:
        raise ValueError("--split: got %r, expected scene seeds >= 0" % text)
    return sorted(set(out))


class SceneCache:
    """Scenes and their ground truth, built once per process per seed."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._scenes: Dict[int, object] = {}
        self._gts: Dict[int, object] = {}

    def scene(self, seed: int):
        if seed not in self._scenes:
            from drivers.sim.generator import generate_scene
            self._scenes[seed] = generate_scene(seed)
        return self._scenes[seed]

    def ground_truth(self, seed: int):
        if seed not in self._gts:
            from drivers.sim.groundtruth import GroundTruth
            s = self.settings
            self._gts[seed] = GroundTruth(self.scene(seed), s.mapping.resolution,
                                          s.robot.radius, s.sim.robot_height)
        return self._gts[seed]


def reachable_targets(gt, success_radius: float) -> List[str]:
    """Labels of the scene with at least one instance the robot can stop near."""
    out = set()
    for obj in gt.scene.objects:
        if obj.label not in out and gt.object_reachable(obj, success_radius):
            out.add(obj.label)
    return sorted(out)


def generate_episodes(seeds: Sequence[int], n: int, settings: Settings, base_seed: int = 0,
                      targets: Optional[Sequence[str]] = None,
                      cache: Optional[SceneCache] = None,
                      min_geodesic: float = MIN_GEODESIC_M) -> List[EpisodeSpec]:
    """n episodes over the scenes `seeds`, balanced over targets (see the module doc).

    targets: restrict to these labels (each must be reachable in at least one scene).
    """
    if n < 1:
        raise ValueError("--episodes: got %r, expected at least 1" % (n,))
    seeds = sorted(set(int(s) for s in seeds))
    if not seeds:
        raise ValueError("no scene seeds given")
    cache = cache or SceneCache(settings)
    radius = settings.nav.success_radius
    step = settings.nav.forward_step
    by_target: Dict[str, List[int]] = {}
    for seed in seeds:
        gt = cache.ground_truth(seed)
        for label in reachable_targets(gt, radius):
            d = gt.geodesic(label, radius)
            if np.any(np.isfinite(d) & (d >= min_geodesic) & gt.free):
                by_target.setdefault(label, []).append(seed)
    if targets:
        missing = [t for t in targets if t not in by_target]
        if missing:
            raise ValueError("target %s: not reachable (>= %g m away) in any of the scenes "
                             "%s; present: %s" % (", ".join(repr(m) for m in missing),
                                                  min_geodesic, seed_text(seeds),
                                                  ", ".join(sorted(by_target))))
        by_target = {t: by_target[t] for t in targets}
    if not by_target:
        raise ValueError("no reachable target in scenes %s" % seed_text(seeds))
    names = sorted(by_target)
    rng = np.random.default_rng(derive_seed("targets", base_seed, *seeds))
    order = [names[i] for i in rng.permutation(len(names))]
    # Each target's scenes in a seeded order, cycled so repeated draws spread over scenes.
    scene_order = {t: [by_target[t][i] for i in np.random.default_rng(
        derive_seed("scenes", base_seed, t)).permutation(len(by_target[t]))] for t in names}
    count: Dict[str, int] = {t: 0 for t in names}
    out: List[EpisodeSpec] = []
    for i in range(n):
        label = order[i % len(order)]
        k = count[label]
        count[label] = k + 1
        seed = scene_order[label][k % len(scene_order[label])]
        pose, geo, prims = _sample_start(cache.ground_truth(seed), label, radius, step,
                                         min_geodesic, ("start", base_seed, seed, label, k))
        out.append(EpisodeSpec("s%d-%s-%02d" % (seed, label.replace(" ", "_"), k), seed,
                               label, (pose.x, pose.y, pose.theta),
                               derive_seed("world", base_seed, seed, label, k), geo, prims))
    log.info("%d episodes over %d scenes and %d targets", len(out), len(seeds), len(names))
    return out


def single_episode(seed: int, target: str, settings: Settings,
                   start: Optional[Tuple[float, float, float]] = None, base_seed: int = 0,
                   cache: Optional[SceneCache] = None) -> EpisodeSpec:
    """One episode in scene `seed` (for `grip sim episode`): the start is drawn like
    generate_episodes' (seeded, >= MIN_GEODESIC_M away) unless given. ValueError names what
    is wrong with the target or the start."""
    from runtime.types import Pose
    cache = cache or SceneCache(settings)
    gt = cache.ground_truth(seed)
    radius = settings.nav.success_radius
    if target not in gt.scene.labels:
        raise ValueError("--target %r: not in scene %s (present: %s)"
                         % (target, gt.scene.name, ", ".join(gt.scene.labels)))
    if target not in reachable_targets(gt, radius):
        raise ValueError("--target %r: no instance in %s can be reached within %g m"
                         % (target, gt.scene.name, radius))
    if start is None:
        pose = _sample_start(gt, target, radius, settings.nav.forward_step, MIN_GEODESIC_M,
                             ("start", base_seed, seed, target, 0))[0]
    else:
        pose = Pose(*start)
        if not gt.is_free(pose.x, pose.y):
            raise ValueError("--start (%.2f, %.2f): not reachable free floor in %s (too close "
                             "to an obstacle, outside, or cut off)" % (pose.x, pose.y,
                                                                      gt.scene.name))
    geo = gt.distance(pose, target, radius)
    prims = gt.min_primitives(pose, target, radius, settings.nav.forward_step)
    if not math.isfinite(geo) or prims < 0:
        raise ValueError("--target %r cannot be reached from (%.2f, %.2f) (on the robot's "
                         "10 cm / 90 deg action lattice from that heading)"
                         % (target, pose.x, pose.y))
    return EpisodeSpec("s%d-%s-x" % (seed, target.replace(" ", "_")), seed, target,
                       (pose.x, pose.y, pose.theta),
                       derive_seed("world", base_seed, seed, target, 0), geo, prims)


MAX_START_DRAWS = 50


def _sample_start(gt, label: str, radius: float, step: float, min_geodesic: float,
                  key: tuple):
    """(pose, geodesic, min primitives) of a seeded start. A start from which the robot's
    own lattice (its start heading, 90 deg turns, `step` forward) cannot reach the success
    region has no minimal primitive count and no SAE: it is drawn again (draw 0 keeps the
    plain key, so episodes without such a start never change)."""
    for attempt in range(MAX_START_DRAWS):
        k = key if attempt == 0 else key + (attempt,)
        pose = gt.sample_start_poses(1, seed=derive_seed(*k), label=label,
                                     success_radius=radius, min_distance=min_geodesic)[0]
        prims = gt.min_primitives(pose, label, radius, step)
        if prims >= 0:
            return pose, gt.distance(pose, label, radius), prims
    raise ValueError("scene %s: no start for %r among %d draws reaches it on the action "
                     "lattice" % (gt.scene.name, label, MAX_START_DRAWS))


def three_room_seeds(seeds: Sequence[int], cache: SceneCache) -> List[int]:
    """Scenes with three rooms besides hallways (the paper's real apartment)."""
    return [s for s in seeds
            if sum(1 for r in cache.scene(s).rooms if r.type != "hallway") == 3]


def paper_table_episodes(settings: Settings, split: str = "test", base_seed: int = 0,
                         trials: int = PAPER_TABLE_TRIALS,
                         targets: Sequence[str] = PAPER_TABLE_TARGETS,
                         cache: Optional[SceneCache] = None) -> List[EpisodeSpec]:
    """The real-robot table replica: three-room apartments of `split`, `trials` episodes
    per target (targets with no such apartment are skipped with a warning)."""
    from drivers.sim.splits import split_seeds
    cache = cache or SceneCache(settings)
    seeds = three_room_seeds(split_seeds(split), cache)
    out: List[EpisodeSpec] = []
    for t in targets:
        have = [s for s in seeds if t in reachable_targets(cache.ground_truth(s),
                                                           settings.nav.success_radius)]
        if not have:
            log.warning("paper table: no three-room %s apartment holds a reachable %r",
                        split, t)
            continue
        out.extend(generate_episodes(have, trials, settings, base_seed, targets=[t],
                                     cache=cache))
    return out


def seed_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return "%d-%d" % (s[0], s[-1])
    return ",".join(str(v) for v in s)


__all__ = ["EpisodeSpec", "generate_episodes", "parse_seeds", "derive_seed", "SceneCache",
           "reachable_targets", "paper_table_episodes", "three_room_seeds", "seed_text",
           "single_episode",
           "MIN_GEODESIC_M", "PAPER_TABLE_TARGETS", "PAPER_TABLE_TRIALS"]
