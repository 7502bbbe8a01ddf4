"""NavEpisode: one ObjectNav episode on the Robot seam (the paper's Algorithm 1).

Each step is stop-and-go: decide (Navigator) -> one primitive -> PoseTracker predict
(odometry, IMU check) -> a scan that started after the primitive ended: scan match,
integrate, re-assert bump marks -> a frame captured after it: perception, target memory,
scene graph (with its view cone), camera coverage. Budgets: nav.max_steps primitives and
nav.max_time_s of robot clock. Heavy work runs through `offload` when given (the service's
executor); with None it runs inline, which SimRobot's auto-advancing VirtualClock needs
(it cannot see executor work and would race ahead).

Map upkeep: SemanticGrid.decay() is never called during an episode; walls and explored
free space must not fade (a 120 s half-life would erase the apartment). What may fade are
the bump / stall marks the LiDAR cannot see (nav.blocked_mark_s); moved furniture and
people are cleared by the next scans' free-space beams, not by time.
"""
from __future__ import annotations

import asyncio
import logging
import math
import random
import time
import zlib
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from runtime.mapping.grid import SemanticGrid
from runtime.memory.evidence import view_for_frame
from runtime.nav import navigator as nv
from runtime.nav.coverage import CameraCoverage, hfov_of
from runtime.nav.exploration import Explorer
from runtime.nav.path_field import cell_near, path_distance
from runtime.nav.pose_tracker import PoseTracker
from runtime.nav.recovery import Recovery
from runtime.nav.relaxed_grid import RelaxedGrid
from runtime.nav.relay_policy import RelayPolicy, goal_likelihood
from runtime.nav.room_prior import RoomPrior
from runtime.nav.rooms import looked_through, segment, wrong_rooms
from runtime.nav.result import (END_CANCELLED, END_DECLARED, END_ERROR, END_GAVE_UP,
                                END_STEP_BUDGET, END_TIME_BUDGET, EpisodeResult)
from runtime.nav.target_memory import OCCLUDERS, TargetMemory
from runtime.perception.object_sizes import typical_height
from runtime.planning.grid_planner import GridPlanner
from runtime.planning.primitives import execute as ideal_poses, path_to_primitives
from runtime.robot import RobotError
from runtime.types import Outcome, Pose, Primitive, PrimitiveKind, wrap_angle

log = logging.getLogger(__name__)

SENSOR_TIMEOUT_S = 5.0
MIN_BOX_PX = 20.0        # the box side the look range is sized for
MAX_BLOCKED_IN_ROW = 3   # bumps / stalls in a row before recovering
NO_PLAN_LIMIT = 25       # decisions in a row without a primitive: give up
_WARM = False


def warm_up() -> None:
    """Compile / load every kernel the loop calls (once per process), through the shared
    registry (runtime/warmup.py, which holds the loop's path-distance kernel too). The
    simulator's own kernels are the caller's (the core never imports drivers/)."""
    global _WARM
    if _WARM:
        return
    from runtime.warmup import warm_up_all
    warm_up_all()
    _WARM = True


