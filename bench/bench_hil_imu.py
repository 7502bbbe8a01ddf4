"""IMU yaw against the world's turn over the HIL rig (HardwareRobot, the real drivers, the
firmware in MicroPython): how far the gyro's integrated yaw is from what the simulated
apartment turned, per 90 deg turn, and how many turns the IMU covered.

    python bench/bench_hil_imu.py [--turns N] [--seed S] [--time-scale X]

Real time on a shared machine: the load at the time (os.getloadavg) is printed with the
numbers; a turn the reader could not cover (its FIFO overflowed) counts as unavailable.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from runtime.clock import RealClock  # noqa: E402
from runtime.config import Settings  # noqa: E402
from runtime.hardware_robot import HardwareRobot  # noqa: E402
from runtime.types import Primitive, wrap_angle  # noqa: E402


async def run(turns: int, seed: int, scale: float) -> dict:
    s = Settings()
    s.hardware.backend = "sim"
    s.hardware.camera.source = "sim"
    s.sim.scene_seed = seed
    s.sim.time_scale = scale
    robot = HardwareRobot(s, RealClock(scale))
    await robot.start()
    errs, missing = [], 0
    try:
        world = robot.rig.world
        for i in range(turns):
            th0 = world.pose.theta
            res = await robot.execute(Primitive.rotate(math.radians(90 if i % 2 == 0 else -90)))
            turned = wrap_angle(world.pose.theta - th0)
            if math.isnan(res.imu_yaw):
                missing += 1
            else:
                errs.append(abs(math.degrees(res.imu_yaw - turned)))
    finally:
        await robot.close()
    return {"turns": turns, "covered": len(errs), "unavailable": missing,
            "median_err_deg": statistics.median(errs) if errs else float("nan"),
            "max_err_deg": max(errs) if errs else float("nan"),
            "load": os.getloadavg()[0]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turns", type=int, default=12)
    ap.add_argument("--seed", type=int, default=2003)
    ap.add_argument("--time-scale", type=float, default=1.0)
    a = ap.parse_args()
    r = asyncio.run(run(a.turns, a.seed, a.time_scale))
    print("turns %(turns)d  covered %(covered)d  unavailable %(unavailable)d  "
          "|imu - world| median %(median_err_deg).2f deg  max %(max_err_deg).2f deg  "
          "(load average %(load).1f)" % r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
