# Regressions of the independent hardening pass (issue "Hardening: defects found by
# independent fuzzing, fault injection and review"): wrapped encoder counters, session
# identity, moves below the drive's deadband, non-finite duties and gains, "." as a number,
# the watchdog under a flooded line, and partial frames left by a silent host.
import protocol as P
import app
import fwconfig
from controller import Controller, tick_diff
from hal_sim import MotorModel
from test_app import ScriptPort
from vhal import Rig, VirtualHal, config

_WRAP = 1 << 32


class WrappingHal(VirtualHal):
    """Encoder counts as the board's 32-bit counters hold them, starting near the wrap."""

    def __init__(self, cfg, offset):
        VirtualHal.__init__(self, cfg)
        self.offset = offset

    def read_ticks(self):
        out = []
        for t in self.motors.read_ticks():
            v = (t + self.offset) % _WRAP
            out.append(v - _WRAP if v >= 1 << 31 else v)
        return (out[0], out[1])


def test_tick_difference_is_wrap_safe():
    assert tick_diff(-(1 << 31) + 5, (1 << 31) - 5) == 10
    assert tick_diff((1 << 31) - 5, -(1 << 31) + 5) == -10
    assert tick_diff(700, 42) == 658 and tick_diff(-3, 4) == -7
    # Inverted encoder: the HAL reports -count, which can reach +2**31.
    assert tick_diff(1 << 31, (1 << 31) - 40) == 40


def test_motion_across_the_counter_wrap_finishes_with_true_ticks():
    rig = Rig()
    rig.hal = WrappingHal(rig.cfg, (1 << 31) - 100)     # wraps 100 ticks into the move
    from dispatcher import Dispatcher
    rig.disp = Dispatcher(rig.cfg, rig.hal, rig.sent.append)
    rig.hello()
    rig.cmd("FWD,2,50")
    d = rig.run_until_done(2, limit_ms=3000)
    assert d[2] == "done" and d[6] == "ok", d
    for t in (int(d[3]), int(d[4])):
        assert 320 < t < 370, d
    assert rig.hal.motors.duty == [0.0, 0.0]


def test_new_host_with_the_old_hello_seq_starts_a_new_session():
    rig = Rig()
    rig.cmd("HELLO,100,1,A1B2C3D4")
    assert rig.sent[-2] == "ACK,100", rig.sent
    assert rig.sent[-1].endswith(",pm=%d,sid=A1B2C3D4" % fwconfig.PROTOCOL_MINOR), rig.sent[-1]
    rig.cmd("FWD,101,50")
    d_old = rig.run_until_done(101)
    rig.cmd("FWD,102,500")
    rig.step(100)
    # The host restarts and, by chance, starts at the same seq: it must not get a DUP.
    rig.cmd("HELLO,100,1,99887766")
    assert "ACK,100" in rig.sent[-3:] and "ACK,100,DUP" not in rig.sent[-3:], rig.sent[-4:]
    d = rig.done(102)
    assert d is not None and d[2] == "aborted" and d[6] == "hello", rig.sent[-4:]
    # Its FWD 101 is a new command: executed, not answered with the old DONE.
    n = len(rig.sent)
    before = rig.hal.motors.read_ticks()
    rig.cmd("FWD,101,50")
    assert rig.sent[n] == "ACK,101", rig.sent[n:]
    rig.step(1000)
    assert rig.disp.c["motions"] == 3, rig.disp.c
    moved = rig.hal.motors.read_ticks()[0] - before[0]
    assert 320 < moved < 370, (moved, d_old)


def test_hello_resend_of_the_same_session_is_a_dup():
    rig = Rig()
    rig.cmd("HELLO,7,1,CAFE")
    rig.cmd("FWD,8,500")
    rig.step(50)
    rig.cmd("HELLO,7,1,CAFE")             # the first ACK was lost: same host, same nonce
    assert rig.sent[-2] == "ACK,7,DUP", rig.sent[-3:]
    assert rig.done(8) is None and rig.disp.ctrl.busy()


