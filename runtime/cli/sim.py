"""grip sim scene | view | splits: the simulated apartments.

    grip sim scene --seed N --png FILE      top-down picture (rooms, walls, furniture, objects)
    grip sim scene --seed N --json FILE     the scene as versioned JSON
    grip sim view --seed N --pose X,Y,THETA --png FILE
                                            what the camera sees there, with detection boxes
    grip sim splits                         the train / val / test seed ranges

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

