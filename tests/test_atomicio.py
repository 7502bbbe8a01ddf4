import os

import numpy as np
import pytest

from runtime.atomicio import atomic_open, atomic_write_json, atomic_write_text


def test_replaces_whole_file_and_keeps_mode(tmp_path):
    p = tmp_path / "state.json"
    p.write_text("old")
    os.chmod(p, 0o640)
    atomic_write_json(str(p), {"a": 1})
    assert p.read_text() == '{\n "a": 1\n}\n'
    assert (os.stat(p).st_mode & 0o777) == 0o640
    assert os.listdir(tmp_path) == ["state.json"]  # no temp file left behind


def test_failure_mid_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "grid.npz"
    atomic_write_text(str(p), "previous")
    with pytest.raises(RuntimeError):
        with atomic_open(str(p), "wb") as fh:
            np.save(fh, np.zeros(10))
            raise RuntimeError("disk full")
    assert p.read_text() == "previous"
    assert os.listdir(tmp_path) == ["grid.npz"]


def test_creates_directories_and_rejects_read_modes(tmp_path):
    p = tmp_path / "a" / "b" / "x.txt"
    atomic_write_text(str(p), "hi")
    assert p.read_text() == "hi"
    with pytest.raises(ValueError, match="mode"):
        with atomic_open(str(p), "r"):
            pass
