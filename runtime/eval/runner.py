"""run_episode: one episode on SimRobot, judged afterwards against the ground truth.

The loop (runtime.nav.NavEpisode) sees only the Robot seam; the harness keeps the truth.
It records the robot's TRUE pose after every primitive (the world's pose, read in a
wrapper around robot.execute the loop cannot tell apart from the robot's own), so the path
length p_i is what the robot really drove, and judges the end pose with the ground truth:
success = declared AND within nav.success_radius of an instance centre (metrics.py).

Determinism: the world's noise stream is the episode's world_seed, the clock is virtual,
and Python's / numpy's global generators are seeded from it too before the loop starts,
so a record depends only on (spec, settings, variant, noise) and never on the engine or
the process that ran it (wall times aside).
"""
from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import os
import random
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from runtime.config import Settings
from runtime.eval.episodes import EpisodeSpec, SceneCache
from runtime.eval.metrics import MetricError, judged_success, sae_term, spl_term
from runtime.eval.variants import Variant
from runtime.types import Pose

log = logging.getLogger(__name__)

# Fields that differ between runs of the same episode on different machines or engines.
WALL_FIELDS = ("wall_s", "cpu_s", "wall_components")
# The true trajectory is stored at this precision (m) and only where the robot moved.
TRAJ_DECIMALS = 3


@dataclass
class EpisodeRecord:
    episode_id: str
    seed: int
    start: List[float]               # true start (x, y, theta), world frame
    target: str
    variant: str
    noise: str
    success: bool                    # S_i: declared AND truly within success_radius
    declared_success: bool
    path_length: float               # p_i (m): true distance driven
    geodesic: float                  # l_i (m)
    primitives: int                  # a_i: every primitive executed
    min_primitives: int              # l_i (primitives)
    final_distance: float            # true planar distance to the nearest instance centre
    success_radius: float
    time_s: float                    # robot (virtual) clock, start to end
    wall_s: float                    # wall-clock seconds of the whole episode
    cpu_s: float                     # CPU seconds of this process for it (load-robust)
    end_reason: str                  # the loop's own reason (EpisodeResult.end_reason)
    failure: str                     # "" on success, else why it counts as a failure
    chain: List[str] = field(default_factory=list)
    spl: float = 0.0                 # this episode's SPL term (metrics.spl_term)
    sae: float = 0.0                 # this episode's SAE term (metrics.sae_term)
    forward_primitives: int = 0
    rotate_primitives: int = 0
    blocked_primitives: int = 0
    final_pose: List[float] = field(default_factory=list)       # true, world frame
    estimated_pose: List[float] = field(default_factory=list)   # the robot's, map frame
    trajectory: List[List[float]] = field(default_factory=list)  # true [x, y] after moves
    detail: str = ""
    trace: str = ""                  # trace file path ("" when not traced)
    loop_stats: Dict[str, float] = field(default_factory=dict)  # the loop's own counters
    wall_components: Dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> "EpisodeRecord":
        names = set(cls.__dataclass_fields__)
        missing = [k for k in ("episode_id", "seed", "target", "variant", "success",
                               "declared_success", "path_length", "geodesic", "primitives",
                               "min_primitives") if k not in d]
        if missing:
            raise ValueError("episode record lacks %s" % ", ".join(missing))
        d = dict(d)
        d.setdefault("cpu_s", 0.0)
        return cls(**{k: v for k, v in d.items() if k in names})

    def comparable(self) -> Dict[str, Any]:
        """The record without wall-clock fields (what must match across engines)."""
        d = self.to_dict()
        for k in WALL_FIELDS:
            d.pop(k, None)
        return d


class NavNotAvailable(RuntimeError):
    """runtime.nav has no NavEpisode yet (the loop has not landed)."""


def default_episode_factory() -> Callable:
    try:
        from runtime.nav import NavEpisode  # type: ignore[attr-defined]
    except ImportError as exc:
        raise NavNotAvailable("the navigation loop runtime.nav.NavEpisode is not available "
                              "in this version (%s); nothing was run" % exc) from None
    return NavEpisode


def warm_up() -> None:
    """Compile / load every kernel once per process, the simulator's with the loop's, so
    no episode's wall time pays for compilation."""
    from drivers.sim.warmup import register_sim_kernels
    from runtime.warmup import warm_up_all
    register_sim_kernels()
    warm_up_all(sim=True)


