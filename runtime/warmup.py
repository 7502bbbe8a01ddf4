"""One registry of every numba kernel, and the warm-up that compiles or loads them.

A numba kernel's first call in a process compiles it (seconds to minutes on a Jetson Nano)
unless numba's on-disk cache (cache=True) already holds it, in which case it loads in
milliseconds. `grip warmup` runs warm_up_all() once at install time so the cache is full
and a boot never compiles; the service runs it again at start (off the event loop) and
its log shows, per kernel, how long it took and whether it was loaded or compiled.

Each entry exercises one kernel (or one planner's few kernels) on a tiny input. The core
registers its own entries here; the simulator's (drivers/sim) register theirs with
register(..., group="sim") from drivers.sim.warmup.register_sim_kernels(), so this
module never imports drivers.
"""
from __future__ import annotations

import logging
import time
from collections import OrderedDict
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

log = logging.getLogger(__name__)

# progress(name, seconds, compiled): called after each kernel
Progress = Callable[[str, float, bool], None]

GROUPS = ("core", "sim")


class WarmupError(RuntimeError):
    """A registered kernel failed to compile or run (a broken install); names the entry."""


_REGISTRY: "OrderedDict[str, Tuple[str, Callable[[], object]]]" = OrderedDict()


def register(name: str, run: Callable[[], object], group: str = "core") -> None:
    """Add (or replace) the entry `name`: run() calls its kernel(s) once on a tiny input."""
    if group not in GROUPS:
        raise ValueError("warm-up group %r: expected one of %s" % (group, ", ".join(GROUPS)))
    if not callable(run):
        raise TypeError("warm-up entry %r: run must be callable, got %r" % (name, run))
    _REGISTRY[name] = (group, run)


def kernels(sim: bool = False) -> List[str]:
    """Registered entry names in run order: the core's, then (sim=True) the simulator's."""
    groups = ("core", "sim") if sim else ("core",)
    return [n for g in groups for n, (grp, _) in _REGISTRY.items() if grp == g]


def _compile_counter():
    """A numba event listener counting real compiles: numba emits "numba:compile" only on
    a cache miss, so count > 0 after a call means it compiled rather than loaded."""
    from numba.core import event

    class CompileCounter(event.Listener):
        count = 0

        def on_start(self, ev) -> None:
            self.count += 1

        def on_end(self, ev) -> None:
            pass

        def __enter__(self) -> "CompileCounter":
            event.register("numba:compile", self)
            return self

        def __exit__(self, *exc: object) -> None:
            event.unregister("numba:compile", self)

    return CompileCounter()


def _log_progress(name: str, seconds: float, cpu: float, compiled: bool) -> None:
    # CPU seconds too: on a shared or throttled machine wall time says little about cost
    log.info("warm-up %-24s %7.2f s (CPU %6.2f s)  %s", name, seconds, cpu,
             "compiled" if compiled else "cached")


def warm_up_all(sim: bool = False, progress: Optional[Progress] = None) -> Dict[str, float]:
    """Run every registered kernel once; returns {entry name: seconds}, in run order.

    Each entry is logged (name, seconds, "cached" or "compiled") and reported to
    progress(name, seconds, compiled) if given. sim=True also runs the simulator's kernels,
    which drivers.sim.warmup.register_sim_kernels() must have registered (ValueError
    otherwise: the core cannot import drivers itself). An entry that raises stops the
    warm-up with WarmupError naming it: a kernel that does not compile is a broken
    install."""
    names = kernels(sim)
    if sim and not any(_REGISTRY[n][0] == "sim" for n in names):
        raise ValueError("warm_up_all(sim=True): no simulator kernels registered; call "
                         "drivers.sim.warmup.register_sim_kernels() first")
    t_all, c_all = time.perf_counter(), time.process_time()
    out = _run(names, progress)
    log.info("warm-up: %d kernels ready in %.1f s (CPU %.1f s)", len(out),
             time.perf_counter() - t_all, time.process_time() - c_all)
    return out


def warm_up_some(names, progress: Optional[Progress] = None) -> Dict[str, float]:
    """warm_up_all restricted to the given entry names (run in registry order)."""
    wanted = set(names)
    unknown = wanted - set(_REGISTRY)
    if unknown:
        raise ValueError("warm-up: unknown kernel entries %s; registered: %s"
                         % (sorted(unknown), ", ".join(_REGISTRY)))
    return _run([n for n in _REGISTRY if n in wanted], progress)


def _run(names: List[str], progress: Optional[Progress]) -> Dict[str, float]:
    out: Dict[str, float] = OrderedDict()
    for name in names:
        with _compile_counter() as cc:
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                _REGISTRY[name][1]()
            except Exception as exc:
                raise WarmupError("warm-up entry %s failed: %s: %s"
                                  % (name, type(exc).__name__, exc)) from exc
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        out[name] = dt
        _log_progress(name, dt, cpu, cc.count > 0)
        if progress is not None:
            progress(name, dt, cc.count > 0)
    return out


# --- the core's kernels ----------------------------------------------------------------

def _square_room_scan():
    from runtime.types import Scan
    n = 90
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    ranges = 1.0 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))
    return Scan(0.0, angles, ranges, np.full(n, 40))


