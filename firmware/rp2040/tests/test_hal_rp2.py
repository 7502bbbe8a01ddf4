# The rp2 HAL against a stand-in `machine` module (pins with levels and IRQ handlers, PWM
# slices with duty registers, a WDT): bridge outputs, polarity, power-on state and the
# quadrature decoder, all run by the real hal_rp2 code inside MicroPython.
import sys

import fwconfig


class _Pin:
    IN = 0
    OUT = 1
    PULL_UP = 1
    IRQ_RISING = 4
    IRQ_FALLING = 8
    pins = {}

    def __init__(self, pid, mode=None, pull=None, value=None):
        self.id = pid
        self.mode = mode
        self.level = value if value is not None else (1 if pull == _Pin.PULL_UP else 0)
        self.handler = None
        self.hard = None
        _Pin.pins[pid] = self

    def value(self, v=None):
        if v is None:
            return self.level
        self.level = 1 if v else 0

    def irq(self, handler=None, trigger=0, hard=False):
        self.handler = handler
        self.trigger = trigger
        self.hard = hard

    def drive(self, level):
        # An edge from the encoder: level changes, then the IRQ fires.
        if level != self.level:
            self.level = level
            if self.handler:
                self.handler(self)


class _PWM:
    all = {}

    def __init__(self, pin):
        self.pin = pin
        self.f = None
        self.duty = None
        _PWM.all[pin.id] = self

    def freq(self, f):
        self.f = f

    def duty_u16(self, d):
        assert 0 <= d <= 65535, d
        self.duty = d


class _WDT:
    feeds = 0

    def __init__(self, timeout):
        self.timeout = timeout

    def feed(self):
        _WDT.feeds += 1


class _Reset(Exception):
    pass


def _reset():
    raise _Reset()


class _Machine:
    Pin = _Pin
    PWM = _PWM
    WDT = _WDT
    reset = staticmethod(_reset)


sys.modules["machine"] = _Machine()
import hal_rp2   # noqa: E402  (after the stand-in is installed)


def _hal(**kw):
    _Pin.pins = {}
    _PWM.all = {}
    return hal_rp2.Rp2Hal(fwconfig.make(kw))


def test_power_on_all_bridge_inputs_off():
    hal = _hal()
    cfg = hal.cfg
    for pid in tuple(cfg["left_pins"]) + tuple(cfg["right_pins"]):
        assert _PWM.all[pid].duty == 0 and _PWM.all[pid].f == cfg["pwm_freq_hz"]
    assert hal.read_ticks() == (0, 0)


def test_in1_in2_drive_and_polarity():
    hal = _hal(right_invert=True)
    l1, l2 = hal.cfg["left_pins"]
    r1, r2 = hal.cfg["right_pins"]
    hal.set_duty(0.5, 0.5)
    assert _PWM.all[l1].duty == 32767 and _PWM.all[l2].duty == 0
    # Right motor mounted mirrored: forward is IN2.
    assert _PWM.all[r1].duty == 0 and _PWM.all[r2].duty == 32767
    hal.set_duty(-1.0, 2.0)        # clamped to full scale
    assert _PWM.all[l1].duty == 0 and _PWM.all[l2].duty == 65535
    assert _PWM.all[r1].duty == 0 and _PWM.all[r2].duty == 65535   # forward, mirrored
    hal.set_duty(0.0, 0.0)
    assert all(p.duty == 0 for p in _PWM.all.values())


def test_dir_pwm_mode():
    hal = _hal(motor_mode="dir_pwm", left_invert=False, right_invert=False)
    pwm_l, dir_l = hal.cfg["left_pins"]
    hal.set_duty(-0.25, 0.25)
    assert _PWM.all[pwm_l].duty == 16383 and _Pin.pins[dir_l].level == 1


def _turn(a, b, steps, forward=True):
    seq = [(0, 0), (1, 0), (1, 1), (0, 1)]
    if not forward:
        seq = list(reversed(seq))
    # Start from the current state's position in the cycle.
    cur = (a.level, b.level)
    i = seq.index(cur)
    for _ in range(steps):
        i = (i + 1) % 4
        na, nb = seq[i]
        a.drive(na)
        b.drive(nb)


