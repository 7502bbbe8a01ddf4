# Simulated HAL for the desktop (MicroPython unix port).
#
# Motor model per wheel: first-order lag from duty to wheel speed (time constant sim_tau_ms,
# free speed sim_free_speed_mm_s at duty 1, no torque below sim_deadband, static friction
# stopping an undriven wheel below sim_stop_speed_mm_s) and a quadrature-equivalent tick
# counter. Time may run faster than real time (sim_time_scale) so tests are quick; the
# firmware only ever sees now_ms().
#
# Plant link (hardware-in-the-loop, DESIGN.md; the world side is drivers/sim/plant_link.py,
# whose docstring is the reference for the datagrams). Every control tick the HAL sends the
# travel each wheel's drive turns in that tick (the intended travel) with the applied duty:
#   firmware -> world  W,<n>,<t_ms>,<d_left_m>,<d_right_m>,<duty_left>,<duty_right>
#                      E,<t_ms>,<name>,<detail>       (events: BOOT, DONE, WATCHDOG, FAULT)
#   world -> firmware  B,<n>,<blocked_left 0|1>,<blocked_right 0|1>,<moved_left_m>,<moved_right_m>
# The world moves the robot, answers tick n with the travel it accepted and whether each
# wheel is held. The encoders count a free wheel's travel at once (no link latency in the
# loop) and the correction (accepted - counted) when the answer arrives, so they end up
# counting exactly the travel the world accepted. A held wheel does not turn and its
# encoder is silent (the controller's stall detection fires), but while it is driven the
# HAL keeps sending the travel its drive would make from rest, so the world sees the push
# and keeps the wheel held until the robot backs off, turns away or stops driving.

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


# How many ticks' counted travel wait for the world's answer; an answer older than this
# (or lost) leaves what the encoders counted as it was.
PENDING = 64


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
        self.bad = 0                   # malformed answers (dropped)
        self.newest = 0                # newest tick whose answer set the flags
        # Ring of (n, counted_left_mm, counted_right_mm) awaiting the world's answer.
        self.pending = [(0, 0.0, 0.0)] * PENDING

    def _send(self, text):
        try:
            self.sock.send(text.encode())
            self.sent += 1
        except OSError:
            self.errors += 1     # world not up yet (ECONNREFUSED): keep going

    def send_tick(self, t_ms, dl_m, dr_m, duty_l, duty_r, counted_l_mm, counted_r_mm):
        """Report this tick's intended travel; remember what the encoders counted of it."""
        self.n += 1
        self.pending[self.n % PENDING] = (self.n, counted_l_mm, counted_r_mm)
        self._send("W,%d,%d,%.7f,%.7f,%.3f,%.3f" % (self.n, t_ms, dl_m, dr_m, duty_l, duty_r))

    def poll(self):
        """Drain the world's answers: ([corr_left_mm, corr_right_mm], newest flags or None).

        The corrections (accepted - counted, per answered tick) make the encoders count
        what the world accepted; the flags are those of the newest tick answered."""
        corr = [0.0, 0.0]
        flags = None
        while True:
            try:
                data = self.sock.recv(96)
            except OSError:
                break
            parsed = parse_answer(data)
            if parsed is None:
                self.bad += 1
                if self.bad == 1:
                    sys.stderr.write("plant link: dropped answer %r; expected "
                                     "B,<n>,<0|1>,<0|1>,<moved_l_m>,<moved_r_m>\n" % (data,))
                continue
            n, bl, br, ml, mr = parsed
            slot = self.pending[n % PENDING]
            if slot[0] == n:
                corr[0] += ml * 1000.0 - slot[1]
                corr[1] += mr * 1000.0 - slot[2]
                self.pending[n % PENDING] = (0, 0.0, 0.0)   # each tick corrected once
            if n > self.newest:
                self.newest = n
                flags = (bl, br)
        return corr, flags

    def event(self, t_ms, name, detail):
        self._send("E,%d,%s,%s" % (t_ms, name, detail))


