"""grip config check FILE | grip config show [FILE] [--docs]"""
from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="validate or show a config file",
                       description="Validate a TOML config, or print the effective one.")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    c = csub.add_parser("check", help="validate FILE; print every problem; exit 1 on any")
    c.add_argument("file")
    c.set_defaults(func=_check)
    s = csub.add_parser("show", help="print the effective config (defaults merged) as TOML")
    s.add_argument("file", nargs="?", help="config file (default: $GRIP_CONFIG or built-ins)")
    s.add_argument("--docs", action="store_true", help="annotate every key with its doc")
    s.set_defaults(func=_show)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), 2)[1])


def _check(args: argparse.Namespace) -> int:
    from runtime.config import parse_file
    _, problems = parse_file(args.file)
    if problems:
        sys.stderr.write("%s: %d problem%s\n" % (args.file, len(problems),
                                                 "" if len(problems) == 1 else "s"))
        for prob in problems:
            sys.stderr.write("  %s\n" % prob)
        return 1
    sys.stdout.write("%s: ok\n" % args.file)
    return 0


def _show(args: argparse.Namespace) -> int:
    from runtime.config import ConfigError, load_settings, to_toml
    try:
        settings = load_settings(args.file)
    except ConfigError as exc:
        sys.stderr.write("%s\n" % exc)
        return 1
    sys.stdout.write(to_toml(settings, with_docs=args.docs))
    return 0
