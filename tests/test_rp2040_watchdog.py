"""Safety when the host side disappears, and reconnecting when the board does.

Real time (time_scale 1). The stop is measured twice: by the firmware's own report (the
frame age in its WATCHDOG event, on its clock: watchdog + a few control periods), and from
the moment the driver side dies to the first plant-link tick on which the firmware no
longer drives the wheels (real time on two loaded cores: watchdog + 400 ms).
"""
import asyncio
import os
import subprocess
import sys
import time

import pytest
import serial

from drivers.rp2040 import Rp2040Link, frame
from drivers.sim.firmware_sim import FirmwareSim
from drivers.sim.plant_link import PlantLink
from runtime.clock import RealClock
from runtime.config import Rp2040Config
from runtime.types import Outcome, Primitive

pytestmark = [pytest.mark.firmware, pytest.mark.hil, pytest.mark.timeout(60)]

WATCHDOG_S = 0.300
BOUND_S = WATCHDOG_S + 0.400          # real time, robust under load
FW_AGE_BOUND_MS = 300 + 100           # firmware clock: watchdog + ten control periods
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

CLIENT = r"""
import asyncio, sys
from drivers.rp2040 import Rp2040Link
from runtime.clock import RealClock
from runtime.config import Rp2040Config
from runtime.types import Primitive

async def main():
    link = Rp2040Link(sys.argv[1], Rp2040Config(), RealClock())
    await link.connect()
    task = asyncio.ensure_future(link.execute(Primitive.forward(1.0)))
    print("started", flush=True)
    print(await task, flush=True)

asyncio.run(main())
"""


@pytest.fixture
def plant():
    with PlantLink() as p:
        yield p


@pytest.fixture
def sim(plant):
    s = FirmwareSim(plant=plant.address, time_scale=1.0)
    s.start()
    yield s
    s.close()


def _stop_latency(plant, t_dead):
    """Seconds from t_dead to the first tick without drive (None if it never came)."""
    ok = plant.wait_for(lambda p: any(t.recv_t > t_dead and not t.driven for t in p.ticks), 3.0)
    if not ok:
        return None
    first = min(t.recv_t for t in list(plant.ticks) if t.recv_t > t_dead and not t.driven)
    return first - t_dead


def _watchdog_age_ms(plant):
    """The frame age the firmware reported when its watchdog tripped (EVT,0,WATCHDOG,AGE)."""
    assert plant.wait_for(lambda p: p.events_named("EVT"), 2.0)
    evt = [e for e in plant.events_named("EVT") if "WATCHDOG" in e.detail]
    assert evt, plant.events_named("EVT")
    return int(evt[-1].detail.split(",")[-1])


def _stays_stopped(plant, ticks=30):
    """Wait (on plant ticks, not wall time) until the wheels are at rest, then check that
    `ticks` further control ticks bring no driven tick and no travel."""
    assert plant.wait_for(lambda p: len(p.ticks) >= 3 and all(
        not t.driven and t.d_left == 0.0 and t.d_right == 0.0
        for t in list(p.ticks)[-3:]), 5.0), "the wheels never came to rest"
    travel, n0 = tuple(plant.travel), plant.n_ticks
    assert plant.wait_for(lambda p: p.n_ticks >= n0 + ticks, 5.0)
    recent = list(plant.ticks)[-ticks:]
    assert not any(t.driven for t in recent)
    assert tuple(plant.travel) == travel
    return travel


def _driving(plant):
    return plant.wait_for(lambda p: p.last_tick() is not None and p.last_tick().driven
                          and p.travel[0] > 0.03, 10.0)


def test_killed_client_process_stops_motors_within_watchdog(sim, plant):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", CLIENT, sim.path], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"started", proc.stderr.read()
        assert _driving(plant)
        t_kill = time.monotonic()
        proc.kill()
        latency = _stop_latency(plant, t_kill)
    finally:
        proc.kill()
        proc.wait()
    assert latency is not None, "the firmware kept driving after its host died"
    assert latency < BOUND_S, "stopped %.0f ms after the client died" % (latency * 1000)
    # It was the watchdog, and the firmware said so (plant link event + DONE reason).
    assert plant.wait_for(lambda p: p.events_named("EVT"), 1.0)
    assert "WATCHDOG" in plant.events_named("EVT")[-1].detail
    done = [e for e in plant.events_named("DONE") if "watchdog" in e.detail]
    assert done and ",aborted," in done[-1].detail
    assert _watchdog_age_ms(plant) <= FW_AGE_BOUND_MS
    # The wheels stay stopped, after coasting only a little.
    travel = tuple(plant.travel)
    rest = _stays_stopped(plant)
    assert rest[0] - travel[0] < 0.02


