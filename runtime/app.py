"""The robot service (`grip run`): one asyncio process, what systemd starts.

Start:   warm up every numba kernel and the detector off the loop (before the devices
         stream: a cold compile holds the GIL), open the Robot (hardware.backend jetbot:
         the real devices; sim: the HIL rig), decide whether the saved state is resumed
         (runtime/persist.py), open the debug shell, then READY=1.
Run:     sensor watches, the health monitor (WATCHDOG=1 only while healthy; unhealthy
         disables motion and stops the motors), periodic snapshots, and the navigation
         core: one episode (runtime.nav.NavEpisode) per goal from --goal or the shell.
Stop:    SIGTERM / SIGINT (the shell has no such command) stop the motors first and
         wait for the encoders to stand still, then cancel the episode, persist, close
         the shell and the devices, and return 0, all bounded by
         service.shutdown_timeout_s.
A crash leaves the motors to the firmware's watchdog (the link goes quiet) and the restart
to systemd (Restart=on-failure).
"""
from __future__ import annotations

import asyncio
import copy
import dataclasses
import logging
import math
import os
import signal
import time
from typing import Any, Dict, List, Optional

from runtime.health import SensorWatch, assess
from runtime.motion_gate import GatedRobot
from runtime.persist import Snapshot, StateStore, state_dir
from runtime.sdnotify import Notifier, watchdog_interval
from runtime.types import Outcome, Pose, Primitive

log = logging.getLogger(__name__)

# Service states (status, STATUS= lines).
STARTING, WARMING, READY, NAVIGATING, MOVING, STOPPING, UNHEALTHY = (
    "starting", "warming up", "idle", "navigating", "moving", "stopping", "unhealthy")


def make_robot(settings: Any, rig: Any = None) -> Any:
    """The Robot for hardware.backend (composition root: the only place drivers enter)."""
    from runtime.clock import RealClock
    from runtime.hardware_robot import HardwareRobot
    if settings.hardware.backend == "sim":
        from runtime.hil_frames import SimLabelledFrames, needs_labels
        hw = dataclasses.replace(settings.hardware, camera=dataclasses.replace(
            settings.hardware.camera, source="sim"))
        settings = dataclasses.replace(settings, hardware=hw)
        robot = HardwareRobot(settings, RealClock(settings.sim.time_scale), rig=rig)
        return SimLabelledFrames(robot) if needs_labels(settings) else robot
    return HardwareRobot(settings, RealClock())


def warm_up(settings: Any) -> Dict[str, float]:
    """Compile (or load from numba's cache) every kernel, and open the detector once.

    Runs in a daemon thread before READY=1. Seconds per part; a detector that cannot load is
    logged (navigation then has no detector: the camera's own detections, in sim, or
    nothing) but does not keep the service from starting: the shell says so."""
    from runtime.warmup import warm_up_all
    out: Dict[str, float] = {}
    t0 = time.perf_counter()
    sim = settings.hardware.backend == "sim"
    if sim:   # the HIL rig's fakes run the simulator's kernels in this process too
        from drivers.sim.warmup import register_sim_kernels
        register_sim_kernels()
    out["kernels"] = len(warm_up_all(sim=sim))  # type: ignore[assignment]
    out["kernels_s"] = time.perf_counter() - t0
    if settings.hardware.backend != "sim" or settings.hardware.camera.source != "sim":
        t1 = time.perf_counter()
        try:
            from runtime.perception.detector import Detector
            Detector(settings.perception)
        except Exception as exc:
            log.error("detector not ready: %s", exc)
            out["detector_error"] = str(exc)  # type: ignore[assignment]
        out["detector_s"] = time.perf_counter() - t1
    return out


