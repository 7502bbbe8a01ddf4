"""The service's state on disk: the map, the scene graph and the current goal.

    <state_dir>/grid.npz          SemanticGrid.save (atomic)
    <state_dir>/scene_graph.json  SceneGraphStore (versioned JSON, atomic)
    <state_dir>/service.json      format, version, goal, pose, what was saved when (atomic,
                                  written last: it names a complete snapshot)
    <state_dir>/previous/         the last snapshot, moved here when a start does not resume
                                  it (so `grip shell resume` can still bring it back)

A file that cannot be used (truncated, corrupt, another format, a newer version) is never
fatal and never silently lost: it is reported and renamed beside itself as
`<name>.bad-<UTC time>`, and the service starts without it.
"""
from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import time
from typing import Any, List, Optional

from runtime.atomicio import atomic_write_json
from runtime.types import Pose

log = logging.getLogger(__name__)

FORMAT = "grip-service-state"
VERSION = 1
GRID_FILE = "grid.npz"
GRAPH_FILE = "scene_graph.json"
META_FILE = "service.json"
PREVIOUS_DIR = "previous"


def state_dir(settings: Any) -> str:
    """$STATE_DIRECTORY (systemd's StateDirectory=, first entry) or service.state_dir."""
    env = os.environ.get("STATE_DIRECTORY", "")
    if env:
        return env.split(":")[0]
    return os.path.expanduser(settings.service.state_dir)


@dataclasses.dataclass
class Snapshot:
    """What a saved state holds; any part may be missing (None)."""

    grid: Any = None
    graph: Any = None
    goal: Optional[str] = None
    pose: Optional[Pose] = None
    saved_at: float = 0.0          # wall time (for people reading status)
    notes: List[str] = dataclasses.field(default_factory=list)  # what was set aside, why

    @property
    def empty(self) -> bool:
        return self.grid is None and self.graph is None and self.goal is None