def parse_answer(data):
    """B,<n>,<0|1>,<0|1>,<moved_l_m>,<moved_r_m> -> (n, bl, br, ml, mr), or None."""
    try:
        parts = data.decode().split(",")
        if len(parts) != 6 or parts[0] != "B" or parts[2] not in ("0", "1") \
                or parts[3] not in ("0", "1"):
            return None
        ml, mr = float(parts[4]), float(parts[5])
        if not (abs(ml) < 1.0 and abs(mr) < 1.0):    # also rejects nan / inf
            return None
        return int(parts[1]), parts[2] == "1", parts[3] == "1", ml, mr
    except (ValueError, UnicodeError):
        return None


class MotorModel:
    """Two wheels: duty -> speed through a first-order lag; ticks from counted travel."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.duty = [0.0, 0.0]
        self.speed = [0.0, 0.0]        # mm/s
        self.pos = [0.0, 0.0]          # mm the encoders counted
        self.blocked = [False, False]  # the world holds the wheel
        self.mm_per_tick = 2.0 * math.pi * cfg["wheel_radius_mm"] / cfg["ticks_per_rev"]

    def set_duty(self, left, right):
        self.duty[0] = left
        self.duty[1] = right

    def read_ticks(self):
        m = self.mm_per_tick
        return (int(math.floor(self.pos[0] / m)), int(math.floor(self.pos[1] / m)))

    def correct(self, left_mm, right_mm):
        """The world accepted a different travel than the encoders counted."""
        self.pos[0] += left_mm
        self.pos[1] += right_mm

    def _target(self, d):
        db = self.cfg["sim_deadband"]
        if abs(d) <= db:
            return 0.0     # below the deadband the motor does not overcome friction
        mag = (abs(d) - db) / (1.0 - db) * self.cfg["sim_free_speed_mm_s"]
        return mag if d > 0 else -mag

    def step(self, dt_ms):
        """Advance by dt_ms; returns (intended, counted) travel per wheel in mm.

        intended: what the drive turns the wheel by if nothing holds it (for a held wheel,
        what it would turn from rest: the push the world has to resist); counted: what
        the encoders counted (zero for a held wheel, which stands still)."""
        intended = [0.0, 0.0]
        counted = [0.0, 0.0]
        if dt_ms <= 0:
            return intended, counted
        cfg = self.cfg
        a = 1.0 - math.exp(-dt_ms / cfg["sim_tau_ms"])
        for w in (0, 1):
            target = self._target(self.duty[w])
            if self.blocked[w]:
                self.speed[w] = 0.0
                intended[w] = target * a * dt_ms / 1000.0
                continue
            self.speed[w] += (target - self.speed[w]) * a
            if target == 0.0 and abs(self.speed[w]) < cfg["sim_stop_speed_mm_s"]:
                self.speed[w] = 0.0   # static friction holds a slow, undriven wheel
            intended[w] = counted[w] = self.speed[w] * dt_ms / 1000.0
            self.pos[w] += counted[w]
        return intended, counted


def plant_step(motors, plant, dt_ms, t_ms):
    """One control tick through the world: take in its answers (encoder corrections, held
    wheels), advance the motors by dt_ms, report the tick's intended travel."""
    corr, flags = plant.poll()
    motors.correct(corr[0], corr[1])
    if flags is not None:
        motors.blocked[0], motors.blocked[1] = flags
    if dt_ms > 0:
        intended, counted = motors.step(dt_ms)
        plant.send_tick(t_ms, intended[0] / 1000.0, intended[1] / 1000.0,
                        motors.duty[0], motors.duty[1], counted[0], counted[1])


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
        """Advance the motor model by dt_ms (closing the loop through the world, if any)."""
        if self.plant is None:
            self.motors.step(dt_ms)
        else:
            plant_step(self.motors, self.plant, dt_ms, self.now_ms())

    def event(self, name, detail):
        if self.plant is not None:
            self.plant.event(self.now_ms(), name, detail)

    def log(self, msg):
        sys.stderr.write("fw %d: %s\n" % (self.now_ms(), msg))

    def feed_hw_watchdog(self):
        pass

    def leave_to_repl(self):
        self.set_duty(0.0, 0.0)     # the unix port simply ends (sim_main.py)
