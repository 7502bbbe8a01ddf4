"""An RPLIDAR A1 on a pseudo-terminal, speaking the serial protocol byte for byte.

The fake owns the master side of a pty (raw mode) and points a stable symlink (the
"device path", e.g. /tmp/x/ttyLIDAR) at the slave, so any serial driver opens it like
/dev/ttyUSB0. A server thread parses requests and streams measurement nodes.

Protocol (SLAMTEC RPLIDAR interface protocol):
  request   0xA5 cmd                     (cmd < 0x80, no payload)
            0xA5 cmd size payload chk    (cmd >= 0x80; chk = XOR of every byte before it)
  response  0xA5 0x5A len(30 bit LE) | mode(2 bit, 0 single / 1 multiple) << 30, type
  STOP 0x25 and RESET 0x40 have no response (RESET prints a boot banner, as the A1 does);
  GET_INFO 0x50 -> type 0x04, 20 bytes: model, fw minor, fw major, hardware, serial[16];
  GET_HEALTH 0x52 -> type 0x06, 3 bytes: status, error code (u16 LE);
  GET_SAMPLERATE 0x59 -> type 0x15, 4 bytes: T_standard, T_express in microseconds (u16 LE);
  SCAN 0x20 / FORCE_SCAN 0x21 -> type 0x81, multiple mode, 5-byte nodes:
      byte0 = quality << 2 | (not S) << 1 | S   (S = first node of a new revolution)
      byte1 = (angle_q6 & 0x7F) << 1 | 1        (check bit C = 1)
      byte2 = angle_q6 >> 7                     (angle_q6 = clockwise degrees * 64)
      byte3..4 = distance_q2 (mm * 4, u16 LE; 0 = no return)
  MOTOR_PWM 0xF0 (payload u16 LE) is the A2/A3 motor command; the A1 ignores it.

Motor: on the A1 the motor is switched by the USB adapter's DTR line (asserted = stopped,
which is what pyserial sets on open). A pty has no modem lines (TIOCMBIS fails with
ENOTTY on both sides), so the DTR level is carried out of band: the fake listens on a
Unix datagram socket at `<device path>.dtr`, and drivers.rplidar_a1.LidarSerial sends the
level there when the ioctl is unsupported. That is the only emulated part: with
motor_control="pwm" the fake behaves as an A2/A3 and follows MOTOR_PWM instead. While
the motor is stopped a scan request is acknowledged but no nodes flow (the real head
does not measure until it spins).

Rate: 360 nodes per revolution at 5.5 Hz is 1980 nodes/s = 9900 B/s; at 115200 baud
8N1 the line carries 11520 B/s, so the stream uses 86 % of it (checked at construction).
A pty has no baud rate, so the fake paces the bytes itself (in 10 ms bursts) and, like a
real UART, drops what the reader's full buffer cannot take (non-blocking writes).
`time_scale` runs the head faster for tests (the budget check is for real time);
`lossless` makes writes wait for the reader instead (benchmarks of decode capacity).

Each revolution samples the source once at its start (no motion distortion within a
revolution). The source returns (angles, ranges): CCW radians in the LiDAR frame and
metres, inf where there is no return (the Scan convention); the fake resamples them to
its own beam angles by nearest neighbour.
"""
from __future__ import annotations

import errno
import logging
import os
import pty
import select
import socket
import struct
import threading
import time
import tty
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

log = logging.getLogger(__name__)

SYNC1, SYNC2 = 0xA5, 0x5A
CMD_STOP, CMD_RESET, CMD_SCAN, CMD_FORCE_SCAN = 0x25, 0x40, 0x20, 0x21
CMD_GET_INFO, CMD_GET_HEALTH, CMD_GET_SAMPLERATE = 0x50, 0x52, 0x59
CMD_EXPRESS_SCAN, CMD_MOTOR_PWM = 0x82, 0xF0
TYPE_INFO, TYPE_HEALTH, TYPE_SAMPLERATE, TYPE_SCAN = 0x04, 0x06, 0x15, 0x81
MODE_SINGLE, MODE_MULTI = 0, 1
BOOT_BANNER = b"RP LIDAR System.\r\nFirmware Ver 1.29 - rtm, HW Ver 7\r\nModel: 18\r\n"

