# Closed-loop execution of one motion primitive on encoder ticks.
#
# Both wheels track one ramped setpoint s(t) (mm along the wheel's path): duty =
# feed-forward(v) + kp * (s - wheel travel). Tracking a shared setpoint keeps the wheels
# in step (straight lines, turns on the spot) without a separate heading loop. The ramp
# is a trapezoid: accelerate at accel, cruise, and brake so that v = sqrt(2 a d_left).

import math

# Encoder counters are 32-bit on the board (hal_rp2) and wrap; every tick difference goes
# through tick_diff, which is right across the wrap for any motion under 2**31 ticks.
_WRAP = 1 << 32
_HALF = 1 << 31


def tick_diff(a, b):
    """a - b for counts of a 32-bit counter (signed result in -2**31 .. 2**31 - 1)."""
    return (a - b + _HALF) % _WRAP - _HALF


def _finite(x):
    return x == x and -1e30 < x < 1e30     # NaN fails x == x; inf fails the bounds


DONE = "done"
STALLED = "stalled"
BLOCKED = "blocked"
ABORTED = "aborted"
TIMEOUT = "timeout"
FAULT = "fault"


class Ramp:
    """Trapezoidal speed profile over a distance (mm); step(dt) -> (s, v)."""

    def __init__(self, distance, cruise, accel, v_min):
        self.d = distance
        self.cruise = cruise
        self.accel = accel
        self.v_min = min(v_min, cruise)
        self.s = 0.0
        self.v = 0.0

    def step(self, dt_s):
        if self.s >= self.d:
            self.v = 0.0
            return self.s, 0.0
        v = self.v + self.accel * dt_s
        if v > self.cruise:
            v = self.cruise
        brake = math.sqrt(2.0 * self.accel * (self.d - self.s))
        if v > brake:
            v = brake
        if v < self.v_min:
            v = self.v_min
        self.v = v
        self.s += v * dt_s
        if self.s > self.d:
            self.s = self.d
        return self.s, v

    def nominal_ms(self):
        """Duration of the ideal profile (used for the motion timeout)."""
        t_acc = self.cruise / self.accel
        d_acc = self.cruise * t_acc   # accelerate + brake distance together
        if d_acc >= self.d:           # triangle: never reaches cruise
            return int(2000.0 * math.sqrt(self.d / self.accel))
        return int(1000.0 * (2.0 * t_acc + (self.d - d_acc) / self.cruise))


class Motion:
    def __init__(self, seq, kind, sign_l, sign_r, ramp, start_l, start_r, now_ms, deadline_ms):
        self.seq = seq
        self.kind = kind
        self.sign = (sign_l, sign_r)
        self.ramp = ramp
        self.start = (start_l, start_r)
        self.t0 = now_ms
        self.deadline = deadline_ms
        self.arrived = [False, False]
        self.settle_from = None
        self.last_ticks = [start_l, start_r]
        self.last_change = [now_ms, now_ms]
        self.prev = [start_l, start_r]
        self.vel = [0.0, 0.0]          # measured wheel speed, mm/s, filtered


