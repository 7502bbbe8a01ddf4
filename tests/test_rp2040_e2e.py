"""End to end: drivers/rp2040.py on a pty <-> the real firmware in `micropython`.

The firmware runs its own control loop on the simulated HAL; the world side of the plant
link (PlantLink) sees every tick's wheel travel and duty and can block wheels.
Motion tests run the firmware's simulated time 2x faster (the driver's clock matches);
watchdog timing is measured in real time in test_rp2040_watchdog.py.
"""
import asyncio
import math
import random

import pytest
import serial

import drivers.rp2040 as rp
from drivers.rp2040 import FirmwareInfo, LinkError, Rp2040Link, VersionMismatch, frame, \
    wrap_ticks
from drivers.sim.firmware_sim import FirmwareSim
from drivers.sim.plant_link import PlantLink
from runtime.clock import RealClock, VirtualClock
from runtime.config import Rp2040Config
from runtime.types import Outcome, Primitive

pytestmark = [pytest.mark.firmware, pytest.mark.hil, pytest.mark.timeout(60)]

SCALE = 2.0
TPR, WR, WB = 1400, 0.0325, 0.12
M_PER_TICK = 2 * math.pi * WR / TPR


class World:
    """A plant callback whose wheels a test can block."""

    def __init__(self):
        self.blocked = (False, False)
        self.calls = 0

    def apply(self, dl, dr):
        self.calls += 1
        return self.blocked


@pytest.fixture
def world():
    return World()


@pytest.fixture
def plant(world):
    with PlantLink(world.apply) as p:
        yield p


@pytest.fixture
def sim(plant):
    s = FirmwareSim(plant=plant.address, time_scale=SCALE)
    s.start()
    yield s
    s.close()


async def _link(path, serial_factory=None, **cfg):
    link = Rp2040Link(path, Rp2040Config(**cfg), RealClock(SCALE),
                      serial_factory=serial_factory)
    await link.connect()
    return link


@pytest.fixture
async def link(sim):
    lk = await _link(sim.path)
    yield lk
    await lk.close()


async def _settled(plant, timeout=1.0):
    """True once the plant's newest tick shows both duties at zero (next control tick)."""
    return await asyncio.get_running_loop().run_in_executor(
        None, plant.wait_for, lambda p: p.last_tick() is not None and not p.last_tick().driven,
        timeout)


def _driven_ticks(plant):
    return sum(1 for t in list(plant.ticks) if t.driven)


async def test_forward_10cm_expected_ticks(link, plant):
    r = await link.execute(Primitive.forward(0.10))
    assert r.outcome is Outcome.DONE, r
    want = 0.10 / M_PER_TICK                     # 685.6 ticks
    assert abs(r.ticks[0] - want) <= 0.02 * want and abs(r.ticks[1] - want) <= 0.02 * want
    assert r.odom.x == pytest.approx(0.10, abs=0.003) and abs(r.odom.theta) < 0.02
    # The world saw the same motion through the plant link.
    assert plant.travel[0] == pytest.approx(0.10, abs=0.004)
    assert plant.travel[1] == pytest.approx(0.10, abs=0.004)
    assert 0.3 < r.duration < 3.0                # firmware-measured, simulated seconds
    assert await _settled(plant)


@pytest.mark.parametrize("angle", [math.pi / 2, -math.pi / 2])
async def test_rotation_expected_ticks(link, angle):
    r = await link.execute(Primitive.rotate(angle))
    assert r.outcome is Outcome.DONE, r
    want = abs(angle) * WB / 2 / M_PER_TICK      # 646 ticks per wheel, opposite signs
    tl, tr = r.ticks
    assert tl * angle < 0 and tr * angle > 0, r.ticks
    assert abs(abs(tl) - want) <= 0.03 * want and abs(abs(tr) - want) <= 0.03 * want
    assert r.odom.theta == pytest.approx(angle, abs=math.radians(3))
    assert math.hypot(r.odom.x, r.odom.y) < 0.005


