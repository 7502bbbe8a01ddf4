"""The runtime's link to the RP2040 motor board (firmware/rp2040, PROTOCOL.md v1.2).

asyncio on pyserial. A reader thread and a writer thread own the serial port, so the event
loop never blocks on it; every wait is on the injected Clock. Used by HardwareRobot:

    link = Rp2040Link(port, settings.hardware.rp2040, clock, geometry=settings.robot,
                      limits=PrimitiveLimits.from_nav(settings.nav))
    info = await link.connect()            # HELLO + protocol check; RobotError if not
    result = await link.execute(Primitive.forward(0.10))   # -> PrimitiveResult, never raises
    await link.stop()                      # STOP now; True when the firmware acknowledged
    link.status()                          # dict: state, counters, last firmware STAT
    await link.query_status()              # fresh STAT from the firmware, as a dict
    await link.close()                     # STOP, BYE, release the port

While connected it heartbeats every `heartbeat_s`. A command whose ACK is lost is resent
with the SAME sequence number (`retries` times, every `ack_timeout_s`); the firmware
acknowledges a repeat again but never executes it twice. When the port fails (USB device
gone) or the firmware falls silent, in-flight commands end with Outcome.ERROR and the link
keeps trying to reopen the port and HELLO again until it is back or closed.

Motion safety: a primitive is checked against runtime/primitive_limits.py (the same check
and detail as SimRobot) before anything is sent; a cancelled execute() sends STOP before
re-raising; a FWD/ROT never acknowledged is stopped and then resolved through its DONE or
STAT `lm` (PROTOCOL.md "Sequence numbers and retries"), so the result never says the robot
is still while it may be moving.
"""
from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import queue
import random
import threading
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

from runtime.clock import Clock
from runtime.odometry import wheel_odometry
from runtime.primitive_limits import PrimitiveLimits, rejected
from runtime.robot import RobotError
from runtime.types import Outcome, Pose, Primitive, PrimitiveKind, PrimitiveResult

log = logging.getLogger(__name__)

PROTOCOL_VERSION = 1
# Revision of version 1 this driver relies on (HELLO `pm`, PROTOCOL.md "Versions"): 1 =
# HB/STATUS do not make a resent command stale; STAT reports lm. 2 = HELLO carries a
# session nonce. Older firmware still works, with the weaknesses a warning at connect
# names (a revision-0/1 firmware refuses the nonce, and the HELLO is sent without it).
PROTOCOL_MINOR = 2
_MINOR_WEAKNESS = {
    0: "a resent command whose first frame was lost may be refused E_STALE",
    1: "no session identity: a new host whose first SEQ equals the previous session's "
       "HELLO may be taken for it (its motion not aborted, an old DONE answered)",
}
MAX_LINE = 512           # longest line accepted from the firmware (STAT is the longest)
_TIMEOUT = object()

# Firmware outcome word -> runtime Outcome.
OUTCOMES = {"done": Outcome.DONE, "stalled": Outcome.STALLED, "blocked": Outcome.BLOCKED,
            "aborted": Outcome.ABORTED, "timeout": Outcome.TIMEOUT, "fault": Outcome.ERROR}


class LinkError(RobotError):
    """The link to the motor board failed (port, timeout, protocol)."""


class VersionMismatch(LinkError):
    """The firmware speaks another protocol version: flash a matching firmware."""


class _LinkLost(Exception):
    pass


class _NoAck(LinkError):
    """A motion command went unacknowledged after every retry; it may be running."""

    def __init__(self, msg: str, seq: int, pending: "_Pending") -> None:
        super().__init__(msg)
        self.seq = seq
        self.pending = pending


# --- framing (PROTOCOL.md "Framing"): "$BODY*CS\r\n", CS = CRC-8/SMBUS of BODY ------------

def _crc_table() -> bytes:
    table = bytearray(256)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[i] = c
    return bytes(table)


_CRC = _crc_table()


def checksum(body: bytes) -> int:
    """CRC-8/SMBUS (poly 0x07, init 0): checksum(b"123456789") == 0xF4."""
    c = 0
    for b in body:
        c = _CRC[c ^ b]
    return c


def frame(body: str) -> bytes:
    """Wire bytes for a frame body, e.g. frame("FWD,7,100") -> b"$FWD,7,100*XX\\r\\n"."""
    raw = body.encode("ascii")
    return b"$%s*%02X\r\n" % (raw, checksum(raw))