class Controller:
    """Runs at most one primitive; every exit path leaves the motors at zero duty."""

    def __init__(self, cfg, hal):
        self.cfg = cfg
        self.hal = hal
        self.mm_per_tick = 2.0 * math.pi * cfg["wheel_radius_mm"] / cfg["ticks_per_rev"]
        self.active = None
        self.duty = [0.0, 0.0]

    def busy(self):
        return self.active is not None

    def travel_mm(self, kind, amount):
        """Wheel travel (mm) of FWD amount mm or ROT amount degrees."""
        if kind == "FWD":
            return abs(amount)
        return abs(math.radians(amount)) * self.cfg["wheel_base_mm"] / 2.0

    def start(self, seq, kind, amount, speed, now_ms):
        """Begin FWD (amount mm, signed) or ROT (amount degrees, CCW positive)."""
        cfg = self.cfg
        dist = self.travel_mm(kind, amount)
        if kind == "FWD":
            s = 1 if amount >= 0 else -1
            sign_l, sign_r = s, s
            cruise = speed or cfg["speed_mm_s"]
        else:
            s = 1 if amount >= 0 else -1
            sign_l, sign_r = -s, s     # CCW: left wheel back, right wheel forward
            cruise = speed or cfg["turn_speed_mm_s"]
        ramp = Ramp(dist, cruise, cfg["accel_mm_s2"], cfg["min_speed_mm_s"])
        tl, tr = self.hal.read_ticks()
        deadline = now_ms + int(cfg["motion_margin"] * ramp.nominal_ms()) + cfg["motion_extra_ms"]
        self.active = Motion(seq, kind, sign_l, sign_r, ramp, tl, tr, now_ms, deadline)
        return ramp.nominal_ms()

    def _finish(self, outcome, reason, now_ms):
        self.halt()
        m = self.active
        self.active = None
        tl, tr = self.hal.read_ticks()
        return (m.seq, outcome, reason, tick_diff(tl, m.start[0]), tick_diff(tr, m.start[1]),
                now_ms - m.t0)

    def halt(self):
        self.duty[0] = 0.0
        self.duty[1] = 0.0
        self.hal.set_duty(0.0, 0.0)

    def abort(self, reason, now_ms):
        """Stop now; the result of the running primitive (or None when idle)."""
        if self.active is None:
            self.halt()
            return None
        return self._finish(ABORTED, reason, now_ms)

    def step(self, now_ms, dt_ms):
        """One control period. Returns a result tuple when the primitive ends, else None."""
        m = self.active
        if m is None:
            return None
        cfg = self.cfg
        ticks = self.hal.read_ticks()
        for w in (0, 1):
            if ticks[w] != m.last_ticks[w]:
                m.last_ticks[w] = ticks[w]
                m.last_change[w] = now_ms
        if now_ms > m.deadline:
            return self._finish(TIMEOUT, "deadline", now_ms)
        # Stall: a wheel that is driven but whose encoder stays silent.
        stalled = [False, False]
        for w in (0, 1):
            if (not m.arrived[w] and abs(self.duty[w]) >= cfg["stall_min_duty"]
                    and now_ms - m.last_change[w] > cfg["stall_ms"]):
                stalled[w] = True
        if stalled[0] or stalled[1]:
            if stalled[0] and stalled[1]:
                return self._finish(BLOCKED, "both", now_ms)
            return self._finish(STALLED, "left" if stalled[0] else "right", now_ms)
        s, v = m.ramp.step(dt_ms / 1000.0)
        tol = cfg["tolerance_ticks"] * self.mm_per_tick
        coast_s = cfg["coast_ms"] / 1000.0
        duty = [0.0, 0.0]
        for w in (0, 1):
            travel = m.sign[w] * tick_diff(ticks[w], m.start[w]) * self.mm_per_tick
            if dt_ms > 0:
                inst = m.sign[w] * tick_diff(ticks[w], m.prev[w]) * self.mm_per_tick * 1000.0 / dt_ms
                m.vel[w] += 0.5 * (inst - m.vel[w])
            m.prev[w] = ticks[w]
            # Cut the drive early by the distance the wheel will coast (inertia).
            if travel + max(0.0, m.vel[w]) * coast_s >= m.ramp.d - tol:
                m.arrived[w] = True
            if m.arrived[w]:
                continue
            d = cfg["ff_duty_per_mm_s"] * v + cfg["kp_duty_per_mm"] * (s - travel)
            if not _finite(d):
                # A NaN passes every clamp below (and min(1.0, nan) is 1.0: full PWM).
                return self._finish(FAULT, "duty", now_ms)
            lim = cfg["max_duty"]
            if d > lim:
                d = lim
            elif d < -lim:
                d = -lim
            duty[w] = m.sign[w] * d
        self.duty[0], self.duty[1] = duty[0], duty[1]
        self.hal.set_duty(duty[0], duty[1])
        if m.arrived[0] and m.arrived[1]:
            # Both at target: wait for the wheels to coast to a stop so the reported
            # ticks are the final ones.
            if m.settle_from is None:
                m.settle_from = now_ms
            quiet = now_ms - m.last_change[0] >= 40 and now_ms - m.last_change[1] >= 40
            if quiet or now_ms - m.settle_from >= cfg["settle_ms"]:
                return self._finish(DONE, "ok", now_ms)
        return None
