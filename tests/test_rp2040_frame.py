"""Host-side framing and odometry of the RP2040 link (pure CPython, no firmware)."""
import math

import pytest

from drivers.rp2040 import FirmwareInfo, checksum, frame, odometry, parse_frame

INFO = FirmwareInfo(1, "0.1.0", 1400, 0.0325, 0.12, 0.3)


def test_crc8_catalogue_value_and_frame_roundtrip():
    assert checksum(b"123456789") == 0xF4
    f = frame("FWD,7,100.0")
    assert f.startswith(b"$FWD,7,100.0*") and f.endswith(b"\r\n")
    assert parse_frame(f) == "FWD,7,100.0"
    assert parse_frame(f.replace(b"100", b"010")) is None     # transposition caught


@pytest.mark.parametrize("bad", [b"", b"garbage", b"$ACK,1*00", b"$ACK,1*G0", b"ACK,1*5A",
                                 b"$ACK,1", b"$\x01CK,1*00"])
def test_parse_frame_rejects(bad):
    assert parse_frame(bad) is None


def test_odometry_straight_and_turn():
    n = 1400 / (2 * math.pi * 0.0325) * 0.10
    p = odometry(int(round(n)), int(round(n)), INFO)
    assert p.x == pytest.approx(0.10, abs=2e-4) and p.y == 0 and p.theta == 0
    arc = math.pi / 2 * 0.06 / INFO.metres_per_tick
    p = odometry(-int(round(arc)), int(round(arc)), INFO)
    assert p.theta == pytest.approx(math.pi / 2, abs=0.01)
    assert abs(p.x) < 1e-9 and abs(p.y) < 1e-9
    # A gentle left arc moves forward and to the left.
    p = odometry(600, 700, INFO)
    assert p.x > 0 and p.y > 0 and p.theta > 0


# --- properties and agreement with the firmware's own codec ----------------------------

import json  # noqa: E402
import random  # noqa: E402
import subprocess  # noqa: E402

from hypothesis import given, settings, strategies as st  # noqa: E402

from drivers.sim.firmware_sim import find_micropython  # noqa: E402
from runtime.paths import FIRMWARE_DIR  # noqa: E402

_BODY = st.text(alphabet=[chr(c) for c in range(32, 127) if chr(c) not in "$*"],
                min_size=1, max_size=100)


@given(_BODY)
def test_frame_roundtrip_property(body):
    assert parse_frame(frame(body)) == body


@settings(max_examples=300)
@given(_BODY, st.data())
def test_any_single_byte_change_is_rejected(body, data):
    f = bytearray(frame(body)[:-2])          # without CRLF
    i = data.draw(st.integers(0, len(f) - 1))
    new = data.draw(st.integers(0, 255).filter(lambda b: b != f[i] and b not in (10, 13)))
    # Lower/upper case of a checksum hex digit is the same value: not a corruption.
    if i >= len(f) - 2 and chr(new).upper() == chr(f[i]).upper():
        return
    f[i] = new
    assert parse_frame(bytes(f)) is None


def test_host_and_firmware_codecs_agree():
    rng = random.Random(3)
    alphabet = [chr(c) for c in range(32, 127) if chr(c) not in "$*"]
    bodies = ["".join(rng.choice(alphabet) for _ in range(rng.randrange(1, 100)))
              for _ in range(300)]
    code = ("import json, sys, protocol\n"
            "for b in json.loads(sys.stdin.read()):\n"
            "    sys.stdout.write(protocol.frame(b).decode())\n")
    r = subprocess.run([find_micropython(), "-c", code], input=json.dumps(bodies),
                       capture_output=True, text=True, timeout=60, cwd=FIRMWARE_DIR)
    assert r.returncode == 0, r.stderr
    fw = r.stdout.splitlines()
    assert fw == [frame(b).decode().rstrip("\r\n") for b in bodies]


@pytest.mark.parametrize("body", [
    "DONE,5,done,abc,1,2,ok",          # ticks not a number
    "DONE,5,done,1,2,3.5,ok",          # ms not an integer
    "DONE,5,sideways,1,2,3,ok",        # unknown outcome
    "DONE,5,done,1,2,3,ok,extra",      # wrong field count
    "DONE,5,done,,,,"])
def test_malformed_done_body_is_an_error_result_not_a_raise(body):
    from drivers.rp2040 import Rp2040Link
    from runtime.clock import VirtualClock
    from runtime.config import Rp2040Config
    from runtime.types import Outcome, Primitive
    link = Rp2040Link("/dev/null", Rp2040Config(), VirtualClock())
    link.info = INFO
    r = link._result(Primitive.forward(0.1), body.split(","))
    assert r.outcome is Outcome.ERROR and "malformed DONE" in r.detail, r
    assert r.ticks == (0, 0)
    # Without HELLO geometry too.
    link.info = None
    r = link._result(Primitive.forward(0.1), "DONE,5,done,1,2,3,ok".split(","))
    assert r.outcome is Outcome.ERROR and "geometry" in r.detail


def test_one_odometry_for_sim_and_hardware():
    # rp2040.odometry (firmware ticks) and SimRobot._odom (simulated encoders) are the same
    # runtime.odometry.wheel_odometry: equal for equal wheel travel, heading wrapped.
    from drivers.sim.sim_robot import SimRobot
    from drivers.sim.simple_scenes import room_scene
    from runtime.config import Settings
    from runtime.odometry import wheel_odometry
    s = Settings()
    s.robot.wheel_base, s.robot.wheel_radius = INFO.wheel_base, INFO.wheel_radius
    robot = SimRobot(s, scene=room_scene(depth=4.0, width=4.0), noise=False)
    m = INFO.metres_per_tick
    for tl, tr in ((686, 686), (-647, 647), (300, 900), (-2000, 2000), (5, -700)):
        hw = odometry(tl, tr, INFO)
        sim = robot._odom(tl * m, tr * m)
        assert hw == sim, (tl, tr, hw, sim)
        assert -math.pi <= hw.theta < math.pi
    # Opposite travel of 0.75 turn per wheel around a 0.12 m base: +3pi/2 wraps to -pi/2.
    p = wheel_odometry(-0.75 * math.pi * 0.12, 0.75 * math.pi * 0.12, 0.12)
    assert p.theta == pytest.approx(-0.5 * math.pi)
    with pytest.raises(ValueError):
        wheel_odometry(0.1, 0.1, 0.0)
