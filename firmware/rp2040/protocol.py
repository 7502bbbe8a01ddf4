# Wire protocol v1 framing (see PROTOCOL.md): "$BODY*CS" + CR and/or LF, CS = CRC-8 of the
# BODY bytes as two hex digits, BODY = comma-separated ASCII fields "TYPE,SEQ,ARG...".
# NMEA's framing, but CRC-8 (SMBus: poly 0x07, init 0) instead of NMEA's XOR: XOR cannot
# see swapped characters, and "FWD,7,100" -> "FWD,7,010" must never pass.
# The receiver never trusts a byte it cannot account for: every segment of input that is
# not a well-formed frame is dropped and counted under exactly one reason.

_HEX = b"0123456789ABCDEF"

# Drop reasons (counter names; PROTOCOL.md "Counters").
NOISE = "noise"          # bytes outside a frame (no "$" before the line end)
TRUNCATED = "truncated"  # a frame cut short by the next "$"
OVERSIZE = "oversize"    # longer than max_frame
BAD_CHAR = "bad_char"    # a byte outside printable ASCII inside a frame
BAD_FORMAT = "bad_format"  # no "*", checksum not two hex digits, empty body/fields
BAD_CHECKSUM = "bad_checksum"
GAP = "gap"              # a frame whose bytes stopped for gap_ms (the rest never came)
DROP_REASONS = (NOISE, TRUNCATED, OVERSIZE, BAD_CHAR, BAD_FORMAT, BAD_CHECKSUM, GAP)


def _crc_table():
    t = bytearray(256)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        t[i] = c
    return bytes(t)


_CRC = _crc_table()


def checksum(body):
    """CRC-8/SMBUS of `body` (bytes or str); checksum(b"123456789") == 0xF4."""
    if isinstance(body, str):
        body = body.encode()
    c = 0
    t = _CRC
    for b in body:
        c = t[c ^ b]
    return c


def frame(body):
    """The wire bytes for a BODY string: b"$BODY*CS\\r\\n"."""
    b = body.encode() if isinstance(body, str) else bytes(body)
    c = checksum(b)
    return b"$" + b + b"*" + bytes((_HEX[c >> 4], _HEX[c & 15])) + b"\r\n"


def _hexval(ch):
    if 48 <= ch <= 57:
        return ch - 48
    if 65 <= ch <= 70:
        return ch - 55
    if 97 <= ch <= 102:   # lower case accepted: people type it
        return ch - 87
    return -1


def check_frame(buf):
    """Validate one complete frame (bytes from "$" to the checksum, no terminator).

    Returns (body_str, None) or (None, reason).
    """
    n = len(buf)
    for i in range(1, n):
        ch = buf[i]
        if ch < 32 or ch > 126:
            return None, BAD_CHAR
    star = -1
    for i in range(n - 1, 0, -1):
        if buf[i] == 42:  # "*"
            star = i
            break
    if star < 0 or n - star != 3 or star == 1:
        return None, BAD_FORMAT
    hi = _hexval(buf[star + 1])
    lo = _hexval(buf[star + 2])
    if hi < 0 or lo < 0:
        return None, BAD_FORMAT
    body = bytes(buf[1:star])
    if body.find(b"*") >= 0:
        return None, BAD_FORMAT
    if checksum(body) != (hi << 4 | lo):
        return None, BAD_CHECKSUM
    return body.decode(), None


