"""Logging set up once for the process, journald-friendly.

Format: "LEVEL logger: message" (journald adds its own timestamp; on a terminal we add
one). Colour only on a tty unless forced. Library code only ever calls
logging.getLogger(__name__).
"""
from __future__ import annotations

import logging
import os
import sys
from typing import Optional

_COLOURS = {"DEBUG": "\033[2m", "INFO": "", "WARNING": "\033[33m", "ERROR": "\033[31m",
            "CRITICAL": "\033[1;31m"}
_RESET = "\033[0m"
_HANDLER_NAME = "grip-root"


class _Formatter(logging.Formatter):
    def __init__(self, colour: bool, timestamps: bool) -> None:
        fmt = ("%(asctime)s " if timestamps else "") + "%(levelname)s %(name)s: %(message)s"
        super().__init__(fmt, datefmt="%H:%M:%S")
        self.colour = colour

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        if self.colour and _COLOURS.get(record.levelname):
            return _COLOURS[record.levelname] + text + _RESET
        return text


class _CurrentStderr:
    """Writes to whatever sys.stderr is at the time of writing, not at setup: a handler
    that kept the setup-time object would write to a closed stream once that object is
    replaced (pytest's capture, a daemon that reopens its stderr)."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()

    def isatty(self) -> bool:
        return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


def setup_logging(level: str = "INFO", color: str = "auto",
                  stream: Optional[object] = None) -> None:
    """Install the one root handler (idempotent: calling again reconfigures it).

    With no stream, records go to the current sys.stderr."""
    stream = stream or _CurrentStderr()
    tty = hasattr(stream, "isatty") and stream.isatty()
    under_journald = bool(os.environ.get("JOURNAL_STREAM"))
    colour = color == "always" or (color == "auto" and tty and not under_journald)
    root = logging.getLogger()
    for h in list(root.handlers):
        if h.get_name() == _HANDLER_NAME:
            root.removeHandler(h)
    handler = logging.StreamHandler(stream)  # type: ignore[arg-type]
    handler.set_name(_HANDLER_NAME)
    handler.setFormatter(_Formatter(colour, timestamps=tty and not under_journald))
    root.addHandler(handler)
    root.setLevel(getattr(logging, level.upper(), logging.INFO))