_HEX_DIGITS = frozenset(b"0123456789abcdefABCDEF")


def parse_frame(line: bytes) -> Optional[str]:
    """The body of one received line if it is a valid frame, else None."""
    line = line.strip()
    if len(line) < 5 or line[:1] != b"$" or line[-3:-2] != b"*":
        return None
    body = line[1:-3]
    digits = line[-2:]
    # exactly two hex digits: int(..., 16) alone would accept " 5" or "\t5"
    if any(c not in _HEX_DIGITS for c in digits):
        return None
    cs = int(digits.decode("ascii"), 16)
    if checksum(body) != cs or any(c < 32 or c > 126 for c in body):
        return None
    return body.decode("ascii")


@dataclass(frozen=True)
class FirmwareInfo:
    """What the firmware reported in its HELLO (geometry in metres)."""

    protocol: int
    firmware: str
    ticks_per_rev: int
    wheel_radius: float
    wheel_base: float
    watchdog_s: float
    minor: int = 0          # protocol revision (HELLO pm; absent = 0)

    @property
    def metres_per_tick(self) -> float:
        return 2.0 * math.pi * self.wheel_radius / self.ticks_per_rev


def wrap_ticks(t: int) -> int:
    """A tick difference of the firmware's 32-bit counters, taken modulo 2**32 into the
    signed range: a firmware without wrap-safe differences reports a move across the
    counter's wrap as about -4.29e9 ticks (its true value modulo 2**32)."""
    return (int(t) + (1 << 31)) % (1 << 32) - (1 << 31)


def odometry(ticks_left: int, ticks_right: int, info: FirmwareInfo) -> Pose:
    """Displacement of a differential drive from wheel ticks, in the start pose's frame."""
    m = info.metres_per_tick
    return wheel_odometry(ticks_left * m, ticks_right * m, info.wheel_base)


def _kv(fields: List[str]) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for f in fields:
        k, sep, v = f.partition("=")
        if not sep:
            continue
        try:
            out[k] = int(v)
        except ValueError:
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
    return out


class _Pending:
    def __init__(self, loop: asyncio.AbstractEventLoop, kind: str, line: bytes) -> None:
        self.kind = kind
        self.line = line
        self.ack: asyncio.Future = loop.create_future()
        self.done: asyncio.Future = loop.create_future()      # DONE fields
        self.reply: asyncio.Future = loop.create_future()     # HELLO / STAT fields

    def fail(self, exc: Exception) -> None:
        for f in (self.ack, self.done, self.reply):
            if not f.done():
                f.set_exception(exc)
                f.exception()   # mark retrieved: nobody may be waiting on this one


