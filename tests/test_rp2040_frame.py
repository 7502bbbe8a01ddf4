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
