"""bench/bench_search_phases.py: a trace's first sighting, first boxable pose and path split."""
import importlib.util
import math
import os

import numpy as np

from runtime.config import Settings
from runtime.eval.episodes import SceneCache, generate_episodes
from runtime.types import Pose

PROJECT_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _bench():
    path = os.path.join(PROJECT_DIR, "bench", "bench_search_phases.py")
    spec = importlib.util.spec_from_file_location("bench_search_phases", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_phases_read_the_trace_in_the_start_pose_frame():
    from drivers.sim.noise import apply_noise_preset
    from drivers.sim.world import SimWorld
    bench = _bench()
    s = apply_noise_preset(Settings(), "realistic")
    spec = generate_episodes([1001], 1, s)[0]
    gt = SceneCache(s).ground_truth(spec.seed)
    world = SimWorld(gt.scene, rng_seed=spec.seed, noise=False, settings=s)
    det = world.detector
    # a start pose (the map frame's origin) from which the camera boxes the target
    rows, cols = np.nonzero(gt.free)
    start = None
    for r, c in zip(rows[::7].tolist(), cols[::7].tolist()):
        for k in range(8):
            p = Pose(float(gt.xs[r, c]), float(gt.ys[r, c]), -math.pi + k * math.pi / 4)
            if any(det.objects[i].label == spec.target for i, _b, _v, _q in
                   det.candidates(p)):
                start = p
                break
        if start is not None:
            break
    assert start is not None
    rec = {"episode_id": spec.episode_id, "success": True, "target": spec.target,
           "start": [start.x, start.y, start.theta], "primitives": 4, "geodesic": 2.0,
           "spl": 0.5}
    moves = [{"event": "primitive", "step": k, "pose": [0.1 * k, 0.0, 0.0]}
             for k in range(1, 5)]
    hit = {"event": "goal_memory", "step": 3, "hit": [1]}
    p = bench.phases(world, rec, moves[:3] + [hit] + moves[3:])
    assert p["first_sighting"] == 3 and p["first_boxable"] == 0
    assert p["first_boxable_any"] == 0
    assert math.isclose(p["search_m"], 0.3) and math.isclose(p["after_m"], 0.1)
    # started facing away: its own heading boxes the goal only once turned half round
    # (step 2), though some heading could from the start
    back = dict(rec, start=[start.x, start.y, start.theta + math.pi])
    turn = [{"event": "primitive", "step": 1, "pose": [0.0, 0.0, 0.5 * math.pi]},
            {"event": "primitive", "step": 2, "pose": [0.0, 0.0, math.pi]}]
    q = bench.phases(world, back, turn)
    assert q["first_sighting"] is None and q["search_m"] == 0.0
    assert q["first_boxable"] == 2 and q["first_boxable_any"] == 0
