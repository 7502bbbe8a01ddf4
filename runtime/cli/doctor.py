"""grip doctor [--json] [--config FILE]: what the robot needs, one row per item."""
from __future__ import annotations

import argparse
import json
import sys

from runtime.cli.common import add_config_arg, settings_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="check what the robot needs and report",
                       description="Check serial ports, I2C and the IMU, the camera, the model, "
                       "the numba cache and onnxruntime. Exit 0 when all are ok, 1 otherwise.")
    p.add_argument("--json", action="store_true", help="print the checks as JSON")
    add_config_arg(p)
    p.set_defaults(func=_doctor)


def _doctor(args: argparse.Namespace) -> int:
    from runtime.doctor import OK, as_dicts, run_checks
    settings = settings_from_args(args)
    rows = run_checks(settings)
    healthy = all(r.status == OK for r in rows)
    if args.json:
        json.dump({"ok": healthy, "checks": as_dicts(rows)}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        width = max(len(r.name) for r in rows)
        for r in rows:
            line = "%-*s  %-7s  %s" % (width, r.name, r.status, r.detail)
            if r.hint:
                line += "  -> " + r.hint
            sys.stdout.write(line + "\n")
        sys.stdout.write("%s\n" % ("all ok" if healthy else
                                   "%d of %d checks not ok" % (sum(r.status != OK for r in rows),
                                                               len(rows))))
    return 0 if healthy else 1