async def test_stop_mid_motion_halts_wheels(link, plant):
    task = asyncio.ensure_future(link.execute(Primitive.forward(0.50)))
    assert await asyncio.get_running_loop().run_in_executor(
        None, plant.wait_for, lambda p: p.travel[0] > 0.05, 5.0)
    assert await link.stop() is True
    r = await task
    assert r.outcome is Outcome.ABORTED and "stop" in r.detail, r
    assert 0.04 < r.ticks[0] * M_PER_TICK < 0.30
    # Wheels spin down and stay still: no driven ticks, no more travel.
    await asyncio.sleep(0.3)
    before = tuple(plant.travel)
    await asyncio.sleep(0.3)
    assert tuple(plant.travel) == before
    assert await _settled(plant)


async def test_long_motion_survives_on_heartbeats(link):
    # 0.5 m takes ~2.8 s of firmware time, nine times the watchdog: heartbeats feed it.
    r = await link.execute(Primitive.forward(0.50))
    assert r.outcome is Outcome.DONE, r
    st = await link.query_status()
    assert st["wd"] == 0 and st["motions"] == 1 and st["st"] == "idle"


@pytest.mark.parametrize("blocked,outcome,reason", [
    ((True, False), Outcome.STALLED, "left"),
    ((False, True), Outcome.STALLED, "right"),
    ((True, True), Outcome.BLOCKED, "both")])
async def test_blocked_wheel_fails_the_primitive(link, world, plant, blocked, outcome, reason):
    world.blocked = blocked
    r = await link.execute(Primitive.forward(0.10))
    assert r.outcome is outcome and not r.ok, r
    assert reason in r.detail
    for w in (0, 1):
        if blocked[w]:
            assert abs(r.ticks[w]) <= 2      # that wheel never turned
    assert await _settled(plant)


class _DropFirstMotionAck:
    """A serial port that loses the first ACK of the first motion command (line noise)."""

    def __init__(self, port):
        self.ser = serial.Serial(port, timeout=0.05, exclusive=True)
        self.armed = None
        self.dropped = []
        self._buf = b""

    @property
    def in_waiting(self):
        return self.ser.in_waiting

    def reset_input_buffer(self):
        self.ser.reset_input_buffer()

    def write(self, data):
        if self.armed is None and (data.startswith(b"$FWD,") or data.startswith(b"$ROT,")):
            self.armed = b"$ACK," + data.split(b",")[1] + b"*"
        return self.ser.write(data)

    def read(self, n):
        self._buf += self.ser.read(n)
        out = b""
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            if self.armed and not self.dropped and line.startswith(self.armed):
                self.dropped.append(line)
                continue
            out += line + b"\n"
        return out

    def close(self):
        self.ser.close()


async def test_lost_ack_resends_same_seq_and_executes_once(sim):
    port = {}

    def factory(path):
        port["p"] = _DropFirstMotionAck(path)
        return port["p"]

    link = await _link(sim.path, serial_factory=factory)
    try:
        r = await link.execute(Primitive.forward(0.10))
        assert port["p"].dropped, "the test did not drop an ACK"
        assert r.outcome is Outcome.DONE, r
        assert link.counters["resent"] >= 1 and link.counters["dups"] >= 1
        st = await link.query_status()
        assert st["motions"] == 1 and st["dup"] >= 1       # executed once
        want = 0.10 / M_PER_TICK
        assert abs(st["tl"] - want) <= 0.02 * want        # one 10 cm, not two
    finally:
        await link.close()


async def test_version_mismatch_is_a_clear_error(sim, monkeypatch):
    import drivers.rp2040 as mod
    monkeypatch.setattr(mod, "PROTOCOL_VERSION", 2)
    link = Rp2040Link(sim.path, Rp2040Config(), RealClock(SCALE))
    with pytest.raises(VersionMismatch) as ei:
        await link.connect()
    msg = str(ei.value)
    assert "protocol 1" in msg and "protocol 2" in msg and "flash" in msg
    assert link.state == "failed"
    r = await link.execute(Primitive.forward(0.1))
    assert r.outcome is Outcome.ERROR


async def test_missing_port_is_a_clear_error(tmp_path):
    link = Rp2040Link(str(tmp_path / "ttyACM9"), Rp2040Config(), RealClock())
    with pytest.raises(LinkError) as ei:
        await link.connect()
    assert "cannot open" in str(ei.value) and "ttyACM9" in str(ei.value)