def test_hello_nonce_must_be_a_short_word():
    rig = Rig()
    for bad in ("HELLO,3,1,", "HELLO,4,1,ab-cd", "HELLO,5,1," + "A" * 17, "HELLO,6,1,X,Y"):
        rig.cmd(bad)
        assert rig.sent[-1] == "NAK,%s,E_FORMAT" % bad.split(",")[1], (bad, rig.sent[-1])
    assert not rig.disp.session
    rig.cmd("HELLO,9,1")                  # a host of revision < 2: no nonce, still served
    assert rig.sent[-2] == "ACK,9" and rig.disp.session


def test_moves_below_the_deadband_are_refused_not_hummed():
    rig = Rig()
    rig.hello()
    # 5 mm and 5 deg (5.2 mm of wheel travel) were accepted, and over the plant link a
    # third of them hummed short of the target until the deadline
    for i, body in enumerate(("FWD,%d,3", "FWD,%d,-4.9", "ROT,%d,4", "ROT,%d,-2",
                              "FWD,%d,0", "ROT,%d,0", "FWD,%d,5", "FWD,%d,-6.9",
                              "ROT,%d,5", "ROT,%d,-6.5")):
        seq = 10 + i
        rig.cmd(body % seq)
        assert rig.sent[-1] == "NAK,%d,E_RANGE" % seq, (body, rig.sent[-1])
    rig.step(300)
    assert rig.hal.nonzero_duty == 0
    for seq, body in ((20, "FWD,20,7"), (21, "ROT,21,7")):
        rig.cmd(body)
        assert rig.sent[-1] == "ACK,%d" % seq
        d = rig.run_until_done(seq)
        assert d[2] == "done" and d[6] == "ok", d


def test_dot_is_not_a_number():
    for text in (".", "-.", "+.", "", "-", "+", "1.2.", "..5", "-+1", "1-"):
        try:
            P.parse_number(text, -100, 100)
        except ValueError as exc:
            assert str(exc) == "E_ARGS", (text, exc)
        else:
            raise AssertionError("accepted %r" % text)
    for text, v in (("5", 5.0), ("-45.5", -45.5), ("+7", 7.0), ("5.", 5.0), (".5", 0.5),
                    ("-0.25", -0.25)):
        assert P.parse_number(text, -100, 100) == v, text
    rig = Rig()
    rig.hello()
    for seq, body in ((2, "FWD,2,."), (3, "ROT,3,-."), (4, "FWD,4,100,.")):
        rig.cmd(body)
        assert rig.sent[-1] == "NAK,%d,E_ARGS" % seq, (body, rig.sent[-1])
    assert rig.disp.c["motions"] == 0


def _refused(overrides, key):
    try:
        fwconfig.make(overrides)
    except ValueError as exc:
        assert key in str(exc), (overrides, exc)
    else:
        raise AssertionError("fwconfig accepted %r" % (overrides,))


def test_fwconfig_rejects_non_finite_and_nonsense_gains():
    inf = float("inf")
    nan = float("nan")
    for key, bad in (("kp_duty_per_mm", inf), ("kp_duty_per_mm", nan), ("kp_duty_per_mm", -1),
                     ("ff_duty_per_mm_s", inf), ("ff_duty_per_mm_s", -0.001),
                     ("accel_mm_s2", inf), ("speed_mm_s", inf), ("watchdog_ms", inf),
                     ("stall_min_duty", -0.1), ("motion_margin", 0.5), ("coast_ms", -1),
                     ("tolerance_ticks", nan), ("sim_deadband", 1.0), ("min_travel_mm", -1),
                     ("max_distance_mm", inf), ("ticks_per_rev", True), ("kp_duty_per_mm", "1")):
        _refused({key: bad}, key)
    fwconfig.make({"kp_duty_per_mm": 0.03, "ff_duty_per_mm_s": 0.0})


