"""A test-only episode policy with the NavEpisode call signature, to exercise the harness.

It is real (it drives SimRobot with real primitives and reports a real EpisodeResult) but
not a navigation loop: it cheats with the ground truth (the primitive field of the
target), so the harness's plumbing and judging can be checked before and independently of
runtime/nav. Never used outside tests.
"""
from __future__ import annotations

import math

from drivers.sim.groundtruth import GroundTruth
from runtime.nav.result import END_DECLARED, END_STEP_BUDGET, EpisodeResult
from runtime.primitive_limits import MIN_ROTATION_DEG
from runtime.types import Pose, Primitive, PrimitiveKind

MIN_ROTATION = math.radians(MIN_ROTATION_DEG)


class ScriptedEpisode:
    """Align to an axis, then follow the ground truth's fewest-primitives field; declare at
    the success region (or, with `declare_at_start`, declare at once: a false success)."""

    declare_at_start = False

    def __init__(self, robot, settings, goal, symbolic=None, grid=None, trace=None,
                 offload=None) -> None:
        self.robot = robot
        self.settings = settings
        self.goal = goal
        self.grid = grid

    async def run(self) -> EpisodeResult:
        robot, s = self.robot, self.settings
        world = robot.world
        gt = GroundTruth(world.scene, s.mapping.resolution, s.robot.radius,
                         s.sim.robot_height)
        field = gt.primitive_field(self.goal, s.nav.success_radius, s.nav.forward_step)
        n = fwd = rot = 0
        t0 = robot.clock.now()
        declared = self.declare_at_start
        while not declared and n < s.nav.max_steps:
            p = world.pose
            h = int(round(p.theta / (math.pi / 2))) % 4
            err = math.atan2(math.sin(h * math.pi / 2 - p.theta),
                             math.cos(h * math.pi / 2 - p.theta))
            r, c = gt.cell(p.x, p.y)
            if abs(err) >= MIN_ROTATION:   # smaller turns are below the drive's deadband
                prim = Primitive.rotate(err)
            elif field[h, r, c] == 0:
                declared = True
                break
            else:
                # The field is a BFS: some successor of (h, r, c) is one primitive closer.
                d = field[h, r, c]
                k = int(round(s.nav.forward_step / gt.resolution))
                dr, dc = ((0, 1), (1, 0), (0, -1), (-1, 0))[h]
                if field[h, r + k * dr, c + k * dc] == d - 1:
                    prim = Primitive.forward(s.nav.forward_step)
                elif field[(h + 1) % 4, r, c] == d - 1:
                    prim = Primitive.rotate(math.pi / 2)
                else:
                    prim = Primitive.rotate(-math.pi / 2)
            await robot.execute(prim)
            n += 1
            if prim.kind is PrimitiveKind.FORWARD:
                fwd += 1
            else:
                rot += 1
        return EpisodeResult(goal=self.goal, declared_success=declared,
                             end_reason=END_DECLARED if declared else END_STEP_BUDGET,
                             primitives=n, forward_primitives=fwd, rotate_primitives=rot,
                             duration_s=robot.clock.now() - t0, final_pose=Pose(),
                             chain=["scripted"])


class FalseClaimEpisode(ScriptedEpisode):
    declare_at_start = True