async def test_no_motion_without_hello_over_the_wire(sim, plant):
    ser = serial.Serial(sim.path, timeout=0.2)
    try:
        ser.reset_input_buffer()
        ser.write(frame("FWD,5,100"))
        line = ser.readline()
        assert line.startswith(b"$NAK,5,E_NOSESSION*"), line
    finally:
        ser.close()
    await asyncio.sleep(0.2)
    assert _driven_ticks(plant) == 0


# --- fuzz over the pty ---------------------------------------------------------------

_PRINTABLE = bytes(c for c in range(32, 127) if c not in (36, 42))


def _fuzz_items(rng, n, max_frame=120):
    """(bytes, reason) pairs, one segment each (reason names as in the firmware STAT)."""
    items = []
    for i in range(n):
        seq = 1000 + i
        good = frame(rng.choice(["FWD,%d,100", "ROT,%d,90", "FWD,%d,-200"]) % seq)[:-2]
        k = rng.randrange(6)
        if k == 0:
            b = bytes(rng.choice([c for c in range(256) if c not in (10, 13, 36)])
                      for _ in range(rng.randrange(1, 60)))
            if not b.strip(b" \t"):
                b += b"x"
            items.append((b + b"\n", "noise"))
        elif k == 1:
            items.append((good[:rng.randrange(1, len(good) - 1)] + b"\n", "bad_format"))
        elif k == 2:
            cs = int(good[-2:], 16)
            items.append((good[:-2] + b"%02X" % ((cs + rng.randrange(1, 256)) % 256) + b"\n",
                          "bad_checksum"))
        elif k == 3:
            items.append((b"$" + bytes(rng.choice(_PRINTABLE) for _ in range(
                max_frame + rng.randrange(1, 80))) + b"*00\n", "oversize"))
        elif k == 4:
            i2 = rng.randrange(1, len(good) - 3)
            items.append((good[:i2] + bytes([rng.choice([c for c in range(32) if c not in (10, 13)])]) + good[i2 + 1:] + b"\n",
                          "bad_char"))
        else:   # cut short by the next "$" (a frame with a wrong checksum)
            cs = int(good[-2:], 16)
            items.append((good[:rng.randrange(1, len(good))] + good[:-2]
                          + b"%02X" % ((cs + 1) % 256) + b"\r\n", "truncated"))
    return items


@pytest.fixture(scope="module")
def fuzz_batches():
    """The fuzz data, built before any link connects: generating it takes 1-2 s of CPU,
    and on the event loop of a live link that starves the heartbeat and the firmware
    ends the session. (Module scope: pytest sets it up before the function-scoped link.)
    Returns (50-item chunks of bytes, expected count per reason)."""
    items = _fuzz_items(random.Random(7), 3000)
    chunks = [b"".join(b for b, _ in items[i:i + 50]) for i in range(0, len(items), 50)]
    want = {}
    for _, reason in items:
        want[reason] = want.get(reason, 0) + 1
    want["bad_checksum"] += want["truncated"]      # the frame that cut each one short
    return chunks, want


async def test_fuzz_over_pty_no_motion_and_counted(fuzz_batches, link, plant):
    chunks, want = fuzz_batches
    before = await link.query_status()
    for chunk in chunks:
        link._write(chunk)
        # Flow control: the round trip waits until the firmware has parsed this chunk, so
        # its backlog never outgrows one chunk and a loaded machine cannot make the next
        # ACK (or the heartbeat behind the garbage) late.
        await link.query_status()
    after = await link.query_status()
    for reason in ("noise", "bad_format", "bad_checksum", "oversize", "bad_char", "truncated"):
        assert after[reason] - before[reason] == want.get(reason, 0), (reason, before, after)
    assert after["motions"] == before["motions"] == 0
    assert after["txdrop"] == 0
    assert _driven_ticks(plant) == 0
    # Still obedient.
    r = await link.execute(Primitive.forward(0.05))
    assert r.outcome is Outcome.DONE, r


