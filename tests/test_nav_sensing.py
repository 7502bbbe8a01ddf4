"""Stop-and-go sensing on SimRobot: `since` gives a scan that started (a frame captured)
after the primitive ended; a revolution that overlaps a motion is swept, not clean."""
from __future__ import annotations

import asyncio
import math

import numpy as np

from drivers.sim.simple_scenes import room_scene
from drivers.sim.sim_robot import SimRobot
from runtime.config import Settings
from runtime.types import Pose, Primitive


def test_since_waits_for_a_scan_and_frame_after_the_primitive():
    s = Settings()
    robot = SimRobot(s, scene=room_scene(), seed=2, start_pose=Pose(1.0, 1.5, 0.0),
                     noise=False)

    async def go():
        await robot.start()
        r = await robot.execute(Primitive.rotate(math.pi / 2))
        t_end = robot.clock.now()
        scan = await robot.next_scan(since=t_end)
        frame = await robot.next_frame(since=t_end)
        old = await robot.next_scan()       # the old call still works
        return r, t_end, scan, frame, old
    r, t_end, scan, frame, old = asyncio.run(go())
    assert r.ok
    assert scan.stamp - robot.scan_period >= t_end - 1e-9
    assert frame.stamp >= t_end - 1e-9
    assert old.stamp > scan.stamp


def test_a_revolution_during_a_rotation_is_swept():
    s = Settings()

    async def scan_during(rotate: bool):
        robot = SimRobot(s, scene=room_scene(), seed=2, start_pose=Pose(1.0, 1.5, 0.0),
                         noise=False)
        await robot.start()
        if not rotate:
            return await robot.next_scan()
        task = asyncio.ensure_future(robot.execute(Primitive.rotate(math.pi / 2)))
        await robot.clock.sleep(0.3)
        scan = await robot.next_scan()       # starts and completes while the robot turns
        await task
        end = await robot.next_scan()        # at rest at the end pose
        return scan, end
    still = asyncio.run(scan_during(False))
    swept, end = asyncio.run(scan_during(True))
    # a clean scan from the start pose and the swept one differ: the sweep saw the turn
    order = np.argsort(swept.angles)
    a, r = swept.angles[order], swept.ranges[order]
    for clean in (still, end):  # neither the start pose's view nor the end pose's
        ref = np.interp(a, np.sort(clean.angles), clean.ranges[np.argsort(clean.angles)],
                        period=2 * math.pi)
        assert np.nanmean(np.abs(r - ref)) > 0.05
    assert len(swept.angles) == len(still.angles)