class _TrueTrajectory:
    """Wraps robot.execute to log the world's pose after every primitive."""

    def __init__(self, robot) -> None:
        self.world = robot.world
        p = self.world.pose
        self.poses: List[Pose] = [p]
        self.length = 0.0
        self.blocked = 0
        inner = robot.execute

        async def execute(primitive, *args, **kwargs):
            result = await inner(primitive, *args, **kwargs)
            q = self.world.pose
            last = self.poses[-1]
            self.length += math.hypot(q.x - last.x, q.y - last.y)
            self.poses.append(q)
            if getattr(result.outcome, "value", "") == "blocked":
                self.blocked += 1
            return result

        robot.execute = execute   # an instance attribute: the loop calls this one

    def points(self) -> List[List[float]]:
        out: List[List[float]] = []
        for p in self.poses:
            xy = [round(p.x, TRAJ_DECIMALS), round(p.y, TRAJ_DECIMALS)]
            if not out or out[-1] != xy:
                out.append(xy)
        return out


_CACHE: Dict[Tuple[float, float, float], SceneCache] = {}


def _scene_cache(settings: Settings) -> SceneCache:
    """One ground-truth cache per process and robot geometry (workers reuse it)."""
    key = (settings.mapping.resolution, settings.robot.radius, settings.sim.robot_height)
    if key not in _CACHE:
        _CACHE[key] = SceneCache(settings)
    return _CACHE[key]


def prepare_settings(settings: Settings, variant: Variant, noise: str) -> Settings:
    """The episode's settings: the noise preset, then the variant's overrides. Every
    episode starts with an empty scene graph: a memory.path from the config (a robot's
    saved graph) would hand it another apartment's objects as places to look."""
    from drivers.sim.noise import apply_noise_preset
    s = variant.apply(apply_noise_preset(settings, noise))
    if s.memory.path:
        s = dataclasses.replace(s, memory=dataclasses.replace(s.memory, path=""))
    return s


def run_episode(spec: EpisodeSpec, settings: Settings, variant: Variant,
                noise: str = "realistic", trace_path: Optional[str] = None,
                episode_factory: Optional[Callable] = None,
                grid_out: Optional[list] = None) -> EpisodeRecord:
    """Run one episode and judge it (see the module doc).

    episode_factory: the loop class (default runtime.nav.NavEpisode), called as
    factory(robot, settings, goal=..., grid=..., trace=...) with the NavEpisode contract.
    grid_out: if a list, the SemanticGrid the robot built is appended to it (for pictures).
    """
    factory = episode_factory or default_episode_factory()
    s = prepare_settings(settings, variant, noise)
    cache = _scene_cache(s)
    scene = cache.scene(spec.seed)
    gt = cache.ground_truth(spec.seed)
    start = Pose(*spec.start)
    from drivers.sim.sim_robot import SimRobot
    from runtime.clock import VirtualClock
    robot = SimRobot(s, scene=scene, seed=spec.world_seed, clock=VirtualClock(auto=True),
                     start_pose=start)
    truth = _TrueTrajectory(robot)
    if variant.oracle_grid:
        from runtime.eval.oracle import oracle_grid
        grid = oracle_grid(gt, start, s)
    else:
        from runtime.mapping.grid import SemanticGrid
        grid = SemanticGrid(s.mapping, footprint_radius=s.robot.radius)
    if grid_out is not None:
        grid_out.append(grid)
    trace = _open_trace(trace_path) if trace_path else None
    warm_up()   # once per process, outside the episode's wall time
    random.seed(spec.world_seed)
    np.random.seed(spec.world_seed & 0xFFFFFFFF)
    t0, c0 = time.perf_counter(), time.process_time()
    result = None
    error = ""
    try:
        result = asyncio.run(_drive(robot, factory, s, spec.target, grid, trace))
    except Exception as exc:  # judged as a failure with the reason, never lost
        log.warning("episode %s (%s) raised %s: %s", spec.episode_id, variant.name,
                    type(exc).__name__, exc, exc_info=log.isEnabledFor(logging.DEBUG))
        error = "%s: %s" % (type(exc).__name__, exc)
    finally:
        if trace is not None and hasattr(trace, "close"):
            trace.close()
    wall = (time.perf_counter() - t0, time.process_time() - c0)
    return _judge(spec, s, variant, noise, gt, robot, truth, result, error, wall,
                  trace_path or "")