async def test_silent_device_times_out_cleanly():
    import os
    master, slave = os.openpty()          # a serial device with nothing answering
    try:
        link = Rp2040Link(os.ttyname(slave), Rp2040Config(ack_timeout_s=0.05, retries=2),
                          RealClock())
        with pytest.raises(LinkError) as ei:
            await link.connect()
        assert "no ACK for HELLO" in str(ei.value) and "3 tries" in str(ei.value)
        assert link.state == "closed"
        # Exactly three HELLOs went out, all with the same sequence number.
        sent = os.read(master, 4096).split(b"\r\n")
        hellos = [s for s in sent if s.startswith(b"$HELLO,")]
        assert len(hellos) == 3 and len(set(hellos)) == 1
    finally:
        os.close(master)
        os.close(slave)


async def test_motion_timeout_stops_and_reports(sim, plant):
    link = await _link(sim.path, motion_timeout_s=0.5)
    try:
        r = await link.execute(Primitive.forward(1.0))     # needs ~5 s: cut at 0.5 s
        assert r.outcome is Outcome.TIMEOUT, r
        assert 0 < r.ticks[0] < 1.0 / M_PER_TICK / 2      # moved, then was stopped
        assert await _settled(plant)
        st = await link.query_status()
        assert st["last"] == "aborted:stop" and st["st"] == "idle"
    finally:
        await link.close()


_BAD = [Primitive.forward(5.0), Primitive.forward(1.5), Primitive.forward(0.0),
        Primitive.forward(-1.01), Primitive.rotate(2 * math.pi), Primitive.rotate(-3.2),
        Primitive.rotate(0.0), Primitive.rotate(float("nan")), Primitive.forward(float("inf")),
        "forward"]


@pytest.fixture
async def room_robot():
    """A started SimRobot whose world's kernels are loaded, all before the link fixture
    connects: built on the loop of a live link, the world (and a cold compile of its
    kernels) would hold the loop for seconds and starve the heartbeat."""
    from drivers.sim.sim_robot import SimRobot
    from drivers.sim.simple_scenes import room_scene
    from drivers.sim.warmup import register_sim_kernels
    from runtime.config import Settings
    from runtime.warmup import kernels, warm_up_some
    register_sim_kernels()
    warm_up_some([n for n in kernels(sim=True) if n in ("sim.lidar", "sim.motion")])
    settings = Settings()
    robot = SimRobot(settings, scene=room_scene(depth=6.0, width=6.0), noise=False)
    await robot.start()
    yield robot, settings
    await robot.close()


async def test_rejected_primitive_is_the_same_error_as_on_sim_robot(room_robot, link, plant):
    # One validator (runtime/primitive_limits.py): what SimRobot refuses, the hardware link
    # refuses before sending anything, with the same outcome and detail.
    from runtime.primitive_limits import PrimitiveLimits
    robot, settings = room_robot
    link.limits = PrimitiveLimits.from_nav(settings.nav)
    for p in _BAD:
        hw, sim = await link.execute(p), await robot.execute(p)
        assert hw.outcome is sim.outcome is Outcome.ERROR, (p, hw, sim)
        assert hw.detail == sim.detail and hw.detail.startswith("rejected: "), (hw, sim)
    # Both accept the limits themselves, and the firmware executes them (the smallest
    # too: its own deadband floor, fwconfig min_travel_mm, is below the shared one).
    for p in (Primitive.rotate(math.pi), Primitive.forward(-0.05),
              Primitive.forward(PrimitiveLimits().min_forward),
              Primitive.rotate(-PrimitiveLimits().min_rotation)):
        hw, sim = await link.execute(p), await robot.execute(p)
        assert hw.outcome is Outcome.DONE, (p, hw)
        assert sim.outcome is not Outcome.ERROR, (p, sim)
    st = await link.query_status()
    # Nothing of the refused ones reached the firmware: no NAK, only the four motions.
    assert st["motions"] == 4 and st["nak"] == 0, st


