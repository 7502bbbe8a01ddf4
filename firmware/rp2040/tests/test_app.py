# The real main loop (app.run) on virtual time with a scripted host: boot, session,
# motion, an exception inside the control loop (motors off, reported, loop survives),
# then REPL leaves the loop.
import protocol as P
import app
from vhal import VirtualHal, config


class ScriptPort:
    """Host side: frames to deliver at given virtual times; everything sent is kept."""

    def __init__(self, hal, script):
        self.hal = hal
        self.script = script          # [(t_ms, bytes)], sorted
        self.out = bytearray()
        self.tx_dropped = 0

    def read(self, limit=256):
        data = b""
        while self.script and self.script[0][0] <= self.hal.t:
            data += self.script.pop(0)[1]
        return data

    def send(self, data):
        self.out += data

    def flush(self):
        pass

    def bodies(self):
        r = P.Receiver(512)
        return r.feed(bytes(self.out))


class LoopHal(VirtualHal):
    def __init__(self, cfg, script, fail_at=None):
        VirtualHal.__init__(self, cfg)
        self.port = ScriptPort(self, script)
        self.fail_at = fail_at
        self.duty_at_fail = None

    def wait(self, ms):
        self.t += max(1, int(ms))
        if self.t > 60000:
            raise KeyboardInterrupt   # the script forgot REPL: stop the test loop

    def control_step(self, dt_ms):
        if self.fail_at is not None and self.t >= self.fail_at:
            self.fail_at = None
            self.duty_at_fail = list(self.motors.duty)
            raise ValueError("sensor glitch")
        self.motors.step(dt_ms)


def _hb(t0, t1, seq0):
    return [(t, P.frame("HB,%d" % (seq0 + i))) for i, t in enumerate(range(t0, t1, 100))]


def test_main_loop_fault_stops_motors_and_keeps_serving():
    script = [(0, P.frame("HELLO,10,1")), (20, P.frame("FWD,11,300"))]
    script += _hb(100, 1500, 12)
    script += [(1500, P.frame("STATUS,40")), (1600, P.frame("HELLO,50,1")),
               (1700, P.frame("REPL,51"))]
    hal = LoopHal(config(), script, fail_at=400)
    app.run(hal.cfg, hal)
    bodies = hal.port.bodies()
    assert bodies[0].startswith("EVT,0,BOOT,fw=")
    assert "ACK,11" in bodies
    assert hal.duty_at_fail is not None and hal.duty_at_fail != [0.0, 0.0]  # was driving
    done = [b for b in bodies if b.startswith("DONE,11,")]
    assert done and done[0].startswith("DONE,11,fault,") and done[0].endswith(",ValueError")
    assert "EVT,0,FAULT,ValueError" in bodies
    assert "EVT,0,SESSION_END,fault" in bodies
    # The loop survived: it answered STATUS and a new HELLO, then left on REPL.
    stat = [b for b in bodies if b.startswith("STAT,40,")][0]
    assert "faults=1" in stat and "st=idle" in stat
    assert "ACK,50" in bodies and "ACK,51" in bodies
    assert hal.motors.duty == [0.0, 0.0]


def test_main_loop_watchdog_in_real_loop():
    script = [(0, P.frame("HELLO,1,1")), (10, P.frame("FWD,2,1000")),
              (100, P.frame("HB,3")), (200, P.frame("HB,4")),
              (2000, P.frame("REPL,5"))]
    hal = LoopHal(config(), script)
    app.run(hal.cfg, hal)
    bodies = hal.port.bodies()
    done = [b for b in bodies if b.startswith("DONE,2,")][0]
    f = done.split(",")
    assert f[2] == "aborted" and f[6] == "watchdog", done
    # Last frame at t=200 ms, watchdog 300 ms, control period 10 ms: stopped by ~510 ms.
    assert int(f[5]) <= 200 + 300 + 2 * 10 - 10, done
    assert "ACK,5" in bodies