def test_quadrature_x4_both_directions_and_invert():
    hal = _hal(left_enc_invert=False, right_enc_invert=True)
    la, lb = [_Pin.pins[p] for p in hal.cfg["left_enc_pins"]]
    ra, rb = [_Pin.pins[p] for p in hal.cfg["right_enc_pins"]]
    assert la.hard is True and la.handler is not None and lb.handler is not None
    # Encoders idle high (pull-ups): move both to 00 first, then count from there.
    la.drive(0); lb.drive(0); ra.drive(0); rb.drive(0)
    base = hal.read_ticks()
    _turn(la, lb, 40, forward=True)
    _turn(ra, rb, 40, forward=True)
    tl, tr = hal.read_ticks()
    assert tl - base[0] == 40 and tr - base[1] == -40, (tl, tr, base)
    _turn(la, lb, 12, forward=False)
    assert hal.read_ticks()[0] - base[0] == 28


def test_missed_edge_counts_nothing():
    hal = _hal()
    a, b = [_Pin.pins[p] for p in hal.cfg["left_enc_pins"]]
    a.drive(0); b.drive(0)
    t0 = hal.read_ticks()[0]
    # Both channels change "at once" (a missed edge): the decoder must not guess.
    a.level = 1
    b.level = 1
    a.handler(a)
    assert hal.read_ticks()[0] == t0


def test_hardware_watchdog_fed_each_control_step():
    hal = _hal(hw_wdt_ms=1500)
    assert hal.wdt.timeout == 1500
    n = _WDT.feeds
    hal.control_step(10)
    hal.control_step(10)
    assert _WDT.feeds == n + 2
    assert _hal(hw_wdt_ms=0).wdt is None


def test_leave_to_repl_with_wdt_flags_and_resets():
    import os
    import random
    import time
    here = os.getcwd()
    # A directory of our own: parallel runs must not see (or remove) each other's flag.
    tmp = "/tmp/grip-fw-hal-%d-%d" % (time.ticks_us(), random.getrandbits(24))
    os.mkdir(tmp)
    os.chdir(tmp)
    try:
        hal = _hal(hw_wdt_ms=1000)
        hal.set_duty(0.5, 0.5)
        try:
            hal.leave_to_repl()
        except _Reset:
            pass
        else:
            raise AssertionError("no reset with the WDT running")
        assert all(p.duty == 0 for p in _PWM.all.values())
        os.stat(hal_rp2.SAFE_FLAG)          # main.py will skip the firmware once
        os.remove(hal_rp2.SAFE_FLAG)
        _hal(hw_wdt_ms=0).leave_to_repl()   # no WDT: just return to the prompt
        try:
            os.stat(hal_rp2.SAFE_FLAG)
            raise AssertionError("flag written without a WDT")
        except OSError:
            pass
    finally:
        os.chdir(here)
        for name in os.listdir(tmp):
            os.remove(tmp + "/" + name)
        os.rmdir(tmp)


def test_encoder_counter_wrap_is_a_small_difference():
    # The IRQ counter is a 32-bit array slot: it wraps silently. A motion across the wrap
    # must see a few ticks, not -4.29e9 (which drove at full duty until the deadline).
    from controller import tick_diff
    hal = _hal(left_enc_invert=False, right_enc_invert=True)
    la, lb = [_Pin.pins[p] for p in hal.cfg["left_enc_pins"]]
    ra, rb = [_Pin.pins[p] for p in hal.cfg["right_enc_pins"]]
    la.drive(0); lb.drive(0); ra.drive(0); rb.drive(0)
    hal.enc_l.state[1] = (1 << 31) - 10
    hal.enc_r.state[1] = -(1 << 31) + 10
    base = hal.read_ticks()
    _turn(la, lb, 40, forward=True)
    _turn(ra, rb, 40, forward=False)      # inverted encoder counting down through -2**31
    now = hal.read_ticks()
    assert now[0] < base[0], (now, base)  # it did wrap
    assert tick_diff(now[0], base[0]) == 40 and tick_diff(now[1], base[1]) == 40, (now, base)


def test_non_finite_duty_drives_nothing():
    hal = _hal()
    hal.set_duty(0.5, 0.5)
    for bad in (float("nan"), float("inf"), -float("inf")):
        try:
            hal.set_duty(bad, 0.5)
        except ValueError:
            pass
        else:
            raise AssertionError("set_duty took %r" % bad)
        assert all(p.duty == 0 for p in _PWM.all.values()), bad
    hal.left.set(float("nan"))            # the bridge itself never turns NaN into full PWM
    assert all(p.duty == 0 for p in _PWM.all.values())