class Receiver:
    """Byte-at-a-time frame assembler with drop counters.

    feed(data) returns the list of bodies of the valid frames completed by `data`.
    A segment ends at CR, LF or a "$" (which always starts a new frame, as in NMEA);
    blank segments (spaces, tabs) are ignored so a person may press Enter freely.
    """

    def __init__(self, max_frame=120, gap_ms=100):
        self.max_frame = max_frame
        self.gap_ms = gap_ms
        self.quiet_since = None  # when the line was seen empty with a frame half in
        self.buf = bytearray()
        self.in_frame = False
        self.overflow = False
        self.junk = False        # non-blank bytes seen outside a frame
        self.frames = 0          # valid frames delivered
        self.drops = {}
        for r in DROP_REASONS:
            self.drops[r] = 0

    def dropped(self):
        t = 0
        for r in DROP_REASONS:
            t += self.drops[r]
        return t

    def _drop(self, reason):
        self.drops[reason] += 1

    def _end_segment(self, out):
        if self.in_frame:
            if self.overflow:
                self._drop(OVERSIZE)
            else:
                body, reason = check_frame(self.buf)
                if body is None:
                    self._drop(reason)
                else:
                    self.frames += 1
                    out.append(body)
        elif self.junk:
            self._drop(NOISE)
        self.buf = bytearray()
        self.in_frame = False
        self.overflow = False
        self.junk = False

    def _reset(self):
        self.buf = bytearray()
        self.in_frame = False
        self.overflow = False
        self.junk = False
        self.quiet_since = None

    def idle(self, now_ms):
        """The line had nothing more to read at now_ms. A frame begun before and silent
        since for more than gap_ms is dropped (counted `gap`): its rest, if it ever comes,
        must not complete it seconds (or a session) later."""
        if not self.in_frame:
            self.quiet_since = None
        elif self.quiet_since is None:
            self.quiet_since = now_ms
        elif now_ms - self.quiet_since > self.gap_ms:
            self._drop(GAP)
            self._reset()

    def feed(self, data, now_ms=None):
        """Bodies of the valid frames completed by `data` (read at now_ms, if given)."""
        if now_ms is not None and self.in_frame and self.quiet_since is not None \
                and now_ms - self.quiet_since > self.gap_ms:
            self._drop(GAP)
            self._reset()
        self.quiet_since = None
        out = []
        for ch in data:
            if ch == 10 or ch == 13:
                self._end_segment(out)
            elif ch == 36:  # "$": a new frame, whatever was before it
                if self.in_frame:
                    if self.overflow:
                        self._drop(OVERSIZE)
                    else:
                        self._drop(TRUNCATED)
                elif self.junk:
                    self._drop(NOISE)
                self.buf = bytearray(b"$")
                self.in_frame = True
                self.overflow = False
                self.junk = False
            elif self.in_frame:
                if not self.overflow:
                    if len(self.buf) >= self.max_frame:
                        self.overflow = True
                        self.buf = bytearray()
                    else:
                        self.buf.append(ch)
            elif ch != 32 and ch != 9:
                self.junk = True
        return out


def split_body(body):
    """(TYPE, seq, [args]) from a BODY string, or raise ValueError with what was wrong."""
    fields = body.split(",")
    kind = fields[0]
    if not kind or not kind.isalpha():
        raise ValueError("E_FORMAT")
    if len(fields) < 2:
        raise ValueError("E_FORMAT")
    s = fields[1]
    if not s or len(s) > 5 or not s.isdigit():
        raise ValueError("E_SEQ")
    seq = int(s)
    if seq < 1 or seq > 65535:
        raise ValueError("E_SEQ")
    return kind.upper(), seq, fields[2:]


def parse_number(text, lo, hi):
    """A finite decimal number within [lo, hi] from a field, else ValueError("E_ARGS")."""
    if not text or len(text) > 12:
        raise ValueError("E_ARGS")
    # [+-] digits [. digits] or [+-] . digits: at least one digit, one dot at most, the
    # sign first. No exponents, inf or nan on the wire; and not "." or "-." (MicroPython's
    # float() reads those as 0).
    i = 1 if text[0] in "+-" else 0
    digits = dots = 0
    for ch in text[i:]:
        if "0" <= ch <= "9":
            digits += 1
        elif ch == "." and not dots:
            dots = 1
        else:
            raise ValueError("E_ARGS")
    if not digits:
        raise ValueError("E_ARGS")
    try:
        v = float(text)
    except ValueError:
        raise ValueError("E_ARGS")
    if not (lo <= v <= hi):
        raise ValueError("E_RANGE")
    return v


def seq_newer(a, b):
    """True when sequence number a comes after b (serial-number arithmetic over 1..65535)."""
    d = (a - b) % 65535
    return 0 < d < 32768
