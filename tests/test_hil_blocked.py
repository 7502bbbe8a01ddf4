"""Driving into a wall in the loop: the world holds the wheels, the encoders count only the
travel the world accepted, and the firmware's stall detection ends the primitive.

Three levels: the plant link's wire protocol from a Python "firmware"; the real firmware
(MicroPython) against the reviewer's wall stub, a slow world and a silent one (the plant
link is authoritative: no answer, no counted travel); and HardwareRobot on the HIL rig in
a small room with a wall 6 cm ahead of the robot.
"""
from __future__ import annotations

import asyncio
import socket
import threading
import time

import pytest

from drivers.rp2040 import Rp2040Link
from drivers.sim.firmware_sim import FirmwareSim
from drivers.sim.hil import HilRig
from drivers.sim.plant_link import PlantLink
from drivers.sim.simple_scenes import room_scene
from drivers.sim.world import SimWorld
from runtime.clock import RealClock
from runtime.config import Rp2040Config, Settings
from runtime.hardware_robot import HardwareRobot
from runtime.types import Outcome, Pose, Primitive

pytestmark = [pytest.mark.hil, pytest.mark.firmware, pytest.mark.timeout(120)]

SCALE = 2.0


# --- the plant link's wire protocol ------------------------------------------------------

class _Firmware:
    """The firmware side of the plant link, spoken by hand."""

    def __init__(self, plant: PlantLink) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(2.0)
        self.sock.connect((plant.host, plant.port))
        self.n = 0

    def tick(self, dl: float, dr: float, duty=(0.5, 0.5)) -> list:
        self.n += 1
        self.sock.send(("W,%d,%d,%.7f,%.7f,%.3f,%.3f"
                        % (self.n, 10 * self.n, dl, dr, duty[0], duty[1])).encode())
        return self.sock.recv(128).decode().split(",")

    def close(self) -> None:
        self.sock.close()


def _with_plant(apply):
    plant = PlantLink(apply).start()
    return plant, _Firmware(plant)


def test_answer_carries_the_travel_the_world_accepted():
    # A wall 3 mm ahead: the first 2 mm tick is accepted, the next only 1 mm, then none.
    room = {"x": 0.0}

    def apply(dl, dr):
        step = min(0.5 * (dl + dr), 0.003 - room["x"])
        room["x"] += step
        blocked = step < 0.5 * (dl + dr)
        return blocked, blocked, step, step

    plant, fw = _with_plant(apply)
    try:
        answers = [fw.tick(0.002, 0.002) for _ in range(3)]
        assert answers[0] == ["B", "1", "0", "0", "0.0020000", "0.0020000"]
        assert answers[1][:4] == ["B", "2", "1", "1"]
        assert float(answers[1][4]) == pytest.approx(0.001, abs=1e-7)
        assert answers[2][2:4] == ["1", "1"] and float(answers[2][4]) == 0.0
        # The totals are the accepted travel, not what the firmware asked for.
        assert plant.travel == pytest.approx([0.003, 0.003], abs=1e-7)
        assert plant.wait_for(lambda p: p.n_ticks == 3, 2.0)
        t = plant.last_tick()
        assert t.blocked == (True, True) and t.moved == (0.0, 0.0) and t.d_left == 0.002
    finally:
        fw.close()
        plant.close()


def test_flags_only_answer_means_held_wheels_moved_nothing():
    plant, fw = _with_plant(lambda dl, dr: (True, False))
    try:
        a = fw.tick(0.002, 0.003)
        assert a[2:4] == ["1", "0"] and float(a[4]) == 0.0 and float(a[5]) == 0.003
        assert plant.travel == pytest.approx([0.0, 0.003])
    finally:
        fw.close()
        plant.close()


