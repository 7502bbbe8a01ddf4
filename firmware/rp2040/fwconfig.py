# Firmware configuration: every pin, geometry constant, speed and timing lives here, not in
# the code. On the board this file is copied as-is (edit it before `grip firmware flash`);
# the desktop sim can override keys through the GRIP_FW_CONFIG environment variable (JSON).
# Units: metres, seconds are NOT used here; the firmware works in mm, ms and degrees so the
# numbers read the same as on the wire (PROTOCOL.md).

FW_VERSION = "0.1.0"
PROTOCOL_VERSION = 1
# Compatible revisions of version 1 (PROTOCOL.md "Versions"): 1 = HB/STATUS do not advance
# the sequence number that staleness is judged against; STAT reports lm. 2 = HELLO carries
# the host's session nonce (a new host is a new session whatever its first SEQ).
PROTOCOL_MINOR = 2

DEFAULTS = {
    # --- H-bridge (two channels). mode "dir_pwm": one PWM pin (speed) + one direction pin
    # per motor (TB6612 with IN2 = !IN1, L298N with ENA PWM); "in1_in2": two PWM pins per
    # motor (DRV8833 style: forward PWMs IN1, reverse PWMs IN2).
    "motor_mode": "in1_in2",
    "left_pins": (2, 3),        # (pwm, dir) or (in1, in2)
    "right_pins": (6, 7),
    "left_invert": False,       # motor wired backwards
    "right_invert": True,       # mirrored mounting: forward is the opposite spin
    "pwm_freq_hz": 20000,
    # --- quadrature encoders (pin IRQs, x4 decoding: every edge of A and B counts)
    "left_enc_pins": (10, 11),   # (A, B)
    "right_enc_pins": (12, 13),
    "left_enc_invert": False,
    "right_enc_invert": True,
    "ticks_per_rev": 1400,       # counted ticks per wheel revolution, after x4 decoding
    "wheel_radius_mm": 32.5,
    "wheel_base_mm": 120.0,
    # --- motion profile
    "speed_mm_s": 200.0,         # cruise wheel speed for forward
    "turn_speed_mm_s": 150.0,    # cruise wheel speed for rotations
    "max_speed_mm_s": 400.0,     # fastest speed a FWD/ROT may ask for
    "min_speed_mm_s": 30.0,      # never command slower than this until the target is reached
    "accel_mm_s2": 600.0,        # ramp up / down
    "kp_duty_per_mm": 0.02,      # position-tracking gain (duty per mm of lag)
    "ff_duty_per_mm_s": 0.0019,  # feed-forward duty per mm/s of commanded speed
    "max_duty": 1.0,
    "tolerance_ticks": 3,        # a wheel is at its target within this many ticks
    "coast_ms": 45,              # drive is cut this early (wheel speed x coast_ms to go)
    "settle_ms": 150,            # after both wheels arrive: wait for them to stop
    "max_distance_mm": 2000.0,   # largest FWD accepted
    "max_angle_deg": 360.0,      # largest ROT accepted
    "min_travel_mm": 7.0,        # smaller wheel travel is refused (E_RANGE): below the
                                 # motors' deadband it would only hum until the deadline
    # --- safety
    "watchdog_ms": 300,          # no valid frame for this long while moving: stop
    "session_ms": 3000,          # no valid frame for this long: the session ends
    "stall_ms": 250,             # duty applied, encoder silent this long: stalled
    "stall_min_duty": 0.15,      # below this duty a still wheel is not a stall
    "motion_margin": 3.0,        # a primitive may take this many times its nominal time ...
    "motion_extra_ms": 1500,     # ... plus this, before it fails with outcome timeout
    "control_hz": 100,
    "hw_wdt_ms": 2000,           # hardware watchdog (rp2 only; 0 = off): resets a hung board
    "safe_pin": 22,              # held low at boot: main.py does not start (rp2 only)
    "max_frame": 120,            # longest accepted frame in bytes, "$" to checksum
    "frame_gap_ms": 100,         # a frame whose bytes stop this long is dropped (gap)
    "history": 32,               # sequence numbers remembered for duplicate detection
    # --- simulated HAL (desktop only)
    "sim_free_speed_mm_s": 500.0,   # wheel speed at duty 1.0 with no load
    "sim_tau_ms": 60.0,             # motor + wheel time constant (inertia)
    "sim_deadband": 0.05,           # duty below which the motor does not turn
    "sim_stop_speed_mm_s": 10.0,    # an undriven wheel slower than this stops (friction)
    "sim_time_scale": 1.0,          # simulated time runs this many times faster than real
    "sim_plant": "",                # "host:port" of the world's plant link (UDP), "" = none
    "sim_plant_timeout_ms": 100,    # real ms a control tick waits for the world's answer
}


