"""Mapping benchmark: scan integration, inflation, frontiers, Reachable(o), scan matching.

    python bench/bench_mapping.py [--quick]

One RPLIDAR-like revolution of 1,440 beams is cast in the 400 x 400 cluttered apartment
(bench/apartment.py, 5 cm cells) and integrated into runtime.mapping.grid.SemanticGrid
(the numba kernel, and the whole integrate_scan call), against a vectorised numpy
reference doing the same update (dense sampling along each beam, one update per cell and
scan, hits win). Inflation is compared with scipy.ndimage's exact EDT. numba compile
time is measured in fresh subprocesses, empty cache vs filled cache.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from apartment import apartment  # noqa: E402

from runtime.config import MappingConfig  # noqa: E402
from runtime.mapping.grid import SemanticGrid  # noqa: E402
from runtime.mapping.raycast import integrate_scan_kernel  # noqa: E402
from runtime.mapping.scan_match import match_scan  # noqa: E402
from runtime.types import Pose, Scan  # noqa: E402

RES = 0.05


def cast_raster(occ, x, y, theta, n=1440, range_max=12.0, noise=0.01, seed=0):
    """Scan from world pose (x, y, theta) against the raster (origin (0, 0)), by marching
    each beam at 1 mm; ranges get Gaussian noise like a real LiDAR."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(-math.pi, math.pi, n, endpoint=False)
    t = np.arange(0.0, range_max, 0.001)
    a = theta + ang
    xs = x + np.outer(np.cos(a), t)
    ys = y + np.outer(np.sin(a), t)
    c = np.clip((xs / RES).astype(int), 0, occ.shape[1] - 1)
    r = np.clip((ys / RES).astype(int), 0, occ.shape[0] - 1)
    hit = occ[r, c]
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    ranges = np.where(first >= 0, t[np.maximum(first, 0)], np.inf)
    ranges = np.where(np.isfinite(ranges), ranges + rng.normal(0, noise, n), ranges)
    q = np.where(np.isfinite(ranges), 47, 0)
    return Scan(0.0, ang, ranges, q, 0.15, range_max)


def numpy_integrate(logodds, scan, pose, ox, oy, cfg, clear_range):
    """Vectorised reference of the same update: the cells a beam crosses are found by
    sampling it every res / 8 (flat arrays, no padding to the longest beam), each cell is
    updated once per scan and hits win over clearing."""
    h, w = logodds.shape
    ranges = np.asarray(scan.ranges)
    angles = np.asarray(scan.angles)
    quality = np.asarray(scan.quality)
    returned = np.isfinite(ranges) & (quality > 0)
    ok_hit = returned & (ranges >= scan.range_min) & (ranges <= scan.range_max)
    # no-return beams clear nothing (mapping.no_return_clear = 0, the default)
    use = returned & (ranges >= scan.range_min)
    length = np.where(ok_hit, ranges, clear_range)[use]
    a = pose.theta + angles[use]
    step = RES / 8
    counts = np.ceil(length / step).astype(np.int64)
    beam = np.repeat(np.arange(len(length)), counts)
    first = np.cumsum(counts) - counts
    t = (np.arange(counts.sum()) - np.repeat(first, counts)) * step
    xs = pose.x + t * np.cos(a)[beam]
    ys = pose.y + t * np.sin(a)[beam]
    cols = np.floor((xs - ox) / RES).astype(np.int64)
    rows = np.floor((ys - oy) / RES).astype(np.int64)
    inb = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    free = np.unique(rows[inb] * w + cols[inb])
    ex = pose.x + ranges[ok_hit] * np.cos(pose.theta + angles[ok_hit])
    ey = pose.y + ranges[ok_hit] * np.sin(pose.theta + angles[ok_hit])
    hr = np.floor((ey - oy) / RES).astype(np.int64)
    hc = np.floor((ex - ox) / RES).astype(np.int64)
    hin = (hr >= 0) & (hr < h) & (hc >= 0) & (hc < w)
    hits = np.unique(hr[hin] * w + hc[hin])
    free = np.setdiff1d(free, hits, assume_unique=True)
    flat = logodds.reshape(-1)
    flat[free] = np.clip(flat[free] + cfg.l_free, cfg.l_min, cfg.l_max)
    flat[hits] = np.clip(flat[hits] + cfg.l_occ, cfg.l_min, cfg.l_max)
    return len(free) + len(hits)


