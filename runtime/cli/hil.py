"""grip hil: drive the robot over the hardware-in-the-loop fakes.

HardwareRobot with hardware.backend = "sim": the real drivers talk to the RPLIDAR
protocol fake, the MPU-9250 register fake, the camera pipe fake and the RP2040 firmware
in the MicroPython unix port, whose control loop moves the simulated apartment through
the plant link. `--moves` executes primitives and prints what each measured next to
the world's true pose; `--serve` keeps the rig up and prints the device paths so a person
(a serial terminal on the firmware pty, rplidar tools on the LiDAR pty) can poke at it.
`--target WORDS` runs one ObjectNav episode through `grip run`'s path (runtime/app.py:
warm-up, health monitor, motion gate, NavEpisode) on the rig, judges it against the
world's ground truth, and prints `grip sim episode`'s result for the same seed beside it
when the evaluation harness is installed.
"""
from __future__ import annotations

import argparse
import asyncio
import dataclasses
import math
import sys
from typing import List

from runtime.cli.common import add_config_arg, config_number_arg, settings_from_args

_MOVES = {"f": "forward", "l": "left", "r": "right", "b": "back"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("hil", help="drive the robot over the hardware-in-the-loop fakes",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    add_config_arg(p)
    p.add_argument("--seed", type=config_number_arg("sim.scene_seed"),
                   help="apartment seed (default: sim.scene_seed)")
    p.add_argument("--moves", default="f,f,l,f",
                   help="primitives to run, comma-separated: f (forward nav.forward_step), "
                   "b (back), l / r (rotate nav.rotate_step_deg left / right); default f,f,l,f")
    p.add_argument("--time-scale", type=config_number_arg("sim.time_scale"),
                   help="real-time factor (default: sim.time_scale)")
    p.add_argument("--serve", action="store_true",
                   help="after the moves, keep the rig up and print its devices until Ctrl-C")
    p.add_argument("--target", metavar="WORDS", nargs="+",
                   help="run one find-the-object episode through the service instead of "
                   "--moves")
    p.add_argument("--max-steps", type=config_number_arg("nav.max_steps"), metavar="N",
                   help="primitive budget of the --target episode (default nav.max_steps)")
    p.add_argument("--no-compare", action="store_true",
                   help="with --target: skip the `grip sim episode` run for comparison")
    p.add_argument("--json", action="store_true", help="with --target: also print JSON")
    p.set_defaults(func=_hil)


def parse_moves(text: str) -> List[str]:
    moves = [m.strip().lower() for m in text.split(",") if m.strip()]
    bad = [m for m in moves if m not in _MOVES]
    expected = "a comma-separated list of %s" % ", ".join("%s (%s)" % kv
                                                           for kv in _MOVES.items())
    if bad:
        raise ValueError("--moves: unknown move %s; expected %s"
                         % (", ".join(repr(b[:20]) for b in bad[:5]), expected))
    if not moves:
        raise ValueError("--moves: got %r, expected at least one move: %s"
                         % (text[:40], expected))
    return moves


def _hil(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    try:
        moves = parse_moves(args.moves)
    except ValueError as exc:
        sys.stderr.write("grip hil: %s\n" % exc)
        return 2
    sim = settings.sim
    if args.seed is not None:  # --seed and --time-scale are range-checked by argparse
        sim = dataclasses.replace(sim, scene_seed=args.seed, scene_path="")
    if args.time_scale is not None:
        sim = dataclasses.replace(sim, time_scale=args.time_scale)
    hardware = dataclasses.replace(settings.hardware, backend="sim",
                                   camera=dataclasses.replace(settings.hardware.camera,
                                                              source="sim"))
    settings = dataclasses.replace(settings, hardware=hardware, sim=sim)
    if args.target:
        if args.max_steps is not None:
            if args.max_steps < 1:
                sys.stderr.write("grip hil: --max-steps must be >= 1, got %d\n"
                                 % args.max_steps)
                return 2
            settings = dataclasses.replace(settings, nav=dataclasses.replace(
                settings.nav, max_steps=args.max_steps))
        from runtime.cli.hil_episode import run_target
        return run_target(settings, " ".join(args.target), compare=not args.no_compare,
                          as_json=args.json)
    return asyncio.run(_drive(settings, moves, args.serve))


async def _drive(settings, moves: List[str], serve: bool) -> int:
    from runtime.clock import RealClock
    from runtime.hardware_robot import HardwareRobot
    from runtime.types import Primitive

    nav = settings.nav
    step = nav.forward_step
    turn = math.radians(nav.rotate_step_deg)
    prims = {"f": Primitive.forward(step), "b": Primitive.forward(-step),
             "l": Primitive.rotate(turn), "r": Primitive.rotate(-turn)}
    robot = HardwareRobot(settings, RealClock(settings.sim.time_scale))
    failures = 0
    try:
        await robot.start()
        rig = robot.rig
        out = sys.stdout
        out.write("HIL rig in %s (time scale %g), apartment seed %d\n"
                  % (rig.workdir, rig.time_scale, settings.sim.scene_seed))
        out.write("  lidar  %s\n  rp2040 %s\n  camera %s\n"
                  % (rig.lidar_port, rig.rp2040_port, " ".join(rig.camera_argv())))
        _print_pose(rig, "start")
        scan = await robot.next_scan(timeout=5.0)
        valid = scan.ranges[scan.valid]
        out.write("scan: %d beams, %d returns, nearest %.2f m\n"
                  % (len(scan.ranges), len(valid), float(valid.min()) if len(valid) else -1))
        for m in moves:
            res = await robot.execute(prims[m])
            failures += not res.ok
            out.write("%-18s %-8s odom (%+.3f, %+.3f, %+.1f deg) imu %+.1f deg ticks %s "
                      "%.2f s%s\n" % (str(res.primitive), res.outcome.value, res.odom.x,
                                      res.odom.y, math.degrees(res.odom.theta),
                                      math.degrees(res.imu_yaw), res.ticks, res.duration,
                                      ("  (" + res.detail + ")") if res.detail else ""))
            _print_pose(rig, "  world")
        if serve:
            out.write("serving until Ctrl-C\n")
            out.flush()
            while True:
                await robot.clock.sleep(1.0)
    finally:
        await robot.close()
    return 1 if failures else 0


def _print_pose(rig, what: str) -> None:
    with rig.lock:
        pose = rig.world.pose
    sys.stdout.write("%s pose x=%.3f y=%.3f theta=%.1f deg\n"
                     % (what, pose.x, pose.y, math.degrees(pose.theta)))