SourceFn = Callable[[], Tuple[np.ndarray, np.ndarray]]


def descriptor(length: int, mode: int, dtype: int) -> bytes:
    """A response descriptor: sync bytes, 30-bit length with the 2-bit mode, data type."""
    if not 0 <= length < (1 << 30) or mode not in (0, 1, 2, 3):
        raise ValueError("descriptor length %r / mode %r out of range" % (length, mode))
    return bytes((SYNC1, SYNC2)) + struct.pack("<I", length | (mode << 30)) + bytes((dtype,))


def encode_nodes(angles_cw_deg: np.ndarray, dist_mm: np.ndarray, quality: np.ndarray,
                 first_new: bool = True) -> bytes:
    """Measurement nodes (5 bytes each) for one revolution; node 0 carries S=1."""
    n = len(angles_cw_deg)
    out = np.empty((n, 5), dtype=np.uint8)
    s = np.zeros(n, dtype=np.uint8)
    if first_new and n:
        s[0] = 1
    q = np.clip(quality, 0, 63).astype(np.uint8)
    out[:, 0] = (q << 2) | ((1 - s) << 1) | s
    a = (np.mod(angles_cw_deg, 360.0) * 64.0).astype(np.int64) & 0x7FFF
    out[:, 1] = (((a & 0x7F) << 1) | 1).astype(np.uint8)
    out[:, 2] = (a >> 7).astype(np.uint8)
    d = np.clip(np.round(np.nan_to_num(dist_mm, nan=0.0, posinf=0.0) * 4.0), 0, 65535)
    d = d.astype(np.uint16)
    out[:, 3] = (d & 0xFF).astype(np.uint8)
    out[:, 4] = (d >> 8).astype(np.uint8)
    return out.tobytes()


def resample(src_angles: np.ndarray, src_ranges: np.ndarray,
             want_ccw: np.ndarray) -> np.ndarray:
    """Nearest-neighbour ranges of the source beams at the wanted CCW angles."""
    a = np.mod(np.asarray(src_angles, dtype=np.float64), 2 * np.pi)
    r = np.asarray(src_ranges, dtype=np.float64)
    if a.shape != r.shape or a.size == 0:
        raise ValueError("LiDAR source gave %s angles and %s ranges; expected two equal, "
                         "non-empty arrays" % (a.shape, r.shape))
    order = np.argsort(a, kind="stable")
    a, r = a[order], r[order]
    # Wrap the ends so the nearest neighbour works across 0 / 2 pi.
    a = np.concatenate(([a[-1] - 2 * np.pi], a, [a[0] + 2 * np.pi]))
    r = np.concatenate(([r[-1]], r, [r[0]]))
    w = np.mod(want_ccw, 2 * np.pi)
    idx = np.clip(np.searchsorted(a, w), 1, len(a) - 1)
    left_closer = (w - a[idx - 1]) < (a[idx] - w)
    return np.where(left_closer, r[idx - 1], r[idx])


