"""SimRobot and the firmware in the loop count wheel ticks with the same encoder resolution,
read from the firmware's fwconfig (drivers/sim/encoder.py)."""
from __future__ import annotations

import math

import pytest

from drivers.rp2040 import Rp2040Link
from drivers.sim.encoder import TICKS_PER_REV, firmware_defaults
from drivers.sim.firmware_sim import FirmwareSim
from drivers.sim.plant_link import PlantLink
from drivers.sim.sim_robot import SimRobot
from drivers.sim.simple_scenes import room_scene
from runtime.clock import RealClock
from runtime.config import Rp2040Config, Settings
from runtime.types import Outcome, Pose, Primitive

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(60)]


def test_resolution_comes_from_the_firmware_config(tmp_path):
    assert TICKS_PER_REV == firmware_defaults()["ticks_per_rev"] == 1400
    (tmp_path / "fwconfig.py").write_text("DEFAULTS = {'ticks_per_rev': 2048}\n")
    assert firmware_defaults(str(tmp_path))["ticks_per_rev"] == 2048
    with pytest.raises(ImportError, match="fwconfig.py not found"):
        firmware_defaults(str(tmp_path / "missing"))


async def test_sim_robot_and_firmware_report_comparable_ticks():
    s = Settings()
    sim_robot = SimRobot(s, scene=room_scene(4.0, 3.0), noise=False,
                         start_pose=Pose(1.0, 1.5, 0.0))
    await sim_robot.start()
    try:
        r_sim = await sim_robot.execute(Primitive.forward(0.10))
    finally:
        await sim_robot.close()
    with PlantLink() as plant:
        fw = FirmwareSim(plant=plant.address, time_scale=2.0)
        fw.start()
        try:
            link = Rp2040Link(fw.path, Rp2040Config(), RealClock(2.0))
            info = await link.connect()
            try:
                r_fw = await link.execute(Primitive.forward(0.10))
            finally:
                await link.close()
        finally:
            fw.close()
    assert info.ticks_per_rev == TICKS_PER_REV
    assert r_sim.outcome is Outcome.DONE and r_fw.outcome is Outcome.DONE
    want = 0.10 * TICKS_PER_REV / (2 * math.pi * s.robot.wheel_radius)    # 685.6
    for w in (0, 1):
        assert r_sim.ticks[w] == pytest.approx(want, abs=1)
        assert r_fw.ticks[w] == pytest.approx(r_sim.ticks[w], rel=0.02)