async def _drive(robot, factory, settings, goal, grid, trace):
    await robot.start()
    try:
        episode = factory(robot, settings, goal=goal, grid=grid, trace=trace)
        return await episode.run()
    finally:
        await robot.close()


def trace_file(trace_dir: str, spec: EpisodeSpec, variant: Variant) -> str:
    """Where an engine puts an episode's trace under trace_dir."""
    return os.path.join(trace_dir, "%s.%s.jsonl" % (spec.episode_id, variant.name))


def _open_trace(path: str):
    try:
        from runtime.nav import TraceWriter  # type: ignore[attr-defined]
    except ImportError:
        raise NavNotAvailable("tracing needs runtime.nav.TraceWriter, which this version "
                              "does not have") from None
    return TraceWriter(path)


def _judge(spec, s, variant, noise, gt, robot, truth, result, error, wall, trace_path
           ) -> EpisodeRecord:
    radius = s.nav.success_radius
    end = robot.world.pose
    dist = gt.goal_distance(end.x, end.y, spec.target)
    declared = bool(result is not None and result.declared_success)
    success = judged_success(declared, dist, radius)
    if success:
        failure = ""
    elif error:
        failure = "error: " + error
    elif declared:
        failure = "declared %.2f m from the nearest %s (radius %.2f m)" % (
            dist, spec.target, radius)
    else:
        failure = result.end_reason + (": " + result.detail if result.detail else "")
    # a_i as the harness counted it (every execute call), not as the loop reports it.
    n_prims = len(truth.poses) - 1
    if result is not None and int(result.primitives) != n_prims:
        log.debug("episode %s: the loop reports %d primitives, %d were executed",
                  spec.episode_id, result.primitives, n_prims)
    ident = spec.episode_id
    est = result.final_pose if result is not None else None
    terms = []
    for fn, args in ((spl_term, (spec.geodesic, truth.length)),
                     (sae_term, (spec.min_primitives, n_prims))):
        try:
            terms.append(fn(success, *args, ident))
        except MetricError as exc:
            # Keep the record (nothing is lost); the report raises on it, naming the episode.
            log.error("%s", exc)
            terms.append(float("nan"))
    return EpisodeRecord(
        episode_id=spec.episode_id, seed=spec.seed, start=list(spec.start),
        target=spec.target, variant=variant.name, noise=noise, success=success,
        declared_success=declared, path_length=truth.length, geodesic=spec.geodesic,
        primitives=n_prims, min_primitives=spec.min_primitives, final_distance=dist,
        success_radius=radius,
        time_s=float(result.duration_s) if result is not None else float(robot.clock.now()),
        wall_s=wall[0], cpu_s=wall[1],
        end_reason=result.end_reason if result is not None else "error",
        failure=failure, chain=list(result.chain) if result is not None else [],
        spl=terms[0],
        sae=terms[1],
        forward_primitives=int(result.forward_primitives) if result is not None else 0,
        rotate_primitives=int(result.rotate_primitives) if result is not None else 0,
        blocked_primitives=truth.blocked,
        final_pose=[end.x, end.y, end.theta],
        estimated_pose=[est.x, est.y, est.theta] if est is not None else [],
        trajectory=truth.points(), detail=result.detail if result is not None else error,
        trace=trace_path,
        wall_components=dict(result.wall_s) if result is not None else {},
        loop_stats=_loop_stats(result))


# EpisodeResult counters worth keeping per episode (those the loop version provides).
_STATS = ("steps", "slips", "bumps", "dstar_repairs", "scan_matches", "pose_sigma")


def _loop_stats(result) -> Dict[str, float]:
    if result is None:
        return {}
    return {k: float(getattr(result, k)) for k in _STATS if hasattr(result, k)}


__all__ = ["EpisodeRecord", "run_episode", "prepare_settings", "NavNotAvailable",
           "default_episode_factory", "trace_file", "warm_up", "WALL_FIELDS"]