class RplidarFake:
    """A pty device that behaves as an RPLIDAR A1 scanning the world given by `source`."""

    def __init__(self, source: SourceFn, device_path: str, *, rate_hz: float = 5.5,
                 nodes_per_rev: int = 360, time_scale: float = 1.0, baudrate: int = 115200,
                 motor_control: str = "dtr", model: int = 0x18, firmware: Tuple[int, int] = (1, 29),
                 hardware: int = 7, serial_number: bytes = bytes(range(0x10, 0x20)),
                 health: Tuple[int, int] = (0, 0), range_max_m: float = 12.0,
                 angle_jitter_deg: float = 0.3, clears_on_reset: bool = True,
                 lossless: bool = False, seed: int = 0) -> None:
        if not 1.0 <= rate_hz <= 15.0:
            raise ValueError("rate_hz %r outside the A1's 1..15 Hz" % (rate_hz,))
        if not 16 <= nodes_per_rev <= 2000:
            raise ValueError("nodes_per_rev %r outside 16..2000" % (nodes_per_rev,))
        if time_scale <= 0:
            raise ValueError("time_scale must be > 0, got %r" % (time_scale,))
        if motor_control not in ("dtr", "pwm"):
            raise ValueError("motor_control %r: expected 'dtr' (A1) or 'pwm' (A2/A3)"
                             % (motor_control,))
        if len(serial_number) != 16:
            raise ValueError("serial_number must be 16 bytes, got %d" % len(serial_number))
        need = rate_hz * nodes_per_rev * 5  # bytes/s at real time
        line = baudrate / 10.0  # 8N1: 10 bits per byte
        if need > line:
            raise ValueError("%.0f B/s of nodes exceed the %.0f B/s a %d baud line carries"
                             % (need, line, baudrate))
        self.source = source
        self.device_path = device_path
        self.rate_hz = rate_hz
        self.nodes_per_rev = nodes_per_rev
        self.time_scale = time_scale
        self.motor_control = motor_control
        self.range_max_m = range_max_m
        self.angle_jitter_deg = angle_jitter_deg
        self.info = bytes((model, firmware[1], firmware[0], hardware)) + bytes(serial_number)
        self.health = health
        self.clears_on_reset = clears_on_reset
        self.lossless = lossless
        self._garble = 0
        self._rng = np.random.default_rng(seed)
        self._master = -1
        self._slave = -1
        self._dtr_sock: Optional[socket.socket] = None
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._plugged = threading.Event()
        self._lock = threading.Lock()
        # Device state (power-on: idle, DTR asserted by the opener = motor stopped).
        self.dtr_asserted = True
        self.pwm = 0
        self.scanning = False
        self._rx = bytearray()
        self._rev: bytes = b""
        self._rev_pos = 0
        self._node_t0 = 0.0
        self._nodes_sent = 0
        self._banner_at: Optional[float] = None
        self.stats: Dict[str, int] = {"revolutions": 0, "bytes_out": 0, "bytes_dropped": 0,
                                      "requests": 0, "bad_requests": 0, "plugs": 0}
        self.commands: List[int] = []

    # --- lifecycle ---------------------------------------------------------------------

    @property
    def motor_running(self) -> bool:
        if self.motor_control == "dtr":
            return not self.dtr_asserted
        return self.pwm > 0

    @property
    def plugged(self) -> bool:
        return self._plugged.is_set()

    def start(self) -> "RplidarFake":
        self._bind_dtr_socket()
        self.plug()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="rplidar-fake", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.unplug()
        if self._dtr_sock is not None:
            self._dtr_sock.close()
            self._dtr_sock = None
            _unlink(self.device_path + ".dtr")

    def __enter__(self) -> "RplidarFake":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def plug(self) -> None:
        """Create a fresh pty and point the device path at it (power-on state)."""
        with self._lock:
            if self._plugged.is_set():
                return
            master, slave = pty.openpty()
            tty.setraw(master)
            tty.setraw(slave)
            os.set_blocking(master, False)
            tmp = self.device_path + ".tmp"
            _unlink(tmp)
            os.symlink(os.ttyname(slave), tmp)
            os.replace(tmp, self.device_path)
            self._master, self._slave = master, slave
            self.dtr_asserted, self.pwm, self.scanning = True, 0, False
            self._rx.clear()
            self.stats["plugs"] += 1
            self._plugged.set()
        log.info("RPLIDAR fake plugged at %s -> %s", self.device_path, os.ttyname(slave))

    def unplug(self) -> None:
        """Pull the USB cable: the pty goes away (readers see a hang-up), the path vanishes."""
        with self._lock:
            if not self._plugged.is_set():
                return
            self._plugged.clear()
            _unlink(self.device_path)
            for fd in (self._master, self._slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
            self._master = self._slave = -1
            self.scanning = False
        log.info("RPLIDAR fake unplugged from %s", self.device_path)

    def inject(self, data: bytes) -> None:
        """Write raw bytes onto the line (line noise, a burst, a torn node) for fault tests."""
        with self._lock:
            self._write(data)

    def garble_descriptors(self, n: int = 1) -> None:
        """The next n response descriptors go out with a corrupted sync byte."""
        self._garble += n

    def set_health(self, status: int, error_code: int = 0) -> None:
        """0 Good, 1 Warning, 2 Error (protection stop); cleared by RESET if clears_on_reset."""
        if status not in (0, 1, 2) or not 0 <= error_code <= 0xFFFF:
            raise ValueError("health status %r / code %r: expected 0..2 and a u16"
                             % (status, error_code))
        self.health = (status, error_code)

    # --- server ------------------------------------------------------------------------

    def _bind_dtr_socket(self) -> None:
        path = self.device_path + ".dtr"
        _unlink(path)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        sock.bind(path)
        sock.setblocking(False)
        self._dtr_sock = sock

    def _serve(self) -> None:
        tick = 0.01
        while not self._stop.is_set():
            fds = [self._dtr_sock] if self._dtr_sock is not None else []
            master = self._master
            if master >= 0:
                fds.append(master)
            try:
                ready, _, _ = select.select(fds, [], [], tick)
            except (OSError, ValueError):  # fd closed by unplug() meanwhile
                time.sleep(tick)
                continue
            if self._dtr_sock in ready:
                self._read_dtr()
            if master in ready:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    data = b""
                if data:
                    self._rx.extend(data)
                    self._parse()
            self._emit()

    def _read_dtr(self) -> None:
        assert self._dtr_sock is not None
        try:
            while True:
                msg = self._dtr_sock.recv(16)
                if msg[:1] in (b"0", b"1"):
                    was = self.motor_running
                    self.dtr_asserted = msg[:1] == b"1"
                    if was != self.motor_running:
                        log.debug("RPLIDAR fake motor %s (DTR)",
                                  "started" if self.motor_running else "stopped")
        except (BlockingIOError, OSError):
            pass

    def _parse(self) -> None:
        rx = self._rx
        while rx:
            if rx[0] != SYNC1:
                i = rx.find(bytes((SYNC1,)))
                self.stats["bad_requests"] += 1
                del rx[:len(rx) if i < 0 else i]
                continue
            if len(rx) < 2:
                return
            cmd = rx[1]
            if cmd & 0x80:
                if len(rx) < 3 or len(rx) < 4 + rx[2]:
                    return
                size = rx[2]
                frame = bytes(rx[:4 + size])
                del rx[:4 + size]
                chk = 0
                for b in frame[:-1]:
                    chk ^= b
                if chk != frame[-1]:
                    self.stats["bad_requests"] += 1
                    log.debug("RPLIDAR fake: bad checksum on command 0x%02x", cmd)
                    continue
                self._command(cmd, frame[3:-1])
            else:
                del rx[:2]
                self._command(cmd, b"")

    def _command(self, cmd: int, payload: bytes) -> None:
        self.stats["requests"] += 1
        self.commands.append(cmd)
        if cmd == CMD_STOP:
            self.scanning = False
        elif cmd == CMD_RESET:
            self.scanning = False
            if self.clears_on_reset:
                self.health = (0, 0)
            self._banner_at = time.monotonic() + 0.05 / self.time_scale
        elif cmd in (CMD_SCAN, CMD_FORCE_SCAN):
            d = descriptor(5, MODE_MULTI, TYPE_SCAN)
            if self._garble > 0:
                self._garble -= 1
                d = b"\x5A" + d[1:]
            self._write(d)
            self.scanning = True
            self._rev, self._rev_pos = b"", 0
        elif cmd == CMD_GET_INFO and not self.scanning:
            self._write(descriptor(20, MODE_SINGLE, TYPE_INFO) + self.info)
        elif cmd == CMD_GET_HEALTH and not self.scanning:
            status, code = self.health
            self._write(descriptor(3, MODE_SINGLE, TYPE_HEALTH) + struct.pack("<BH", status, code))
        elif cmd == CMD_GET_SAMPLERATE and not self.scanning:
            t_std = int(round(1e6 / (self.rate_hz * self.nodes_per_rev)))
            self._write(descriptor(4, MODE_SINGLE, TYPE_SAMPLERATE)
                        + struct.pack("<HH", t_std, t_std // 2))
        elif cmd == CMD_MOTOR_PWM and len(payload) == 2:
            self.pwm = struct.unpack("<H", payload)[0]
        else:
            # The A1 ignores what it does not know (express scan included).
            log.debug("RPLIDAR fake ignores command 0x%02x", cmd)

    def _new_revolution(self) -> None:
        n = self.nodes_per_rev
        step = 360.0 / n
        cw = np.arange(n) * step + self._rng.uniform(0.0, self.angle_jitter_deg, n)
        ccw = -np.radians(cw)
        angles, ranges = self.source()
        r = resample(angles, ranges, ccw)
        r = np.where(np.isfinite(r) & (r > 0) & (r <= self.range_max_m), r, 0.0)
        quality = np.where(r > 0, np.clip(63 - 3.0 * r, 10, 63), 0)
        self._rev = encode_nodes(cw, r * 1000.0, quality)
        self._rev_pos = 0
        self.stats["revolutions"] += 1

    def _emit(self) -> None:
        now = time.monotonic()
        if self._banner_at is not None and now >= self._banner_at:
            self._banner_at = None
            self._write(BOOT_BANNER)
        if not (self.scanning and self.motor_running and self._plugged.is_set()):
            self._node_t0 = now
            self._nodes_sent = 0
            return
        node_period = 1.0 / (self.rate_hz * self.nodes_per_rev * self.time_scale)
        due = int((now - self._node_t0) / node_period) - self._nodes_sent
        if due > max(4 * self.nodes_per_rev, 0.25 / node_period):
            # The thread was starved (> 0.25 s behind): do not burst a backlog.
            self._node_t0, self._nodes_sent, due = now, 0, 1
        chunks = []
        while due > 0:
            if self._rev_pos >= len(self._rev):
                try:
                    self._new_revolution()
                except Exception:  # a broken source must not kill the device
                    log.exception("LiDAR fake source failed; sending an empty revolution")
                    self._rev = encode_nodes(np.arange(self.nodes_per_rev) * 360.0
                                             / self.nodes_per_rev,
                                             np.zeros(self.nodes_per_rev),
                                             np.zeros(self.nodes_per_rev))
                    self._rev_pos = 0
            take = min(due, (len(self._rev) - self._rev_pos) // 5)
            chunks.append(self._rev[self._rev_pos:self._rev_pos + 5 * take])
            self._rev_pos += 5 * take
            self._nodes_sent += take
            due -= take
        if chunks:
            self._write(b"".join(chunks))

    def _write(self, data: bytes) -> None:
        fd = self._master
        if fd < 0:
            return
        if self.lossless:
            self._write_all(fd, data)
            return
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EBADF):
                log.warning("RPLIDAR fake write failed: %s", exc)
            n = 0
        self.stats["bytes_out"] += n
        self.stats["bytes_dropped"] += len(data) - n


    def _write_all(self, fd: int, data: bytes) -> None:
        """Benchmarks: wait for the reader instead of dropping (no UART does this)."""
        view = memoryview(data)
        while view and not self._stop.is_set() and self._master == fd:
            try:
                n = os.write(fd, view)
            except BlockingIOError:
                select.select([], [fd], [], 0.05)
                continue
            except OSError:
                return
            self.stats["bytes_out"] += n
            view = view[n:]


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