class _Context:
    """What the navigator reads for one decision (built once per step)."""

    def __init__(self, ep: "NavEpisode") -> None:
        self.ep = ep
        self.grid = ep.grid
        self.pose = ep.tracker.pose
        self.pose_sigma = ep.tracker.estimate.sigma_xy
        start = ep.grid.world_to_cell(self.pose.x, self.pose.y)
        t0 = time.perf_counter()
        ep.plan_grid.robot_xy = (self.pose.x, self.pose.y)
        self.dist = path_distance(ep.plan_grid.traversability(), start, ep.grid.resolution)
        self.looked = ep.coverage.array()
        self._gain: Optional[np.ndarray] = None
        self._room: Any = False   # not computed yet
        self._done: Any = False
        self._turns: Optional[List[Tuple[float, float, int]]] = None
        ep._wall["planning"] += time.perf_counter() - t0

    @property
    def room_done(self) -> Optional[np.ndarray]:
        """Per cell: its room was looked through (rooms.py); None when nav.room_search is
        off. Computed on first use this step."""
        if self._done is False:
            self._done = None
            if self.ep.settings.nav.room_search:
                t0 = time.perf_counter()
                g = self.grid
                rooms = segment(g.free(), g.resolution)
                self._done = looked_through(rooms, self.looked, g.resolution,
                                            self.ep.wrong_rooms(rooms))[0]
                self.ep._wall["planning"] += time.perf_counter() - t0
        return self._done

    @property
    def room_weight(self) -> Optional[np.ndarray]:
        """The room prior per cell (room_prior.py), computed on first use this step."""
        if self._room is False:
            self._room = self.ep.room_weight()
        return self._room

    def view_gain(self, xy: Tuple[float, float], radius: float) -> float:
        g = self.grid
        r, c = g.world_to_cell(*xy)
        k = max(1, int(round(radius / g.resolution)))
        h, w = g.shape
        r0, r1, c0, c1 = max(0, r - k), min(h, r + k + 1), max(0, c - k), min(w, c + k + 1)
        if r0 >= r1 or c0 >= c1:
            return 0.0
        free = g.free()[r0:r1, c0:c1] & (self.looked[r0:r1, c0:c1] < 1.0)
        return float(free.sum()) * g.resolution ** 2

    def look_again(self) -> None:
        """Forget what the camera has looked at (the navigator's second sweep)."""
        ep = self.ep
        ep.coverage.forget()
        self.looked = ep.coverage.array()
        # looking again is progress afresh (the mark is the looked-at area)
        ep._progress_mark = (0.0,) + ep._progress_mark[1:]

    def dist_from(self, cell: Tuple[int, int]) -> np.ndarray:
        """Path distance from `cell` to every cell (the field `dist` is from the robot)."""
        t0 = time.perf_counter()
        out = path_distance(self.ep.plan_grid.traversability(), cell, self.grid.resolution)
        self.ep._wall["planning"] += time.perf_counter() - t0
        return out

    def cell_near(self, xy: Tuple[float, float], radius: float,
                  inner: float = 0.0) -> Optional[Tuple[int, int]]:
        """The reachable cell within radius of xy (and at least `inner` from it) that is
        nearest the robot by path."""
        return cell_near(self.grid, self.dist, xy, radius, inner)

    def prior_at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        return self.ep.prior_at(xs, ys)

    def turns(self) -> List[Tuple[float, float, int]]:
        """(angle, unlooked m^2 a frame there would cover, rotations) per other heading
        (once per decision: nothing a decision does changes them)."""
        if self._turns is None:
            self._turns = self._turns_now()
        return self._turns

    def _turns_now(self) -> List[Tuple[float, float, int]]:
        ep = self.ep
        if ep.last_scan is None:
            return []
        step = math.radians(ep.settings.nav.rotate_step_deg)
        n_max = max(1, int(round(math.pi / step)))
        turns = []
        for k in range(1, n_max + 1):
            for sgn in ((1,) if k * step >= math.pi - 1e-6 else (1, -1)):
                turns.append((sgn * k * step, 1 if k * step <= math.radians(
                    ep.settings.nav.max_rotation_deg) else 2))
        cam = self.pose.compose(ep.camera_offset)
        gains = ep.coverage.unlooked_by_heading(
            cam, [cam.theta + a for a, _ in turns], ep.last_scan, ep.tracker.lidar_pose(),
            self.room_weight)
        return [(a, g, n) for (a, n), g in zip(turns, gains)]

    def visit(self, label: str, outcome: str, xy: Tuple[float, float]) -> None:
        self.ep.visit(label, outcome, xy)

    @property
    def last_frame_stamp(self) -> float:
        return self.ep._last_frame_stamp

    def can_see(self, h: Any) -> Any:
        """Would the camera, where it stands now, see hypothesis h?"""
        ep = self.ep
        cam = self.pose.compose(ep.camera_offset)
        return ep.memory.visibility(h, cam, ep.last_scan, ep.tracker.lidar_pose(),
                                    ep.occluders())


