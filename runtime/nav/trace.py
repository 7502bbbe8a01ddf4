"""TraceWriter: every decision of an episode as one JSON line.

An event is {"t": clock stamp, "step": primitives so far, "event": kind, ...}: the
navigator's decisions carry state, goal, reason and the alternatives it weighed with
their scores; primitive events carry the command, its outcome and the pose before and
after. A trace explains an episode after the fact (`grip sim episode --trace FILE`, the
evaluation stores it); events are also kept in memory (bounded) for the shell.
"""
from __future__ import annotations

import json
import logging
import math
from collections import deque
from typing import IO, Any, Deque, Dict, List, Optional

from runtime.types import Pose

log = logging.getLogger(__name__)


def _clean(v: Any) -> Any:
    """JSON-able: poses as [x, y, theta], non-finite floats as null, tuples as lists."""
    if isinstance(v, Pose):
        return [round(v.x, 4), round(v.y, 4), round(v.theta, 4)]
    if isinstance(v, float):
        return round(v, 5) if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if hasattr(v, "item") and callable(v.item):  # numpy scalars
        return _clean(v.item())
    if isinstance(v, (str, int, bool)) or v is None:
        return v
    return str(v)


class TraceWriter:
    """Write events to a file (or stream) as JSON lines; keep the last `keep` in memory.

    path: a file to write ('-' is not special); stream: an open text stream instead."""

    def __init__(self, path: Optional[str] = None, stream: Optional[IO[str]] = None,
                 keep: int = 10000) -> None:
        if path is not None and stream is not None:
            raise ValueError("TraceWriter: give a path or a stream, not both")
        self._own = path is not None
        self._fh: Optional[IO[str]] = open(path, "w", encoding="utf-8") if path else stream
        self.events: Deque[Dict[str, Any]] = deque(maxlen=max(1, int(keep)))
        self.count = 0

    def write(self, event: str, **fields: Any) -> Dict[str, Any]:
        rec = {"event": str(event)}
        rec.update(_clean(fields))
        self.events.append(rec)
        self.count += 1
        if self._fh is not None:
            self._fh.write(json.dumps(rec, sort_keys=False) + "\n")
        return rec

    def of_kind(self, event: str) -> List[Dict[str, Any]]:
        return [e for e in self.events if e["event"] == event]

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            if self._own:
                self._fh.close()
            self._fh = None

    def __enter__(self) -> "TraceWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
