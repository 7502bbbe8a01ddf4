"""Helpers shared by the subcommand modules (not a subcommand itself)."""
from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Callable, Optional


def add_config_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE",
                        help="config file (default: $GRIP_CONFIG, else the built-in defaults)")


def settings_from_args(args: argparse.Namespace):
    """Load the config named by --config / $GRIP_CONFIG and apply its logging section.

    A bad config is reported (every problem) and exits 1 before anything is done.
    """
    from runtime.config import ConfigError, load_settings
    from runtime.logsetup import setup_logging
    try:
        settings = load_settings(getattr(args, "config", None))
    except ConfigError as exc:
        sys.stderr.write("%s\n" % exc)
        raise SystemExit(1)
    setup_logging(getattr(args, "log_level", None) or settings.logging.level,
                  settings.logging.color)
    return settings


def number_arg(kind: type, lo: Optional[float] = None, hi: Optional[float] = None,
               key: str = "") -> Callable[[str], Any]:
    """An argparse type: a finite int or float within [lo, hi] (either bound optional).

    Anything else (nan, inf, 1e999, a 5000-digit integer, 2.5 for an integer, a value out
    of range) is an argparse error naming the option, the value and what was expected, so
    a bad number never reaches the code (exit 2, nothing done).
    """
    if kind not in (int, float):
        raise TypeError("number_arg: kind must be int or float, got %r" % (kind,))

    def convert(text: str) -> Any:
        expected = _expected(kind, lo, hi, key)
        shown = text if len(text) <= 40 else "%s... (%d characters)" % (text[:20], len(text))
        try:
            value = kind(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError("got %r, expected %s" % (shown, expected))
        if (kind is float and not math.isfinite(value)) or \
                (lo is not None and value < lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError("got %r, expected %s" % (shown, expected))
        return value
    convert.__name__ = kind.__name__  # argparse's fallback message names the type
    return convert


def config_number_arg(key: str) -> Callable[[str], Any]:
    """number_arg with the type and range of config key `key` (e.g. "planning.relay_top_k"),
    for an option that overrides that key: the CLI accepts exactly what the config does."""
    from runtime.config import field_spec
    kind, meta = field_spec(key)
    if kind not in (int, float):
        raise TypeError("config_number_arg: %s is not a number" % key)
    return number_arg(kind, meta.get("lo"), meta.get("hi"), key)


def _expected(kind: type, lo: Optional[float], hi: Optional[float], key: str) -> str:
    what = "an integer" if kind is int else "a finite number"
    if lo is not None and hi is not None:
        what += " in [%g, %g]" % (lo, hi)
    elif lo is not None:
        what += " >= %g" % lo
    elif hi is not None:
        what += " <= %g" % hi
    return what + (" (%s)" % key if key else "")