def best_of(fn, repeat):
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), statistics.median(ts), out


def compile_times():
    code = ("import time, numpy as np; t=time.perf_counter();"
            "from runtime.config import MappingConfig;"
            "from runtime.mapping.grid import SemanticGrid;"
            "from runtime.mapping.scan_match import match_scan;"
            "from runtime.types import Scan, Pose;"
            "g=SemanticGrid(MappingConfig(size=4.0));"
            "a=np.linspace(-3.1,3.1,64); s=Scan(0.0,a,np.full(64,1.5),np.full(64,40));"
            "g.integrate_scan(s,Pose()); g.integrate_scan(s,Pose()); g.traversability();"
            "g.frontiers(); g.reachable((0.5,0.0),0.3,(0.0,0.0)); match_scan(g,s,Pose());"
            "g.decay(5.0); print(time.perf_counter()-t)")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d, PYTHONPATH=os.path.dirname(HERE))
        return [float(subprocess.check_output([sys.executable, "-c", code], env=env))
                for _ in range(2)]


def integration(scene, scans, poses, cfg, repeat):
    grid = SemanticGrid(cfg, origin=(0.0, 0.0))
    clear = min(cfg.max_clear_range, 12.0)
    for s, p in zip(scans, poses):  # warm
        grid.integrate_scan(s, p)
    # the same with no-return beams clearing 3 m (neighbour check, guarded walk)
    grid_nr = SemanticGrid(dataclasses.replace(cfg, no_return_clear=3.0), origin=(0.0, 0.0))
    for s, p in zip(scans, poses):
        grid_nr.integrate_scan(s, p)
    kern, call, ref, call_nr = [], [], [], []
    upd_k, upd_r = [], []
    for s, p in zip(scans, poses):
        ang = np.ascontiguousarray(s.angles)
        rg = np.ascontiguousarray(s.ranges)
        q = np.ascontiguousarray(s.quality, dtype=np.int64)
        no_open = np.zeros(len(rg), np.uint8)

        def k():
            grid._scan_tag += 2
            return integrate_scan_kernel(grid.logodds, grid._tref, grid._mark, grid._scan_tag,
                                         0.0, 0.0, RES, p.x, p.y, p.theta, ang, rg, q, 0.15,
                                         12.0, clear, cfg.l_occ, cfg.l_free, cfg.l_min,
                                         cfg.l_max, 1.0, cfg.decay_half_life_s, 2.0,
                                         no_open, 0.0)
        tk, _, n = best_of(k, repeat)
        kern.append(tk)
        upd_k.append(n)
        tc, _, _ = best_of(lambda: grid.integrate_scan(s, p), repeat)
        call.append(tc)
        tn, _, _ = best_of(lambda: grid_nr.integrate_scan(s, p), repeat)
        call_nr.append(tn)
        lo = np.zeros_like(grid.logodds)
        tr, _, n2 = best_of(lambda: numpy_integrate(lo, s, p, 0.0, 0.0, cfg, clear),
                            max(3, repeat // 4))
        ref.append(tr)
        upd_r.append(n2)
    mk, mc, mr = (statistics.median(x) for x in (kern, call, ref))
    print("\nscan integration, %s (median over poses, best of %d):" % (scene, repeat))
    print("  numba kernel            %7.3f ms  (%d cell updates)" % (mk * 1e3,
                                                                     statistics.median(upd_k)))
    print("  SemanticGrid.integrate_scan (validation, growth check, kernel) %7.3f ms"
          % (mc * 1e3))
    print("  integrate_scan, mapping.no_return_clear = 3 m (%.0f%% beams without return) "
          "%7.3f ms" % (100 * np.mean([np.isinf(s.ranges).mean() for s in scans]),
                        statistics.median(call_nr) * 1e3))
    print("  numpy reference         %7.3f ms  (%d cell updates)" % (mr * 1e3,
                                                                     statistics.median(upd_r)))
    print("  speed-up: kernel x%.0f, full call x%.0f (target: < 2 ms and >= 20x)"
          % (mr / mk, mr / mc))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeat = 5 if args.quick else 20
    occ = apartment(400)
    free = np.argwhere(~occ)
    rng = np.random.default_rng(1)
    cfg = MappingConfig(size=20.0, decay_half_life_s=120.0)
    poses = []
    from scipy import ndimage
    clearance = ndimage.distance_transform_edt(~occ) * RES
    while len(poses) < 5:
        r, c = free[rng.integers(len(free))]
        if clearance[r, c] > 0.3:
            poses.append(Pose((c + 0.5) * RES, (r + 0.5) * RES, float(rng.uniform(-3, 3))))
    scans = [cast_raster(occ, p.x, p.y, p.theta, seed=i) for i, p in enumerate(poses)]
    print("%d poses, 1,440 beams per scan, %.0f%% with a return, mean range %.2f m"
          % (len(poses), 100 * np.mean([np.isfinite(s.ranges).mean() for s in scans]),
             np.mean([s.ranges[np.isfinite(s.ranges)].mean() for s in scans])))

    # a second scene with long beams: the empty 20 x 20 m shell with a few pillars
    hall = np.zeros_like(occ)
    hall[:2, :] = hall[-2:, :] = hall[:, :2] = hall[:, -2:] = True
    for r, c in [(100, 100), (100, 300), (300, 100), (300, 300), (200, 200)]:
        hall[r:r + 6, c:c + 6] = True
    hall_poses = [Pose(6.0 + 2 * i, 7.0 + i, 0.3 * i) for i in range(5)]
    hall_scans = [cast_raster(hall, p.x, p.y, p.theta, seed=10 + i)
                  for i, p in enumerate(hall_poses)]
    print("hall scene: mean range %.2f m"
          % np.mean([s.ranges[np.isfinite(s.ranges)].mean() for s in hall_scans]))
    for scene, sc, ps in (("apartment", scans, poses), ("hall", hall_scans, hall_poses)):
        integration(scene, sc, ps, cfg, repeat)

    # the rest of the per-cycle work on a mapped apartment, recomputed over the whole
    # grid each time (incremental=False; bench_step.py times the incremental layers)
    g = SemanticGrid(cfg, origin=(0.0, 0.0), incremental=False)
    for s, p in zip(scans, poses):
        for _ in range(3):
            g.integrate_scan(s, p)
    def infl():
        g.version += 1
        return g.traversability()
    ti, _, cost = best_of(infl, repeat)

    def scipy_infl():
        d = ndimage.distance_transform_edt(~g.occupied()) * RES
        out = np.where(d <= cfg.inflation_radius, np.inf, 1.0)
        return out
    ts, _, _ = best_of(scipy_infl, repeat)
    print("\ninflation (EDT + costs) %7.2f ms; scipy.ndimage EDT + threshold %7.2f ms (x%.2f)"
          % (ti * 1e3, ts * 1e3, ts / ti))
    tf, _, fr = best_of(lambda: g.frontiers(), repeat)
    print("frontiers               %7.2f ms (%d regions)" % (tf * 1e3, len(fr)))
    p0 = poses[0]

    def reach():
        g._reach_cache = None
        return g.reachable_cell((poses[1].x, poses[1].y), 0.5, (p0.x, p0.y))
    tr, _, cell = best_of(reach, repeat)
    print("Reachable(o) (flood fill + disc search) %7.2f ms -> %s" % (tr * 1e3, cell))
    offs = [(0.12, -0.08, math.radians(4)), (-0.15, 0.1, math.radians(-6))]
    errs, times = [], []
    for (s, p) in zip(scans, poses):
        for dx, dy, dth in offs:
            prior = Pose(p.x + dx, p.y + dy, p.theta + dth)
            g._match_field = None
            t0 = time.perf_counter()
            m = match_scan(g, s, prior)
            times.append(time.perf_counter() - t0)
            errs.append((math.hypot(m.pose.x - p.x, m.pose.y - p.y),
                         abs(math.degrees(math.remainder(m.pose.theta - p.theta, 2 * math.pi))),
                         m.ok))
    e = np.array(errs, float)
    print("scan matching (+-0.25 m, +-10 deg window, field rebuilt each time) %.1f ms median; "
          "error after match: %.1f mm / %.2f deg median, %d/%d ok"
          % (statistics.median(times) * 1e3, 1e3 * np.median(e[:, 0]), np.median(e[:, 1]),
             int(e[:, 2].sum()), len(e)))
    first, cached = compile_times()
    print("\nnumba: import + first use of every mapping kernel in a fresh process: %.2f s with "
          "an empty cache (compiling), %.2f s with the cache filled" % (first, cached))


if __name__ == "__main__":
    main()
