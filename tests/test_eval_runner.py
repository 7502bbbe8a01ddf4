"""run_episode on the real SimRobot, judged by the ground truth; engines agree.

The policy here is tests/eval_scripted.py (a ground-truth-following script with the
NavEpisode signature): it checks the harness's plumbing, not navigation.
"""
import math
import os
import sys

import pytest

from runtime.config import Settings
from runtime.eval.engine import ray_available, run_jobs
from runtime.eval.episodes import generate_episodes
from runtime.eval.oracle import oracle_grid
from runtime.eval.runner import EpisodeRecord, run_episode
from runtime.eval.variants import get_variant
from runtime.types import Pose

sys.path.insert(0, os.path.dirname(__file__))
from eval_scripted import FalseClaimEpisode, ScriptedEpisode  # noqa: E402


@pytest.fixture(scope="module")
def specs():
    return generate_episodes([1001], 3, Settings())


def test_scripted_episode_is_judged_a_success_with_true_path(specs):
    s = Settings()
    rec = run_episode(specs[0], s, get_variant("full"), "clean",
                      episode_factory=ScriptedEpisode)
    assert rec.success and rec.declared_success and rec.failure == ""
    assert rec.final_distance <= s.nav.success_radius
    # the true path: 10 cm per forward primitive on a clean floor, no less than l_i
    assert rec.path_length == pytest.approx(0.1 * rec.forward_primitives, abs=1e-6)
    assert rec.path_length >= rec.geodesic * 0.95
    assert rec.primitives == rec.forward_primitives + rec.rotate_primitives
    assert 0 < rec.spl <= 1 and 0 < rec.sae <= 1
    assert rec.spl == pytest.approx(rec.geodesic / rec.path_length)
    assert rec.trajectory[0] == [round(v, 3) for v in specs[0].start[:2]]
    assert math.hypot(rec.trajectory[-1][0] - rec.final_pose[0],
                      rec.trajectory[-1][1] - rec.final_pose[1]) < 1e-3
    assert EpisodeRecord.from_dict(rec.to_dict()) == rec


def test_declared_success_far_away_is_a_failure(specs):
    rec = run_episode(specs[0], Settings(), get_variant("full"), "clean",
                      episode_factory=FalseClaimEpisode)
    assert rec.declared_success and not rec.success
    assert rec.failure.startswith("declared") and rec.spl == 0.0 and rec.sae == 0.0
    assert rec.primitives == 0 and rec.path_length == 0.0


def test_an_exception_in_the_loop_is_a_recorded_failure(specs):
    class Broken(ScriptedEpisode):
        async def run(self):
            raise RuntimeError("lidar fell off")
    rec = run_episode(specs[0], Settings(), get_variant("full"), "clean",
                      episode_factory=Broken)
    assert not rec.success and rec.failure == "error: RuntimeError: lidar fell off"


def test_pool_and_serial_give_identical_records(specs):
    s = Settings()
    jobs = [(sp, get_variant(v)) for sp in specs for v in ("full", "frontier")]
    serial = run_jobs(jobs, s, "realistic", workers=1, episode_factory=ScriptedEpisode)
    pool = run_jobs(jobs, s, "realistic", workers=2, episode_factory=ScriptedEpisode)
    assert [r.comparable() for r in serial] == [r.comparable() for r in pool]
    assert [(r.episode_id, r.variant) for r in serial] == \
        [(sp.episode_id, v.name) for sp, v in jobs]


def test_ray_engine_equals_local(specs):
    ok, why = ray_available()
    if not ok:
        pytest.skip(why)
    s = Settings()
    jobs = [(sp, get_variant("full")) for sp in specs[:2]]
    local = run_jobs(jobs, s, "realistic", workers=1, episode_factory=ScriptedEpisode)
    ray = run_jobs(jobs, s, "realistic", workers=2, backend="ray",
                   episode_factory=ScriptedEpisode)
    assert [r.comparable() for r in local] == [r.comparable() for r in ray]


def test_oracle_grid_is_the_ground_truth_in_the_map_frame():
    from drivers.sim.generator import generate_scene
    from drivers.sim.groundtruth import GroundTruth
    s = Settings()
    scene = generate_scene(1001)
    gt = GroundTruth(scene, s.mapping.resolution, s.robot.radius, s.sim.robot_height)
    start = gt.sample_start_poses(1, seed=5)[0]
    grid = oracle_grid(gt, start, s)
    assert grid.contains(0.0, 0.0)
    assert grid.free()[grid.world_to_cell(0.0, 0.0)]      # the robot stands on free floor
    # every ground-truth obstacle cell maps to an occupied cell, free to free
    hits = agree = 0
    for (r, c) in zip(*gt.obstacle.nonzero()):
        if not gt.inside[r, c]:
            continue
        p = start.inverse().compose(Pose(float(gt.xs[r, c]), float(gt.ys[r, c]), 0.0))
        hits += 1
        agree += bool(grid.occupied()[grid.world_to_cell(p.x, p.y)])
    assert hits > 100 and agree / hits > 0.9       # nearest-cell resampling at an angle
    assert grid.labels == []                        # objects stay unknown


def test_the_real_loop_gives_identical_records_serially_and_on_the_pool(specs):
    """NavEpisode itself (short budget): same seeds, same records on both engines."""
    from runtime.eval.variants import apply_overrides
    s = apply_overrides(Settings(), {"nav.max_steps": 25})
    jobs = [(sp, get_variant("full")) for sp in specs[:2]]
    serial = run_jobs(jobs, s, "realistic", workers=1)
    pool = run_jobs(jobs, s, "realistic", workers=2)
    assert all(r.primitives > 0 for r in serial)
    assert [r.comparable() for r in serial] == [r.comparable() for r in pool]


def test_episodes_start_with_an_empty_scene_graph_whatever_the_config_says():
    from runtime.config import Settings
    from runtime.eval.runner import prepare_settings
    from runtime.eval.variants import get_variant
    s = Settings()
    s.memory.path = "/var/lib/grip-r/scene_graph.json"   # a robot's saved graph
    out = prepare_settings(s, get_variant("full"), "realistic")
    assert out.memory.path == "" and s.memory.path.endswith("scene_graph.json")
