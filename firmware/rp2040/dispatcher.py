# Command dispatcher: sessions, sequence numbers, the watchdog and the controller.
#
# Safety rules enforced here (PROTOCOL.md "Safety"):
# - motion only on a valid FWD/ROT from a session opened by HELLO with our version;
# - a sequence number seen before is acknowledged again (ACK,seq,DUP) and its DONE re-sent
#   if it has one, never executed again; an older unseen one is refused (E_STALE);
# - no valid frame for watchdog_ms while moving stops the motors (DONE aborted/watchdog);
# - the session ends after session_ms of silence, on BYE, or on a fault.

import protocol
from controller import Controller
from watchdog import Watchdog
import fwconfig

# NAK codes (PROTOCOL.md "Error codes").
E_FORMAT = "E_FORMAT"        # fields missing or malformed
E_SEQ = "E_SEQ"              # sequence number missing or outside 1..65535
E_UNKNOWN = "E_UNKNOWN"      # no such command
E_ARGS = "E_ARGS"            # an argument is not a plain decimal number
E_RANGE = "E_RANGE"          # an argument is outside its allowed range
E_VERSION = "E_VERSION"      # HELLO with a protocol version we do not speak
E_NOSESSION = "E_NOSESSION"  # motion before HELLO (or after the session ended)
E_BUSY = "E_BUSY"            # a primitive is already running
E_STALE = "E_STALE"          # sequence number older than the newest seen, not in history


_KNOWN = ("HELLO", "HB", "STATUS", "FWD", "ROT", "STOP", "BYE", "REPL")


