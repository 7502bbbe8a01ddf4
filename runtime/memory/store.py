"""Saving and restoring the scene graph across restarts (versioned JSON, atomic writes).

A file that cannot be used (corrupt, truncated, wrong format, written by a newer version)
raises SceneGraphFileError naming the file and the problem, and is never overwritten: after
a failed load the store refuses to save over it until the operator moves it away, so a bad
upgrade or a disk error loses nothing. Writes go through runtime.atomicio.
"""
from __future__ import annotations

import json
import logging
import os
from typing import Any, Optional, Tuple

from runtime.atomicio import atomic_write_json
from runtime.memory.dovsg import FORMAT, VERSION, SceneGraph, SceneGraphParams

log = logging.getLogger(__name__)


class SceneGraphFileError(ValueError):
    pass


class SceneGraphStore:
    def __init__(self, path: str) -> None:
        self.path = path
        self.blocked: Optional[str] = None   # why saving to path is refused

    def load(self, vocabulary: Any, params: Optional[SceneGraphParams] = None) -> SceneGraph:
        """The saved graph; raises FileNotFoundError or SceneGraphFileError."""
        try:
            with open(self.path, "r", encoding="utf-8") as fh:
                text = fh.read()
        except FileNotFoundError:
            raise
        except (OSError, UnicodeDecodeError) as exc:
            raise self._fail("cannot read it (%s)" % exc) from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise self._fail("not valid JSON (%s); the file may be truncated" % exc) from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise self._fail("format: got %r, expected %r" % (
                data.get("format") if isinstance(data, dict) else type(data).__name__, FORMAT))
        ver = data.get("version")
        if not isinstance(ver, int) or isinstance(ver, bool) or ver < 1:
            raise self._fail("version: got %r, expected a positive integer" % (ver,))
        if ver > VERSION:
            raise self._fail("version %d is newer than this GRIP-R reads (%d)" % (ver, VERSION))
        try:
            graph = SceneGraph.from_dict(data, vocabulary, params)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            what = "missing field %s" % exc if isinstance(exc, KeyError) else str(exc)
            raise self._fail("malformed content: %s" % what) from None
        log.info("scene graph restored from %s: %d nodes, %d regions", self.path,
                 len(graph.nodes), len(graph.regions))
        return graph

    def _fail(self, why: str) -> SceneGraphFileError:
        self.blocked = why
        return SceneGraphFileError("%s: unusable scene-graph file: %s. It is left untouched "
                                   "and will not be overwritten; move it away to start afresh"
                                   % (self.path, why))

    def load_or_new(self, vocabulary: Any,
                    params: Optional[SceneGraphParams] = None) -> Tuple[SceneGraph, str]:
        """(graph, note): the saved graph, or an empty one when there is none or it is bad."""
        try:
            return self.load(vocabulary, params), "restored from %s" % self.path
        except FileNotFoundError:
            return SceneGraph(vocabulary, params), "new (no file at %s yet)" % self.path
        except SceneGraphFileError as exc:
            log.error("%s", exc)
            return SceneGraph(vocabulary, params), "new in memory only: %s" % exc

    def save(self, graph: SceneGraph) -> None:
        if self.blocked is not None:
            raise SceneGraphFileError("%s: not saving the scene graph over a file that could "
                                      "not be read (%s); move it away first"
                                      % (self.path, self.blocked))
        atomic_write_json(self.path, graph.to_dict())
        log.debug("scene graph saved to %s (%d nodes)", self.path, len(graph.nodes))

    def unblock(self) -> None:
        """Allow saving again (after the operator moved the bad file away)."""
        if self.blocked is not None and os.path.exists(self.path):
            raise SceneGraphFileError("%s is still there; move it away before saving"
                                      % self.path)
        self.blocked = None