def test_non_finite_duty_is_never_applied():
    # A gain that became non-finite after the check (memory corruption, a bug): the
    # controller must fault the motion, never hand the PWM a NaN (min(1.0, nan) is 1.0).
    cfg = config()
    cfg["kp_duty_per_mm"] = float("nan")
    hal = VirtualHal(cfg)
    applied = []
    real_set = hal.set_duty

    def record(left, right):
        applied.append((left, right))
        real_set(left, right)
    hal.set_duty = record
    ctrl = Controller(cfg, hal)
    ctrl.start(5, "FWD", 100.0, 0.0, 0)
    res = None
    for i in range(1, 20):
        hal.motors.step(10)
        res = ctrl.step(i * 10, 10)
        if res is not None:
            break
    assert res is not None and res[1] == "fault" and res[2] == "duty", res
    for left, right in applied:
        assert left == left and right == right and abs(left) <= 1 and abs(right) <= 1, applied
    assert hal.motors.duty == [0.0, 0.0] and not ctrl.busy()


def test_sim_motor_model_refuses_non_finite_duty():
    m = MotorModel(config())
    m.set_duty(0.5, 0.5)
    for bad in (float("nan"), float("inf")):
        try:
            m.set_duty(bad, 0.2)
        except ValueError:
            pass
        else:
            raise AssertionError("MotorModel took duty %r" % bad)
        assert m.duty == [0.0, 0.0], m.duty


class FloodPort(ScriptPort):
    """A line whose bytes arrive faster than the firmware reads them: read() returns at
    most `limit` bytes of what has arrived (the rest waits in the OS buffer)."""

    def __init__(self, hal, script):
        ScriptPort.__init__(self, hal, script)
        self.pending = bytearray()

    def read(self, limit=256):
        self.pending += ScriptPort.read(self, limit)
        data = bytes(self.pending[:limit])
        self.pending = self.pending[limit:]
        return data


class FloodHal(VirtualHal):
    def __init__(self, cfg, script):
        VirtualHal.__init__(self, cfg)
        self.port = FloodPort(self, script)

    def wait(self, ms):
        self.t += max(1, int(ms))
        if self.t > 20000:
            raise KeyboardInterrupt

    def control_step(self, dt_ms):
        self.motors.step(dt_ms)


def test_flooded_line_cannot_keep_the_motors_driven():
    # The host floods 4000 heartbeats at t=100 ms and then falls silent: they pile up in
    # the line's buffer faster than the loop reads them. Frames read late must not count
    # as signs of life at the time they are read, or the motors run on for seconds.
    flood = b"".join(P.frame("HB,%d" % (3 + i)) for i in range(4000))
    script = [(0, P.frame("HELLO,1,1")), (10, P.frame("FWD,2,1500")), (100, flood),
              (14900, P.frame("HELLO,9000,1")), (15000, P.frame("REPL,9001"))]
    hal = FloodHal(config(), script)
    app.run(hal.cfg, hal)
    bodies = hal.port.bodies()
    done = [b for b in bodies if b.startswith("DONE,2,")]
    assert done, bodies[-5:]
    f = done[0].split(",")
    assert f[2] == "aborted" and f[6] == "watchdog", done[0]
    # Started at 10 ms, last write at 100 ms, watchdog 300 ms, 10 ms control period.
    assert int(f[5]) <= 100 + 300 + 2 * 10, done[0]


def test_a_steady_host_keeps_the_motion_alive():
    # The same loop with heartbeats at their normal pace: no watchdog trip.
    script = [(0, P.frame("HELLO,1,1")), (10, P.frame("FWD,2,300"))]
    script += [(t, P.frame("HB,%d" % (3 + i))) for i, t in enumerate(range(100, 3000, 100))]
    script += [(3000, P.frame("REPL,100"))]
    hal = FloodHal(config(), script)
    app.run(hal.cfg, hal)
    done = [b for b in hal.port.bodies() if b.startswith("DONE,2,")]
    assert done and done[0].split(",")[2] == "done", done


