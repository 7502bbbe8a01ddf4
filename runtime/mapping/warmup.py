"""Compile (or load from numba's cache) every mapping and planning kernel up front.

The first call of a numba kernel compiles it (~15 s for all of them on a desktop, several
times that on a Jetson Nano) unless the on-disk cache (cache=True) already holds it. Call
warm_up() once at install time (it fills the cache) and at service start in an executor,
so the first scan or plan of an episode does not stall the loop.
"""
from __future__ import annotations

import logging
import time

import numpy as np

log = logging.getLogger(__name__)


def warm_up() -> float:
    """Run every kernel once on a tiny map; returns the seconds it took."""
    from runtime.config import MappingConfig
    from runtime.mapping.grid import SemanticGrid
    from runtime.mapping.scan_match import match_scan
    from runtime.planning.astar import astar
    from runtime.planning.dstar_lite import DStarLite
    from runtime.planning.primitives import path_to_primitives
    from runtime.types import ObjectObservation, Pose, Scan

    t0 = time.perf_counter()
    g = SemanticGrid(MappingConfig(size=3.0, decay_half_life_s=10.0))
    n = 90
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    ranges = 1.0 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))  # a square room
    scan = Scan(0.0, angles, ranges, np.full(n, 40))
    g.integrate_scan(scan, Pose())
    g.traversability()   # builds the incremental layers (mapping.layers) ...
    for _ in range(2):
        g.integrate_scan(scan, Pose())
    g.add_observation(ObjectObservation("warmup", 0.5, (0.5, 0.0, 0.0), 0.1, 0.0))
    g.decay(1.0)
    g.frontiers()        # ... and updates them in the changed box
    g.reachable((0.5, 0.0), 0.3, (0.0, 0.0))
    match_scan(g, scan, Pose(0.02, 0.0, 0.0))
    cost = g.traversability()
    # the whole-grid reference path (incremental=False: benches, property tests)
    ref = SemanticGrid(MappingConfig(size=3.0), incremental=False)
    for _ in range(3):
        ref.integrate_scan(scan, Pose())
    ref.reachable((0.5, 0.0), 0.3, (0.0, 0.0))
    match_scan(ref, scan, Pose(0.02, 0.0, 0.0))
    s, t = g.world_to_cell(0.0, 0.0), g.world_to_cell(0.6, 0.6)
    astar(cost, s, t)
    d = DStarLite(cost)
    res = d.plan(s, t)
    d.update_cells([t], [2.0])
    d.plan(s, t)
    if res.reachable:
        path_to_primitives(res.path, Pose(*g.cell_to_world(*s), 0.0), g)
    dt = time.perf_counter() - t0
    log.info("mapping and planning kernels ready in %.1f s", dt)
    return dt