class App:
    def __init__(self, settings: Any, *, goal: Optional[str] = None, robot: Any = None,
                 notifier: Optional[Notifier] = None) -> None:
        self.settings = settings
        self.cfg = settings.service
        self.robot = GatedRobot(robot if robot is not None else make_robot(settings))
        self.clock = self.robot.clock
        self.notifier = notifier or Notifier()
        self.store = StateStore(state_dir(settings), settings)
        from runtime.nav.trace import TraceWriter
        self.trace = TraceWriter(keep=self.cfg.trace_keep)   # in memory; the shell reads it
        self.state = STARTING
        self.goal: Optional[str] = goal
        self.initial_goal = goal
        self.problems: List[str] = []
        self.healthy = False
        self.watch: Optional[SensorWatch] = None
        self.grid: Any = None
        self.symbolic: Any = None
        self.vocab: Any = None
        self.episode: Any = None
        self.last_result: Any = None
        self.saved_snapshot: Optional[Snapshot] = None   # not resumed at start
        self._matched_pose: Optional[Pose] = None   # the first scan's pose on the saved map
        self.resumed = ""
        self.warmup_report: Dict[str, float] = {}
        self.watchdog_s = watchdog_interval(self.cfg.watchdog_interval_s)
        self.watchdog_pings = 0
        self.pose_source = "start"
        self._pose = Pose()
        self._motion_task: Optional[asyncio.Task] = None
        self._tasks: List[asyncio.Task] = []
        # made in run(): on Python 3.8 an Event binds to the loop current at creation
        self._stop: Optional[asyncio.Event] = None
        self._stop_requested = False
        self.stop_reason = ""
        self.shell: Any = None
        self._status_text = ""
        self._loop_lag = 0.0
        self._map_busy = False
        self._plan_xy: List[Any] = []
        self._offloads = 0            # executor jobs of the running episode

    # --- public: what the shell and the CLI may ask -------------------------------------

    @property
    def pose(self) -> Pose:
        ep = self.episode
        tracker = getattr(ep, "tracker", None)
        return tracker.pose if tracker is not None else self._pose

    @property
    def path(self) -> List[Any]:
        """For the shell's map: goto's planned path, else where the robot went lately
        (the poses of the trace's primitive events)."""
        if self._plan_xy:
            return list(self._plan_xy)
        out = []
        for e in self.trace.events:
            p = e.get("pose") if e.get("event") in ("primitive", "goto_step", "teleop") \
                else None
            if isinstance(p, list) and len(p) >= 2:
                out.append((float(p[0]), float(p[1])))
        return out[-500:]

    @property
    def busy(self) -> bool:
        return (self._motion_task is not None and not self._motion_task.done()) or \
            self.robot.current is not None

    def request_stop(self, why: str) -> None:
        if not self._stop_requested:
            log.info("stop requested: %s", why)
            self.stop_reason = why
            self._stop_requested = True
        if self._stop is not None:
            self._stop.set()

    def status(self) -> Dict[str, Any]:
        p = self.pose
        res = self.last_result
        return {"state": self.state, "goal": self.goal, "healthy": self.healthy,
                "problems": list(self.problems),
                "pose": {"x": round(p.x, 3), "y": round(p.y, 3),
                         "theta_deg": round(math.degrees(p.theta), 1),
                         "source": "episode" if self.episode is not None else self.pose_source},
                "primitive": str(self.robot.current) if self.robot.current else None,
                "motion": "disabled: " + self.robot.blocked if self.robot.blocked else "enabled",
                "primitives": self.robot.executed, "resumed": self.resumed,
                "last_result": None if res is None else {
                    "goal": res.goal, "declared_success": res.declared_success,
                    "end_reason": res.end_reason, "primitives": res.primitives,
                    "detail": res.detail},
                "watchdog": {"interval_s": self.watchdog_s, "pings": self.watchdog_pings,
                             "notify_socket": self.notifier.address or None},
                "state_dir": self.store.dir, "saves": self.store.saves,
                "warmup": self.warmup_report}

    def sensors(self) -> Dict[str, Any]:
        out: Dict[str, Any] = {"streams": self.watch.report() if self.watch else {}}
        try:
            out["devices"] = self.robot.health()
        except Exception as exc:
            out["devices"] = {"error": str(exc)}
        return out

    async def find(self, words: str) -> str:
        words = " ".join(words.split())
        if not words:
            raise ValueError("find needs the object's name, e.g. `find backpack`")
        if self.busy:
            raise RuntimeError("busy (%s): `stop` first" % self.state)
        episode = self._episode(words)      # a word the vocabulary does not know fails here
        self._start_motion(self._navigate(episode), NAVIGATING)
        return "searching for %r (label %r)" % (words, episode.goal)

    async def goto(self, x: float, y: float) -> str:
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError("goto needs finite map coordinates in metres")
        if self.busy:
            raise RuntimeError("busy (%s): `stop` first" % self.state)
        if self.grid is None:
            raise RuntimeError("no map yet")
        self._start_motion(self._goto(x, y), MOVING)
        return "going to (%.2f, %.2f)" % (x, y)

    async def teleop(self, primitive: Primitive) -> Dict[str, Any]:
        if self.busy:
            raise RuntimeError("refused while %s: `stop` first" % self.state)
        self.state = MOVING
        try:
            res = await self.robot.execute(primitive)
        finally:
            if self.state != STOPPING:
                self.state = UNHEALTHY if not self.healthy else READY
        self._pose = self._pose.compose(res.odom)
        self.pose_source = "odometry"
        self.trace.write("teleop", primitive=str(primitive),
                         outcome=res.outcome.value, detail=res.detail, pose=self._pose)
        return {"primitive": str(primitive), "outcome": res.outcome.value,
                "odom": [round(res.odom.x, 3), round(res.odom.y, 3),
                         round(math.degrees(res.odom.theta), 1)],
                "duration_s": round(res.duration, 3), "detail": res.detail}

    async def stop_motion(self) -> str:
        task = self._motion_task
        await self.robot.stop_now(2.0)
        if task is not None and not task.done():
            task.cancel()
            await asyncio.wait({task}, timeout=self.cfg.shutdown_timeout_s)
            await self.robot.stop_now(2.0)
            return "stopped (%s cancelled)" % ("episode" if self.goal else "motion")
        return "stopped"

    async def save_now(self) -> bool:
        # Copy the map only while no executor job writes it (an episode's offloaded step,
        # the idle map update), so the snapshot is one consistent map (bounded wait).
        t_end = time.monotonic() + 2.0
        while (self._offloads or self._map_busy) and time.monotonic() < t_end:
            await asyncio.sleep(0.01)
        grid = copy.deepcopy(self.grid) if self.grid is not None else None
        graph = self.symbolic.graph if self.symbolic is not None else None
        loop = asyncio.get_running_loop()
        # the graph is serialised here, on the loop, so no episode step changes it mid-way
        graph_copy = _GraphSnapshot(graph.to_dict(), len(graph.nodes)) if graph else None
        return await loop.run_in_executor(None, self.store.save, grid, graph_copy, self.goal,
                                          self.pose)

    async def resume_saved(self) -> str:
        """Bring back the snapshot a start did not resume (the shell's `resume`)."""
        if self.busy:
            raise RuntimeError("refused while %s: `stop` first" % self.state)
        snap = self.saved_snapshot
        if snap is None or snap.empty:
            loop = asyncio.get_running_loop()
            snap = await loop.run_in_executor(None, self.store.load, self.vocab, True)
            if snap.empty:
                raise RuntimeError("no saved state to resume in %s" % self.store.dir)
        self._adopt(snap, "by the shell")
        self.saved_snapshot = None
        return "resumed: %s" % self.resumed

    # --- lifecycle ----------------------------------------------------------------------

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        if self._stop_requested:
            self._stop.set()
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                loop.add_signal_handler(sig, self.request_stop, signal.Signals(sig).name)
            except (NotImplementedError, RuntimeError, ValueError):  # not the main thread
                pass
        code = 0
        try:
            code = await self._start()
            if code == 0:
                await self._stop.wait()  # type: ignore[union-attr]
        finally:
            await self._shutdown()
            for sig in (signal.SIGTERM, signal.SIGINT):
                try:
                    loop.remove_signal_handler(sig)
                except (NotImplementedError, RuntimeError, ValueError):
                    pass
        return code

    def _set_status(self, text: str) -> None:
        if text != self._status_text:
            self._status_text = text
            self.notifier.status(text)
            log.info("status: %s", text)

    async def _start(self) -> int:
        loop = asyncio.get_running_loop()
        # Warm up before the devices stream: a cold numba compile holds the GIL for
        # seconds, which would starve the drivers' reader threads (LiDAR bytes overflow).
        self.state = WARMING
        self._set_status("warming up kernels and the detector")
        warm = _in_daemon_thread(warm_up, self.settings)
        extender = asyncio.ensure_future(self._extend_start_while(warm))
        await asyncio.sleep(0)   # its first EXTEND_TIMEOUT_USEC goes out now
        try:
            if await self._until_stop(warm):
                return 0
        finally:
            extender.cancel()
        self.warmup_report = {k: (round(v, 2) if isinstance(v, float) else v)
                              for k, v in warm.result().items()}
        self.state = STARTING
        self._set_status("opening the robot (%s)" % self.settings.hardware.backend)
        start = asyncio.ensure_future(self.robot.start())
        if await self._until_stop(start):
            return 0
        self.watch = SensorWatch(self.robot)
        self._tasks += [asyncio.ensure_future(c) for c in (
            self.watch.watch_lidar(), self.watch.watch_camera(), self.watch.watch_imu())]
        self._set_status("loading saved state from %s" % self.store.dir)
        prep = asyncio.ensure_future(self._prepare_state())
        if await self._until_stop(prep):
            return 0
        if self.settings.shell.enabled:
            from runtime.shell.server import ShellServer
            self.shell = ShellServer(self, self.settings.shell)
            try:
                await self.shell.start()
            except OSError as exc:   # the service still runs; the shell is a debug aid
                log.error("debug shell not started: %s", exc)
                self.shell = None
        self.state = READY
        self._tasks.append(asyncio.ensure_future(self._monitor()))
        if self.cfg.persist_period_s > 0:
            self._tasks.append(asyncio.ensure_future(self._persist_loop()))
        self.watch.scan_listeners.append(self._on_scan)
        self.notifier.ready("ready: %s" % self._describe())
        log.info("ready (%s); watchdog %s", self._describe(),
                 "every %.2f s" % self.watchdog_s if self.watchdog_s else "off")
        self.trace.write("ready", resumed=self.resumed,
                         warmup=self.warmup_report)
        goal = self.initial_goal or self.goal   # --goal, else a resumed search goes on
        if goal:
            try:
                await self.find(goal)
            except (ValueError, RuntimeError) as exc:
                log.error("goal %r not started: %s", goal, exc)
                self.goal = None
        return 0

    async def _extend_start_while(self, fut: "asyncio.Future") -> None:
        """A cold numba cache compiles for minutes (more on a Jetson Nano): keep systemd's
        start timeout moving while the warm-up works, so it only fires on a real hang."""
        self.notifier.extend_timeout(60.0)
        while True:
            await asyncio.sleep(20.0)
            if fut.done():
                return
            self.notifier.extend_timeout(60.0)

    async def _until_stop(self, fut: "asyncio.Future") -> bool:
        """Wait for a start step; True if a stop request came first (the step is
        cancelled, or for an executor job, left to finish on its own)."""
        assert self._stop is not None
        stopper = asyncio.ensure_future(self._stop.wait())
        try:
            await asyncio.wait({fut, stopper}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            stopper.cancel()
        if fut.done():
            fut.result()   # a failure of the step propagates
            return False
        fut.cancel()
        return True

    def _describe(self) -> str:
        if self.busy:
            return "%s%s" % (self.state, " to find " + self.goal if self.goal else "")
        return "%s, %s" % (self.state, self.resumed or "clean start")

    async def _shutdown(self) -> None:
        """Motors first, then everything else; bounded as a whole."""
        self.state = STOPPING
        self.robot.block("service stopping")
        self.notifier.stopping("stopping: %s" % (self.stop_reason or "start failed"))
        t0 = time.monotonic()
        bound = self.cfg.shutdown_timeout_s
        if self.robot.inner is not None and getattr(self.robot.inner, "started", True):
            stopped = await self.robot.stop_now(min(2.0, bound / 3))
            still = await self._wheels_at_rest(min(2.0, bound / 4)) if stopped else False
            log.info("motors %s (%.2f s after the stop request)%s",
                     "stopped" if stopped else "left to the firmware watchdog",
                     time.monotonic() - t0, ", wheels at rest" if still else "")
        task = self._motion_task
        if task is not None and not task.done():
            task.cancel()
            await asyncio.wait({task}, timeout=max(0.5, bound / 4))
        for t in self._tasks:
            t.cancel()
        if self._tasks:
            await asyncio.wait(self._tasks, timeout=1.0)
        if self.grid is not None or self.symbolic is not None:
            try:
                ok = await asyncio.wait_for(self.save_now(), max(1.0, bound / 3))
                log.info("state %s in %s", "saved" if ok else "NOT saved", self.store.dir)
            except asyncio.TimeoutError:
                log.error("saving the state took longer than %.1f s; the last periodic "
                          "snapshot stands", bound / 3)
        if self.shell is not None:
            await self.shell.close()
        left = max(0.5, bound - (time.monotonic() - t0))
        try:
            await asyncio.wait_for(self.robot.close(), left)
        except asyncio.TimeoutError:
            log.error("closing the devices took longer than %.1f s; exiting anyway", left)
        except Exception as exc:
            log.error("closing the devices failed: %s", exc)
        self.notifier.close()
        log.info("stopped in %.2f s", time.monotonic() - t0)

    async def _wheels_at_rest(self, timeout: float) -> bool:
        """After STOP the wheels coast a little: wait (bounded) until the firmware's
        encoder counts stop changing, so the process never ends with the robot rolling."""
        link = getattr(self.robot.inner, "link", None)
        if link is None or not hasattr(link, "query_status"):
            return False
        t_end = time.monotonic() + timeout
        last = None
        while time.monotonic() < t_end:
            try:
                st = await asyncio.wait_for(link.query_status(), max(0.05, t_end -
                                                                      time.monotonic()))
            except Exception:   # the link is going: the firmware watchdog has the motors
                return False
            ticks = (st.get("tl"), st.get("tr"), st.get("st"))
            if ticks == last and ticks[2] != "moving":
                return True
            last = ticks
            await asyncio.sleep(0.05)
        return False

    # --- state: resume or start clean ---------------------------------------------------

    async def _prepare_state(self) -> None:
        from runtime.memory.layer import load_vocabulary
        loop = asyncio.get_running_loop()
        self.vocab = await loop.run_in_executor(None, load_vocabulary, self.settings)
        await loop.run_in_executor(None, self.store.ensure_dir)
        snap = await loop.run_in_executor(None, self.store.load, self.vocab, False)
        for note in snap.notes:
            self.trace.write("state_set_aside", detail=note)
        mode = self.cfg.resume
        why = ""
        if snap.empty:
            why = "no saved state"
        elif mode == "never":
            why = "service.resume = never"
        elif mode == "auto":
            why = await self._same_start(snap)
        if snap.empty or why:
            if not snap.empty:
                log.info("saved state not resumed: %s (`grip shell resume` brings it back)",
                         why)
                await loop.run_in_executor(None, self.store.retire)
                self.saved_snapshot = snap
            self._adopt(Snapshot(), "")
            self.resumed = ""
            self.trace.write("clean_start", reason=why)
        else:
            self._adopt(snap, "at start" if mode == "always" else "at start (scan matches)")
            if mode == "auto" and self._matched_pose is not None:
                # the robot stands where the first scan matched (near the map's origin),
                # not where it was when the state was last saved
                self._pose = self._matched_pose
                self.pose_source = "matched"

    async def _same_start(self, snap: Snapshot) -> str:
        """'' when the first scan matches the saved map at its origin (the saved map's
        start pose, which is this start's map frame too); else why not."""
        if snap.grid is None:
            return "no saved map to compare the first scan with"
        from runtime.mapping.frames import lidar_pose, robot_pose_from_lidar
        from runtime.mapping.scan_match import match_scan
        self._matched_pose = None
        try:
            scan = await self.robot.next_scan(timeout=10.0)  # the robot has not moved
        except Exception as exc:
            return "no scan to compare with the saved map (%s)" % (exc or "timeout")
        loop = asyncio.get_running_loop()
        prior = lidar_pose(Pose(), self.settings.hardware.lidar)
        m = await loop.run_in_executor(None, match_scan, snap.grid, scan, prior)
        log.info("first scan against the saved map: score %.2f (at the origin %.2f), %s",
                 m.score, m.prior_score, "match" if m.ok else m.reason or "no match")
        if not m.ok or m.score < self.cfg.resume_min_score:
            return ("the first scan does not match the saved map at its start pose (score "
                    "%.2f, need %.2f%s)" % (m.score, self.cfg.resume_min_score,
                                            "; " + m.reason if m.reason else ""))
        self._matched_pose = robot_pose_from_lidar(m.pose, self.settings.hardware.lidar)
        return ""

    def _adopt(self, snap: Snapshot, how: str) -> None:
        from runtime.mapping.grid import SemanticGrid
        from runtime.memory.layer import SymbolicLayer
        from runtime.persist import GRAPH_FILE
        now = self.clock.now()   # saved stamps are on the saving process's clock
        if snap.grid is not None:
            snap.grid.rebase(now)
        grid = snap.grid if snap.grid is not None else SemanticGrid(
            self.settings.mapping, footprint_radius=self.settings.robot.radius)
        mem = dataclasses.replace(self.settings.memory, path="")
        layer = SymbolicLayer.from_settings(dataclasses.replace(self.settings, memory=mem),
                                            grid=grid, vocabulary=self.vocab)
        if snap.graph is not None:
            snap.graph.rebase(now)
            layer = SymbolicLayer(self.settings, self.vocab, layer.kg, snap.graph, None, grid)
        from runtime.memory.store import SceneGraphStore
        layer.store = SceneGraphStore(self.store.path(GRAPH_FILE))
        self.grid, self.symbolic = grid, layer
        self._pose = snap.pose if (snap.pose is not None and how) else Pose()
        self.pose_source = "saved" if how else "start"
        if how:
            self.goal = self.goal or snap.goal
            self.resumed = "resumed %s: %s%s%s" % (
                how, "map" if snap.grid is not None else "no map",
                ", %d objects" % len(snap.graph.nodes) if snap.graph is not None else "",
                ", goal %r" % snap.goal if snap.goal else "")
            log.info("%s", self.resumed)
            self.trace.write("resumed", how=how, goal=snap.goal)

    # --- running ------------------------------------------------------------------------

    def _start_motion(self, coro: Any, state: str) -> None:
        self.state = state
        self._motion_task = asyncio.ensure_future(self._guard(coro))

    async def _guard(self, coro: Any) -> None:
        try:
            await coro
        except asyncio.CancelledError:
            self.trace.write("cancelled", goal=self.goal)
            raise
        except Exception as exc:  # an episode's bug ends the episode, not the service
            log.exception("motion task failed")
            self.trace.write("error", detail="%s: %s" % (type(exc).__name__, exc))
        finally:
            if self.episode is not None:   # cancelled or failed: keep where it got to
                self._pose = self.episode.tracker.pose
                self.pose_source = "episode"
            self.episode = None
            self.goal = None
            self._plan_xy = []
            if self.state != STOPPING:
                self.state = READY if self.healthy else UNHEALTHY

    def _episode(self, goal: str) -> Any:
        from runtime.nav import NavEpisode
        from runtime.nav.pose_tracker import PoseTracker
        loop = asyncio.get_running_loop()

        async def offload(fn: Any, *args: Any) -> Any:
            self._offloads += 1
            try:
                return await loop.run_in_executor(None, fn, *args)
            finally:
                self._offloads -= 1

        episode = NavEpisode(self.robot, self.settings, goal, symbolic=self.symbolic,
                             grid=self.grid, trace=self.trace, offload=offload)
        # The map outlives episodes: the next one starts where the robot is on it, not at
        # the origin (NavEpisode has no start-pose argument; its tracker takes one).
        episode.tracker = PoseTracker(self.settings, start=self._pose)
        return episode

    async def _navigate(self, episode: Any) -> None:
        goal = episode.goal
        self.goal = goal
        self.episode = episode
        self.trace.write("goal", goal=goal)
        self._set_status("navigating: %s" % goal)
        result = await self.episode.run()
        self.last_result = result
        self._pose = result.final_pose
        self.pose_source = "episode end"
        self.goal = None
        self.trace.write("episode_end", goal=result.goal,
                         declared_success=result.declared_success,
                         end_reason=result.end_reason, primitives=result.primitives,
                         detail=result.detail)
        log.info("episode %s: %s (%s), %d primitives", result.goal, result.end_reason,
                 "found" if result.declared_success else "not found", result.primitives)
        self._set_status("idle after %s: %s" % (result.goal, result.end_reason))

    async def _goto(self, x: float, y: float) -> None:
        """Plan on the map to (x, y) and drive there, re-planning after every primitive."""
        from runtime.planning.grid_planner import GridPlanner
        from runtime.planning.primitives import path_to_primitives
        loop = asyncio.get_running_loop()
        planner = GridPlanner(self.settings.planning)
        nav = self.settings.nav
        self.trace.write("goto", x=x, y=y)
        for _ in range(nav.max_steps):
            p = self._pose
            if math.hypot(p.x - x, p.y - y) <= nav.forward_step:
                self.trace.write("goto_done", x=x, y=y)
                return
            plan = await loop.run_in_executor(None, planner.plan, self.grid, (p.x, p.y), (x, y))
            if not plan.reachable:
                self.trace.write("goto_failed", reason=plan.reason)
                log.warning("goto (%.2f, %.2f): %s", x, y, plan.reason)
                return
            self._plan_xy = [self.grid.cell_to_world(r, c) for r, c in plan.path]
            prims = path_to_primitives(plan.path, p, self.grid, nav.forward_step,
                                       math.radians(nav.rotate_step_deg))
            if not prims:
                return
            res = await self.robot.execute(prims[0])
            self._pose = self._pose.compose(res.odom)
            self.pose_source = "odometry"
            self.trace.write("goto_step", primitive=str(prims[0]),
                             outcome=res.outcome.value, pose=self._pose)
            if res.outcome is not Outcome.DONE:
                self.trace.write("goto_failed", reason=res.detail or
                                 res.outcome.value)
                return

    def _on_scan(self, scan: Any) -> None:
        """Keep the map current while no episode owns it: integrate scans at the pose
        corrected by scan matching (in an executor, at most one at a time)."""
        if self.episode is not None or self._map_busy or self.grid is None or \
                self.robot.current is not None or self.state == STOPPING:
            return
        self._map_busy = True
        loop = asyncio.get_running_loop()
        fut = loop.run_in_executor(None, self._integrate, scan, self._pose)
        fut.add_done_callback(self._integrated)

    def _integrate(self, scan: Any, pose: Pose) -> Optional[Pose]:
        from runtime.mapping.frames import lidar_pose, robot_pose_from_lidar
        from runtime.mapping.scan_match import match_scan
        cfg = self.settings.hardware.lidar
        lp = lidar_pose(pose, cfg)
        corrected = None
        if self.grid.occupied().any():
            m = match_scan(self.grid, scan, lp)
            if m.ok:
                lp = m.pose
                corrected = robot_pose_from_lidar(m.pose, cfg)
        self.grid.integrate_scan(scan, lp, scan.stamp)
        return corrected

    def _integrated(self, fut: "asyncio.Future") -> None:
        self._map_busy = False
        if fut.cancelled():
            return
        exc = fut.exception()
        if exc is not None:
            log.warning("idle map update failed: %s", exc)
            return
        pose = fut.result()
        if pose is not None and self.episode is None and self.robot.current is None:
            self._pose = pose

    async def _monitor(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.cfg.health_period_s
        if self.watchdog_s:
            period = min(period, self.watchdog_s)
        last_ping = 0.0
        expected = loop.time() + period
        while True:
            await asyncio.sleep(max(0.0, expected - loop.time()))
            now = loop.time()
            self._loop_lag = max(0.0, now - expected)
            expected = max(expected + period, now)  # after a stall, do not burst
            try:
                devices = self.robot.health()
            except Exception as exc:
                devices = {"error": str(exc)}
            problems = assess(self.watch, devices, self.cfg, self._loop_lag)
            self._set_health(problems)
            if self.healthy and self.watchdog_s and now - last_ping >= self.watchdog_s * 0.98:
                if self.notifier.watchdog():
                    self.watchdog_pings += 1
                last_ping = now
            self._set_status(self._describe() if self.healthy
                             else "unhealthy: " + "; ".join(problems))

    def _set_health(self, problems: List[str]) -> None:
        was = self.healthy
        self.problems = problems
        self.healthy = not problems
        if was and not self.healthy or (not was and not self.healthy and
                                        not self.robot.blocked):
            log.error("unhealthy: %s; motion disabled, motors stopped, watchdog pings "
                      "withheld", "; ".join(problems))
            self.robot.block("unhealthy: " + "; ".join(problems))
            asyncio.ensure_future(self.robot.stop_now(2.0))
            task = self._motion_task
            if task is not None and not task.done():   # the episode / goto ends here
                task.cancel()
            if self.state not in (STOPPING,):
                self.state = UNHEALTHY
            self.trace.write("unhealthy", problems=problems)
        elif not was and self.healthy:
            if self.robot.blocked.startswith("unhealthy"):
                self.robot.unblock()
            if self.state == UNHEALTHY:
                self.state = NAVIGATING if self.busy else READY
            self.trace.write("healthy")
            log.info("healthy")

    async def _persist_loop(self) -> None:
        while True:
            await asyncio.sleep(self.cfg.persist_period_s)
            try:
                await self.save_now()
            except Exception as exc:  # a full disk is reported, never fatal
                log.error("periodic snapshot failed: %s", exc)


def _in_daemon_thread(fn: Any, *args: Any) -> "asyncio.Future":
    """Run fn in a daemon thread: a stop during a long warm-up must not wait for it (an
    executor's worker would hold the process past its shutdown bound)."""
    import threading
    loop = asyncio.get_running_loop()
    fut: asyncio.Future = loop.create_future()

    def done(ok: bool, value: Any) -> None:
        if not fut.done():
            (fut.set_result if ok else fut.set_exception)(value)

    def body() -> None:
        try:
            r = fn(*args)
        except BaseException as exc:  # handed to the awaiting coroutine
            r, ok = exc, False
        else:
            ok = True
        try:
            loop.call_soon_threadsafe(done, ok, r)
        except RuntimeError:   # the loop is gone: nobody is waiting any more
            pass

    threading.Thread(target=body, name="grip-warmup", daemon=True).start()
    return fut


class _GraphSnapshot:
    """A scene graph already serialised (so the executor writes a consistent copy)."""

    def __init__(self, data: Dict[str, Any], n_nodes: int) -> None:
        self._data = data
        self.nodes = range(n_nodes)

    def to_dict(self) -> Dict[str, Any]:
        return self._data


def env_summary() -> str:
    keys = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "STATE_DIRECTORY", "RUNTIME_DIRECTORY")
    return ", ".join("%s=%s" % (k, os.environ[k]) for k in keys if k in os.environ) or "-"