def test_failing_or_nonsense_world_holds_both_wheels():
    def broken(dl, dr):
        raise RuntimeError("world exploded")

    for apply in (broken, lambda dl, dr: "yes", lambda dl, dr: (False, False, float("nan"), 0.0)):
        plant, fw = _with_plant(apply)
        try:
            a = fw.tick(0.002, 0.002)
            assert a[2:] == ["1", "1", "0.0000000", "0.0000000"], apply
            assert plant.apply_errors == 1 and plant.travel == [0.0, 0.0]
        finally:
            fw.close()
            plant.close()


def test_malformed_tick_is_dropped_and_counted():
    plant, fw = _with_plant(None)
    try:
        fw.sock.send(b"W,1,10,nan,0.001,0.5,0.5")
        fw.sock.send(b"W,2,20,0.001")
        assert fw.tick(0.001, 0.001)[:2] == ["B", "1"]   # still serving
        assert plant.wait_for(lambda p: p.n_ticks == 1, 2.0)
        assert plant.bad_datagrams == 2 and plant.n_ticks == 1
    finally:
        fw.close()
        plant.close()


# --- the real firmware against the reviewer's wall ---------------------------------------

class _Wall:
    """SimWorld semantics at a wall: any travel is refused, zero travel is no push."""

    def apply(self, dl, dr):
        pushing = dl != 0.0 or dr != 0.0
        return pushing, pushing, 0.0, 0.0


async def test_firmware_reports_blocked_at_a_wall_with_silent_encoders():
    wall = _Wall()
    with PlantLink(wall.apply) as plant:
        sim = FirmwareSim(plant=plant.address, time_scale=SCALE)
        sim.start()
        try:
            link = Rp2040Link(sim.path, Rp2040Config(), RealClock(SCALE))
            await link.connect()
            try:
                r = await link.execute(Primitive.forward(0.10))
            finally:
                await link.close()
        finally:
            sim.close()
    # The review saw TIMEOUT after 4 s with ticks (657, 657) here.
    assert r.outcome is Outcome.BLOCKED and "both" in r.detail, r
    assert r.ticks == (0, 0) and r.odom.x == 0.0
    assert r.duration < 1.0
    assert plant.travel == [0.0, 0.0]
    # While it drove, every tick asked the world for travel and was held.
    driven = [t for t in plant.ticks if t.driven]
    assert len(driven) > 10
    assert all(t.d_left > 0 and t.d_right > 0 and t.blocked == (True, True) for t in driven)


class _SlowWall:
    """A wall 30 mm ahead that takes SLOW_S real time to answer every tick (a loaded world).

    It accepts travel up to the wall and holds both wheels while they push into it."""

    SLOW_S = 0.04

    def __init__(self, gap_m: float = 0.03) -> None:
        self.x = 0.0
        self.gap = gap_m

    def apply(self, dl, dr):
        time.sleep(self.SLOW_S)
        want = 0.5 * (dl + dr)
        if want == 0.0:
            return False, False, 0.0, 0.0
        step = min(want, self.gap - self.x)
        self.x += step
        held = step < want
        return held, held, step, step


async def _forward(plant_address: str, distance: float, scale: float):
    sim = FirmwareSim(plant=plant_address, time_scale=scale)
    sim.start()
    try:
        link = Rp2040Link(sim.path, Rp2040Config(), RealClock(scale))
        await link.connect()
        try:
            return await link.execute(Primitive.forward(distance)), link.info.metres_per_tick
        finally:
            await link.close()
    finally:
        sim.close()


async def test_slow_world_still_ends_at_the_wall_with_true_ticks():
    # Each answer takes 40 ms: the firmware waits for it and counts only what the world
    # accepted, so it cannot reach its target on travel that never happened.
    wall = _SlowWall()
    with PlantLink(wall.apply) as plant:
        r, m_per_tick = await _forward(plant.address, 0.10, SCALE)
    assert r.outcome in (Outcome.BLOCKED, Outcome.STALLED), r
    assert not r.ok
    assert plant.travel == pytest.approx([0.03, 0.03], abs=1e-9)
    for w in (0, 1):
        # The encoders count what the world accepted: within one tick of it, never more.
        assert r.ticks[w] * m_per_tick <= plant.travel[w] + 1e-9, r
        assert r.ticks[w] * m_per_tick == pytest.approx(plant.travel[w], abs=m_per_tick), r
    assert r.odom.x == pytest.approx(0.03, abs=0.002), r


