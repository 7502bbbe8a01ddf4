"""grip bench [NAME ...] [--list] [-- ARGS]: run the benchmarks in bench/.

Each benchmark is a script bench/bench_<name>.py that measures against its peers in the
same run and prints the ratios recorded in BENCHMARKS.md. They need the bench extra
(pip install -e '.[bench]'). They are never run by the tests: a wall-clock number is a
measurement, not an assertion.
"""
from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys
from typing import Dict, List

from runtime.paths import PROJECT_DIR

BENCH_DIR = os.path.join(PROJECT_DIR, "bench")


def available() -> Dict[str, str]:
    """name -> script path of every bench/bench_<name>.py."""
    out = {}
    for path in sorted(glob.glob(os.path.join(BENCH_DIR, "bench_*.py"))):
        out[os.path.basename(path)[len("bench_"):-len(".py")]] = path
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the benchmarks in bench/",
                       description="Run bench/bench_<NAME>.py scripts (all of them without "
                       "NAME). Arguments after -- go to every script, e.g. "
                       "`grip bench planning -- --quick`. Results belong in BENCHMARKS.md.")
    p.add_argument("names", nargs="*", metavar="NAME", help="benchmark names (see --list)")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    p.set_defaults(func=_bench)


def _bench(args: argparse.Namespace) -> int:
    scripts = available()
    names: List[str] = list(args.names)
    extra: List[str] = list(getattr(args, "bench_args", []))  # after -- (runtime.cli.main)
    if args.list:
        for name, path in scripts.items():
            sys.stdout.write("%-10s %s\n" % (name, os.path.relpath(path, PROJECT_DIR)))
        return 0
    unknown = [n for n in names if n not in scripts]
    if unknown:
        sys.stderr.write("grip bench: unknown benchmark %s; available: %s\n"
                         % (", ".join(repr(n) for n in unknown), ", ".join(scripts)))
        return 2
    failed = []
    for name in names or list(scripts):
        cmd = [sys.executable, scripts[name]] + extra
        sys.stdout.write("=== %s: %s\n" % (name, " ".join(cmd[1:])))
        sys.stdout.flush()
        if subprocess.run(cmd, cwd=PROJECT_DIR).returncode != 0:
            failed.append(name)
    if failed:
        sys.stderr.write("grip bench: failed: %s\n" % ", ".join(failed))
        return 1
    return 0
