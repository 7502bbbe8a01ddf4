# Simulated HAL for the desktop (MicroPython unix port).
#
# Motor model per wheel: first-order lag from duty to wheel speed (time constant sim_tau_ms,
# free speed sim_free_speed_mm_s at duty 1, no torque below sim_deadband, static friction
# stopping an undriven wheel below sim_stop_speed_mm_s) and a quadrature-equivalent tick
# counter. Time may run faster than real time (sim_time_scale) so tests are quick; the
# firmware only ever sees now_ms().
#
# Plant link (hardware-in-the-loop, docs/architecture.md; the world side is
# drivers/sim/plant_link.py, whose docstring is the reference for the datagrams). Every
# control tick the HAL sends the travel each wheel's drive turns in that tick (the intended
# travel) with the applied duty:
#   firmware -> world  W,<n>,<t_ms>,<d_left_m>,<d_right_m>,<duty_left>,<duty_right>
#                      E,<t_ms>,<name>,<detail>       (events: BOOT, DONE, WATCHDOG, FAULT,
#                                                       PLANT timeouts)
#   world -> firmware  B,<n>,<blocked_left 0|1>,<blocked_right 0|1>,<moved_left_m>,<moved_right_m>
# The world is authoritative: the HAL waits for the answer to THAT tick (blocking, at most
# sim_plant_timeout_ms of real time, short enough that the main loop still serves the
# serial line and its watchdog) and the encoders count only the travel the world accepted,
# never what the motor model turned on its own. Answers to other ticks are not taken for
# this one. If the world does not answer in time the tick counts no travel (and is counted:
# PlantClient.timeouts, a PLANT event), so a slow or dead world stalls the robot and can
# never make the firmware believe in motion that did not happen; an answer that comes late
# (within PENDING ticks) still counts its accepted travel then, as the world did move the
# robot that far. A held wheel does not turn and its encoder is silent (the controller's
# stall detection fires), but while it is driven the HAL keeps sending the travel its drive
# would make from rest, so the world sees the push and keeps the wheel held until the
# robot backs off, turns away or stops driving.

import math
import select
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


# A tick whose answer timed out still counts the world's answer if it arrives within this
# many ticks; older (or lost) answers count nothing.
PENDING = 64
# Longest accepted wait for one answer (real ms): the main loop must keep serving input.
MAX_TIMEOUT_MS = 500


