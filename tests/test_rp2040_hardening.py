"""Link regressions of the hardening pass, driver <-> the real firmware in `micropython`:
a new host always opens a new session (HELLO nonce), and tick differences are wrap-safe
on the host too."""
import asyncio
import math

import pytest
import serial

import drivers.rp2040 as rp
from drivers.rp2040 import FirmwareInfo, Rp2040Link, frame, wrap_ticks
from drivers.sim.firmware_sim import FirmwareSim
from drivers.sim.plant_link import PlantLink
from runtime.clock import RealClock, VirtualClock
from runtime.config import Rp2040Config
from runtime.types import Outcome, Primitive

SCALE = 2.0
INFO = FirmwareInfo(1, "0.1.0", 1400, 0.0325, 0.12, 0.3, 2)
M_PER_TICK = INFO.metres_per_tick


def test_done_ticks_across_the_counter_wrap_are_small():
    # A firmware without wrap-safe differences reports 40 ticks across the wrap as
    # 40 - 2**32: the driver must not turn that into 1.1e5 km of odometry.
    assert wrap_ticks(40 - (1 << 32)) == 40 and wrap_ticks((1 << 32) - 40) == -40
    assert wrap_ticks(686) == 686 and wrap_ticks(-647) == -647
    link = Rp2040Link("/dev/null", Rp2040Config(), VirtualClock())
    link.info = INFO
    r = link._result(Primitive.forward(0.01),
                     ("DONE,5,done,%d,%d,80,ok" % (69 - (1 << 32), 69 - (1 << 32))).split(","))
    assert r.ticks == (69, 69) and r.odom.x == pytest.approx(69 * M_PER_TICK), r


@pytest.fixture
def plant():
    with PlantLink(lambda dl, dr: (False, False)) as p:
        yield p


@pytest.fixture
def sim(plant):
    s = FirmwareSim(plant=plant.address, time_scale=SCALE)
    s.start()
    yield s
    s.close()


def _driven(plant):
    t = plant.last_tick()
    return t is not None and t.driven


@pytest.mark.firmware
@pytest.mark.hil
@pytest.mark.timeout(60)
async def test_new_host_with_the_old_first_seq_opens_a_new_session(sim, plant, monkeypatch):
    # Host A opens a session at HELLO seq 4001, starts a long FWD 4002 and dies without
    # BYE. Host B restarts with the same first seq: it must get a new session (A's motion
    # aborted), and its own FWD 4002 must run, not be answered with A's DONE.
    a = serial.Serial(sim.path, timeout=0.2)
    try:
        a.reset_input_buffer()
        a.write(frame("HELLO,4001,1,0A0A0A0A"))
        a.write(frame("FWD,4002,1500"))
        loop = asyncio.get_running_loop()
        assert await loop.run_in_executor(None, plant.wait_for, _driven, 5.0)
    finally:
        a.close()
    monkeypatch.setattr(rp.random, "randint", lambda lo, hi: 4000)   # B's first seq: 4001
    link = Rp2040Link(sim.path, Rp2040Config(), RealClock(SCALE))
    await link.connect()
    try:
        assert link.info.minor >= 2
        t0 = plant.n_ticks
        r = await link.execute(Primitive.forward(0.10))
        assert r.outcome is Outcome.DONE and r.detail == "done: ok", r
        want = 0.10 / M_PER_TICK
        assert all(abs(t - want) <= 0.03 * want for t in r.ticks), r.ticks
        st = await link.query_status()
        assert st["motions"] == 2 and st["dup"] == 0, st
        assert "hello" in st["last"] or st["done"] == 2, st
        assert plant.n_ticks > t0
    finally:
        await link.close()