# Numeric keys and their ranges: (key, low, high, low_inclusive); None = unbounded.
_POSITIVE = ("wheel_radius_mm", "wheel_base_mm", "speed_mm_s", "turn_speed_mm_s",
             "max_speed_mm_s", "min_speed_mm_s", "accel_mm_s2", "kp_duty_per_mm",
             "watchdog_ms", "session_ms", "stall_ms", "settle_ms", "max_distance_mm",
             "max_angle_deg", "pwm_freq_hz", "frame_gap_ms", "sim_free_speed_mm_s",
             "sim_tau_ms", "sim_time_scale", "sim_plant_timeout_ms")
# stall_min_duty above max_duty turns stall detection off.
_NON_NEGATIVE = ("ff_duty_per_mm_s", "tolerance_ticks", "coast_ms", "motion_extra_ms",
                 "hw_wdt_ms", "min_travel_mm", "sim_stop_speed_mm_s", "stall_min_duty")
_INTEGERS = ("ticks_per_rev", "control_hz", "max_frame", "history")


def _number(key, v):
    # bool is an int in Python: True must not pass as 1 tick per revolution.
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v == v) \
            or not -1e30 < v < 1e30:
        raise ValueError("fwconfig %s: got %r, expected a finite number" % (key, v))
    return v


def _check(cfg):
    # Reject nonsense early with the key name: a typo here must not reach the motors, and
    # a non-finite gain would make a NaN duty (which passes every clamp).
    for key in _INTEGERS:
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ValueError("fwconfig %s: got %r, expected an integer > 0" % (key, v))
    for key in _POSITIVE:
        if not _number(key, cfg[key]) > 0:
            raise ValueError("fwconfig %s: got %r, expected a number > 0" % (key, cfg[key]))
    for key in _NON_NEGATIVE:
        if _number(key, cfg[key]) < 0:
            raise ValueError("fwconfig %s: got %r, expected a number >= 0" % (key, cfg[key]))
    if cfg["motor_mode"] not in ("dir_pwm", "in1_in2"):
        raise ValueError("fwconfig motor_mode: got %r, expected 'dir_pwm' or 'in1_in2'"
                         % (cfg["motor_mode"],))
    if not 0 < _number("max_duty", cfg["max_duty"]) <= 1:
        raise ValueError("fwconfig max_duty: got %r, expected 0 < max_duty <= 1"
                         % (cfg["max_duty"],))
    if not 0 <= _number("sim_deadband", cfg["sim_deadband"]) < 1:
        raise ValueError("fwconfig sim_deadband: got %r, expected 0 <= x < 1"
                         % (cfg["sim_deadband"],))
    if _number("motion_margin", cfg["motion_margin"]) < 1:
        raise ValueError("fwconfig motion_margin: got %r, expected a number >= 1"
                         % (cfg["motion_margin"],))
    if cfg["min_speed_mm_s"] > cfg["speed_mm_s"]:
        raise ValueError("fwconfig min_speed_mm_s: got %r, expected <= speed_mm_s (%r)"
                         % (cfg["min_speed_mm_s"], cfg["speed_mm_s"]))
    if cfg["max_frame"] < 32:
        raise ValueError("fwconfig max_frame: got %r, expected >= 32" % (cfg["max_frame"],))


def make(overrides=None):
    """The effective configuration: DEFAULTS with `overrides` (a dict) applied and checked."""
    cfg = dict(DEFAULTS)
    if overrides:
        for key in overrides:
            if key not in DEFAULTS:
                raise ValueError("fwconfig: unknown key %r (known: %s)"
                                 % (key, ", ".join(sorted(DEFAULTS))))
            cfg[key] = overrides[key]
    _check(cfg)
    return cfg