def _small_grid(incremental: bool = True):
    """A 3 m grid that has seen a square room three times (integrate_scan's kernels); the
    derived layers are built after the first scan, so the later scans run the kernels
    that update them in the changed box (runtime/mapping/layers.py)."""
    from runtime.config import MappingConfig
    from runtime.mapping.grid import SemanticGrid
    from runtime.types import Pose
    g = SemanticGrid(MappingConfig(size=3.0, decay_half_life_s=10.0), incremental=incremental)
    scan = _square_room_scan()
    g.integrate_scan(scan, Pose())
    g.traversability()
    for _ in range(2):
        g.integrate_scan(scan, Pose())
    return g, scan


def _mapping_reference() -> None:
    # the whole-grid reference path (incremental=False: benches, property tests)
    from runtime.mapping.scan_match import match_scan
    from runtime.types import Pose
    g, scan = _small_grid(incremental=False)
    g.traversability()
    g.reachable((0.5, 0.0), 0.3, (0.0, 0.0))
    match_scan(g, scan, Pose(0.02, 0.0, 0.0))


def _mapping_scan() -> None:
    g, _ = _small_grid()
    g.frontiers()


def _mapping_decay() -> None:
    from runtime.types import ObjectObservation
    g, _ = _small_grid()
    g.add_observation(ObjectObservation("warmup", 0.5, (0.5, 0.0, 0.0), 0.1, 0.0))
    g.decay(1.0)


def _mapping_frontiers() -> None:
    _small_grid()[0].frontiers()


def _mapping_traversability() -> None:
    _small_grid()[0].traversability()


def _mapping_reachability() -> None:
    _small_grid()[0].reachable((0.5, 0.0), 0.3, (0.0, 0.0))


def _mapping_scan_match() -> None:
    from runtime.mapping.scan_match import match_scan
    from runtime.types import Pose
    g, scan = _small_grid()
    match_scan(g, scan, Pose(0.02, 0.0, 0.0))


def _plan_grid():
    cost = np.ones((12, 12))
    cost[3:9, 6] = np.inf
    return cost, (1, 1), (10, 10)


def _planning_astar() -> None:
    from runtime.planning.astar import astar
    astar(*_plan_grid())


def _planning_dstar_lite() -> None:
    from runtime.planning.dstar_lite import DStarLite
    cost, s, t = _plan_grid()
    d = DStarLite(cost)
    d.plan(s, t)
    d.update_cells(np.array([[5, 5]]), np.array([np.inf]))   # the repair kernels
    d.move_start((2, 2))
    d.plan((2, 2), t)


def _planning_primitives() -> None:
    # path_to_primitives is plain Python over the grid; it runs here so the first
    # episode's conversion does not import and check the grid helpers lazily
    from runtime.planning.dstar_lite import DStarLite
    from runtime.planning.primitives import path_to_primitives
    from runtime.types import Pose
    g, _ = _small_grid()
    cost = g.traversability()
    s, t = g.world_to_cell(0.0, 0.0), g.world_to_cell(0.6, 0.6)
    res = DStarLite(cost).plan(s, t)
    if res.reachable:
        path_to_primitives(res.path, Pose(*g.cell_to_world(*s), 0.0), g)


def _planning_relay() -> None:
    from runtime.planning import relay
    relay.warmup()


def _memory_relations() -> None:
    from runtime.memory import relations
    relations.warmup()


def _memory_matching() -> None:
    from runtime.memory import matching
    matching.warmup()


def _nav_path_field() -> None:
    from runtime.nav.path_field import path_distance
    path_distance(np.ones((8, 8)), (1, 1), 0.05)


def _perception_nms() -> None:
    from runtime.perception.postprocess import nms
    boxes = np.array([[0.0, 0.0, 1.0, 1.0], [0.1, 0.1, 1.0, 1.0], [2.0, 2.0, 3.0, 3.0]])
    nms(boxes, np.array([0.9, 0.8, 0.7]), np.zeros(3, np.int64), 0.5, 10)


# the kernels runtime.mapping.warmup.warm_up() has always covered
MAPPING_AND_PLANNING = ("mapping.integrate_scan", "mapping.decay", "mapping.frontiers",
                        "mapping.traversability", "mapping.reachability", "mapping.scan_match",
                        "mapping.reference", "planning.astar", "planning.dstar_lite", "planning.primitives")

for _entry in (("mapping.integrate_scan", _mapping_scan), ("mapping.decay", _mapping_decay),
               ("mapping.frontiers", _mapping_frontiers),
               ("mapping.traversability", _mapping_traversability),
               ("mapping.reachability", _mapping_reachability),
               ("mapping.scan_match", _mapping_scan_match),
               ("mapping.reference", _mapping_reference),
               ("planning.astar", _planning_astar), ("planning.dstar_lite", _planning_dstar_lite),
               ("planning.primitives", _planning_primitives),
               ("planning.relay", _planning_relay), ("memory.relations", _memory_relations),
               ("memory.matching", _memory_matching), ("nav.path_field", _nav_path_field),
               ("perception.nms", _perception_nms)):
    register(*_entry)
del _entry