def test_partial_frame_is_discarded_after_an_inter_byte_gap():
    r = P.Receiver(120, gap_ms=100)
    f = P.frame("FWD,5,100")
    assert r.feed(f[:7], 0) == []
    r.idle(0)                                     # nothing more on the line at t=0
    assert r.feed(f[7:], 250) == []               # the rest came 250 ms later: not a frame
    assert r.drops[P.GAP] == 1 and r.frames == 0, r.drops
    assert r.feed(f[:7], 1000) == []
    r.idle(1000)
    assert r.feed(f[7:], 1050) == ["FWD,5,100"]
    assert r.feed(f[:7], 2000) == []
    r.idle(2000)
    r.idle(2050)
    assert r.in_frame
    r.idle(2101)                                  # dropped while the line stays silent
    assert r.drops[P.GAP] == 2 and not r.in_frame
    # A frame split by a full read (the rest already waiting, no idle seen) is whole.
    assert r.feed(f[:7], 3000) == [] and r.feed(f[7:], 3500) == ["FWD,5,100"]
    assert r.feed(f, 5000) == ["FWD,5,100"]


def test_partial_frame_does_not_survive_silence_in_the_loop():
    fwd = P.frame("FWD,11,100")
    stop = P.frame("STOP,12")
    fwd2 = P.frame("FWD,21,100")
    script = [(0, P.frame("HELLO,10,1")),
              (50, fwd[:8]), (1000, fwd[8:]),         # 950 ms of silence inside a frame
              (1100, stop[:6]), (4500, stop[6:]),      # ... and across the session's end
              (4600, P.frame("HELLO,20,1")),
              (4700, fwd2[:8]), (4705, fwd2[8:]),      # one frame in two quick writes
              (6000, P.frame("REPL,30"))]
    hal = FloodHal(config(), script)
    app.run(hal.cfg, hal)
    bodies = hal.port.bodies()
    assert "ACK,11" not in bodies and "ACK,12" not in bodies, bodies
    assert "EVT,0,SESSION_END,timeout" in bodies
    i = bodies.index("ACK,20")
    assert "ACK,21" in bodies[i:], bodies
    assert hal.motors.duty == [0.0, 0.0]


class StallHal(FloodHal):
    """The loop stalls once (a blocked write, a slow plant tick): after the pass at
    stall_at the next pass runs stall_ms later; the line's bytes keep arriving."""

    def __init__(self, cfg, script, stall_at, stall_ms):
        FloodHal.__init__(self, cfg, script)
        self.stall_at, self.stall_ms = stall_at, stall_ms

    def wait(self, ms):
        FloodHal.wait(self, ms)
        if self.stall_at is not None and self.t >= self.stall_at:
            self.stall_at = None
            self.t += self.stall_ms


def test_a_frame_read_after_a_stall_counts_from_when_it_may_have_arrived():
    # The host's last heartbeat comes at 100 ms, while the loop is stalled from ~95 ms to
    # ~1095 ms. The loop cannot know when during the stall it arrived: the watchdog must
    # count from the earliest (the previous read), not from when it was read, or the
    # motors run on for the watchdog's 300 ms after the stall, 1.3 s after the last write.
    script = [(0, P.frame("HELLO,1,1")), (10, P.frame("FWD,2,1500")),
              (50, P.frame("HB,3")), (100, P.frame("HB,4")),
              (14900, P.frame("HELLO,9000,1")), (15000, P.frame("REPL,9001"))]
    hal = StallHal(config(), script, stall_at=95, stall_ms=1000)
    app.run(hal.cfg, hal)
    done = [b for b in hal.port.bodies() if b.startswith("DONE,2,")]
    assert done, hal.port.bodies()[-5:]
    f = done[0].split(",")
    assert f[2] == "aborted" and f[6] == "watchdog", done[0]
    # started at 10 ms; the first pass after the stall (~1095 ms) must stop it
    assert int(f[5]) <= 1100 + 2 * 10 - 10, done[0]
