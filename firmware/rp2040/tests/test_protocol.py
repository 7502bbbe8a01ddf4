import protocol as P


def test_crc8_check_value():
    # CRC-8/SMBUS catalogue check value.
    assert P.checksum(b"123456789") == 0xF4
    assert P.checksum("") == 0


def test_frame_format():
    f = P.frame("HB,7")
    assert f.startswith(b"$HB,7*") and f.endswith(b"\r\n") and len(f) == len("$HB,7*XX\r\n")
    cs = int(f[6:8].decode(), 16)
    assert cs == P.checksum(b"HB,7")


def test_receiver_roundtrip_and_lowercase():
    r = P.Receiver(120)
    f = P.frame("FWD,3,100")
    assert r.feed(f) == ["FWD,3,100"]
    assert r.feed(f.lower().replace(b"$fwd", b"$FWD")) == ["FWD,3,100"]
    # Split across reads, LF only, CR only.
    assert r.feed(f[:4]) == []
    assert r.feed(f[4:-2] + b"\n") == ["FWD,3,100"]
    assert r.feed(f[:-2] + b"\r") == ["FWD,3,100"]
    assert r.frames == 4 and r.dropped() == 0


def test_blank_lines_ignored():
    r = P.Receiver()
    assert r.feed(b"\r\n\n  \t \r\n") == []
    assert r.dropped() == 0


def test_each_drop_reason():
    r = P.Receiver(40)
    good = P.frame("HB,1")
    cases = [
        (b"hello there\n", P.NOISE),
        (good[:5] + good, P.TRUNCATED),                # "$HB,1" cut by the next "$"
        (b"$" + b"A" * 60 + b"*00\n", P.OVERSIZE),
        (b"$HB,\x011*00\n", P.BAD_CHAR),
        (b"$HB,1\n", P.BAD_FORMAT),                   # no checksum
        (b"$HB,1*0\n", P.BAD_FORMAT),                 # one digit
        (b"$HB,1*ZZ\n", P.BAD_FORMAT),
        (b"$*00\n", P.BAD_FORMAT),                    # empty body
        (good[:-4] + b"00\r\n" if good[-4:-2] != b"00" else good[:-4] + b"01\r\n",
         P.BAD_CHECKSUM),
    ]
    for data, reason in cases:
        before = dict(r.drops)
        out = r.feed(data)
        for k in P.DROP_REASONS:
            want = before[k] + (1 if k == reason else 0)
            assert r.drops[k] == want, (data, k, r.drops[k], want)
        if reason == P.TRUNCATED:
            assert out == ["HB,1"], out   # the frame after the cut still counts
        else:
            assert out == [], (data, out)


def test_oversize_recovers():
    r = P.Receiver(32)
    assert r.feed(b"$" + b"9" * 500 + P.frame("HB,2")) == ["HB,2"]
    assert r.drops[P.OVERSIZE] == 1


def test_split_body():
    assert P.split_body("FWD,12,100") == ("FWD", 12, ["100"])
    assert P.split_body("hb,1") == ("HB", 1, [])
    for bad, code in (("FWD", "E_FORMAT"), (",1", "E_FORMAT"), ("F1,1", "E_FORMAT"),
                      ("HB,0", "E_SEQ"), ("HB,65536", "E_SEQ"), ("HB,x", "E_SEQ"),
                      ("HB,-1", "E_SEQ"), ("HB,", "E_SEQ")):
        try:
            P.split_body(bad)
        except ValueError as exc:
            assert str(exc) == code, (bad, exc)
        else:
            raise AssertionError("accepted %r" % bad)


def test_parse_number():
    assert P.parse_number("100", -200, 200) == 100.0
    assert P.parse_number("-45.5", -360, 360) == -45.5
    for bad, code in (("inf", "E_ARGS"), ("nan", "E_ARGS"), ("1e3", "E_ARGS"), ("", "E_ARGS"),
                      ("1.2.3", "E_ARGS"), ("--1", "E_ARGS"), ("2001", "E_RANGE"),
                      ("1" * 13, "E_ARGS")):
        try:
            P.parse_number(bad, -2000, 2000)
        except ValueError as exc:
            assert str(exc) == code, (bad, exc)
        else:
            raise AssertionError("accepted %r" % bad)


def test_seq_newer_wraps():
    assert P.seq_newer(2, 1)
    assert not P.seq_newer(1, 2)
    assert not P.seq_newer(5, 5)
    assert P.seq_newer(1, 65535)
    assert P.seq_newer(10, 65530)
    assert not P.seq_newer(65530, 10)