class StateStore:
    def __init__(self, directory: str, settings: Any) -> None:
        self.dir = directory
        self.settings = settings
        self.saves = 0
        self.last_save_wall = 0.0
        self.last_error = ""

    def path(self, name: str, previous: bool = False) -> str:
        return os.path.join(self.dir, PREVIOUS_DIR, name) if previous \
            else os.path.join(self.dir, name)

    def ensure_dir(self) -> None:
        os.makedirs(self.dir, mode=0o750, exist_ok=True)

    # --- writing ------------------------------------------------------------------------

    def save(self, grid: Any, graph: Any, goal: Optional[str], pose: Optional[Pose]) -> bool:
        """Write a snapshot (each file atomically, the index last); False (logged) if any
        part could not be written: the previous files stay as they were."""
        try:
            self.ensure_dir()
            if grid is not None:
                grid.save(self.path(GRID_FILE))
            if graph is not None:
                atomic_write_json(self.path(GRAPH_FILE), graph.to_dict())
            meta = {"format": FORMAT, "version": VERSION, "goal": goal,
                    "pose": None if pose is None else [pose.x, pose.y, pose.theta],
                    "saved_at": time.time(), "grid": grid is not None,
                    "graph_nodes": len(graph.nodes) if graph is not None else None}
            atomic_write_json(self.path(META_FILE), meta)
        except (OSError, ValueError, TypeError) as exc:
            self.last_error = str(exc)
            log.error("state not saved to %s: %s", self.dir, exc)
            return False
        self.saves += 1
        self.last_save_wall = time.time()
        self.last_error = ""
        return True

    def retire(self) -> bool:
        """Move the current snapshot to previous/ (a start that does not resume it)."""
        names = [n for n in (GRID_FILE, GRAPH_FILE, META_FILE) if os.path.exists(self.path(n))]
        if not names:
            return False
        prev = os.path.join(self.dir, PREVIOUS_DIR)
        try:
            os.makedirs(prev, exist_ok=True)
            for n in (GRID_FILE, GRAPH_FILE, META_FILE):   # a stale part must not mix in
                if os.path.exists(self.path(n, True)):
                    os.unlink(self.path(n, True))
            for n in names:
                os.replace(self.path(n), self.path(n, True))
        except OSError as exc:
            log.error("could not move the saved state to %s: %s", prev, exc)
            return False
        log.info("saved state kept in %s (not resumed)", prev)
        return True

    # --- reading ------------------------------------------------------------------------

    def load(self, vocabulary: Any, previous: bool = False) -> Snapshot:
        """The saved snapshot; unusable files are set aside and noted, never raised."""
        snap = Snapshot()
        meta_path = self.path(META_FILE, previous)
        if os.path.exists(meta_path):
            meta = self._read_meta(meta_path, snap)
            if meta is not None:
                snap.goal = meta.get("goal") if isinstance(meta.get("goal"), str) else None
                p = meta.get("pose")
                if isinstance(p, list) and len(p) == 3 and \
                        all(isinstance(v, (int, float)) for v in p):
                    snap.pose = Pose(float(p[0]), float(p[1]), float(p[2]))
                snap.saved_at = float(meta.get("saved_at") or 0.0)
        grid_path = self.path(GRID_FILE, previous)
        if os.path.exists(grid_path):
            from runtime.mapping.grid import SemanticGrid
            try:
                snap.grid = SemanticGrid.load(grid_path, self.settings.mapping)
                snap.grid.footprint_radius = float(self.settings.robot.radius)
            except Exception as exc:   # zipfile, zlib, numpy: anything a bad file raises
                snap.notes.append(self.set_aside(grid_path, "%s: %s" % (type(exc).__name__,
                                                                        exc)))
        graph_path = self.path(GRAPH_FILE, previous)
        if os.path.exists(graph_path):
            from runtime.memory.dovsg import SceneGraphParams
            from runtime.memory.store import SceneGraphFileError, SceneGraphStore
            store = SceneGraphStore(graph_path)
            try:
                snap.graph = store.load(vocabulary,
                                        SceneGraphParams.from_config(self.settings.memory))
            except SceneGraphFileError as exc:
                snap.notes.append(self.set_aside(graph_path, store.blocked or str(exc)))
        return snap

    def _read_meta(self, path: str, snap: Snapshot) -> Optional[dict]:
        try:
            with open(path, "r", encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            snap.notes.append(self.set_aside(path, "not valid JSON (%s); the file may be "
                                             "truncated" % exc))
            return None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, dict) else type(data).__name__
            snap.notes.append(self.set_aside(path, "format %r, expected %r" % (got, FORMAT)))
            return None
        ver = data.get("version")
        if not isinstance(ver, int) or isinstance(ver, bool) or not 1 <= ver <= VERSION:
            snap.notes.append(self.set_aside(path, "version %r, this GRIP-R reads 1 .. %d"
                                             % (ver, VERSION)))
            return None
        return data

    def set_aside(self, path: str, why: str) -> str:
        """Rename an unusable file beside itself; returns the message (also logged)."""
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        dest = "%s.bad-%s" % (path, stamp)
        n = 1
        while os.path.exists(dest):
            n += 1
            dest = "%s.bad-%s-%d" % (path, stamp, n)
        try:
            os.replace(path, dest)
            msg = ("state file %s is unusable (%s); set aside as %s, starting without it"
                   % (path, why, os.path.basename(dest)))
        except OSError as exc:
            msg = ("state file %s is unusable (%s) and could not be set aside (%s); "
                   "ignoring it" % (path, why, exc))
        log.error("%s", msg)
        return msg

    def has_previous(self) -> bool:
        return any(os.path.exists(self.path(n, True)) for n in (GRID_FILE, GRAPH_FILE))

    def restore_previous(self) -> bool:
        """Put previous/ back in place of the current files (the shell's `resume`)."""
        if not self.has_previous():
            return False
        for n in (GRID_FILE, GRAPH_FILE, META_FILE):
            src = self.path(n, True)
            if os.path.exists(src):
                shutil.copy2(src, self.path(n) + ".restore")
                os.replace(self.path(n) + ".restore", self.path(n))
        return True
