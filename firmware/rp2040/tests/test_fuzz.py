# Fuzz the receiver + dispatcher inside MicroPython: many thousands of random, truncated,
# corrupted, oversized and wrong-checksum frames into an OPEN session (the worst case)
# must produce no motion, no exception, and counters that account for every segment.
import random
import protocol as P
from vhal import Rig

N_ITEMS = 30000
MOTIONS = ("FWD,%d,100", "ROT,%d,90", "FWD,%d,-250", "ROT,%d,-45.5", "FWD,%d,10,150")
KNOWN = ("HELLO", "HB", "FWD", "ROT", "STOP", "STATUS", "BYE", "REPL")
PRINTABLE = bytes(c for c in range(32, 127) if c not in (36, 42))   # no "$" or "*"


def rbytes(n, pool=None):
    out = bytearray()
    for _ in range(n):
        if pool is None:
            c = random.getrandbits(8)
            while c in (10, 13, 36):
                c = random.getrandbits(8)
        else:
            c = pool[random.getrandbits(16) % len(pool)]
        out.append(c)
    return out


def valid_motion(seq):
    return P.frame(MOTIONS[random.getrandbits(8) % len(MOTIONS)] % seq)[:-2]  # no CRLF


def gen(seq, max_frame):
    """(bytes, {reason: count}, n_valid_frames)."""
    k = random.getrandbits(8) % 8
    f = valid_motion(seq)
    if k == 0:   # line noise, binary included
        b = rbytes(1 + random.getrandbits(6))
        if not any(c not in (32, 9) for c in b):
            b.append(65)
        return bytes(b) + b"\n", {P.NOISE: 1}, 0
    if k == 1:   # truncated at the line end
        return f[:1 + random.getrandbits(8) % (len(f) - 2)] + b"\n", {P.BAD_FORMAT: 1}, 0
    if k == 2:   # truncated by the next frame, which has a wrong checksum
        cut = f[:1 + random.getrandbits(8) % (len(f) - 1)]
        g = valid_motion(seq)
        good = int(g[-2:].decode(), 16)
        g = g[:-2] + ("%02X" % ((good + 1 + random.getrandbits(7)) % 256)).encode()
        return cut + g + b"\r\n", {P.TRUNCATED: 1, P.BAD_CHECKSUM: 1}, 0
    if k == 3:   # body bytes substituted, checksum kept
        body = bytearray(f[1:-3])
        for _ in range(1 + random.getrandbits(2) % 3):
            i = random.getrandbits(8) % len(body)
            c = random.getrandbits(8)
            while c in (10, 13, 36) or c == body[i]:
                c = random.getrandbits(8)
            body[i] = c
        data = b"$" + bytes(body) + f[-3:]
        if any(c < 32 or c > 126 for c in body):
            reason = P.BAD_CHAR
        elif body.find(b"*") >= 0:
            reason = P.BAD_FORMAT
        elif P.checksum(bytes(body)) == int(f[-2:].decode(), 16):
            return gen(seq, max_frame)       # corruption the CRC cannot see: re-roll
        else:
            reason = P.BAD_CHECKSUM
        return data + b"\n", {reason: 1}, 0
    if k == 4:   # oversized
        return b"$" + bytes(rbytes(max_frame + random.getrandbits(7), PRINTABLE)) + b"*00\n", \
            {P.OVERSIZE: 1}, 0
    if k == 5:   # checksum not hex
        return f[:-2] + b"G" + f[-1:] + b"\n", {P.BAD_FORMAT: 1}, 0
    if k == 6:   # well-framed garbage body with a correct checksum: parsed, then refused
        body = bytes(rbytes(1 + random.getrandbits(5), PRINTABLE))
        if body.split(b",")[0].upper().decode() in KNOWN:
            body = b"X" + body
        return P.frame(body), {}, 1
    # k == 7: well-formed motion frames with bad arguments
    bad = ("FWD,%d,1e9", "ROT,%d,inf", "FWD,%d,99999", "ROT,%d,nan", "FWD,%d,",
           "ROT,%d,1,2,3", "FWD,%d,0x10")
    return P.frame(bad[random.getrandbits(8) % len(bad)] % seq), {}, 1


def test_fuzz_no_motion_counters_account():
    random.seed(4)
    rig = Rig()
    rx = P.Receiver(rig.cfg["max_frame"])
    rig.hello(1)
    seq = 2
    want = {}
    for r in P.DROP_REASONS:
        want[r] = 0
    valid = 0
    naks0 = rig.disp.c["nak"]
    for i in range(N_ITEMS):
        data, reasons, nvalid = gen(seq, rig.cfg["max_frame"])
        seq += 1
        for r in reasons:
            want[r] += reasons[r]
        valid += nvalid
        # Feed in random chunk sizes, as a serial line delivers it.
        j = 0
        while j < len(data):
            n = 1 + random.getrandbits(5)
            for body in rx.feed(data[j:j + n]):
                rig.disp.handle(body, rig.hal.t)
            j += n
        if i % 50 == 0:     # a live host: heartbeats keep the session open
            for body in rx.feed(P.frame("HB,%d" % seq)):
                rig.disp.handle(body, rig.hal.t)
            seq += 1
            valid += 1
            rig.step(10)
        assert rig.hal.nonzero_duty == 0, (i, data)
        del rig.sent[:]
    assert rig.hal.motors.read_ticks() == (0, 0)
    assert rig.disp.c["motions"] == 0
    for r in P.DROP_REASONS:
        assert rx.drops[r] == want[r], (r, rx.drops[r], want[r])
    assert rx.frames == valid, (rx.frames, valid)
    n_hb = (N_ITEMS + 49) // 50
    assert rig.disp.c["nak"] - naks0 == valid - n_hb, (rig.disp.c["nak"], valid, n_hb)
    assert rx.dropped() > N_ITEMS * 0.6
    print("     fuzz: %d items, %d frames parsed, drops %r" % (N_ITEMS, rx.frames, rx.drops))
    # Still alive and obedient afterwards: a real command runs.
    assert rig.disp.session
    rig.cmd("FWD,%d,50" % seq)
    d = rig.run_until_done(seq)
    assert d[2] == "done", d
