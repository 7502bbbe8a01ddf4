"""State snapshots: round trip, and unusable files set aside (renamed) with a message."""
from __future__ import annotations

import json
import logging
import os

import numpy as np
import pytest

from runtime.config import Settings
from runtime.mapping.grid import SemanticGrid
from runtime.memory.dovsg import SceneGraph, SceneGraphParams
from runtime.memory.layer import load_vocabulary
from runtime.persist import GRAPH_FILE, GRID_FILE, META_FILE, StateStore, state_dir
from runtime.types import ObjectObservation, Pose, Scan


@pytest.fixture(scope="module")
def vocab():
    return load_vocabulary(Settings())


def _world(settings, vocab):
    grid = SemanticGrid(settings.mapping)
    n = 180
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    ranges = 1.5 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))
    grid.integrate_scan(Scan(0.0, angles, ranges, np.full(n, 40)), Pose(), 0.0)
    graph = SceneGraph(vocab, SceneGraphParams.from_config(settings.memory))
    graph.update([ObjectObservation("backpack", 0.9, (1.0, 0.5, 0.2), 0.1, 1.0)], 1.0)
    return grid, graph


def test_round_trip(tmp_path, vocab):
    s = Settings()
    grid, graph = _world(s, vocab)
    store = StateStore(str(tmp_path), s)
    assert store.save(grid, graph, "backpack", Pose(0.3, -0.1, 1.2))
    snap = StateStore(str(tmp_path), s).load(vocab)
    assert snap.notes == []
    assert snap.goal == "backpack" and snap.pose == Pose(0.3, -0.1, 1.2)
    np.testing.assert_array_equal(snap.grid.logodds, grid.logodds)
    assert [n.label for n in snap.graph.nodes.values()] == ["backpack"]
    assert snap.saved_at > 0


def test_truncated_grid_is_set_aside_with_a_message(tmp_path, vocab, caplog):
    s = Settings()
    grid, graph = _world(s, vocab)
    store = StateStore(str(tmp_path), s)
    assert store.save(grid, graph, None, Pose())
    path = tmp_path / GRID_FILE
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])          # a power cut mid-copy, say
    with caplog.at_level(logging.ERROR):
        snap = store.load(vocab)
    assert snap.grid is None and snap.graph is not None       # the rest still loads
    assert not path.exists()
    aside = [f for f in os.listdir(tmp_path) if f.startswith(GRID_FILE + ".bad-")]
    assert len(aside) == 1
    assert (tmp_path / aside[0]).read_bytes() == data[:len(data) // 2]   # nothing lost
    assert len(snap.notes) == 1 and "set aside as " + aside[0] in snap.notes[0]
    assert "unusable" in caplog.text and aside[0] in caplog.text
    # and the next save writes a fresh file where the bad one was
    assert store.save(grid, graph, None, Pose()) and path.exists()


def test_foreign_version_and_corrupt_graph_are_set_aside(tmp_path, vocab):
    s = Settings()
    grid, graph = _world(s, vocab)
    store = StateStore(str(tmp_path), s)
    assert store.save(grid, graph, "cup", Pose())
    meta = json.loads((tmp_path / META_FILE).read_text())
    meta["version"] = 99
    (tmp_path / META_FILE).write_text(json.dumps(meta))
    (tmp_path / GRAPH_FILE).write_text('{"format": "grip-dovsg", "nod')
    snap = store.load(vocab)
    assert snap.goal is None and snap.graph is None and snap.grid is not None
    joined = " | ".join(snap.notes)
    assert "version 99" in joined and "truncated" in joined
    names = os.listdir(tmp_path)
    assert any(n.startswith(META_FILE + ".bad-") for n in names)
    assert any(n.startswith(GRAPH_FILE + ".bad-") for n in names)


def test_retire_and_restore_previous(tmp_path, vocab):
    s = Settings()
    grid, graph = _world(s, vocab)
    store = StateStore(str(tmp_path), s)
    assert store.save(grid, graph, "cup", Pose())
    assert store.retire() and store.has_previous()
    assert store.load(vocab).empty
    prev = store.load(vocab, previous=True)
    assert prev.grid is not None and prev.goal == "cup"
    assert store.restore_previous() and store.load(vocab).grid is not None


def test_state_directory_from_systemd_wins(monkeypatch, tmp_path):
    s = Settings()
    monkeypatch.setenv("STATE_DIRECTORY", "%s:/elsewhere" % tmp_path)
    assert state_dir(s) == str(tmp_path)
    monkeypatch.delenv("STATE_DIRECTORY")
    assert state_dir(s) == s.service.state_dir


def test_unwritable_directory_is_reported_not_raised(tmp_path, vocab):
    s = Settings()
    grid, graph = _world(s, vocab)
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    store = StateStore(str(blocker / "state"), s)
    assert not store.save(grid, graph, None, Pose())
    assert store.last_error
