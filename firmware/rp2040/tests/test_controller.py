import math
from vhal import Rig


def expected_ticks(rig, mm):
    c = rig.cfg
    return mm / (2 * math.pi * c["wheel_radius_mm"]) * c["ticks_per_rev"]


def test_forward_10cm_hits_target_ticks():
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,100")
    assert rig.sent[-1] == "ACK,2"
    d = rig.run_until_done(2)
    assert d[2] == "done" and d[6] == "ok", d
    want = expected_ticks(rig, 100.0)
    for t in (int(d[3]), int(d[4])):
        assert abs(t - want) <= 0.02 * want, (t, want)
    assert rig.hal.motors.duty == [0.0, 0.0]


def test_rotations_turn_wheels_opposite():
    for deg, sl in ((90, -1), (-90, 1)):
        rig = Rig()
        rig.hello()
        rig.cmd("ROT,2,%d" % deg)
        d = rig.run_until_done(2)
        assert d[2] == "done", d
        want = expected_ticks(rig, math.radians(90) * rig.cfg["wheel_base_mm"] / 2)
        tl, tr = int(d[3]), int(d[4])
        assert tl * sl > 0 and tr * sl < 0, (deg, tl, tr)
        assert abs(abs(tl) - want) <= 0.03 * want and abs(abs(tr) - want) <= 0.03 * want


def test_backward():
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,-50")
    d = rig.run_until_done(2)
    assert d[2] == "done" and int(d[3]) < 0 and int(d[4]) < 0, d


def test_stalled_wheel_fails():
    rig = Rig()
    rig.hello()
    rig.hal.motors.blocked[0] = True
    rig.cmd("FWD,2,100")
    d = rig.run_until_done(2)
    assert d[2] == "stalled" and d[6] == "left", d
    assert int(d[3]) == 0
    assert rig.hal.motors.duty == [0.0, 0.0]


def test_both_blocked_is_blocked():
    rig = Rig()
    rig.hello()
    rig.step(50)
    rig.cmd("FWD,2,100")
    rig.step(100)
    rig.hal.motors.blocked[0] = rig.hal.motors.blocked[1] = True
    d = rig.run_until_done(2)
    assert d[2] == "blocked" and d[6] == "both", d
    assert 0 < int(d[3]) < expected_ticks(rig, 100)


def test_stop_mid_motion():
    rig = Rig()
    rig.hello()
    rig.cmd("FWD,2,200")
    rig.step(300)
    assert rig.hal.motors.speed[0] > 50
    rig.cmd("STOP,3")
    assert rig.sent[-2] == "ACK,3", rig.sent[-3:]
    d = rig.done(2)
    assert d[2] == "aborted" and d[6] == "stop", d
    assert rig.hal.motors.duty == [0.0, 0.0]
    rig.step(500)
    assert abs(rig.hal.motors.speed[0]) < 1.0, rig.hal.motors.speed   # wheels spun down


def test_motion_timeout():
    # Free speed so low the wheels cannot keep up: the deadline ends it.
    rig = Rig(sim_free_speed_mm_s=40.0, stall_min_duty=2.0, motion_margin=1.0,
              motion_extra_ms=100)
    rig.hello()
    rig.cmd("FWD,2,300")
    d = rig.run_until_done(2, limit_ms=20000)
    assert d[2] == "timeout", d