class Rp2040Link:
    """Async link to the firmware. See the module docstring for the API."""

    def __init__(self, port: str, config: Any, clock: Clock, *, geometry: Any = None,
                 reconnect_s: Optional[float] = None, serial_factory: Any = None,
                 limits: Optional[PrimitiveLimits] = None) -> None:
        self.port = port
        self.limits = limits if limits is not None else PrimitiveLimits()
        self.config = config
        self.clock = clock
        self.geometry = geometry            # RobotConfig (wheel_radius, wheel_base) to check
        self.reconnect_s = (reconnect_s if reconnect_s is not None
                            else getattr(config, "reconnect_s", 0.5))
        self._serial_factory = serial_factory
        self.info: Optional[FirmwareInfo] = None
        self.state = "closed"               # closed, connecting, connected, reconnecting, failed
        self.last_error = ""
        self.last_status: Dict[str, Any] = {}
        self.last_event = ""
        self.counters = {"sent": 0, "resent": 0, "acks": 0, "dups": 0, "naks": 0,
                         "bad_lines": 0, "ack_timeouts": 0, "link_losses": 0,
                         "reconnects": 0, "primitives": 0}
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._ser: Any = None
        self._gen = 0                       # connection generation (stale thread callbacks)
        self._wq: "queue.Queue[Optional[bytes]]" = queue.Queue()
        self._threads: List[threading.Thread] = []
        self._pending: Dict[int, _Pending] = {}
        self._seq = 0
        self._last_rx = 0.0
        # Created in connect(): on Python 3.8 they bind to the loop current at creation.
        self._connected: Optional[asyncio.Event] = None
        self._motion: Optional[asyncio.Lock] = None
        self._tasks: List[asyncio.Task] = []
        self._closing = False
        self._bye = False

    # -- public API ----------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self.state == "connected"

    async def connect(self) -> FirmwareInfo:
        """Open the port, HELLO, check the protocol version; start heartbeats.

        Raises VersionMismatch for a firmware speaking another protocol version and
        LinkError when the port cannot be opened or the firmware does not answer.
        """
        self._loop = asyncio.get_running_loop()
        if self._connected is None:
            self._connected = asyncio.Event()
            self._motion = asyncio.Lock()
        self._closing = False
        self._bye = False
        self.state = "connecting"
        try:
            info = await self._open_and_hello()
        except LinkError as exc:
            self.state = "failed" if isinstance(exc, VersionMismatch) else "closed"
            self.last_error = str(exc)
            self._close_port()
            raise
        self._tasks = [self._loop.create_task(self._heartbeat(), name="rp2040-heartbeat")]
        return info

    async def execute(self, primitive: Primitive) -> PrimitiveResult:
        """Run one primitive to its DONE; every failure is a PrimitiveResult, not a raise."""
        refused = rejected(primitive, self.limits)     # same check and detail as SimRobot
        if refused is not None:
            log.warning("%s", refused.detail)
            return refused
        if primitive.kind is PrimitiveKind.FORWARD:
            body = "FWD,%%d,%.1f" % (primitive.amount * 1000.0)
        else:
            body = "ROT,%%d,%.2f" % math.degrees(primitive.amount)
        if self._motion is None:
            return PrimitiveResult(primitive, Outcome.ERROR, detail="link never connected")
        async with self._motion:
            self.counters["primitives"] += 1
            if not self.connected:
                return PrimitiveResult(primitive, Outcome.ERROR,
                                       detail="link %s: %s" % (self.state, self.last_error))
            t0 = self.clock.now()
            try:
                return await self._run(primitive, body, t0)
            except asyncio.CancelledError:
                # The caller gave up on the primitive: the wheels must not keep going.
                await self._stop_after_cancel(primitive)
                raise
            except Exception as exc:   # a bug here must not raise into the core, nor drive on
                log.exception("executing %s failed", primitive)
                stopped = await self.stop()
                return PrimitiveResult(primitive, Outcome.ERROR,
                                       duration=self.clock.now() - t0,
                                       detail="internal error executing %s: %r; STOP %s" % (
                                           primitive, exc,
                                           "acknowledged" if stopped else "not acknowledged"))

    async def _run(self, primitive: Primitive, body: str, t0: float) -> PrimitiveResult:
        try:
            seq, p, ack = await self._command(body)
        except _NoAck as exc:
            return await self._after_lost_ack(primitive, exc, t0)
        except LinkError as exc:
            return PrimitiveResult(primitive, Outcome.ERROR, duration=self.clock.now() - t0,
                                   detail=str(exc))
        if ack[0] == "NAK":
            if ack[1] == "E_NOSESSION":
                # The firmware forgot us (reset, session timeout): open a new session.
                self._lost("firmware has no session for us")
            return PrimitiveResult(primitive, Outcome.ERROR, duration=self.clock.now() - t0,
                                   detail="firmware refused %s: %s" % (primitive, ack[1]))
        return await self._await_done(primitive, seq, p, t0)

    async def _after_lost_ack(self, primitive: Primitive, exc: _NoAck,
                              t0: float) -> PrimitiveResult:
        """A FWD/ROT never acknowledged may still be running: STOP, then find out.

        STOP aborts it if it runs (its DONE follows). Otherwise STAT's `lm` (the newest
        motion the firmware started) says whether it ever started; if it did, resending the
        same seq makes the firmware repeat its DONE (never a second execution).
        """
        seq, p, cfg = exc.seq, exc.pending, self.config
        wait = cfg.ack_timeout_s * 2
        log.error("%s: %s; stopping the motors", primitive, exc)
        try:
            stopped = await self.stop()
            r: Any = _TIMEOUT
            started: Optional[bool] = None
            if stopped:
                r = await self._wait(p.done, wait)
            if r is _TIMEOUT and self.connected:
                try:
                    st = await self.query_status()
                except LinkError:
                    st = {}
                if isinstance(st.get("lm"), int):
                    started = st["lm"] == seq
                if started:
                    self._write(p.line)
                    r = await self._wait(p.done, wait)
        except _LinkLost as lost:
            r, started, stopped = _TIMEOUT, None, False
            log.error("link lost after the unacknowledged %s: %s", primitive, lost)
        finally:
            self._pending.pop(seq, None)
        dt = self.clock.now() - t0
        if r is not _TIMEOUT:
            res = self._result(primitive, r)
            if res.outcome is Outcome.ERROR:    # malformed DONE: the STOP is acknowledged
                return dataclasses.replace(res, duration=dt,
                                           detail="%s; %s" % (exc, res.detail))
            return dataclasses.replace(res, detail="%s; motors stopped; firmware: %s" % (
                exc, res.detail))
        if started:
            return PrimitiveResult(primitive, Outcome.ABORTED, duration=dt,
                                   detail="%s; the firmware had started it; motors stopped "
                                   "(ticks unknown)" % exc)
        if started is False:
            return PrimitiveResult(primitive, Outcome.ERROR, duration=dt,
                                   detail="%s; the firmware never started it; motors "
                                   "stopped" % exc)
        return PrimitiveResult(primitive, Outcome.ERROR, duration=dt,
                               detail="%s; STOP %s; whether it moved is unknown; motors "
                               "stopped by STOP or by the firmware watchdog when the link is "
                               "gone" % (exc, "acknowledged" if stopped else "unacknowledged"))

    async def _stop_after_cancel(self, primitive: Primitive) -> None:
        """STOP on cancellation: shielded, bounded by the command's retries, never raises.

        A second cancellation while waiting only ends the wait; the STOP task runs on.
        """
        log.warning("%s cancelled: stopping the motors", primitive)
        if not self.connected:
            return        # nothing to talk to: the firmware watchdog stops the motors
        task = asyncio.ensure_future(self.stop())
        bound = self.config.ack_timeout_s * (2 + self.config.retries)
        try:
            r = await self._wait(asyncio.shield(task), bound)
        except asyncio.CancelledError:
            return
        except Exception as exc:
            log.error("STOP after cancelling %s failed: %s", primitive, exc)
            return
        if r is not True:
            log.error("STOP after cancelling %s not acknowledged (%r); the firmware "
                      "watchdog stops the motors if the link is gone", primitive, r)

    async def stop(self) -> bool:
        """Stop the motors now (aborts a running primitive). True when acknowledged.

        Never raises: with the link down the firmware's watchdog has stopped the motors.
        """
        if not self.connected:
            log.warning("stop: link %s; relying on the firmware watchdog", self.state)
            return False
        try:
            _, _, ack = await self._command("STOP,%d")
        except LinkError as exc:
            log.error("stop not acknowledged: %s", exc)
            return False
        return ack[0] == "ACK"

    async def query_status(self) -> Dict[str, Any]:
        """Ask the firmware for STAT; returns it parsed (also kept in last_status)."""
        if not self.connected:
            raise LinkError("status: link %s" % self.state)
        seq, p, _ = await self._command("STATUS,%d")
        try:
            r = await self._wait(p.reply, self.config.ack_timeout_s * (1 + self.config.retries))
        except _LinkLost as exc:
            raise LinkError("link lost waiting for STAT: %s" % exc)
        finally:
            self._pending.pop(seq, None)
        if r is _TIMEOUT:
            raise LinkError("no STAT reply from the firmware")
        return dict(self.last_status)

    def status(self) -> Dict[str, Any]:
        """Link health for the doctor, the shell and HardwareRobot.health()."""
        info = self.info
        return {"state": self.state, "port": self.port, "error": self.last_error,
                "firmware": info.firmware if info else None,
                "protocol": info.protocol if info else None,
                "rx_age_s": (self.clock.now() - self._last_rx) if self._last_rx else None,
                "last_event": self.last_event, "counters": dict(self.counters),
                "firmware_status": dict(self.last_status)}

    async def wait_connected(self, timeout: float) -> bool:
        """Wait (clock time) until the link is connected; False on timeout."""
        if self.connected:
            return True
        if self._connected is None:
            return False
        waiter = asyncio.ensure_future(self._connected.wait())
        try:
            r = await self._wait(waiter, timeout)
        finally:
            waiter.cancel()
        return r is not _TIMEOUT and self.connected

    async def close(self) -> None:
        """Stop the motors, end the session and release the port. Idempotent."""
        if self._closing and self.state == "closed":
            return
        if self.connected:
            self._bye = True        # the SESSION_END that follows is ours
            try:
                await self._command("STOP,%d")
                await self._command("BYE,%d")
            except LinkError as exc:
                log.warning("close: %s", exc)
        self._closing = True
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks = []
        self._fail_pending(LinkError("link closed"))
        self._close_port()
        self.state = "closed"
        if self._connected is not None:
            self._connected.clear()

    # -- commands ------------------------------------------------------------------------

    def _next_seq(self) -> int:
        self._seq = self._seq % 65535 + 1
        return self._seq

    async def _command(self, body_fmt: str) -> Tuple[int, _Pending, Tuple[str, str]]:
        """Send a command and wait for its ACK/NAK, resending the same seq on silence."""
        assert self._loop is not None
        seq = self._next_seq()
        body = body_fmt % seq
        line = frame(body)
        p = _Pending(self._loop, body.split(",")[0], line)
        self._pending[seq] = p
        keep = False        # FWD/ROT/STATUS/HELLO stay registered for their DONE / reply
        try:
            for attempt in range(1 + self.config.retries):
                if attempt:
                    self.counters["resent"] += 1
                    log.info("no ACK for seq %d (%s) after %.2f s: resending (%d/%d)", seq,
                             p.kind, self.config.ack_timeout_s, attempt, self.config.retries)
                self._write(line)
                try:
                    r = await self._wait(p.ack, self.config.ack_timeout_s)
                except _LinkLost as exc:
                    raise LinkError("link lost waiting for the ACK of %s: %s" % (body, exc))
                if r is not _TIMEOUT:
                    keep = p.kind == "HELLO" or (p.kind in ("FWD", "ROT", "STATUS")
                                                 and r[0] == "ACK")
                    return seq, p, r
            self.counters["ack_timeouts"] += 1
            msg = "no ACK for %s after %d tries of %.2f s" % (
                body, 1 + self.config.retries, self.config.ack_timeout_s)
            if p.kind in ("FWD", "ROT"):
                keep = True     # its DONE may still come: _after_lost_ack waits for it
                raise _NoAck(msg, seq, p)
            raise LinkError(msg)
        finally:
            if not keep:
                self._pending.pop(seq, None)

    async def _await_done(self, primitive: Primitive, seq: int, p: _Pending,
                          t0: float) -> PrimitiveResult:
        cfg = self.config
        deadline = t0 + cfg.motion_timeout_s
        # Re-asking with the same seq makes the firmware repeat a DONE we may have lost.
        poll = max(1.0, 4.0 * cfg.ack_timeout_s)
        try:
            while True:
                wait = min(poll, deadline - self.clock.now())
                r = await self._wait(p.done, max(0.0, wait))
                if r is not _TIMEOUT:
                    res = self._result(primitive, r)
                    if res.outcome is Outcome.ERROR:
                        await self.stop()   # we cannot tell what it did: make sure
                    return res
                if self.clock.now() >= deadline:
                    break
                self._write(p.line)
                self.counters["resent"] += 1
            log.error("%s: no DONE within %.1f s; stopping", primitive, cfg.motion_timeout_s)
            await self.stop()
            r = await self._wait(p.done, cfg.ack_timeout_s * (1 + cfg.retries))
            fields = r if r is not _TIMEOUT else None
            res = self._result(primitive, fields) if fields else None
            if res is not None and res.outcome is Outcome.ERROR:
                res = None
            return PrimitiveResult(primitive, Outcome.TIMEOUT,
                                   odom=res.odom if res else Pose(),
                                   duration=self.clock.now() - t0,
                                   ticks=res.ticks if res else (0, 0),
                                   detail="no completion within %.1f s" % cfg.motion_timeout_s)
        except _LinkLost as exc:
            return PrimitiveResult(primitive, Outcome.ERROR, duration=self.clock.now() - t0,
                                   detail="link lost during %s: %s" % (primitive, exc))
        finally:
            self._pending.pop(seq, None)

    def _result(self, primitive: Primitive, f: List[str]) -> PrimitiveResult:
        """The result a DONE reports; a malformed one (checksum-valid, body wrong: a
        firmware bug, a foreign device) is an ERROR naming it, never an exception."""
        # DONE,<seq>,<outcome>,<ticks_l>,<ticks_r>,<ms>,<reason>
        try:
            if len(f) != 7 or f[2] not in OUTCOMES:
                raise ValueError("expected DONE,SEQ,OUTCOME,TICKS_L,TICKS_R,MS,REASON with "
                                 "OUTCOME one of %s" % "/".join(sorted(OUTCOMES)))
            tl, tr, ms = wrap_ticks(int(f[3])), wrap_ticks(int(f[4])), int(f[5])
            if self.info is None:
                raise ValueError("no HELLO geometry to turn ticks into odometry")
            odom = odometry(tl, tr, self.info)
        except (ValueError, TypeError, IndexError, ZeroDivisionError) as exc:
            log.error("malformed DONE from the firmware %r: %s", ",".join(map(str, f)), exc)
            return PrimitiveResult(primitive, Outcome.ERROR,
                                   detail="malformed DONE from the firmware %r: %s; motors "
                                   "stopped" % (",".join(map(str, f))[:80], exc))
        return PrimitiveResult(primitive, OUTCOMES[f[2]], odom=odom, duration=ms / 1000.0,
                               ticks=(tl, tr), detail="%s: %s" % (f[2], f[6]))

    async def _wait(self, fut: "asyncio.Future", timeout: float) -> Any:
        """fut's result, or _TIMEOUT after `timeout` seconds of clock time."""
        if not fut.done():
            sleeper = asyncio.ensure_future(self.clock.sleep(timeout))
            try:
                await asyncio.wait({fut, sleeper}, return_when=asyncio.FIRST_COMPLETED)
            finally:
                sleeper.cancel()
        if fut.done():
            return fut.result()
        return _TIMEOUT

    # -- connection ----------------------------------------------------------------------

    def _open_port(self) -> Any:
        if self._serial_factory is not None:
            return self._serial_factory(self.port)
        import serial
        return serial.Serial(self.port, baudrate=self.config.baudrate, timeout=0.05,
                             write_timeout=1.0, exclusive=True)

    async def _open_and_hello(self) -> FirmwareInfo:
        loop = asyncio.get_running_loop()
        try:
            ser = await loop.run_in_executor(None, self._open_port)
        except Exception as exc:   # SerialException, OSError: clear message, no traceback
            raise LinkError("cannot open %s: %s" % (self.port, exc))
        try:
            ser.reset_input_buffer()      # stale output from before we were here
        except Exception:
            pass
        self._ser = ser
        self._gen += 1
        gen = self._gen
        self._wq = queue.Queue()
        self._threads = [
            threading.Thread(target=self._reader, args=(ser, gen), name="rp2040-rx",
                             daemon=True),
            threading.Thread(target=self._writer, args=(ser, gen, self._wq),
                             name="rp2040-tx", daemon=True)]
        for t in self._threads:
            t.start()
        # A fresh random first seq per connection: never collides with the last session's.
        self._seq = random.randint(1, 65535)
        # And a fresh session nonce (PROTOCOL.md pm=2): even a first SEQ equal to the last
        # session's HELLO opens a new session, which aborts whatever the old one left.
        nonce = "%08X" % random.getrandbits(32)
        self.state = "handshake"
        try:
            seq, p, ack = await self._command("HELLO,%%d,%d,%s" % (PROTOCOL_VERSION, nonce))
            if ack == ("NAK", "E_FORMAT"):
                # A firmware older than revision 2 takes no nonce: HELLO as it expects.
                self._pending.pop(seq, None)
                log.info("firmware on %s refuses the HELLO nonce: revision < 2, HELLO "
                         "without it", self.port)
                nonce = ""
                seq, p, ack = await self._command("HELLO,%%d,%d" % PROTOCOL_VERSION)
            r = await self._wait(p.reply, self.config.ack_timeout_s * (1 + self.config.retries))
        except _LinkLost as exc:
            raise LinkError("link lost during HELLO on %s: %s" % (self.port, exc))
        finally:
            self._pending.clear()
        if r is _TIMEOUT:
            raise LinkError("no HELLO reply from the firmware on %s" % self.port)
        kv = _kv(r[2:])
        if ack[0] == "NAK":
            if ack[1] == "E_VERSION":
                raise VersionMismatch(
                    "firmware on %s speaks protocol %s (firmware %s); this runtime speaks "
                    "protocol %d: flash a matching firmware (grip firmware flash --port %s)"
                    % (self.port, kv.get("proto"), kv.get("fw"), PROTOCOL_VERSION, self.port))
            raise LinkError("firmware refused HELLO: %s" % ack[1])
        try:
            info = FirmwareInfo(int(kv["proto"]), str(kv["fw"]), int(kv["tpr"]),
                                float(kv["wr"]) / 1000.0, float(kv["wb"]) / 1000.0,
                                float(kv["wd"]) / 1000.0, int(kv.get("pm", 0)))
        except (KeyError, ValueError) as exc:
            raise LinkError("malformed HELLO reply %r: %s" % (",".join(r), exc))
        if info.protocol != PROTOCOL_VERSION:
            raise VersionMismatch("firmware HELLO says protocol %d, expected %d"
                                  % (info.protocol, PROTOCOL_VERSION))
        sid = next((f[4:] for f in r[2:] if f.startswith("sid=")), nonce)  # raw: "00AB.."
        if nonce and sid != nonce:
            raise LinkError("HELLO reply on %s belongs to session %s, not ours (%s)"
                            % (self.port, sid, nonce))
        self._check_geometry(info)
        if info.minor < PROTOCOL_MINOR:
            log.warning("firmware %s speaks protocol 1.%d, this driver 1.%d: %s; flash a "
                        "matching firmware (grip firmware flash)", info.firmware, info.minor,
                        PROTOCOL_MINOR, "; ".join(w for m, w in sorted(_MINOR_WEAKNESS.items())
                                                  if m >= info.minor))
        self.info = info
        self.state = "connected"
        self.last_error = ""
        self._last_rx = self.clock.now()
        assert self._connected is not None
        self._connected.set()
        log.info("connected to firmware %s (protocol %d) on %s: %d ticks/rev, wheel radius "
                 "%.4f m, wheel base %.4f m, watchdog %.0f ms", info.firmware, info.protocol,
                 self.port, info.ticks_per_rev, info.wheel_radius, info.wheel_base,
                 info.watchdog_s * 1000)
        if self.config.heartbeat_s >= info.watchdog_s:
            log.warning("heartbeat_s %.3f s is not shorter than the firmware watchdog %.3f s: "
                        "motions will be cut by the watchdog", self.config.heartbeat_s,
                        info.watchdog_s)
        return info

    def _check_geometry(self, info: FirmwareInfo) -> None:
        g = self.geometry
        if g is None:
            return
        for name, fw, cfg in (("wheel_radius", info.wheel_radius, g.wheel_radius),
                              ("wheel_base", info.wheel_base, g.wheel_base)):
            if abs(fw - cfg) > 0.01 * cfg:
                log.warning("firmware %s is %.4f m but robot.%s is %.4f m; odometry uses the "
                            "firmware's value", name, fw, name, cfg)

    def _close_port(self) -> None:
        # No join here (this runs on the loop): the threads see the new generation or
        # the closed port and end within one read timeout (50 ms).
        ser, self._ser = self._ser, None
        self._gen += 1
        self._wq.put(None)
        if ser is not None:
            try:
                ser.close()
            except Exception:
                pass
        self._threads = []

    def _fail_pending(self, exc: Exception) -> None:
        for p in list(self._pending.values()):
            p.fail(exc)
        self._pending.clear()

    def _lost(self, why: str) -> None:
        """The port failed or the firmware went silent or rebooted: reconnect."""
        if self.state != "connected" or self._closing:
            if self.state == "handshake":
                self._fail_pending(_LinkLost(why))
            return
        self.counters["link_losses"] += 1
        self.last_error = why
        log.warning("link to %s lost: %s; reconnecting", self.port, why)
        self.state = "reconnecting"
        assert self._connected is not None
        self._connected.clear()
        self._fail_pending(_LinkLost(why))
        self._close_port()
        assert self._loop is not None
        self._tasks.append(self._loop.create_task(self._reconnect(), name="rp2040-reconnect"))

    async def _reconnect(self) -> None:
        while not self._closing:
            await self.clock.sleep(self.reconnect_s)
            try:
                await self._open_and_hello()
            except VersionMismatch as exc:
                self.state = "failed"
                self.last_error = str(exc)
                log.error("%s", exc)
                self._close_port()
                return
            except LinkError as exc:
                self.state = "reconnecting"
                self.last_error = str(exc)
                log.debug("reconnect: %s", exc)
                self._close_port()
                continue
            self.counters["reconnects"] += 1
            log.info("link to %s is back", self.port)
            return

    async def _heartbeat(self) -> None:
        cfg = self.config
        # Silence for this long (heartbeats are acknowledged) means the firmware is gone.
        dead_after = max(1.0, 5.0 * cfg.heartbeat_s)
        while not self._closing:
            await self.clock.sleep(cfg.heartbeat_s)
            if self.state != "connected":
                continue
            self._write(frame("HB,%d" % self._next_seq()))
            if self.clock.now() - self._last_rx > dead_after:
                self._lost("no reply from the firmware for %.1f s" % dead_after)

    # -- threads and their callbacks (run on the loop) ---------------------------------

    def _write(self, data: bytes) -> None:
        self.counters["sent"] += 1
        self._wq.put(data)

    def _writer(self, ser: Any, gen: int, q: "queue.Queue[Optional[bytes]]") -> None:
        while True:
            data = q.get()
            if data is None or gen != self._gen:
                return
            try:
                ser.write(data)
            except Exception as exc:
                self._post(self._lost_cb, gen, "write failed: %s" % exc)
                return

    def _reader(self, ser: Any, gen: int) -> None:
        buf = b""
        while gen == self._gen:
            try:
                data = ser.read(ser.in_waiting or 1)
            except Exception as exc:  # SerialException/OSError: device gone
                if gen == self._gen:
                    self._post(self._lost_cb, gen, "read failed: %s" % exc)
                return
            if not data:
                continue
            buf += data
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                self._post(self._on_line, gen, line)
            if len(buf) > MAX_LINE:
                buf = b""
                self._post(self._on_line, gen, b"")   # counted as a bad line

    def _post(self, fn: Any, *args: Any) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:   # loop shutting down
                pass

    def _lost_cb(self, gen: int, why: str) -> None:
        if gen == self._gen:
            self._lost(why)

    def _on_line(self, gen: int, line: bytes) -> None:
        if gen != self._gen:
            return
        body = parse_frame(line)
        if body is None:
            if line.strip():
                self.counters["bad_lines"] += 1
                log.debug("dropped line from firmware: %r", line[:80])
            return
        self._last_rx = self.clock.now()
        f = body.split(",")
        kind = f[0]
        try:
            seq = int(f[1])
        except (IndexError, ValueError):
            self.counters["bad_lines"] += 1
            return
        p = self._pending.get(seq)
        if kind == "ACK":
            self.counters["acks"] += 1
            if len(f) > 2 and f[2] == "DUP":
                self.counters["dups"] += 1
            if p is not None and not p.ack.done():
                p.ack.set_result(("ACK", f[2] if len(f) > 2 else ""))
        elif kind == "NAK":
            self.counters["naks"] += 1
            code = f[2] if len(f) > 2 else "?"
            if p is not None and not p.ack.done():
                p.ack.set_result(("NAK", code))
            else:
                log.warning("firmware NAK %s for seq %d", code, seq)
        elif kind == "DONE" and len(f) >= 7:
            if p is not None and not p.done.done():
                p.done.set_result(f)
        elif kind in ("HELLO", "STAT"):
            if kind == "STAT":
                self.last_status = _kv(f[2:])
            if p is not None and not p.reply.done():
                p.reply.set_result(f)
        elif kind == "EVT":
            self._on_event(f[2:] if len(f) > 2 else ["?"])
        else:
            self.counters["bad_lines"] += 1

    def _on_event(self, f: List[str]) -> None:
        name = f[0]
        self.last_event = ",".join(f)
        if name in ("BOOT", "SESSION_END"):
            # The firmware forgot our session (reboot, or it timed out): HELLO again.
            if self.state == "connected" and not self._bye:
                self._lost("firmware event %s" % ",".join(f))
        elif name == "WATCHDOG":
            log.warning("firmware watchdog stopped the motors (%s ms without a frame)",
                        f[1] if len(f) > 1 else "?")
        elif name == "FAULT":
            log.error("firmware fault: %s", ",".join(f[1:]))
        else:
            log.info("firmware event %s", ",".join(f))
