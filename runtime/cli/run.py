"""grip run [--config FILE] [--goal WORDS]: the navigation service (what systemd starts).

Opens the robot (hardware.backend), warms up every kernel and the detector, tells systemd
READY=1, then serves goals (from --goal or the debug shell) until SIGTERM or Ctrl-C, which
stop the motors first, save the map and scene graph, and exit 0. See runtime/app.py.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys

from runtime.cli.common import add_config_arg, settings_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the navigation service on the robot",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    add_config_arg(p)
    p.add_argument("--goal", metavar="WORDS", nargs="+",
                   help="search for this object as soon as the service is ready")
    p.add_argument("--backend", choices=("jetbot", "sim"),
                   help="override hardware.backend (sim: the HIL rig on a desktop)")
    p.add_argument("--state-dir", metavar="DIR",
                   help="override service.state_dir (systemd's $STATE_DIRECTORY wins)")
    p.add_argument("--socket", metavar="PATH", help="override shell.socket_path")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from runtime.app import App, env_summary
    import asyncio
    import logging
    settings = settings_from_args(args)
    if args.backend:
        settings = dataclasses.replace(settings, hardware=dataclasses.replace(
            settings.hardware, backend=args.backend))
    if args.state_dir:
        settings = dataclasses.replace(settings, service=dataclasses.replace(
            settings.service, state_dir=args.state_dir))
    if args.socket:
        settings = dataclasses.replace(settings, shell=dataclasses.replace(
            settings.shell, socket_path=args.socket))
    goal = " ".join(args.goal) if args.goal else None
    if goal is not None and not goal.strip():
        sys.stderr.write("grip run: --goal needs the object's name, e.g. --goal backpack\n")
        return 2
    logging.getLogger("grip").info("grip run: backend %s, environment %s",
                                   settings.hardware.backend, env_summary())
    app = App(settings, goal=goal)
    return asyncio.run(app.run())