def test_closed_port_stops_motors_within_watchdog(sim, plant):
    # A bare client that opens the session, starts a motion, heartbeats, then closes the
    # port without STOP or BYE (a crashed process, a pulled cable on the host side).
    ser = serial.Serial(sim.path, timeout=0.2)
    ser.reset_input_buffer()
    ser.write(frame("HELLO,10,1"))
    ser.write(frame("FWD,11,1000"))
    seq = 12
    t_end = time.monotonic() + 5.0
    while not (plant.last_tick() is not None and plant.travel[0] > 0.05):
        assert time.monotonic() < t_end, "never started moving"
        ser.write(frame("HB,%d" % seq))
        seq += 1
        time.sleep(0.1)
    ser.write(frame("HB,%d" % seq))
    ser.close()
    t_close = time.monotonic()
    latency = _stop_latency(plant, t_close)
    assert latency is not None and latency < BOUND_S, latency
    # Nothing before the watchdog period elapsed stopped it: the last heartbeat was fresh.
    assert latency > WATCHDOG_S - 0.15
    age = _watchdog_age_ms(plant)
    assert 300 <= age <= FW_AGE_BOUND_MS, age
    _stays_stopped(plant)


async def test_reconnects_when_the_device_disappears_and_returns(tmp_path, plant):
    dev = str(tmp_path / "ttyGRIP")          # stable name, like /dev/serial/by-id/...
    sim = FirmwareSim(plant=plant.address, time_scale=2.0, link=dev)
    sim.start()
    link = Rp2040Link(dev, Rp2040Config(), RealClock(2.0), reconnect_s=0.2)
    try:
        await link.connect()
        assert (await link.execute(Primitive.forward(0.05))).outcome is Outcome.DONE
        task = asyncio.ensure_future(link.execute(Primitive.forward(0.5)))
        await asyncio.sleep(0.3)
        sim.kill()                            # USB yanked mid-motion
        r = await task
        assert r.outcome is Outcome.ERROR and "lost" in r.detail, r
        assert link.state == "reconnecting"
        r = await link.execute(Primitive.forward(0.05))
        assert r.outcome is Outcome.ERROR     # refused while down, no waiting forever
        await asyncio.sleep(0.5)
        sim.start()                           # plugged back in (a new pty behind dev)
        assert await link.wait_connected(10.0), link.status()
        r = await link.execute(Primitive.forward(0.10))
        assert r.outcome is Outcome.DONE, r
        st = link.status()
        assert st["counters"]["reconnects"] == 1 and st["counters"]["link_losses"] == 1
    finally:
        await link.close()
        sim.close()


async def test_lost_session_or_reboot_is_noticed_and_session_reopened(plant):
    sim = FirmwareSim(plant=plant.address, time_scale=2.0)
    path = sim.start()
    link = Rp2040Link(path, Rp2040Config(), RealClock(2.0), reconnect_s=0.1)
    try:
        await link.connect()
        # The firmware ends the session (here: BYE from another client on the line).
        ser = serial.Serial(path, timeout=0.2)
        ser.write(frame("BYE,%d" % (link._seq % 65535 + 100)))
        ser.close()
        await asyncio.sleep(0.3)
        assert await link.wait_connected(5.0)
        assert link.counters["link_losses"] == 1 and link.counters["reconnects"] == 1
        assert (await link.execute(Primitive.forward(0.05))).outcome is Outcome.DONE
        # A BOOT event (the board reset) while connected: a new session as well.
        link._on_line(link._gen, frame("EVT,0,BOOT,fw=0.1.0,proto=1"))
        assert link.state == "reconnecting"
        assert await link.wait_connected(5.0)
        assert link.counters["reconnects"] == 2
        assert (await link.execute(Primitive.rotate(0.5))).outcome is Outcome.DONE
    finally:
        await link.close()
        sim.close()
