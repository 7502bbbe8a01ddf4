"""Helpers shared by the subcommand modules (not a subcommand itself)."""
from __future__ import annotations

import argparse
import sys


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