class PlantClient:
    def __init__(self, addr, timeout_ms=100):
        host, _, port = addr.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError("plant link address %r: expected host:port" % (addr,))
        if not isinstance(timeout_ms, (int, float)) or not 0 < timeout_ms <= MAX_TIMEOUT_MS:
            raise ValueError("fwconfig sim_plant_timeout_ms: got %r, expected a number of "
                             "real ms, 0 < t <= %d" % (timeout_ms, MAX_TIMEOUT_MS))
        self.timeout_ms = int(math.ceil(timeout_ms))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(socket.getaddrinfo(host, int(port))[0][-1])
        self.sock.setblocking(False)
        self._poll = select.poll()
        self._poll.register(self.sock, select.POLLIN)
        self.n = 0
        self.sent = 0
        self.errors = 0
        self.bad = 0                   # malformed answers (dropped)
        self.answered = 0              # ticks answered in time
        self.timeouts = 0              # ticks without an answer in time: no travel counted
        self.late = 0                  # late answers whose travel was counted on arrival
        self.stale = 0                 # answers to ticks settled or never sent (dropped)
        self.newest = 0                # newest tick whose answer set the flags
        self.flags = (False, False)    # whether the world holds each wheel
        self._missing = False          # in a run of timeouts (reported once per run)
        # Ticks that timed out, by n % PENDING, awaiting a late answer.
        self._unanswered = [0] * PENDING

    def _send(self, text):
        try:
            self.sock.send(text.encode())
            self.sent += 1
            return True
        except OSError:
            self.errors += 1     # world not up (ECONNREFUSED): no answer can come
            return False

    def exchange(self, t_ms, dl_m, dr_m, duty_l, duty_r):
        """Send this tick's intended travel and wait for the world's answer to it.

        Returns ([accepted_left_mm, accepted_right_mm], flags): the travel the encoders
        count (this tick's accepted travel plus that of late answers to earlier ticks;
        nothing for this tick if the world did not answer within timeout_ms) and the
        held flags of the newest answered tick."""
        self.n += 1
        n = self.n
        moved = [0.0, 0.0]
        if self._send("W,%d,%d,%.7f,%.7f,%.3f,%.3f" % (n, t_ms, dl_m, dr_m, duty_l, duty_r)):
            deadline = time.ticks_add(time.ticks_ms(), self.timeout_ms)
            while True:
                left = time.ticks_diff(deadline, time.ticks_ms())
                if left <= 0 or not self._poll.poll(left):
                    break
                data = self._recv()
                if data is None:
                    break                  # socket error (world gone): no answer
                if self._take(data, moved, n):
                    self.answered += 1
                    if self._missing:
                        self._missing = False
                        self.event(t_ms, "PLANT", "ANSWERING,n=%d,timeouts=%d"
                                   % (n, self.timeouts))
                    return moved, self.flags
        self.timeouts += 1
        self._unanswered[n % PENDING] = n
        if not self._missing:
            self._missing = True
            sys.stderr.write("plant link: no answer to tick %d within %d ms; counting no "
                             "travel until the world answers (%d timeouts)\n"
                             % (n, self.timeout_ms, self.timeouts))
            self.event(t_ms, "PLANT", "TIMEOUT,n=%d,timeouts=%d" % (n, self.timeouts))
        return moved, self.flags

    def drain(self):
        """Take in answers waiting now (late ones count): [accepted_l_mm, accepted_r_mm]."""
        moved = [0.0, 0.0]
        while True:
            data = self._recv()
            if data is None:
                return moved
            self._take(data, moved, 0)

    def _recv(self):
        try:
            return self.sock.recv(96)
        except OSError:
            return None

    def _take(self, data, moved, n):
        """Count one answer into moved; True if it is the answer to tick n."""
        parsed = parse_answer(data)
        if parsed is None:
            self.bad += 1
            if self.bad == 1:
                sys.stderr.write("plant link: dropped answer %r; expected "
                                 "B,<n>,<0|1>,<0|1>,<moved_l_m>,<moved_r_m>\n" % (data,))
            return False
        an, bl, br, ml, mr = parsed
        slot = an % PENDING
        if an == n and n > 0:
            pass
        elif an > 0 and self._unanswered[slot] == an:
            self._unanswered[slot] = 0     # each tick counted once
            self.late += 1
        else:
            self.stale += 1                # duplicate, long forgotten or never sent
            return False
        moved[0] += ml * 1000.0
        moved[1] += mr * 1000.0
        if an > self.newest:
            self.newest = an
            self.flags = (bl, br)
        return an == n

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
        for d in (left, right):
            if not (d == d and -1e30 < d < 1e30):     # NaN or inf: never a drive command
                self.duty[0] = self.duty[1] = 0.0
                raise ValueError("non-finite duty (%r, %r): motors stopped" % (left, right))
        self.duty[0] = left
        self.duty[1] = right

    def read_ticks(self):
        m = self.mm_per_tick
        return (int(math.floor(self.pos[0] / m)), int(math.floor(self.pos[1] / m)))

    def count(self, left_mm, right_mm):
        """The encoders count this travel."""
        self.pos[0] += left_mm
        self.pos[1] += right_mm

    def _target(self, d):
        db = self.cfg["sim_deadband"]
        if abs(d) <= db:
            return 0.0     # below the deadband the motor does not overcome friction
        mag = (abs(d) - db) / (1.0 - db) * self.cfg["sim_free_speed_mm_s"]
        return mag if d > 0 else -mag

    def drive(self, dt_ms):
        """Advance the wheel speeds by dt_ms, counting nothing; returns (intended, turned)
        travel per wheel in mm.

        intended: what the drive turns the wheel by if nothing holds it (for a held wheel,
        what it would turn from rest: the push the world has to resist); turned: what the
        wheel turns by itself (zero for a held wheel, which stands still)."""
        intended = [0.0, 0.0]
        turned = [0.0, 0.0]
        if dt_ms <= 0:
            return intended, turned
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
            intended[w] = turned[w] = self.speed[w] * dt_ms / 1000.0
        return intended, turned

    def step(self, dt_ms):
        """Free running (no world): the encoders count what the wheels turned."""
        intended, turned = self.drive(dt_ms)
        self.count(turned[0], turned[1])
        return intended, turned


def plant_step(motors, plant, dt_ms, t_ms):
    """One control tick through the world: advance the motors by dt_ms, send the tick's
    intended travel, wait for the world's answer and count only what it accepted; the
    answer's held flags apply from the next tick on. dt_ms <= 0 only takes in late answers."""
    if dt_ms <= 0:
        moved = plant.drain()
    else:
        intended, _ = motors.drive(dt_ms)
        moved, _ = plant.exchange(t_ms, intended[0] / 1000.0, intended[1] / 1000.0,
                                  motors.duty[0], motors.duty[1])
    motors.count(moved[0], moved[1])
    motors.blocked[0], motors.blocked[1] = plant.flags


class SimHal:
    def __init__(self, cfg):
        self.cfg = cfg
        self.clock = SimClock(cfg["sim_time_scale"])
        self.port = StdioPort()
        self.motors = MotorModel(cfg)
        self.plant = (PlantClient(cfg["sim_plant"], cfg["sim_plant_timeout_ms"])
                      if cfg["sim_plant"] else None)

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
