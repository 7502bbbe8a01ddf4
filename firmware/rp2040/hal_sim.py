# Simulated HAL for the desktop (MicroPython unix port).
#
# Motor model per wheel: first-order lag from duty to wheel speed (time constant sim_tau_ms,
# free speed sim_free_speed_mm_s at duty 1, no torque below sim_deadband, static friction
# stopping an undriven wheel below sim_stop_speed_mm_s), a quadrature-equivalent tick
# counter, and a hard stall while the world says the wheel is blocked. Time may run faster than real time
# (sim_time_scale) so tests are quick; the firmware only ever sees now_ms().
#
# Plant link (hardware-in-the-loop, DESIGN.md): every control tick the HAL sends the wheel
# travel of that tick to the world over UDP and applies the newest per-wheel blocked flags
# the world sent back. Datagrams (ASCII, one per message):
#   firmware -> world  W,<n>,<t_ms>,<d_left_m>,<d_right_m>,<duty_left>,<duty_right>
#                      E,<t_ms>,<name>,<detail>       (events: BOOT, DONE, WATCHDOG, FAULT)
#   world -> firmware  B,<n>,<blocked_left 0|1>,<blocked_right 0|1>

import math
import socket
import sys
import time

from stdio_port import StdioPort


class SimClock:
    """Monotonic, non-wrapping milliseconds, optionally scaled."""

    def __init__(self, scale):
        self.scale = scale
        self._last = time.ticks_us()
        self._us = 0.0

    def now_ms(self):
        t = time.ticks_us()
        self._us += time.ticks_diff(t, self._last) * self.scale
        self._last = t
        return int(self._us // 1000)


class PlantClient:
    def __init__(self, addr):
        host, _, port = addr.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError("plant link address %r: expected host:port" % (addr,))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(socket.getaddrinfo(host, int(port))[0][-1])
        self.sock.setblocking(False)
        self.n = 0
        self.sent = 0
        self.errors = 0

    def _send(self, text):
        try:
            self.sock.send(text.encode())
            self.sent += 1
        except OSError:
            self.errors += 1     # world not up yet (ECONNREFUSED): keep going

    def exchange(self, t_ms, dl_m, dr_m, duty_l, duty_r):
        """Report this tick's travel; return the newest (bl, br) received, or None."""
        self.n += 1
        self._send("W,%d,%d,%.6f,%.6f,%.3f,%.3f" % (self.n, t_ms, dl_m, dr_m, duty_l, duty_r))
        flags = None
        while True:
            try:
                data = self.sock.recv(64)
            except OSError:
                break
            parts = data.decode().split(",")
            if len(parts) == 4 and parts[0] == "B":
                flags = (parts[2] == "1", parts[3] == "1")
        return flags

    def event(self, t_ms, name, detail):
        self._send("E,%d,%s,%s" % (t_ms, name, detail))


class MotorModel:
    """Two wheels: duty -> speed through a first-order lag; ticks from wheel travel."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.duty = [0.0, 0.0]
        self.speed = [0.0, 0.0]        # mm/s
        self.pos = [0.0, 0.0]          # mm
        self.blocked = [False, False]
        self.mm_per_tick = 2.0 * math.pi * cfg["wheel_radius_mm"] / cfg["ticks_per_rev"]

    def set_duty(self, left, right):
        self.duty[0] = left
        self.duty[1] = right

    def read_ticks(self):
        m = self.mm_per_tick
        return (int(math.floor(self.pos[0] / m)), int(math.floor(self.pos[1] / m)))

    def step(self, dt_ms):
        """Advance by dt_ms; returns this step's travel (left, right) in mm."""
        travel = [0.0, 0.0]
        if dt_ms <= 0:
            return travel
        cfg = self.cfg
        a = 1.0 - math.exp(-dt_ms / cfg["sim_tau_ms"])
        for w in (0, 1):
            if self.blocked[w]:
                self.speed[w] = 0.0
                continue
            d = self.duty[w]
            db = cfg["sim_deadband"]
            if abs(d) <= db:
                target = 0.0      # below the deadband the motor does not overcome friction
            else:
                mag = (abs(d) - db) / (1.0 - db) * cfg["sim_free_speed_mm_s"]
                target = mag if d > 0 else -mag
            self.speed[w] += (target - self.speed[w]) * a
            if target == 0.0 and abs(self.speed[w]) < cfg["sim_stop_speed_mm_s"]:
                self.speed[w] = 0.0   # static friction holds a slow, undriven wheel
            travel[w] = self.speed[w] * dt_ms / 1000.0
            self.pos[w] += travel[w]
        return travel


class SimHal:
    def __init__(self, cfg):
        self.cfg = cfg
        self.clock = SimClock(cfg["sim_time_scale"])
        self.port = StdioPort()
        self.motors = MotorModel(cfg)
        self.plant = PlantClient(cfg["sim_plant"]) if cfg["sim_plant"] else None

    def now_ms(self):
        return self.clock.now_ms()

    def wait(self, sim_ms):
        self.port.wait(int(sim_ms / self.cfg["sim_time_scale"]))

    def set_duty(self, left, right):
        self.motors.set_duty(left, right)

    def read_ticks(self):
        return self.motors.read_ticks()

    def control_step(self, dt_ms):
        """Advance the motor model by dt_ms and exchange with the world."""
        m = self.motors
        travel = m.step(dt_ms)
        if self.plant is not None and dt_ms > 0:
            flags = self.plant.exchange(self.now_ms(), travel[0] / 1000.0, travel[1] / 1000.0,
                                        m.duty[0], m.duty[1])
            if flags is not None:
                m.blocked[0], m.blocked[1] = flags

    def event(self, name, detail):
        if self.plant is not None:
            self.plant.event(self.now_ms(), name, detail)

    def log(self, msg):
        sys.stderr.write("fw %d: %s\n" % (self.now_ms(), msg))

    def feed_hw_watchdog(self):
        pass

    def leave_to_repl(self):
        self.set_duty(0.0, 0.0)     # the unix port simply ends (sim_main.py)