class NavEpisode:
    """See runtime/nav/__init__.py for the contract."""

    def __init__(self, robot: Any, settings: Any, goal: str, symbolic: Any = None,
                 grid: Optional[SemanticGrid] = None, trace: Any = None,
                 offload: Optional[Callable[..., Any]] = None) -> None:
        from runtime.memory.layer import SymbolicLayer
        if not isinstance(goal, str) or not goal.strip():
            raise ValueError("goal: got %r, expected an object name such as 'backpack'"
                             % (goal,))
        self.robot = robot
        self.settings = settings
        self.trace = trace
        self.offload = offload
        self.grid = grid if grid is not None else SemanticGrid(
            settings.mapping, footprint_radius=settings.robot.radius)
        self.symbolic = symbolic if symbolic is not None else SymbolicLayer.from_settings(
            settings, grid=self.grid)
        self.symbolic.set_grid(self.grid)
        # a bad target word fails here, before anything moves
        self.goal_text = goal
        self.goal = self.symbolic.vocab.resolve(goal)
        nav = settings.nav
        # seeded from the goal's bytes, not hash() (salted per process): the same episode
        # gives the same random relays / walk serially, on a pool and on Ray
        self.rng = random.Random(zlib.crc32(str(self.goal).encode("utf-8")))
        self.tracker = PoseTracker(settings)
        hfov, vfov = hfov_of(settings)
        self.hfov, self.vfov = hfov, vfov
        cam = settings.robot.camera
        height = typical_height(self.goal)[0]
        look = min(cam.max_range, cam.fy * height / MIN_BOX_PX)
        self.look_range = max(1.0, look)
        lidar = settings.hardware.lidar
        self.coverage = CameraCoverage(self.grid, hfov, self.look_range,
                                       lidar_yaw=math.radians(lidar.mount_yaw_deg))
        self.memory = TargetMemory(self.goal, hfov, vfov, cam.z, cam.max_range,
                                   pitch=math.radians(cam.pitch_deg))
        g = self.symbolic.graph   # a map kept from earlier episodes: where the goal was
        self.recalled = self.memory.recall(
            (n.position, math.sqrt(max(n.variance, 0.0)),
             g.confidence(n, stamp=max(g.stamp, robot.clock.now())), n.last_seen)
            for n in g.find(self.goal))
        self.explorer = Explorer(nav.explore_policy, self.rng)
        # the KG's room lifts (pure, cached per label): one object serves nav.room_search's
        # wrong rooms (rooms.py) and the room prior's weights
        lifts = (RoomPrior(self.symbolic.kg, self.goal)
                 if nav.use_kg and self.symbolic.kg is not None else None)
        self.room_odds = lifts if nav.room_search else None
        self.room_prior = (lifts if nav.room_prior and nav.explore_policy == "semantic"
                           else None)
        self.relays = RelayPolicy(nav.relay_policy, self.goal, self.symbolic, settings,
                                  self.rng)
        self.navigator = nv.Navigator(settings, self.explorer, self.relays, self.memory, hfov)
        self.planner = GridPlanner(settings.planning)
        self.plan_grid = RelaxedGrid(self.grid)
        self.recovery = Recovery(settings, self.symbolic)
        self._progress_mark = (0.0, 0, 0)   # (looked area, goal hits, relays reached)
        self._since_progress = 0
        self._failures_seen = 0
        self.camera_offset = Pose(cam.x, cam.y, math.radians(cam.yaw_deg))
        self._pipeline = None
        self._wall: Dict[str, float] = {"perception": 0.0, "mapping": 0.0, "planning": 0.0,
                                        "symbolic": 0.0, "robot": 0.0}
        self.primitives = 0
        self.forward = 0
        self.rotations = 0
        self.steps = 0
        self.bumps = 0
        self.dstar_repairs = 0
        self.chain: List[str] = []
        self.visits: List[Any] = []
        self._queue: List[Primitive] = []
        self._queue_goal: Optional[Tuple[int, int]] = None
        self._queue_poses: List[Pose] = []
        self._last_version = -1
        self._blocked_in_row = 0
        self._no_plan = 0
        self._last_progress_step = 0
        self._best_goal_dist = math.inf
        self._t0 = 0.0
        self._last_frame_stamp = -math.inf
        self.last_scan: Any = None

    # --- helpers ------------------------------------------------------------------

    def _event(self, kind: str, **fields: Any) -> None:
        if self.trace is not None:
            self.trace.write(kind, t=self.robot.clock.now() - self._t0, step=self.primitives,
                             **fields)

    async def _run(self, fn: Callable[..., Any], *args: Any) -> Any:
        if self.offload is None:
            return fn(*args)
        return await self.offload(fn, *args)

    def _perception(self) -> Any:
        if self._pipeline is None:
            from runtime.perception.pipeline import PerceptionPipeline
            self._pipeline = PerceptionPipeline(self.settings, detector=None)
        return self._pipeline

    def visit(self, label: str, outcome: str, xy: Tuple[float, float]) -> None:
        from runtime.introspection.diagnosis import AnchorVisit
        self.visits.append(AnchorVisit(label, self.robot.clock.now(), outcome,
                                       (float(xy[0]), float(xy[1]))))
        if outcome == "reached":
            self.chain.append(label)
        self._event("relay", label=label, outcome=outcome, xy=list(xy))

    def occluders(self) -> List[Tuple[float, float]]:
        return [(float(n.position[0]), float(n.position[1]))
                for n in self.symbolic.graph.nodes.values() if n.label in OCCLUDERS]

    def _seen_nodes(self):
        """(label, (x, y), confidence) of every scene-graph node, for the room lifts."""
        g = self.symbolic.graph
        return ((n.label, (float(n.position[0]), float(n.position[1])), g.confidence(n))
                for n in g.nodes.values())

    def wrong_rooms(self, rooms: np.ndarray) -> np.ndarray:
        """Per room id of `rooms`: what was seen in it argues against the goal
        (rooms.py). Without a knowledge graph no room is wrong."""
        if self.room_odds is None:
            return np.zeros(int(rooms.max()) + 1, bool)
        kg = self.symbolic.kg
        return wrong_rooms(rooms, self.grid, (
            n for n in self._seen_nodes() if n[0] != self.goal and n[0] in kg),
            self.room_odds.log_lift)

    def room_weight(self) -> Optional[np.ndarray]:
        """Exploration weight per cell from the labels seen in its room (None: none)."""
        if self.room_prior is None:
            return None
        t = time.perf_counter()
        out = self.room_prior.weight(self.grid, self._seen_nodes())
        self._wall["symbolic"] += time.perf_counter() - t
        return out

    def prior_at(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Co-occurrence prior near world points: max P(goal | label) x confidence over
        the scene-graph nodes within PRIOR_RADIUS (0 with nav.use_kg off)."""
        from runtime.nav.exploration import PRIOR_RADIUS
        out = np.zeros(np.shape(xs))
        if not self.settings.nav.use_kg:
            return out
        g = self.symbolic.graph
        kg = self.symbolic.kg
        for n in g.nodes.values():
            if n.label == self.goal or n.label not in kg:
                continue
            p = goal_likelihood(kg, n.label, self.goal) * g.confidence(n)
            if p <= 0:
                continue
            near = (xs - n.position[0]) ** 2 + (ys - n.position[1]) ** 2 <= PRIOR_RADIUS ** 2
            out = np.where(near, np.maximum(out, p), out)
        return out

    # --- sensing ------------------------------------------------------------------

    async def _sense(self, since: float, matched: bool = True) -> None:
        robot = self.robot
        t = time.perf_counter()
        scan = await robot.next_scan(SENSOR_TIMEOUT_S, since=since)
        self._wall["robot"] += time.perf_counter() - t
        t = time.perf_counter()
        if matched:
            await self._run(self.tracker.correct, self.grid, scan)
        lidar_pose = self.tracker.lidar_pose()
        self.last_scan = scan
        await self._run(self.grid.integrate_scan, scan, lidar_pose)
        self.grid.reassert_marks(robot.clock.now(), self.settings.nav.blocked_mark_s)
        self._wall["mapping"] += time.perf_counter() - t
        await self._look(since, scan, lidar_pose)

    async def _look(self, since: float, scan: Any, lidar_pose: Pose) -> None:
        """One frame captured at or after `since`: perceive, remember, cover."""
        robot = self.robot
        t = time.perf_counter()
        frame = await robot.next_frame(SENSOR_TIMEOUT_S,
                                       since=max(since, self._last_frame_stamp + 1e-6))
        self._last_frame_stamp = frame.stamp
        self._wall["robot"] += time.perf_counter() - t
        pose = self.tracker.pose
        t = time.perf_counter()
        if frame.image is not None and frame.detections is None and \
                self._perception().detector is None:
            from runtime.perception.detector import Detector
            self._perception().detector = Detector(self.settings.perception)
        seen = await self._run(self._perception().process, frame, scan, pose)
        self._wall["perception"] += time.perf_counter() - t
        t = time.perf_counter()
        cam = pose.compose(self.camera_offset)
        obs = [o for o in seen.observations if o.label in self.symbolic.vocab]
        hit, rivaled = self.memory.observe(obs, frame.stamp, (cam.x, cam.y))
        missed = self.memory.missed(cam, scan, lidar_pose, hit, frame.stamp,
                                    self.occluders())
        if hit or missed or rivaled:
            self._event("goal_memory", hit=hit, missed=missed, rivaled=rivaled,
                        hypotheses=[h.to_dict() for h in self.memory.hypotheses])
        # the 3-D view (vertical field of view, occlusion by LiDAR and grid): a node the
        # camera could not really see loses no confidence
        view = view_for_frame(self.settings, pose, scan=scan, grid=self.grid)
        try:
            self.symbolic.observe(obs, frame.stamp, view)
        except ValueError as exc:
            log.warning("scene graph update skipped: %s", exc)
        self._wall["symbolic"] += time.perf_counter() - t
        t = time.perf_counter()
        self.coverage.record(cam, scan, lidar_pose)
        self._wall["mapping"] += time.perf_counter() - t

    # --- motion -------------------------------------------------------------------

    def _rotation(self, angle: float, fine: bool) -> Primitive:
        """A rotation towards `angle` (rad): the paper's +-90 deg, or multiples of
        nav.look_step_deg when fine."""
        step = math.radians(self.settings.nav.look_step_deg if fine else
                            self.settings.nav.rotate_step_deg)
        n = max(1, int(round(abs(angle) / step)))
        amount = math.copysign(min(n * step, math.radians(self.settings.nav.max_rotation_deg)),
                               angle)
        return Primitive.rotate(amount)

    def _plan_primitive(self, decision: nv.Decision) -> Optional[Primitive]:
        pose = self.tracker.pose
        if decision.rotate:
            return self._rotation(decision.rotate, fine=True)
        if decision.state == nv.EXPLORE and decision.goal_cell is None:
            return self._random_walk()
        if decision.goal_cell is None:
            if decision.face_xy is not None:
                b = math.atan2(decision.face_xy[1] - pose.y, decision.face_xy[0] - pose.x)
                off = wrap_angle(b - pose.theta)
                # within half a rotation step is as faced as the steps allow (the
                # navigator's tolerance): a full step would overshoot and turn back
                half = 0.5 * math.radians(self.settings.nav.look_step_deg)
                if abs(off) < max(math.radians(5.0), half + math.radians(1.0)):
                    return None
                return self._rotation(off, fine=True)
            return None
        goal = decision.goal_cell
        # reuse the queued route while it is still valid (same goal, on track, clear)
        if self._queue and self._queue_goal == goal and self._queue_poses:
            exp = self._queue_poses[0]
            ok = pose.distance_to(exp) < 0.05 and abs(wrap_angle(pose.theta - exp.theta)) < \
                math.radians(8.0)
            if ok and self.grid.version != self._last_version:
                ok = self._route_clear(pose, self._queue)
            if ok:
                self._last_version = self.grid.version
                prim = self._queue.pop(0)
                self._queue_poses = ideal_poses(pose, [prim])[1:] + self._queue_poses[1:]
                return prim
        t = time.perf_counter()
        start = self.grid.world_to_cell(pose.x, pose.y)
        before = (self.planner._dstar, self.planner._geometry)
        self.plan_grid.robot_xy = (pose.x, pose.y)
        res = self.planner.plan_cells(self.plan_grid, start, goal)
        if before[0] is not None and self.planner._dstar is before[0] and \
                self.planner._dstar.goal == goal and self._queue_goal == goal and \
                self.grid.version != self._last_version:
            self.dstar_repairs += 1
        prims: List[Primitive] = []
        if res.reachable and len(res.path) >= 2:
            prims = path_to_primitives(res.path, pose, self.plan_grid,
                                       self.settings.nav.forward_step)
            if not prims:
                prims = self._squeeze(pose, res.path)
        self._wall["planning"] += time.perf_counter() - t
        self._last_version = self.grid.version
        if not prims:
            self._queue = []
            self._queue_goal = None
            self._event("plan_failed", goal_cell=list(goal), reason=res.reason or
                        "no lattice route", state=decision.state)
            return None
        self._queue = prims[1:]
        self._queue_goal = goal
        self._queue_poses = ideal_poses(pose, prims)[1:]
        return prims[0]

    def _squeeze(self, pose: Pose, path: List[Tuple[int, int]]) -> List[Primitive]:
        """The lattice follower found no 10 cm route (a gap narrower than its lattice, or
        the robot stands in an inflated cell): turn towards the path a few cells ahead,
        or creep along it by a shorter forward step."""
        tx, ty = self.grid.cell_to_world(*path[min(len(path) - 1, 4)])
        off = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - pose.theta)
        # a turn only when it brings the heading nearer: within half a rotation step it
        # would overshoot, and the next squeeze would turn back (a +-90 deg see-saw)
        half = 0.5 * math.radians(self.settings.nav.look_step_deg)
        if abs(off) > max(math.radians(30.0), half + math.radians(1.0)):
            return [self._rotation(off, fine=True)]
        d = min(self.settings.nav.forward_step, math.hypot(tx - pose.x, ty - pose.y))
        return [Primitive.forward(max(d, 0.02))]

    def _check_progress(self) -> None:
        """Progress = more floor looked at, a new goal sighting or a relay reached; without
        it for long (or on a new failed visit) ask introspection for a repair."""
        looked = float(np.minimum(self.coverage.array(), 1.0).sum()) * \
            self.grid.resolution ** 2
        hits = sum(h.hits for h in self.memory.hypotheses)
        mark = (looked, hits, len(self.chain))
        old = self._progress_mark
        if looked > old[0] + 0.5 or hits > old[1] or mark[2] > old[2]:
            self._progress_mark = mark
            self._since_progress = 0
        else:
            self._since_progress += 1
        failures = sum(1 for v in self.visits if v.outcome != "reached")
        new_failure = failures > self._failures_seen
        self._failures_seen = failures
        if not self.recovery.due(self.primitives, self._since_progress, new_failure):
            return
        from runtime.introspection.diagnosis import NavTrace
        pose = self.tracker.pose
        nxt = [self.navigator.relay.label] if self.navigator.relay is not None else []
        trace = NavTrace(self.goal, (pose.x, pose.y), chain=nxt, visits=list(self.visits),
                         steps=self.primitives, steps_since_progress=self._since_progress,
                         stamp=self.robot.clock.now())
        plan = self.recovery.repair(trace, self.primitives)
        done = self.recovery.apply(plan, self.relays, self.navigator)
        self._since_progress = 0
        self._event("repair", source=plan.source, chain=plan.chain, dropped=plan.dropped,
                    diagnoses=[d.to_dict() for d in plan.diagnoses], applied=done,
                    reasons=plan.reasons)

    def _route_clear(self, pose: Pose, prims: List[Primitive]) -> bool:
        self.plan_grid.robot_xy = (pose.x, pose.y)
        cost = self.plan_grid.traversability()
        for p in ideal_poses(pose, prims)[1:]:
            r, c = self.grid.world_to_cell(p.x, p.y)
            if not self.grid.in_bounds((r, c)) or not math.isfinite(cost[r, c]):
                return False
        return True

    def _random_walk(self) -> Primitive:
        pose = self.tracker.pose
        step = self.settings.nav.forward_step
        cost = self.grid.traversability()
        ok = True
        for f in (0.5, 1.0, 1.5):
            x = pose.x + f * step * math.cos(pose.theta)
            y = pose.y + f * step * math.sin(pose.theta)
            r, c = self.grid.world_to_cell(x, y)
            if not self.grid.in_bounds((r, c)) or not math.isfinite(cost[r, c]):
                ok = False
        if ok and self.rng.random() > 0.1:
            return Primitive.forward(step)
        return Primitive.rotate(self.explorer.random_walk_turn() *
                                math.radians(self.settings.nav.rotate_step_deg))

    def _mark_bump(self, result: Any) -> None:
        pose = self.tracker.pose
        if result.primitive.kind is not PrimitiveKind.FORWARD:
            return
        ahead = self.settings.robot.radius + 0.04
        sign = 1.0 if result.primitive.amount >= 0 else -1.0
        x = pose.x + sign * ahead * math.cos(pose.theta)
        y = pose.y + sign * ahead * math.sin(pose.theta)
        self.grid.mark_blocked(x, y, 0.05, self.robot.clock.now())
        self._event("bump_mark", xy=[x, y], outcome=result.outcome.value)

    # --- the loop -----------------------------------------------------------------

    def _result(self, reason: str, detail: str, declared: bool = False) -> EpisodeResult:
        h = self.memory.best()
        est = None if h is None else Pose(h.x, h.y, 0.0)
        res = EpisodeResult(goal=self.goal, declared_success=declared, end_reason=reason,
                            primitives=self.primitives, forward_primitives=self.forward,
                            rotate_primitives=self.rotations,
                            duration_s=self.robot.clock.now() - self._t0,
                            final_pose=self.tracker.pose, goal_estimate=est,
                            chain=list(self.chain), detail=detail,
                            wall_s={k: round(v, 4) for k, v in self._wall.items()},
                            steps=self.steps)
        res.pose_sigma = self.tracker.estimate.sigma_xy
        res.slips = self.tracker.slips
        res.bumps = self.bumps
        res.dstar_repairs = self.dstar_repairs
        res.scan_matches = self.tracker.matches
        self._event("end", reason=reason, detail=detail, declared=declared,
                    primitives=self.primitives, pose=self.tracker.pose)
        return res

    async def run(self) -> EpisodeResult:
        t = time.perf_counter()
        await self._run(warm_up)
        self._wall["warmup"] = time.perf_counter() - t
        try:
            return await self._loop()
        except asyncio.CancelledError:
            await self.robot.stop()
            raise
        except (RobotError, asyncio.TimeoutError) as exc:
            await self.robot.stop()
            return self._result(END_ERROR, "robot failure: %s" % (exc or type(exc).__name__))

    async def _loop(self) -> EpisodeResult:
        nav = self.settings.nav
        robot = self.robot
        self._t0 = robot.clock.now()
        self._event("start", goal=self.goal, text=self.goal_text, relay_policy=nav.relay_policy,
                    explore_policy=nav.explore_policy, use_kg=nav.use_kg,
                    recalled=[h.to_dict() for h in self.memory.hypotheses
                              if h.id in self.recalled])
        await self._sense(self._t0, matched=False)
        while True:
            if self.primitives >= nav.max_steps:
                return self._result(END_STEP_BUDGET, "%d primitives (nav.max_steps)"
                                    % self.primitives)
            if robot.clock.now() - self._t0 >= nav.max_time_s:
                return self._result(END_TIME_BUDGET, "%.0f s of robot time (nav.max_time_s)"
                                    % (robot.clock.now() - self._t0))
            ctx = _Context(self)
            t = time.perf_counter()
            decision = self.navigator.decide(ctx)
            self._wall["planning"] += time.perf_counter() - t
            for e in self.navigator.events:
                self._event(e.pop("kind"), **e)
            self.navigator.events.clear()
            self.steps += 1
            self._event("decision", state=decision.state, reason=decision.reason,
                        goal=decision.target, goal_xy=decision.goal_xy,
                        alternatives=decision.alternatives, pose=ctx.pose,
                        pose_sigma=ctx.pose_sigma)
            if decision.state == nv.DECLARE:
                await robot.stop()
                return self._result(END_DECLARED, decision.reason, declared=True)
            if decision.state == nv.GIVE_UP:
                return self._result(END_GAVE_UP, decision.reason)
            if decision.state == nv.FACE and decision.goal_cell is None and \
                    self._plan_primitive(decision) is None:
                # faced already: take another frame (no primitive) to verify
                now = robot.clock.now()
                await self._look(now, await robot.next_scan(SENSOR_TIMEOUT_S, since=now),
                                 self.tracker.lidar_pose())
                continue
            prim = self._plan_primitive(decision)
            if prim is None:
                self._no_plan += 1
                self.navigator.goal_failed(decision)
                if self._no_plan >= NO_PLAN_LIMIT:
                    return self._result(END_GAVE_UP, "no executable plan for %d decisions"
                                        % self._no_plan)
                continue
            self._no_plan = 0
            await self._execute(prim, decision)

    async def _execute(self, prim: Primitive, decision: nv.Decision) -> None:
        robot = self.robot
        before = self.tracker.pose
        t = time.perf_counter()
        result = await robot.execute(prim)
        self._wall["robot"] += time.perf_counter() - t
        t_end = robot.clock.now()
        self.primitives += 1
        if prim.kind is PrimitiveKind.FORWARD:
            self.forward += 1
        else:
            self.rotations += 1
        self.navigator.spent()
        est = self.tracker.predict(result, t_end)
        if result.outcome in (Outcome.BLOCKED, Outcome.STALLED):
            self.bumps += 1
            self._blocked_in_row += 1
            self._mark_bump(result)
            self._queue = []
        else:
            self._blocked_in_row = 0
        if result.outcome in (Outcome.ERROR, Outcome.TIMEOUT, Outcome.ABORTED):
            self._queue = []
        await self._sense(t_end)
        self._event("primitive", state=decision.state, primitive=str(prim),
                    outcome=result.outcome.value, detail=result.detail, pose_before=before,
                    pose=self.tracker.pose, sigma=self.tracker.estimate.sigma_xy,
                    slip=est.slip, matched=self.tracker.estimate.matched)
        if est.slip:
            self._event("slip", detail=est.detail)
        self._check_progress()
        if self._blocked_in_row >= MAX_BLOCKED_IN_ROW:
            self._blocked_in_row = 0
            self.navigator.goal_failed(decision)
            self.navigator.start_recover()