class Dispatcher:
    def __init__(self, cfg, hal, send):
        self.cfg = cfg
        self.hal = hal
        self.send = send            # send(body_str): queue one frame for the host
        self.ctrl = Controller(cfg, hal)
        self.wd = Watchdog(cfg["watchdog_ms"])
        self.session = False
        self.last_seq = 0           # newest seq of a command with side effects (not HB/STATUS)
        self.history = []           # [seq, kind, done_body or None], newest last
        self.request_repl = False
        self.c = {"rx": 0, "nak": 0, "dup": 0, "stale": 0, "motions": 0, "done": 0,
                  "wd": 0, "faults": 0, "sessions": 0}
        self.last_stop = ""         # why the motors last stopped (STATUS, plant link)
        self.last_motion = 0        # seq of the newest motion started this session (STAT lm)
        self.nonce = ""             # the session's HELLO nonce ("" from a host of pm < 2)

    # -- helpers -------------------------------------------------------------------------

    def _nak(self, seq, code):
        self.c["nak"] += 1
        self.send("NAK,%d,%s" % (seq, code))

    def _remember(self, seq, kind):
        self.history.append([seq, kind, None])
        if len(self.history) > self.cfg["history"]:
            self.history.pop(0)

    def _find(self, seq):
        for h in self.history:
            if h[0] == seq:
                return h
        return None

    def _emit_done(self, res):
        seq, outcome, reason, tl, tr, ms = res
        body = "DONE,%d,%s,%d,%d,%d,%s" % (seq, outcome, tl, tr, ms, reason)
        h = self._find(seq)
        if h is not None:
            h[2] = body
        self.c["done"] += 1
        self.last_stop = outcome + ":" + reason
        self.send(body)

    def _end_session(self, why, now_ms):
        res = self.ctrl.abort(why, now_ms)
        if res is not None:
            self._emit_done(res)
        if self.session:
            self.session = False
            self.send("EVT,0,SESSION_END,%s" % why)

    # -- input -----------------------------------------------------------------------------

    def handle(self, body, now_ms, arrived_ms=None):
        """Act on one valid frame body (checksum already verified).

        arrived_ms: the earliest the frame can have arrived (app.run: when the line was
        last seen empty; frames read now may have waited in its buffer while the loop was
        behind or stalled); the watchdog counts from there, so neither a backlog nor a
        stall can keep the motors driven."""
        self.c["rx"] += 1
        try:
            kind, seq, args = protocol.split_body(body)
        except ValueError as exc:
            self._nak(0, str(exc))
            return
        if kind not in _KNOWN:
            self._nak(seq, E_UNKNOWN)
            return
        # Only a frame that parses into a known command proves a live host: a garbage body
        # with a valid checksum must not keep a motion (or the session) alive.
        self.wd.feed(now_ms if arrived_ms is None else arrived_ms)
        if kind == "HELLO":
            self._hello(seq, args, now_ms)
            return
        # HB and STATUS have no side effects and do not touch last_seq: only commands that
        # act (HELLO, FWD, ROT, STOP, BYE, REPL) do. Otherwise the heartbeats sent while a
        # lost FWD awaits its resend would make that resend stale (protocol 1.1).
        if kind == "HB":
            self.send("ACK,%d" % seq)
            return
        if kind == "STATUS":
            self.send("ACK,%d" % seq)
            self.send(self.status_body(seq, now_ms))
            return
        if kind == "STOP":
            # STOP works at any moment, with or without a session, and is idempotent.
            h = self._find(seq) if self.session else None
            if h is not None:
                self.c["dup"] += 1
                self.send("ACK,%d,DUP" % seq)
                return
            if self.session:
                self._remember(seq, kind)
                if protocol.seq_newer(seq, self.last_seq):
                    self.last_seq = seq
            self.send("ACK,%d" % seq)
            res = self.ctrl.abort("stop", now_ms)
            if res is not None:
                self._emit_done(res)
            else:
                self.last_stop = "stop"
            return
        if not self.session:
            self._nak(seq, E_NOSESSION)
            return
        h = self._find(seq)
        if h is not None:
            self.c["dup"] += 1
            self.send("ACK,%d,DUP" % seq)
            if h[2] is not None:
                self.send(h[2])
            return
        if not protocol.seq_newer(seq, self.last_seq):
            self.c["stale"] += 1
            self._nak(seq, E_STALE)
            return
        self.last_seq = seq
        if kind == "BYE":
            self._remember(seq, kind)
            self.send("ACK,%d" % seq)
            self._end_session("bye", now_ms)
            return
        if kind == "REPL":
            if self.ctrl.busy():
                self._nak(seq, E_BUSY)
                return
            self._remember(seq, kind)
            self.send("ACK,%d" % seq)
            self._end_session("repl", now_ms)
            self.request_repl = True
            return
        self._motion(kind, seq, args, now_ms)

    def _hello(self, seq, args, now_ms):
        # HELLO,SEQ,VERSION[,NONCE] (revision 2): the nonce names the host's session, so
        # a resend of its HELLO (same nonce) is a DUP, but a new host whose first SEQ
        # happens to equal the old HELLO's is a new session that aborts the old motion.
        if len(args) not in (1, 2) or not args[0].isdigit() \
                or (len(args) == 2 and not _nonce_ok(args[1])):
            self._nak(seq, E_FORMAT)
            return
        nonce = args[1] if len(args) == 2 else ""
        if self.session and nonce == self.nonce:
            h = self._find(seq)
            if h is not None and h[1] == "HELLO":
                self.c["dup"] += 1
                self.send("ACK,%d,DUP" % seq)
                self.send(self.hello_body(seq))
                return
        if int(args[0]) != fwconfig.PROTOCOL_VERSION:
            self.send(self.hello_body(seq))
            self._nak(seq, E_VERSION)
            return
        # A new host: whatever the previous one started is aborted.
        res = self.ctrl.abort("hello", now_ms)
        if res is not None:
            self._emit_done(res)
        self.session = True
        self.nonce = nonce
        self.c["sessions"] += 1
        self.history = []
        self.last_motion = 0
        self._remember(seq, "HELLO")
        self.last_seq = seq
        self.send("ACK,%d" % seq)
        self.send(self.hello_body(seq))

    def _motion(self, kind, seq, args, now_ms):
        cfg = self.cfg
        if len(args) not in (1, 2):
            self._nak(seq, E_FORMAT)
            return
        try:
            if kind == "FWD":
                lim = cfg["max_distance_mm"]
                amount = protocol.parse_number(args[0], -lim, lim)
            else:
                lim = cfg["max_angle_deg"]
                amount = protocol.parse_number(args[0], -lim, lim)
            speed = 0.0
            if len(args) == 2:
                speed = protocol.parse_number(args[1], cfg["min_speed_mm_s"],
                                              cfg["max_speed_mm_s"])
        except ValueError as exc:
            self._nak(seq, str(exc))
            return
        if self.ctrl.travel_mm(kind, amount) < cfg["min_travel_mm"]:
            # Below the motors' deadband: it would hum until the deadline, not move.
            self._nak(seq, E_RANGE)
            return
        if self.ctrl.busy():
            self._nak(seq, E_BUSY)
            return
        self._remember(seq, kind)
        self.c["motions"] += 1
        self.send("ACK,%d" % seq)
        self.last_motion = seq
        self.ctrl.start(seq, kind, amount, speed, now_ms)

    # -- time --------------------------------------------------------------------------

    def tick(self, now_ms, dt_ms):
        """One control period: watchdog, session expiry, then the controller."""
        if self.ctrl.busy() and self.wd.expired(now_ms):
            self.c["wd"] += 1
            self.wd.trips += 1
            self.send("EVT,0,WATCHDOG,%d" % self.wd.age(now_ms))
            res = self.ctrl.abort("watchdog", now_ms)
            self._emit_done(res)
        if self.session and self.wd.age(now_ms) > self.cfg["session_ms"]:
            self._end_session("timeout", now_ms)
        res = self.ctrl.step(now_ms, dt_ms)
        if res is not None:
            self._emit_done(res)

    def fault(self, exc, now_ms):
        """The control loop raised: motors off, session over, tell the host why."""
        self.c["faults"] += 1
        try:
            self.hal.set_duty(0.0, 0.0)
        finally:
            res = None
            try:
                if self.ctrl.active is not None:
                    res = self.ctrl._finish("fault", type(exc).__name__, now_ms)
            except Exception:
                self.ctrl.active = None
            if res is not None:
                self._emit_done(res)
            self.send("EVT,0,FAULT,%s" % type(exc).__name__)
            self._end_session("fault", now_ms)

    # -- reports -----------------------------------------------------------------------

    def hello_body(self, seq):
        cfg = self.cfg
        body = ("HELLO,%d,proto=%d,fw=%s,tpr=%d,wr=%s,wb=%s,wd=%d,pm=%d" % (
            seq, fwconfig.PROTOCOL_VERSION, fwconfig.FW_VERSION, cfg["ticks_per_rev"],
            _num(cfg["wheel_radius_mm"]), _num(cfg["wheel_base_mm"]), cfg["watchdog_ms"],
            fwconfig.PROTOCOL_MINOR))
        if self.session and self.nonce:
            body += ",sid=" + self.nonce      # whose session this reply belongs to
        return body

    def status_body(self, seq, now_ms, rx=None):
        tl, tr = self.hal.read_ticks()
        m = self.ctrl.active
        state = "moving" if m is not None else "idle"
        parts = ["STAT", str(seq), "st=" + state, "ses=%d" % (1 if self.session else 0),
                 "act=%d" % (m.seq if m is not None else 0), "lm=%d" % self.last_motion,
                 "tl=%d" % tl, "tr=%d" % tr,
                 "up=%d" % now_ms, "last=" + (self.last_stop or "none")]
        for k in ("rx", "nak", "dup", "stale", "wd", "faults", "motions", "done"):
            parts.append("%s=%d" % (k, self.c[k]))
        if self.rx_counters is not None:
            for k, v in self.rx_counters():
                parts.append("%s=%d" % (k, v))
        return ",".join(parts)

    rx_counters = None   # set by the app: () -> [(name, count)] of the receiver's drops


def _nonce_ok(text):
    """A HELLO nonce: 1..16 letters or digits."""
    if not 0 < len(text) <= 16:
        return False
    for ch in text:
        if not ("0" <= ch <= "9" or "A" <= ch <= "Z" or "a" <= ch <= "z"):
            return False
    return True


def _num(x):
    # "32.5" rather than "32.500000": short, exact enough for mm.
    s = "%.3f" % x
    s = s.rstrip("0").rstrip(".")
    return s
