"""Simulated apartment benchmarks: one SimRobot step, the LiDAR kernel, ground truth.

    python bench/bench_sim.py [--episodes 5] [--steps 300]

1. SimRobot step = execute(primitive) + next_scan() + next_frame() (detections, no image),
   through the asyncio API on the default VirtualClock, over 300-step episodes in generated
   apartments (a mix of forward 10 cm and +-90 deg turns, like the nav loop issues).
2. LiDAR ray casting, 360 beams, same scene and poses: the numba kernel (beam-span culled)
   vs a pure numpy vectorised caster (every beam against every primitive) and a numba
   brute-force kernel; results are checked equal before timing.
3. Geodesic distance field: our numba Dijkstra (16-connected) vs scikit-image's
   MCP_Geometric (Cython) on the same inflated grid and goal cells.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import statistics
import sys
import time

import numpy as np
from numba import njit

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.sim.generator import generate_scene  # noqa: E402
from drivers.sim.groundtruth import GroundTruth  # noqa: E402
from drivers.sim.raycast import (B_C, B_CX, B_CY, B_HX, B_HY, B_S, C_CX, C_CY, C_R,  # noqa: E402
                                 _ray_box, _ray_circle, cast_rays)
from drivers.sim.sim_robot import SimRobot  # noqa: E402
from drivers.sim.splits import split_seeds  # noqa: E402
from drivers.sim.world import SimWorld  # noqa: E402
from runtime.config import Settings  # noqa: E402
from runtime.types import Primitive  # noqa: E402
from timing import median_s  # noqa: E402  (bench/timing.py)


def numpy_cast(ox, oy, angles, boxes, circles, max_range):
    """Pure numpy: all beams against all primitives at once (same maths as the kernel)."""
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    best = np.full(len(angles), max_range)
    if len(boxes):
        c, s = boxes[:, B_C][None], boxes[:, B_S][None]
        rx, ry = ox - boxes[:, B_CX][None], oy - boxes[:, B_CY][None]
        lx, ly = c * rx + s * ry, -s * rx + c * ry
        ldx, ldy = c * dx + s * dy, -s * dx + c * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            ax = (-boxes[:, B_HX][None] - lx) / ldx
            bx = (boxes[:, B_HX][None] - lx) / ldx
            ay = (-boxes[:, B_HY][None] - ly) / ldy
            by = (boxes[:, B_HY][None] - ly) / ldy
        t0 = np.maximum(np.minimum(ax, bx), np.minimum(ay, by))
        t1 = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
        hit = (t1 >= t0) & (t1 >= 0)
        t = np.where(hit, np.maximum(t0, 0.0), np.inf)
        best = np.minimum(best, np.nan_to_num(t, nan=np.inf).min(axis=1))
    if len(circles):
        fx, fy = ox - circles[:, C_CX][None], oy - circles[:, C_CY][None]
        bq = fx * dx + fy * dy
        disc = bq * bq - (fx * fx + fy * fy - circles[:, C_R][None] ** 2)
        sq = np.sqrt(np.maximum(disc, 0.0))
        t0, t1 = -bq - sq, -bq + sq
        hit = (disc >= 0) & (t1 >= 0)
        best = np.minimum(best, np.where(hit, np.maximum(t0, 0.0), np.inf).min(axis=1))
    return np.where(best >= max_range, np.inf, best)


@njit(cache=False)
def brute_cast(ox, oy, angles, boxes, circles, max_range, out):
    for i in range(angles.shape[0]):
        dx, dy = math.cos(angles[i]), math.sin(angles[i])
        best = max_range
        for j in range(boxes.shape[0]):
            t0, t1, _ = _ray_box(ox, oy, dx, dy, boxes[j])
            if t1 >= t0 and t1 >= 0.0:
                best = min(best, max(t0, 0.0))
        for j in range(circles.shape[0]):
            t0, t1 = _ray_circle(ox, oy, dx, dy, circles[j, 0], circles[j, 1], circles[j, 2])
            if t1 >= t0 and t1 >= 0.0:
                best = min(best, max(t0, 0.0))
        out[i] = np.inf if best >= max_range else best


timeit = median_s   # median seconds per call over `repeat` calls (after one warm-up)


async def episode(seed: int, steps: int) -> list:
    robot = SimRobot(Settings(), scene=generate_scene(seed), seed=seed)
    await robot.start()
    fwd, left, right = Primitive.forward(0.10), Primitive.rotate(math.pi / 2), \
        Primitive.rotate(-math.pi / 2)
    rng = np.random.default_rng(seed)
    per_step = []
    for i in range(steps):
        u = rng.random()
        p = fwd if u < 0.7 else (left if u < 0.85 else right)
        t = time.perf_counter()
        await robot.execute(p)
        await robot.next_scan()
        await robot.next_frame()
        per_step.append(time.perf_counter() - t)
    await robot.close()
    return per_step


def bench_step(episodes: int, steps: int) -> None:
    asyncio.run(episode(0, 20))      # load the numba caches
    all_steps, totals = [], []
    for seed in split_seeds("val")[:episodes]:
        st = asyncio.run(episode(seed, steps))
        all_steps += st
        totals.append(sum(st))
    a = np.array(all_steps) * 1e3
    print("SimRobot step (execute + next_scan + next_frame, detections, no image)")
    print("  %d episodes x %d steps: median %.3f ms, mean %.3f ms, p95 %.3f ms, max %.3f ms"
          % (episodes, steps, np.median(a), a.mean(), np.percentile(a, 95), a.max()))
    print("  %d-step episode: %.3f s wall (median over episodes); budget 2 ms/step -> "
          "%.1fx headroom" % (steps, statistics.median(totals), 2.0 / np.median(a)))

    # Where the time goes, per component, on one world.
    scene = generate_scene(split_seeds("val")[0])
    w = SimWorld(scene, rng_seed=1)
    poses = w.ground_truth().sample_start_poses(50, seed=2)
    k = [0]

    def nxt():
        k[0] = (k[0] + 1) % len(poses)
        w.set_pose(poses[k[0]], check=False)
    t_scan = timeit(lambda: (nxt(), w.lidar_scan(0.0)), 300)
    t_det = timeit(lambda: (nxt(), w.detections()), 300)
    t_move = timeit(lambda: (nxt(), w.begin_motion(), w.move_wheels(0.1, 0.1)), 300)
    t_render = timeit(lambda: (nxt(), w.render_frame(640, 480)), 20)
    print("  components: lidar_scan %.1f us, detections %.1f us, move_wheels (swept) %.1f us;"
          " render_frame 640x480 %.2f ms (only with render=True)"
          % (t_scan * 1e6, t_det * 1e6, t_move * 1e6, t_render * 1e3))


def bench_lidar() -> None:
    s = Settings()
    rows = []
    for seed in split_seeds("val")[:5]:
        scene = generate_scene(seed)
        w = SimWorld(scene, rng_seed=0, noise=False, settings=s)
        boxes, circles = w._lidar_boxes, w._lidar_circles
        poses = w.ground_truth().sample_start_poses(20, seed=1)
        local = np.arange(360) * (2 * math.pi / 360)
        r, c, f, out = np.empty(360), np.empty(360), np.empty(360), np.empty(360)
        for p in poses:   # the three casters agree
            cast_rays(p.x, p.y, 0.18, local, p.theta, boxes, circles, 12.0, r, c, f)
            ref = numpy_cast(p.x, p.y, local + p.theta, boxes, circles, 12.0)
            brute_cast(p.x, p.y, local + p.theta, boxes, circles, 12.0, out)
            assert np.allclose(r, ref, equal_nan=True) and np.allclose(r, out)
        p = poses[0]
        t_nb = timeit(lambda: cast_rays(p.x, p.y, 0.18, local, p.theta, boxes, circles, 12.0,
                                        r, c, f), 500)
        t_bf = timeit(lambda: brute_cast(p.x, p.y, local + p.theta, boxes, circles, 12.0,
                                         out), 500)
        t_np = timeit(lambda: numpy_cast(p.x, p.y, local + p.theta, boxes, circles, 12.0), 200)
        rows.append((len(boxes) + len(circles), t_nb, t_bf, t_np))
    nb = statistics.median(x[1] for x in rows)
    bf = statistics.median(x[2] for x in rows)
    npy = statistics.median(x[3] for x in rows)
    print("LiDAR ray casting, 360 beams, %d-%d primitives in the scan plane (5 val scenes)"
          % (min(x[0] for x in rows), max(x[0] for x in rows)))
    print("  numba beam-span kernel %.1f us | numba brute force %.1f us | numpy vectorised "
          "%.1f us" % (nb * 1e6, bf * 1e6, npy * 1e6))
    print("  ratio: numpy / numba kernel = %.1fx, numba brute / numba kernel = %.1fx"
          % (npy / nb, bf / nb))


def bench_geodesic() -> None:
    from skimage.graph import MCP_Geometric
    scene = generate_scene(split_seeds("val")[1])
    gt = GroundTruth(scene)
    label = "bed" if "bed" in scene.labels else scene.labels[0]
    region = gt.success_region(label, 1.0)
    ours = timeit(lambda: (gt._geo.clear(), gt.geodesic(label, 1.0)), 10)
    d_ours = gt.geodesic(label, 1.0)
    cost = np.where(gt.free, 1.0, np.inf)
    starts = list(zip(*np.nonzero(region)))

    def sk():
        m = MCP_Geometric(cost, fully_connected=True)
        return m.find_costs(starts)[0]
    t_sk = timeit(sk, 10)
    d_sk = sk() * gt.resolution
    both = np.isfinite(d_ours) & np.isfinite(d_sk) & gt.free
    rel = (d_ours[both] - d_sk[both]) / np.maximum(d_sk[both], 1e-9)
    print("Geodesic field (%dx%d cells, goal %r, success radius 1 m)"
          % (gt.shape[0], gt.shape[1], label))
    print("  numba Dijkstra (16-conn) %.2f ms | skimage MCP_Geometric (8-conn) %.2f ms | "
          "ratio skimage/ours %.2fx" % (ours * 1e3, t_sk * 1e3, t_sk / ours))
    print("  ours vs skimage: median %.2f %% shorter (16-connectivity cuts the 8-connected "
          "overestimate), max %.1f %%" % (-100 * np.median(rel), -100 * rel.min()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args()
    print("machine: %d CPUs, python %s" % (os.cpu_count() or 0, sys.version.split()[0]))
    bench_step(args.episodes, args.steps)
    bench_lidar()
    bench_geodesic()


if __name__ == "__main__":
    main()