class _SilentWorld:
    """A plant-link address where the world hears every datagram and answers none."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.address = "%s:%d" % self.sock.getsockname()[:2]
        self.datagrams: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        while not self._stop.is_set():
            try:
                self.datagrams.append(self.sock.recv(512).decode().split(","))
            except socket.timeout:
                continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


async def test_silent_world_means_no_counted_motion_and_a_failed_primitive():
    world = _SilentWorld()
    try:
        r, _ = await _forward(world.address, 0.10, 1.0)
    finally:
        world.close()
    # The drive was on, but no travel was ever accepted: no phantom motion.
    assert not r.ok and r.outcome in (Outcome.STALLED, Outcome.BLOCKED), r
    assert r.ticks == (0, 0) and r.odom.x == 0.0, r
    driven = [d for d in world.datagrams if d[0] == "W" and float(d[5]) != 0.0]
    assert driven and all(float(d[3]) > 0.0 for d in driven), world.datagrams[-5:]
    # The firmware said the world stopped answering (once per run of timeouts).
    timeouts = [d for d in world.datagrams if d[0] == "E" and d[2:4] == ["PLANT", "TIMEOUT"]]
    assert len(timeouts) == 1, timeouts


# --- HardwareRobot on the HIL rig: a wall 6 cm ahead -------------------------------------

DEPTH, WIDTH, WALL = 1.6, 1.2, 0.1


def _settings() -> Settings:
    s = Settings()
    s.hardware.backend = "sim"
    s.sim.noise = False
    s.sim.time_scale = SCALE
    s.hardware.imu.calibration_s = 0.2
    s.hardware.camera.width, s.hardware.camera.height = 160, 120
    return s


async def test_hardware_robot_drives_into_a_wall_and_reports_it():
    s = _settings()
    face = DEPTH - WALL / 2                              # inner face of the far wall
    start = Pose(face - s.robot.radius - 0.06, WIDTH / 2, 0.0)
    world = SimWorld(room_scene(DEPTH, WIDTH, WALL), rng_seed=3, noise=False, settings=s,
                     pose=start)
    rig = HilRig(s, world)
    robot = HardwareRobot(s, RealClock(time_scale=SCALE), rig=rig)
    try:
        await robot.start()
        m_per_tick = robot.link.info.metres_per_tick
        res = await robot.execute(Primitive.forward(0.20))
        await asyncio.sleep(0.2)              # the wheels are at rest; nothing moves now
        p = world.pose
        moved = p.x - start.x
        assert res.outcome in (Outcome.BLOCKED, Outcome.STALLED), res
        assert not res.ok
        # The robot reached the wall and stayed outside it.
        assert 0.05 < moved < 0.0601, moved
        assert world.clearance(p.x, p.y) >= s.robot.radius - 1e-9
        assert abs(p.y - start.y) < 1e-6 and abs(p.theta) < 1e-6
        # Encoders and odometry say what the world did (within a few mm).
        for w in (0, 1):
            assert res.ticks[w] * m_per_tick == pytest.approx(moved, abs=0.003), res.ticks
        assert res.odom.x == pytest.approx(moved, abs=0.003)
        assert rig.plant.travel == pytest.approx([moved, moved], abs=1e-6)

        # Held wheels are free again once the push stops: back off 5 cm.
        res2 = await robot.execute(Primitive.forward(-0.05))
        back = world.pose.x - p.x
        assert res2.outcome is Outcome.DONE, res2
        assert back == pytest.approx(-0.05, abs=0.005)
        assert res2.odom.x == pytest.approx(back, abs=0.003)
    finally:
        await robot.close()
        rig.close()
