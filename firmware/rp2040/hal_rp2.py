# RP2040 HAL: H-bridge PWM, quadrature encoders on pin IRQs, hardware watchdog.
# Pins and polarities come from fwconfig (never literals here). Power-on state: every
# bridge input low (motors free, not driven) before anything else runs.

import time
from array import array

import machine
from machine import Pin, PWM

from stdio_port import StdioPort

# Quadrature x4 decoding: index (previous AB << 2) | current AB -> step (-1, 0, +1).
# Invalid double transitions (both channels changed: a missed edge) count 0.
_QDEC = array("b", [0, -1, 1, 0, 1, 0, 0, -1, -1, 0, 0, 1, 0, 1, -1, 0])
_DUTY_FULL = 65535


def _finite(x):
    return x == x and -1e30 < x < 1e30     # NaN fails x == x; inf fails the bounds


class _Encoder:
    def __init__(self, pins, invert):
        self.a = Pin(pins[0], Pin.IN, Pin.PULL_UP)
        self.b = Pin(pins[1], Pin.IN, Pin.PULL_UP)
        self.state = array("i", [(self.a.value() << 1) | self.b.value(), 0])
        self.sign = -1 if invert else 1
        trig = Pin.IRQ_RISING | Pin.IRQ_FALLING
        # hard IRQs: no heap allocation and no scheduling latency on every edge.
        self.a.irq(self._edge, trig, hard=True)
        self.b.irq(self._edge, trig, hard=True)

    def _edge(self, _pin):
        st = self.state
        cur = (self.a.value() << 1) | self.b.value()
        st[1] += _QDEC[(st[0] << 2) | cur]
        st[0] = cur

    def ticks(self):
        return self.sign * self.state[1]


class _Bridge:
    """One H-bridge channel: dir_pwm (PWM + direction pin) or in1_in2 (two PWMs)."""

    def __init__(self, mode, pins, invert, freq):
        self.mode = mode
        self.sign = -1 if invert else 1
        if mode == "dir_pwm":
            self.pwm = PWM(Pin(pins[0], Pin.OUT, value=0))
            self.pwm.freq(freq)
            self.pwm.duty_u16(0)
            self.dir = Pin(pins[1], Pin.OUT, value=0)
        else:
            self.in1 = PWM(Pin(pins[0], Pin.OUT, value=0))
            self.in2 = PWM(Pin(pins[1], Pin.OUT, value=0))
            for p in (self.in1, self.in2):
                p.freq(freq)
                p.duty_u16(0)

    def set(self, duty):
        if not _finite(duty):
            duty = 0.0    # min(1.0, abs(nan)) is 1.0: a NaN would be full PWM
        duty *= self.sign
        mag = int(min(1.0, abs(duty)) * _DUTY_FULL)
        if self.mode == "dir_pwm":
            self.dir.value(1 if duty < 0 else 0)
            self.pwm.duty_u16(mag)
        elif duty >= 0:
            self.in2.duty_u16(0)
            self.in1.duty_u16(mag)
        else:
            self.in1.duty_u16(0)
            self.in2.duty_u16(mag)


class Rp2Hal:
    def __init__(self, cfg):
        self.cfg = cfg
        f = cfg["pwm_freq_hz"]
        self.left = _Bridge(cfg["motor_mode"], cfg["left_pins"], cfg["left_invert"], f)
        self.right = _Bridge(cfg["motor_mode"], cfg["right_pins"], cfg["right_invert"], f)
        self.enc_l = _Encoder(cfg["left_enc_pins"], cfg["left_enc_invert"])
        self.enc_r = _Encoder(cfg["right_enc_pins"], cfg["right_enc_invert"])
        self.port = StdioPort()
        self._last = time.ticks_ms()
        self._ms = 0
        self.wdt = machine.WDT(timeout=cfg["hw_wdt_ms"]) if cfg["hw_wdt_ms"] else None

    def now_ms(self):
        t = time.ticks_ms()
        self._ms += time.ticks_diff(t, self._last)
        self._last = t
        return self._ms

    def wait(self, ms):
        self.port.wait(int(ms))

    def set_duty(self, left, right):
        if not (_finite(left) and _finite(right)):
            self.left.set(0.0)
            self.right.set(0.0)
            raise ValueError("non-finite duty (%r, %r): motors stopped" % (left, right))
        self.left.set(left)
        self.right.set(right)

    def read_ticks(self):
        return (self.enc_l.ticks(), self.enc_r.ticks())

    def control_step(self, dt_ms):
        if self.wdt is not None:
            self.wdt.feed()

    def event(self, name, detail):
        pass      # stdout is the protocol; events go to the host as EVT frames

    def log(self, msg):
        pass

    def feed_hw_watchdog(self):
        if self.wdt is not None:
            self.wdt.feed()

    def leave_to_repl(self):
        """After REPL: the RP2040's WDT cannot be stopped once started, and would reset
        the board in the middle of a flash. Leave a flag for main.py and reset now: the
        board comes back at the prompt with the WDT never started."""
        self.set_duty(0.0, 0.0)
        if self.wdt is None:
            return
        with open(SAFE_FLAG, "w") as fh:
            fh.write("repl requested\n")
        machine.reset()


SAFE_FLAG = "grip_safe.flag"
