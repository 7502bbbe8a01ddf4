# A HAL on virtual time for the firmware's unit tests: the real motor model from hal_sim,
# milliseconds that only move when the test steps them, and a record of every duty.
from hal_sim import MotorModel
import fwconfig


class VirtualHal:
    def __init__(self, cfg):
        self.cfg = cfg
        self.motors = MotorModel(cfg)
        self.t = 0
        self.events = []
        self.nonzero_duty = 0      # set_duty calls with any wheel driven
        self.raise_in_step = None  # exception to raise from control_step (fault tests)

    def now_ms(self):
        return self.t

    def set_duty(self, left, right):
        if left != 0.0 or right != 0.0:
            self.nonzero_duty += 1
        self.motors.set_duty(left, right)

    def read_ticks(self):
        return self.motors.read_ticks()

    def control_step(self, dt_ms):
        if self.raise_in_step is not None:
            raise self.raise_in_step
        self.motors.step(dt_ms)

    def event(self, name, detail):
        self.events.append((name, detail))

    def log(self, msg):
        pass

    def feed_hw_watchdog(self):
        pass


def config(**kw):
    return fwconfig.make(kw)


class Rig:
    """Dispatcher + virtual HAL + a list of sent bodies; step() runs control periods."""

    def __init__(self, **kw):
        from dispatcher import Dispatcher
        self.cfg = config(**kw)
        self.hal = VirtualHal(self.cfg)
        self.sent = []
        self.disp = Dispatcher(self.cfg, self.hal, self.sent.append)

    def cmd(self, body):
        self.disp.handle(body, self.hal.t)

    def step(self, ms, period=10, heartbeat=True):
        end = self.hal.t + ms
        while self.hal.t < end:
            self.hal.t += period
            self.hal.control_step(period)
            if heartbeat and self.hal.t % 100 == 0:
                self.disp.wd.feed(self.hal.t)
            self.disp.tick(self.hal.t, period)

    def run_until_done(self, seq, limit_ms=10000, heartbeat=True):
        for _ in range(limit_ms // 10):
            d = self.done(seq)
            if d is not None:
                return d
            self.step(10, heartbeat=heartbeat)
        raise AssertionError("no DONE for %d within %d ms; sent %r" % (seq, limit_ms,
                                                                          self.sent[-5:]))

    def done(self, seq):
        for b in self.sent:
            f = b.split(",")
            if f[0] == "DONE" and int(f[1]) == seq:
                return f
        return None

    def last(self, kind):
        for b in reversed(self.sent):
            if b.split(",")[0] == kind:
                return b
        return None

    def hello(self, seq=1):
        self.cmd("HELLO,%d,1" % seq)
        assert self.sent[-2] == "ACK,%d" % seq, self.sent
