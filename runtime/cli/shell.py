"""grip shell [--socket PATH] [--json] [COMMAND...]: the debug shell of a running service.

With a COMMAND it runs that one command and exits (for scripts: `grip shell status
--json`); without, it is interactive (history, tab completion). `grip shell help` lists
the commands. Exit codes: 0 ok, 1 the service refused the command, 3 no service.
"""
from __future__ import annotations

import argparse
import shlex
import sys

from runtime.cli.common import add_config_arg, number_arg


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("shell", help="connect to the debug shell of a running service",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    add_config_arg(p)
    p.add_argument("--socket", metavar="PATH",
                   help="the service's socket (default: shell.socket_path), or HOST:PORT "
                   "when the service serves TCP")
    p.add_argument("--json", action="store_true", help="print the answers as JSON")
    p.add_argument("--timeout", type=number_arg(float, lo=0.1, hi=3600.0), default=30.0, metavar="S",
                   help="seconds to wait for an answer (default 30)")
    p.add_argument("words", nargs=argparse.REMAINDER, metavar="COMMAND",
                   help="a command and its arguments (interactive without)")
    p.set_defaults(func=_shell)


def _shell(args: argparse.Namespace) -> int:
    from runtime.cli.common import settings_from_args
    from runtime.shell import protocol as P
    from runtime.shell.client import EXIT_UNREACHABLE, ShellClient, interactive, show, \
        split_png
    words = list(args.words)
    as_json = args.json
    if "--json" in words:                # `grip shell status --json`
        words.remove("--json")
        as_json = True
    if args.socket:
        path = args.socket
        history = "~/.grip_shell_history"
    else:
        settings = settings_from_args(args)
        path = settings.shell.socket_path
        history = settings.shell.history_path
    client = ShellClient(path, timeout=args.timeout)
    try:
        client.connect()
    except (OSError, ValueError) as exc:
        sys.stderr.write("grip shell: cannot reach the service at %s: %s (is `grip run` "
                         "running, and are you in its group?)\n" % (path, exc))
        return EXIT_UNREACHABLE
    try:
        if not words:
            return interactive(client, history, as_json)
        words, png = split_png(words)
        try:
            resp = client.request(" ".join(shlex.quote(w) for w in words))
        except (OSError, P.ProtocolError) as exc:
            sys.stderr.write("grip shell: %s\n" % exc)
            return EXIT_UNREACHABLE
        return show(resp, as_json, sys.stdout, png)
    finally:
        client.close()
