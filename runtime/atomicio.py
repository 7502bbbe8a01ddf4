"""Atomic file writes: a reader (or a power cut) sees the old file or the new one, never half.

Write to a temporary file in the same directory, fsync it, os.replace() it over the target,
then fsync the directory so the rename itself survives a power loss. Used for every piece
of persisted state (scene graph, knowledge graph, grid, scenes).
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
from typing import IO, Any, Iterator


@contextlib.contextmanager
def atomic_open(path: str, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file for writing that replaces `path` only if the block succeeds."""
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open mode must be 'w' or 'wb', got %r" % (mode,))
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp",
                               dir=directory)
    try:
        # mkstemp creates 0600; keep the target's mode, or the usual 0644 for a new file
        try:
            file_mode = os.stat(path).st_mode & 0o7777
        except OSError:
            file_mode = 0o644
        os.chmod(tmp, file_mode)
        kwargs = {"encoding": "utf-8"} if mode == "w" else {}
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(directory)


def _fsync_dir(directory: str) -> None:
    try:  # persist the rename; not every filesystem allows opening a directory
        dfd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


def atomic_write_text(path: str, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_write_json(path: str, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=1, sort_keys=False) + "\n")
