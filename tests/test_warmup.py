"""The kernel warm-up registry (runtime/warmup.py) and `grip warmup`."""
import json
import logging
from collections import OrderedDict

import numpy as np
import pytest
from numba import njit

from runtime import warmup
from runtime.cli import main

CORE = ["mapping.integrate_scan", "mapping.decay", "mapping.frontiers",
        "mapping.traversability", "mapping.reachability", "mapping.scan_match",
        "mapping.reference", "planning.astar", "planning.dstar_lite", "planning.primitives", "planning.relay",
        "memory.relations", "memory.matching", "nav.path_field", "perception.nms"]


@pytest.fixture
def registry(monkeypatch):
    """A private copy of the registry, so a test's entries do not leak."""
    reg = OrderedDict(warmup._REGISTRY)
    monkeypatch.setattr(warmup, "_REGISTRY", reg)
    return reg


def test_every_core_kernel_runs_and_reports_progress(caplog):
    seen = []
    with caplog.at_level(logging.INFO, logger="runtime.warmup"):
        out = warmup.warm_up_all(progress=lambda n, s, c: seen.append((n, s, c)))
    assert list(out) == CORE == warmup.kernels()
    assert [n for n, _, _ in seen] == CORE
    assert all(s >= 0.0 and isinstance(c, bool) for _, s, c in seen)
    lines = [r.getMessage() for r in caplog.records if r.name == "runtime.warmup"]
    for name in CORE:   # one progress line per kernel: name, seconds, cached or compiled
        line = next(m for m in lines if (" %s " % name) in m)
        assert " s (CPU " in line and (line.endswith("cached") or line.endswith("compiled"))
    assert "15 kernels ready" in lines[-1]


def test_mapping_warm_up_runs_its_subset():
    from runtime.mapping.warmup import warm_up
    assert warm_up() > 0.0
    assert set(warmup.MAPPING_AND_PLANNING) <= set(CORE)


def test_compiled_or_cached_is_told_by_numba_itself(registry):
    @njit(cache=False)
    def twice(x):
        return 2 * x

    warmup.register("test.twice", lambda: twice(np.int64(3)))
    seen = []
    warmup.warm_up_some(["test.twice"], progress=lambda n, s, c: seen.append(c))
    warmup.warm_up_some(["test.twice"], progress=lambda n, s, c: seen.append(c))
    assert seen == [True, False]     # compiled the first time only


def test_sim_kernels_need_registering_and_the_core_does_not_import_drivers(registry):
    for name in [n for n, (g, _) in registry.items() if g == "sim"]:
        del registry[name]
    with pytest.raises(ValueError, match="register_sim_kernels"):
        warmup.warm_up_all(sim=True)
    from drivers.sim.warmup import register_sim_kernels
    register_sim_kernels()
    sim = [n for n in warmup.kernels(sim=True) if n not in CORE]
    assert sim == ["sim.lidar", "sim.imu", "sim.camera_raster", "sim.detections",
                   "sim.motion", "sim.groundtruth"]
    assert warmup.kernels() == CORE          # sim=False leaves them out


def test_sim_kernels_run(registry):
    from drivers.sim.warmup import register_sim_kernels
    register_sim_kernels()
    out = warmup.warm_up_some([n for n in warmup.kernels(sim=True) if n.startswith("sim.")])
    assert list(out) == ["sim.lidar", "sim.imu", "sim.camera_raster", "sim.detections",
                         "sim.motion", "sim.groundtruth"]


def test_a_failing_kernel_is_named(registry):
    def broken():
        raise ValueError("no such array")
    warmup.register("test.broken", broken)
    with pytest.raises(warmup.WarmupError, match=r"test\.broken failed: ValueError: no such"):
        warmup.warm_up_some(["test.broken"])
    with pytest.raises(ValueError, match="unknown kernel entries"):
        warmup.warm_up_some(["test.nope"])


def test_register_refuses_bad_entries(registry):
    with pytest.raises(ValueError, match="expected one of core, sim"):
        warmup.register("x", lambda: None, group="gpu")
    with pytest.raises(TypeError, match="must be callable"):
        warmup.register("x", 42)


def test_cli_json_lists_every_kernel(capsys):
    assert main(["warmup", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [k["name"] for k in doc["kernels"]] == CORE
    assert doc["total_s"] >= 0.0 and doc["numba"] and doc["cache"]
    assert all(isinstance(k["compiled"], bool) for k in doc["kernels"])


def test_cli_reports_a_broken_kernel(registry, capsys):
    def broken():
        raise RuntimeError("LLVM ran out of memory")
    warmup.register("test.broken", broken)
    assert main(["warmup"]) == 1
    err = capsys.readouterr().err
    assert "test.broken failed: RuntimeError: LLVM ran out of memory" in err