async def test_firmware_limits_stay_a_second_line_of_defence(link, plant):
    from runtime.primitive_limits import PrimitiveLimits
    link.limits = PrimitiveLimits(max_forward=10.0, max_rotation=10 * math.pi)
    r = await link.execute(Primitive.forward(5.0))          # beyond max_distance_mm
    assert r.outcome is Outcome.ERROR and "E_RANGE" in r.detail
    r = await link.execute(Primitive.rotate(math.radians(400)))   # beyond max_angle_deg
    assert r.outcome is Outcome.ERROR and "E_RANGE" in r.detail
    assert _driven_ticks(plant) == 0


async def test_no_pending_entries_leak(link):
    for _ in range(5):
        await link.query_status()
        await link.stop()
    await link.execute(Primitive.forward(5.0))            # NAK E_RANGE
    await link.execute(Primitive.forward(0.02))
    assert link._pending == {}


async def test_cancelled_primitive_stops_the_wheels(link, plant):
    # The navigation core cancels a running forward (timeout, new goal): the link must
    # STOP the firmware, not leave it driving on our heartbeats.
    task = asyncio.ensure_future(link.execute(Primitive.forward(0.50)))
    assert await asyncio.get_running_loop().run_in_executor(
        None, plant.wait_for, lambda p: p.travel[0] > 0.05, 5.0)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert await _settled(plant, timeout=1.0), "still driving after the cancel"
    st = await link.query_status()
    assert st["st"] == "idle" and st["last"] == "aborted:stop", st
    # Far short of the 0.5 m that was asked for, and no longer advancing.
    before = tuple(plant.travel)
    assert before[0] < 0.30
    await asyncio.sleep(0.3)
    mid = tuple(plant.travel)
    await asyncio.sleep(0.3)
    assert tuple(plant.travel) == mid and mid[0] - before[0] < 0.03
    # The link is still usable.
    r = await link.execute(Primitive.forward(0.05))
    assert r.outcome is Outcome.DONE, r


class _LossyMotion:
    """A serial port that loses, for the first FWD/ROT seq, every ACK (acks=True) or the
    first `writes` writes of the command frame itself (line noise on the way out)."""

    def __init__(self, port, acks=False, writes=0):
        self.ser = serial.Serial(port, timeout=0.05, exclusive=True)
        self.acks, self.writes = acks, writes
        self.seq = None
        self.dropped = 0
        self._buf = b""

    @property
    def in_waiting(self):
        return self.ser.in_waiting

    def reset_input_buffer(self):
        self.ser.reset_input_buffer()

    def write(self, data):
        if data.startswith(b"$FWD,") or data.startswith(b"$ROT,"):
            seq = data.split(b",")[1]
            if self.seq is None:
                self.seq = seq
            if seq == self.seq and self.dropped < self.writes:
                self.dropped += 1
                return len(data)
        return self.ser.write(data)

    def read(self, n):
        self._buf += self.ser.read(n)
        out = b""
        while b"\n" in self._buf:
            line, self._buf = self._buf.split(b"\n", 1)
            if self.acks and self.seq is not None and (
                    line.startswith(b"$ACK," + self.seq + b"*")
                    or line.startswith(b"$ACK," + self.seq + b",")):
                self.dropped += 1
                continue
            out += line + b"\n"
        return out

    def close(self):
        self.ser.close()


async def _lossy_link(sim, **kw):
    port = {}

    def factory(path):
        port["p"] = _LossyMotion(path, **kw)
        return port["p"]

    return await _link(sim.path, serial_factory=factory), port


async def test_lost_acks_of_a_running_motion_stop_it_and_report_aborted(sim, plant):
    link, port = await _lossy_link(sim, acks=True)
    try:
        r = await link.execute(Primitive.forward(0.50))
        assert port["p"].dropped >= 1 + link.config.retries
        # It ran (only its ACKs were lost): STOP aborted it, and the result says so.
        assert r.outcome is Outcome.ABORTED, r
        assert "no ACK" in r.detail and "motors stopped" in r.detail, r.detail
        assert r.ticks[0] > 0 and r.ticks[0] * M_PER_TICK < 0.45, r.ticks
        assert await _settled(plant)
        st = await link.query_status()
        assert st["st"] == "idle" and st["last"] == "aborted:stop" and st["motions"] == 1
    finally:
        await link.close()


