"""The simulator's numba kernels in the warm-up registry (runtime/warmup.py).

register_sim_kernels() adds them as group "sim"; runtime.warmup.warm_up_all(sim=True) then
runs them after the core's. The core cannot import drivers/, so whoever runs the simulator
(`grip warmup --sim`, the HIL rig, the evaluation) registers them first.
"""
from __future__ import annotations

from typing import Any, Dict

_WORLD: Dict[str, Any] = {}


def _world():
    """One small room (a suitcase, a coffee table) shared by the entries."""
    if "w" not in _WORLD:
        from drivers.sim.simple_scenes import room_scene
        from drivers.sim.world import SimWorld
        from runtime.config import Settings
        from runtime.types import Pose
        scene = room_scene(depth=3.0, width=2.5,
                           objects=[{"name": "suitcase", "pos": (2.2, 1.2),
                                     "size": (0.26, 0.45, 0.66)}],
                           furniture=[{"name": "coffee table", "pos": (1.2, 0.6),
                                       "size": (0.6, 0.4, 0.45)}])
        _WORLD["w"] = SimWorld(scene, rng_seed=0, noise=True, settings=Settings(),
                               pose=Pose(0.6, 1.2, 0.0))
    return _WORLD["w"]


def _lidar() -> None:
    _world().lidar_scan(0.0)            # cast_rays, lidar_returns


def _imu() -> None:
    _world().imu_sample(0.0)            # imu_fill


def _camera() -> None:
    _world().render_frame(64, 48)       # the camera fake's rasteriser


def _detections() -> None:
    _world().detections(0.0)            # visible_fraction / segment_blocked


def _motion() -> None:
    w = _world()
    w.clearance(1.0, 1.0)               # clearance
    w.plan_wheels(0.02, 0.02)           # sweep_motion; plan only, nothing moves


def _groundtruth() -> None:
    w = _world()
    gt = w.ground_truth()               # clearance_grid, _components
    p = w.pose
    gt.distance(p, "suitcase", 0.5)     # _dijkstra
    gt.min_primitives(p, "suitcase", 0.5)          # _lattice_bfs
    gt.primitive_field("suitcase", 0.5, step=0.10)  # _primitive_field


def register_sim_kernels() -> None:
    """Add the simulator's kernels to runtime.warmup's registry (group "sim")."""
    from runtime.warmup import register
    for name, run in (("sim.lidar", _lidar), ("sim.imu", _imu), ("sim.camera_raster", _camera),
                      ("sim.detections", _detections), ("sim.motion", _motion),
                      ("sim.groundtruth", _groundtruth)):
        register(name, run, group="sim")
