"""`grip hil --target WORDS`: one ObjectNav episode through the service on the HIL rig.

The run is `grip run`'s (runtime/app.py: warm-up, READY, health monitor, motion gate,
NavEpisode over HardwareRobot), with the real drivers talking to the device fakes and the
firmware in MicroPython closing its loop through the plant link, time-scaled by
sim.time_scale. The CLI, not the core, then judges the robot's declaration against the
world's ground truth. With the evaluation harness installed, the start pose is the one
`grip sim episode` draws for the seed and target, and its SimRobot result is printed
beside this one. Without YOLOv8 weights the frames are labelled by the simulated detector
(runtime/hil_frames.py).
"""
from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import os
import shutil
import sys
import tempfile
import time
from typing import Any, Dict, Optional


def _sim_episode(settings: Any, target: str) -> Any:
    """The evaluation harness's spec and runner for this seed, or None without it."""
    try:
        from runtime.eval.episodes import single_episode
        from runtime.eval.runner import default_episode_factory, run_episode
        from runtime.eval.variants import get_variant
    except ImportError:
        return None
    spec = single_episode(settings.sim.scene_seed, target, settings)

    def run() -> Any:
        return run_episode(spec, settings, get_variant("full"), settings.sim.noise_preset,
                           episode_factory=default_episode_factory())
    return spec, run


def run_target(settings: Any, words: str, compare: bool = True, as_json: bool = False) -> int:
    from drivers.sim.hil import HilRig, build_world
    from runtime.labels import coco_names
    from runtime.perception.vocabulary import Vocabulary
    from runtime.types import Pose
    try:
        target = Vocabulary(coco_names()).resolve(words)
    except ValueError as exc:
        sys.stderr.write("grip hil: --target: %s\n" % exc)
        return 2
    work = tempfile.mkdtemp(prefix="grip-hil-run-")
    settings = dataclasses.replace(
        settings,
        service=dataclasses.replace(settings.service, state_dir=os.path.join(work, "state"),
                                    resume="never", persist_period_s=0.0),
        shell=dataclasses.replace(settings.shell, socket_path=os.path.join(work, "shell.sock")))
    sim = None
    try:
        sim = _sim_episode(settings, target) if compare else None
    except ValueError as exc:   # the harness refuses the target or finds no start
        sys.stderr.write("grip hil: %s\n" % exc)
        return 2
    world = build_world(settings)
    if sim is not None:
        world.set_pose(Pose(*sim[0].start))
    elif target not in world.scene.labels:
        sys.stderr.write("grip hil: --target %r is not in apt-%05d (present: %s)\n"
                         % (target, settings.sim.scene_seed, ", ".join(world.scene.labels)))
        return 2
    start = world.pose
    rig = HilRig(settings, world)
    t0 = time.monotonic()
    try:
        result = asyncio.run(_episode(settings, rig, target))
        end = world.pose
    finally:
        rig.close()
        shutil.rmtree(work, ignore_errors=True)
    wall = time.monotonic() - t0
    if result is None:
        sys.stderr.write("grip hil: the episode did not run (see the log above)\n")
        return 1
    gt = world.ground_truth()
    dist = float(gt.goal_distance(end.x, end.y, target))
    radius = settings.nav.success_radius
    hil = {"success": bool(result.declared_success and dist <= radius),
           "declared_success": result.declared_success, "end_reason": result.end_reason,
           "primitives": result.primitives, "time_s": result.duration_s, "wall_s": wall,
           "final_distance": dist, "chain": list(result.chain), "detail": result.detail,
           "seed": settings.sim.scene_seed, "target": target,
           "start": [start.x, start.y, start.theta], "time_scale": settings.sim.time_scale}
    w = sys.stdout.write
    w("HIL  %s: find %s in apt-%05d from (%.2f, %.2f, %.0f deg), time scale %g\n" % (
        "SUCCESS" if hil["success"] else "FAILURE", target, settings.sim.scene_seed,
        start.x, start.y, math.degrees(start.theta), settings.sim.time_scale))
    w("     %s (%s), %d primitives, %.1f s robot time, %.1f s wall, final distance "
      "%.2f m, chain %s\n" % (result.end_reason, "declared" if result.declared_success else
                              "not declared", result.primitives, result.duration_s, wall,
                              dist, " -> ".join(result.chain) or "-"))
    out: Dict[str, Any] = {"hil": hil}
    if sim is not None:
        rec = sim[1]()
        out["sim"] = {"success": rec.success, "declared_success": rec.declared_success,
                      "end_reason": rec.end_reason, "primitives": rec.primitives,
                      "time_s": rec.time_s, "final_distance": rec.final_distance,
                      "spl": rec.spl, "chain": rec.chain}
        w("SIM  %s: `grip sim episode --seed %d --target %s` on SimRobot\n" % (
            "SUCCESS" if rec.success else "FAILURE", settings.sim.scene_seed, target))
        w("     %s, %d primitives, %.1f s robot time, final distance %.2f m, SPL %.3f, "
          "chain %s\n" % (rec.end_reason, rec.primitives, rec.time_s, rec.final_distance,
                          rec.spl, " -> ".join(rec.chain) or "-"))
    elif compare:
        w("SIM  (grip sim episode is not in this build: no comparison)\n")
    if as_json:
        w(json.dumps(out, sort_keys=True, default=str) + "\n")
    return 0   # the episode ran; whether it found the object is in the output


async def _episode(settings: Any, rig: Any, target: str) -> Optional[Any]:
    from runtime.app import READY, App, make_robot
    app = App(settings, goal=target, robot=make_robot(settings, rig))
    run = asyncio.ensure_future(app.run())
    try:
        while not run.done():
            if app.last_result is not None:
                break
            if app.state == READY and not app.busy and app.goal is None:
                break       # the goal could not start (logged by the service)
            await asyncio.sleep(0.2)
    finally:
        app.request_stop("episode over")
        await run
    return app.last_result