async def test_motion_frame_never_arriving_is_an_error_with_motors_stopped(sim, plant):
    link, port = await _lossy_link(sim, writes=99)
    try:
        r = await link.execute(Primitive.forward(0.10))
        assert port["p"].dropped == 1 + link.config.retries
        assert r.outcome is Outcome.ERROR, r
        assert "never started" in r.detail and "motors stopped" in r.detail, r.detail
        st = await link.query_status()
        assert st["motions"] == 0 and st["st"] == "idle"
        assert _driven_ticks(plant) == 0
    finally:
        await link.close()


async def test_lost_command_frame_is_resent_and_runs_once(sim, plant):
    # Heartbeats go on while the driver waits for the ACK; the resend (same, older seq)
    # must still run (protocol 1.1: HB/STATUS do not advance the staleness seq).
    link, port = await _lossy_link(sim, writes=1)
    try:
        assert link.info.minor >= 1
        r = await link.execute(Primitive.forward(0.10))
        assert port["p"].dropped == 1
        assert r.outcome is Outcome.DONE, r
        assert link.counters["resent"] >= 1 and link.counters["naks"] == 0
        st = await link.query_status()
        assert st["motions"] == 1 and st["stale"] == 0 and st["lm"] == int(port["p"].seq)
        want = 0.10 / M_PER_TICK
        assert abs(st["tl"] - want) <= 0.02 * want        # one 10 cm, not two
        assert plant.travel[0] == pytest.approx(0.10, abs=0.004)
    finally:
        await link.close()


async def test_malformed_done_over_the_link_is_an_error_and_stops(link, plant):
    # A checksum-valid DONE with a broken body (firmware bug, foreign device): execute
    # reports ERROR naming it, never raises, and makes sure the wheels stop.
    task = asyncio.ensure_future(link.execute(Primitive.forward(0.50)))
    assert await asyncio.get_running_loop().run_in_executor(
        None, plant.wait_for, lambda p: p.travel[0] > 0.03, 5.0)
    seq = next(s for s, p in link._pending.items() if p.kind == "FWD")
    link._on_line(link._gen, frame("DONE,%d,done,12x,7,100,ok" % seq))
    r = await task
    assert r.outcome is Outcome.ERROR and "malformed DONE" in r.detail, r
    assert await _settled(plant)
    st = await link.query_status()
    assert st["st"] == "idle" and st["last"] == "aborted:stop"
    assert (await link.execute(Primitive.forward(0.05))).outcome is Outcome.DONE


# --- hardening regressions (issue "Hardening: defects found by independent fuzzing") ---

_INFO = FirmwareInfo(1, "0.1.0", 1400, WR, WB, 0.3, 2)


def test_done_ticks_across_the_counter_wrap_are_small():
    # A firmware without wrap-safe differences reports 40 ticks across the wrap as
    # 40 - 2**32: the driver must not turn that into 1.1e5 km of odometry.
    assert wrap_ticks(40 - (1 << 32)) == 40 and wrap_ticks((1 << 32) - 40) == -40
    assert wrap_ticks(686) == 686 and wrap_ticks(-647) == -647
    link = Rp2040Link("/dev/null", Rp2040Config(), VirtualClock())
    link.info = _INFO
    r = link._result(Primitive.forward(0.01),
                     ("DONE,5,done,%d,%d,80,ok" % (69 - (1 << 32), 69 - (1 << 32))).split(","))
    assert r.ticks == (69, 69) and r.odom.x == pytest.approx(69 * M_PER_TICK), r


def _driven(plant):
    t = plant.last_tick()
    return t is not None and t.driven


async def test_new_host_with_the_old_first_seq_opens_a_new_session(sim, plant, monkeypatch):
    # Host A opens a session at HELLO seq 4001, starts a long FWD 4002 and dies without
    # BYE. Host B restarts with the same first seq: it must get a new session, and its own
    # FWD 4002 must run, not be answered with A's DONE as a duplicate.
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
        # A's motion ended (its watchdog or B's HELLO), then B's ran: two, no DUP.
        assert st["motions"] == 2 and st["done"] == 2 and st["dup"] == 0, st
        assert plant.n_ticks > t0
    finally:
        await link.close()
