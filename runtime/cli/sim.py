"""grip sim scene | view | splits: the simulated apartments.

    grip sim scene --seed N --png FILE      top-down picture (rooms, walls, furniture, objects)
    grip sim scene --seed N --json FILE     the scene as versioned JSON
    grip sim view --seed N --pose X,Y,THETA --png FILE
                                            what the camera sees there, with detection boxes
    grip sim splits                         the train / val / test seed ranges
    grip sim episode --seed N --target WORDS [--start X,Y,THETA] [--json] [--png FILE]
                     [--trace FILE] [--variant NAME] [--noise PRESET]
                                            one ObjectNav episode on SimRobot, judged
                                            against the ground truth afterwards

--scene FILE reads a scene JSON instead of generating one from --seed.
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import Tuple


def register(sub: argparse._SubParsersAction) -> None:
    from runtime.cli.common import config_number_arg, number_arg
    p = sub.add_parser("sim", help="simulated apartments: scenes, views, fast episodes",
                       description="Generate, inspect and look into simulated apartments.")
    ssub = p.add_subparsers(dest="sim_command", metavar="ACTION")

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--seed", type=config_number_arg("sim.scene_seed"), default=None,
                       help="scene seed (default: sim.scene_seed from the config)")
        q.add_argument("--scene", default=None, help="scene JSON file instead of --seed")
        q.add_argument("--config", default=None, help="config file (default: $GRIP_CONFIG)")

    s = ssub.add_parser("scene", help="write a scene as a top-down PNG and/or JSON")
    common(s)
    s.add_argument("--png", help="top-down picture to write")
    s.add_argument("--json", help="scene JSON to write")
    s.add_argument("--scale", type=number_arg(float, 5.0, 400.0), default=80.0,
                   help="pixels per metre (default 80)")
    s.add_argument("--grid", action="store_true",
                   help="overlay the ground-truth inflated occupancy grid")
    s.set_defaults(func=_scene)

    v = ssub.add_parser("view", help="render the camera view at a pose, with detections")
    common(v)
    v.add_argument("--pose", required=True, help="X,Y,THETA in metres and radians "
                   "(append 'deg' to THETA for degrees, e.g. 1.5,2,90deg)")
    v.add_argument("--png", required=True, help="image to write")
    v.add_argument("--width", type=config_number_arg("hardware.camera.width"), default=None,
                   help="image width (default: camera)")
    v.add_argument("--height", type=config_number_arg("hardware.camera.height"), default=None,
                   help="image height (default: camera)")
    v.add_argument("--no-noise", action="store_true",
                   help="ideal detector: no misses, false positives or confusions")
    v.add_argument("--topdown", help="also write a top-down picture with the pose marked")
    v.set_defaults(func=_view)

    e = ssub.add_parser("episode", help="run one find-the-object episode on SimRobot")
    e.add_argument("--seed", type=config_number_arg("sim.scene_seed"), required=True, help="scene seed")
    e.add_argument("--target", required=True, help="what to find, in words "
                   "(e.g. 'backpack', 'my rucksack')")
    e.add_argument("--start", default=None, help="X,Y,THETA start pose (default: drawn from "
                   "the seed, at least 2 m from the target)")
    e.add_argument("--variant", default="full", help="a `grip eval variants` name (full)")
    e.add_argument("--noise", default=None, help="clean, realistic or harsh "
                   "(default: sim.noise_preset)")
    e.add_argument("--json", action="store_true",
                   help="print the result as one JSON object on the last line")
    e.add_argument("--png", default=None, help="picture: apartment, the robot's map, its "
                   "trajectory, relays and the target")
    e.add_argument("--trace", default=None, help="decision trace (JSON lines) to write")
    e.add_argument("--config", default=None, help="config file (default: $GRIP_CONFIG)")
    e.set_defaults(func=_episode)

    sp = ssub.add_parser("splits", help="print the train / val / test seed ranges")
    sp.set_defaults(func=_splits)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), 2)[1])


def parse_pose(text: str) -> Tuple[float, float, float]:
    """'X,Y,THETA' (THETA in radians, or degrees with a 'deg' suffix)."""
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != 3:
        raise ValueError("--pose: got %r, expected X,Y,THETA (three comma-separated numbers)"
                         % text)
    try:
        x, y = float(parts[0]), float(parts[1])
        th_txt = parts[2].lower()
        th = math.radians(float(th_txt[:-3])) if th_txt.endswith("deg") else float(th_txt)
    except ValueError:
        raise ValueError("--pose: got %r, expected X,Y,THETA as numbers (THETA in radians "
                         "or e.g. 90deg)" % text) from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise ValueError("--pose: got %r, expected finite numbers" % text)
    return x, y, th


def _settings(args: argparse.Namespace):
    from runtime.config import load_settings
    return load_settings(args.config)


def _scene_from(args: argparse.Namespace, settings) -> "object":
    from drivers.sim.generator import generate_scene
    from drivers.sim.scene import load_scene
    if args.scene:
        return load_scene(args.scene)
    seed = settings.sim.scene_seed if args.seed is None else args.seed
    if seed < 0:
        raise ValueError("--seed: got %d, expected an integer >= 0" % seed)
    return generate_scene(seed)


def _write_png(path: str, img) -> None:
    import cv2
    if not cv2.imwrite(path, img):
        raise OSError("could not write PNG %r (does the directory exist and does the name "
                      "end in .png?)" % path)


def _fail(msg: str) -> int:
    sys.stderr.write("grip sim: %s\n" % msg)
    return 1


def _scene(args: argparse.Namespace) -> int:
    from drivers.sim.scene import SceneError, save_scene
    from runtime.config import ConfigError
    if not args.png and not args.json:
        return _fail("scene: nothing to do: give --png FILE and/or --json FILE")
    try:
        settings = _settings(args)
        scene = _scene_from(args, settings)
    except (SceneError, ConfigError, ValueError) as exc:
        return _fail(str(exc))
    if args.json:
        save_scene(scene, args.json)
        sys.stdout.write("wrote %s (%s: %d rooms, %d furniture, %d objects)\n" % (
            args.json, scene.name, len(scene.rooms), len(scene.furniture), len(scene.objects)))
    if args.png:
        from drivers.sim.topdown import overlay_grid, render_topdown, scale_bar
        if not (5.0 <= args.scale <= 400.0):
            return _fail("--scale: got %g, expected 5 .. 400 pixels per metre" % args.scale)
        img = render_topdown(scene, px_per_m=args.scale, robot_radius=settings.robot.radius)
        if args.grid:
            from drivers.sim.groundtruth import GroundTruth
            gt = GroundTruth(scene, settings.mapping.resolution, settings.robot.radius,
                             settings.sim.robot_height)
            img = overlay_grid(img, gt.occupied & gt.inside, gt.origin, gt.resolution, scene,
                               px_per_m=args.scale)
        scale_bar(img, args.scale)
        _write_png(args.png, img)
        sys.stdout.write("wrote %s (%dx%d)\n" % (args.png, img.shape[1], img.shape[0]))
    return 0


def _view(args: argparse.Namespace) -> int:
    from drivers.sim.scene import SceneError
    from runtime.config import ConfigError
    from runtime.types import Pose
    try:
        x, y, th = parse_pose(args.pose)
        settings = _settings(args)
        scene = _scene_from(args, settings)
    except (SceneError, ConfigError, ValueError) as exc:
        return _fail(str(exc))
    from drivers.sim.render import draw_detections
    from drivers.sim.world import SimWorld
    pose = Pose(x, y, th)
    if not _inside(scene, x, y):
        return _fail("--pose: (%g, %g) is outside the apartment %s (bounds x %.2f..%.2f, "
                     "y %.2f..%.2f)" % ((x, y, scene.name) + _bounds_xy(scene)))
    noise = not args.no_noise
    try:
        world = SimWorld(scene, rng_seed=scene.seed or 0, noise=noise, settings=settings,
                         pose=pose)
    except ValueError as exc:
        sys.stderr.write("grip sim: warning: %s; rendering anyway\n" % exc)
        world = SimWorld(scene, rng_seed=scene.seed or 0, noise=noise, settings=settings)
        world.set_pose(pose, check=False)
    dets = world.detections()
    try:
        img = world.render_frame(args.width, args.height)
    except ValueError as exc:
        return _fail(str(exc))
    out = draw_detections(img, dets, world.intrinsics)
    _write_png(args.png, out)
    sys.stdout.write("wrote %s (%dx%d) at %s: %s\n" % (
        args.png, out.shape[1], out.shape[0], args.pose,
        ", ".join("%s %.2f" % (d.label, d.score) for d in dets) or "no detections"))
    if args.topdown:
        from drivers.sim.topdown import render_topdown, scale_bar
        td = render_topdown(scene, poses=[pose], robot_radius=world.radius)
        scale_bar(td, 80.0)
        _write_png(args.topdown, td)
    return 0


def _inside(scene, x: float, y: float) -> bool:
    from drivers.sim.scene import point_in_polygon
    return point_in_polygon(x, y, scene.outline)


def _bounds_xy(scene) -> Tuple[float, float, float, float]:
    x0, y0, x1, y1 = scene.bounds()
    return (x0, x1, y0, y1)


def _splits(args: argparse.Namespace) -> int:
    from drivers.sim.splits import SPLITS
    for name, r in SPLITS.items():
        sys.stdout.write("%-5s seeds %4d .. %4d  (%d scenes)\n" % (name, r.start, r.stop - 1,
                                                                    len(r)))
    return 0



def _episode(args: argparse.Namespace) -> int:
    import json
    from runtime.config import ConfigError
    from runtime.eval.episodes import single_episode
    from runtime.eval.runner import NavNotAvailable, default_episode_factory, run_episode
    from runtime.eval.variants import get_variant
    from runtime.labels import coco_names
    from runtime.perception.vocabulary import Vocabulary
    try:
        settings = _settings(args)
        if args.seed < 0:
            raise ValueError("--seed: got %d, expected an integer >= 0" % args.seed)
        variant = get_variant(args.variant)
        noise = args.noise or settings.sim.noise_preset
        from drivers.sim.noise import PRESETS
        if noise not in PRESETS:
            raise ValueError("--noise: got %r, expected one of %s" % (noise,
                                                                    ", ".join(PRESETS)))
        target = Vocabulary(coco_names()).resolve(args.target)
        start = parse_pose(args.start) if args.start else None
        spec = single_episode(args.seed, target, settings, start)
        factory = default_episode_factory()
    except (ConfigError, ValueError, NavNotAvailable) as exc:
        return _fail("episode: %s" % exc)
    grids: list = []
    rec = run_episode(spec, settings, variant, noise, trace_path=args.trace,
                      episode_factory=factory, grid_out=grids)
    if args.png:
        from drivers.sim.generator import generate_scene
        from runtime.eval.plots import episode as draw_episode
        _write_png(args.png, draw_episode(generate_scene(spec.seed), rec,
                                          grids[0] if grids else None))
    out = {"success": rec.success, "declared_success": rec.declared_success,
           "spl": rec.spl, "sae": rec.sae, "path_length": rec.path_length,
           "primitives": rec.primitives, "geodesic": rec.geodesic,
           "min_primitives": rec.min_primitives, "chain": rec.chain,
           "final_distance": rec.final_distance, "time_s": rec.time_s,
           "wall_s": rec.wall_s, "end_reason": rec.end_reason, "failure": rec.failure,
           "seed": rec.seed, "target": rec.target, "start": rec.start,
           "variant": rec.variant, "noise": rec.noise, "trace": rec.trace}
    w = sys.stdout.write
    w("%s: find %s in %s from (%.2f, %.2f, %.0f deg), %s, noise %s\n" % (
        "SUCCESS" if rec.success else "FAILURE", rec.target, "apt-%05d" % rec.seed,
        rec.start[0], rec.start[1], math.degrees(rec.start[2]), rec.variant, rec.noise))
    w("  path %.2f m (shortest %.2f m), %d primitives (fewest %d), %.1f s robot time, "
      "%.1f s wall\n" % (rec.path_length, rec.geodesic, rec.primitives, rec.min_primitives,
                         rec.time_s, rec.wall_s))
    w("  SPL %.3f  SAE %.3f  final distance %.2f m  (%s)\n" % (
        rec.spl, rec.sae, rec.final_distance, rec.failure or rec.end_reason))
    w("  chain: %s\n" % (" -> ".join(rec.chain) or "(no relays)"))
    if args.png:
        w("  wrote %s\n" % args.png)
    if args.json:
        w(json.dumps(out, sort_keys=True) + "\n")
    return 0   # the episode ran; whether it succeeded is in the output
