"""The `grip` command.

Each subcommand lives in its own module runtime/cli/<name>.py exposing
``register(subparsers)``, which adds its parser and sets ``func`` to a handler
``func(args) -> int`` (the exit code). A subcommand whose module does not exist yet is
registered as unfinished: it says what is missing and exits 2. Modules import their heavy
dependencies inside handlers so `grip --version` stays instant.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import sys
from typing import List, Optional

from runtime import __version__

# name -> (one-line help, what is missing while unfinished)
COMMANDS = {
    "run": ("run the navigation service on the robot", "the navigation loop and service"),
    "sim": ("simulated apartments: scenes, views, fast episodes", "the simulated apartment"),
    "hil": ("drive the robot over the hardware-in-the-loop fakes", "the HIL rig"),
    "shell": ("connect to the debug shell of a running service", "the debug shell"),
    "bench": ("run the benchmarks in bench/", "the benchmark runner"),
    "eval": ("evaluation harness: episodes, SR / SPL / SAE", "the evaluation harness"),
    "kg": ("co-occurrence knowledge graph: build, explain", "the knowledge graph"),
    "doctor": ("check what the robot needs and report", "the doctor checks"),
    "config": ("validate or show a config file", "config tools"),
    "firmware": ("RP2040 firmware: flash a board, run it simulated", "the RP2040 firmware"),
    "warmup": ("compile the numba kernels into the cache (install time)", "the warm-up"),
}

EXIT_UNFINISHED = 2


def _unfinished(name: str, missing: str):
    def handler(args: argparse.Namespace) -> int:
        sys.stderr.write("grip %s: not available yet: %s has not landed in this version "
                         "(%s). Nothing was done.\n" % (name, missing, __version__))
        return EXIT_UNFINISHED
    return handler


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grip", description="GRIP-R object-goal navigation "
                                     "runtime and its desktop twin.")
    parser.add_argument("--version", action="version", version="grip-r " + __version__)
    parser.add_argument("--log-level", default=None,
                        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                        help="override logging.level from the config")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, missing) in COMMANDS.items():
        # runtime/cli/common.py holds shared helpers; only COMMANDS names are subcommands.
        modname = "runtime.cli." + name
        if importlib.util.find_spec(modname) is not None:
            importlib.import_module(modname).register(sub)
        else:
            p = sub.add_parser(name, help=help_text + " [not available yet]",
                               description="Not available yet: %s has not landed." % missing)
            p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
            p.set_defaults(func=_unfinished(name, missing))
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    passthrough: List[str] = []
    if "--" in argv:  # everything after -- belongs to the subcommand's child (grip bench)
        i = argv.index("--")
        argv, passthrough = argv[:i], argv[i + 1:]
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a bad argument (argparse said why)
        return exc.code if isinstance(exc.code, int) else 2
    args.bench_args = passthrough
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_UNFINISHED
    from runtime.logsetup import setup_logging
    setup_logging(args.log_level or "INFO")
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except SystemExit as exc:  # a handler's deliberate exit (e.g. a bad config)
        return exc.code if isinstance(exc.code, int) else 1
    except BrokenPipeError:
        return 0
    except Exception as exc:  # last resort: a clear message, not a traceback
        logging.getLogger("grip").debug("unhandled error", exc_info=True)
        sys.stderr.write("grip %s: error: %s: %s\n" % (args.command, type(exc).__name__, exc))
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
