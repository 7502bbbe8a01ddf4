from vhal import Rig


def test_power_on_idle_and_no_motion_without_hello():
    rig = Rig()
    rig.step(100)
    rig.cmd("FWD,1,100")
    assert rig.sent[-1] == "NAK,1,E_NOSESSION"
    rig.step(500)
    assert rig.hal.nonzero_duty == 0 and rig.hal.motors.read_ticks() == (0, 0)


def test_hello_reports_geometry_and_version_mismatch():
    rig = Rig()
    rig.cmd("HELLO,5,2")
    assert rig.sent[-1] == "NAK,5,E_VERSION", rig.sent
    assert rig.sent[-2].startswith("HELLO,5,proto=1,")
    rig.cmd("FWD,6,100")
    assert rig.sent[-1] == "NAK,6,E_NOSESSION"
    rig.hello(7)
    h = rig.sent[-1]
    assert "tpr=1400" in h and "wr=32.5" in h and "wb=120" in h and "wd=300" in h, h


def test_duplicate_seq_never_executes_twice():
    rig = Rig()
    rig.hello(100)
    rig.cmd("FWD,101,50")
    rig.cmd("FWD,101,50")        # resend while running (lost ACK)
    assert rig.sent[-1] == "ACK,101,DUP"
    d1 = rig.run_until_done(101)
    ticks = rig.hal.motors.read_ticks()
    n = len(rig.sent)
    rig.cmd("FWD,101,50")        # resend after completion (lost DONE): DONE again
    assert rig.sent[n:] == ["ACK,101,DUP", ",".join(d1)], rig.sent[n:]
    rig.step(1000)
    # One 50 mm motion's worth of ticks (342), not two.
    for t in rig.hal.motors.read_ticks():
        assert 320 < t < 370, rig.hal.motors.read_ticks()
    assert rig.hal.motors.read_ticks() == ticks
    assert rig.disp.c["motions"] == 1 and rig.disp.c["dup"] == 2, rig.disp.c


def test_stale_seq_refused():
    rig = Rig()
    rig.hello(10)
    rig.cmd("STOP,20")           # side-effecting: later ones must be newer
    rig.cmd("FWD,15,50")
    assert rig.sent[-1] == "NAK,15,E_STALE"
    rig.step(300)
    assert rig.hal.nonzero_duty == 0


def test_heartbeats_and_status_do_not_make_a_resend_stale():
    # The host sent FWD 11, the frame was lost, heartbeats 12..14 and a STATUS went on:
    # the resend of FWD 11 is still new and runs, once.
    rig = Rig()
    rig.hello(10)
    for s in (12, 13):
        rig.cmd("HB,%d" % s)
    rig.cmd("STATUS,14")
    rig.cmd("FWD,11,50")
    assert rig.sent[-1] == "ACK,11", rig.sent[-3:]
    rig.cmd("HB,15")
    rig.cmd("FWD,11,50")         # its ACK was lost too: a DUP, not a second motion
    assert rig.sent[-1] == "ACK,11,DUP"
    rig.run_until_done(11)
    assert rig.disp.c["motions"] == 1 and rig.disp.c["stale"] == 0, rig.disp.c
    # An older unseen motion after that one is still refused.
    rig.cmd("FWD,9,50")
    assert rig.sent[-1] == "NAK,9,E_STALE"
    assert "lm=11" in rig.disp.status_body(16, 0)


def test_busy_and_bad_args():
    rig = Rig()
    rig.hello()
    for body, code in (("FWD,2,abc", "E_ARGS"), ("FWD,3,5000", "E_RANGE"),
                       ("ROT,4,1e2", "E_ARGS"), ("FWD,5", "E_FORMAT"),
                       ("JUMP,6,1", "E_UNKNOWN"), ("FWD,7,10,5000", "E_RANGE")):
        rig.cmd(body)
        assert rig.sent[-1] == "NAK,%s,%s" % (body.split(",")[1], code), (body, rig.sent[-1])
    assert rig.hal.nonzero_duty == 0
    rig.cmd("FWD,8,100")
    rig.step(50)
    rig.cmd("ROT,9,90")
    assert rig.sent[-1] == "NAK,9,E_BUSY"


def test_watchdog_stops_motion_and_reports():
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,500")
    rig.step(200, heartbeat=True)
    t_last = rig.disp.wd.last_ms
    rig.step(600, heartbeat=False)
    d = rig.done(2)
    assert d is not None and d[2] == "aborted" and d[6] == "watchdog", rig.sent[-4:]
    assert any(b.startswith("EVT,0,WATCHDOG") for b in rig.sent)
    assert int(d[5]) <= t_last + 300 + 10, (d, t_last)
    assert rig.hal.motors.duty == [0.0, 0.0]
    assert rig.disp.c["wd"] == 1


def test_session_times_out():
    rig = Rig(session_ms=1000)
    rig.hello()
    rig.step(1200, heartbeat=False)
    assert "EVT,0,SESSION_END,timeout" in rig.sent
    rig.cmd("FWD,2,100")
    assert rig.sent[-1] == "NAK,2,E_NOSESSION"


def test_stop_without_session_and_status():
    rig = Rig()
    rig.cmd("STOP,9")
    assert rig.sent[-1] == "ACK,9"
    rig.cmd("STATUS,10")
    st = rig.sent[-1]
    assert st.startswith("STAT,10,st=idle,ses=0,"), st


def test_fault_stops_motors_and_ends_session():
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,300")
    rig.step(200)
    assert rig.hal.motors.duty != [0.0, 0.0]
    rig.disp.fault(RuntimeError("boom"), rig.hal.t)
    assert rig.hal.motors.duty == [0.0, 0.0]
    d = rig.done(2)
    assert d[2] == "fault" and d[6] == "RuntimeError", d
    assert "EVT,0,FAULT,RuntimeError" in rig.sent
    rig.cmd("FWD,3,100")
    assert rig.sent[-1] == "NAK,3,E_NOSESSION"


def test_bye_and_repl():
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,300")
    rig.step(100)
    rig.cmd("REPL,3")
    assert rig.sent[-1] == "NAK,3,E_BUSY" and not rig.disp.request_repl
    rig.cmd("BYE,4")
    assert rig.done(2)[6] == "bye"
    rig.hello(50)
    rig.cmd("REPL,51")
    assert rig.disp.request_repl


def test_garbage_bodies_do_not_feed_the_watchdog():
    # Checksum-valid frames whose body is no known command (a foreign device, a corrupted
    # sender) arrive every 50 ms: they must not keep the motion alive.
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,500")
    rig.step(100, heartbeat=True)
    t_last = rig.disp.wd.last_ms
    for i in range(12):
        rig.cmd(["JUMP,%d,1" % (10 + i), "X", "FWD", "HB,0"][i % 4])
        rig.step(50, heartbeat=False)
    d = rig.done(2)
    assert d is not None and d[2] == "aborted" and d[6] == "watchdog", rig.sent[-4:]
    assert int(d[5]) <= t_last + 300 + 10, (d, t_last)
    assert rig.hal.motors.duty == [0.0, 0.0]
    assert rig.disp.c["nak"] >= 12
