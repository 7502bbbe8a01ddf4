"""RPLIDAR A1 driver: rplidar-roboticia (pyserial underneath) in a reader thread.

The protocol work (requests, descriptors, node decoding, the buffer-overrun restart) is
rplidar-roboticia's, unmodified. This module adds what a robot needs around it:

- device info and health at start (a health Error triggers a core reset, as SLAMTEC
  recommends), motor start/stop, STOP on close;
- full revolutions assembled from `iter_measures` into runtime.types.Scan (CCW radians in
  the LiDAR frame, metres, inf where the head saw nothing), handed to asyncio through a
  newest-only bridge, never blocking the loop;
- recovery: a descriptor or node error (stream out of sync) restarts the scan on the open
  port; a serial error (USB cable pulled) closes the port and reopens it until the device
  is back; a silent device (no node for `stall_timeout_s`) is treated as gone.

Motor: the A1's adapter board switches the motor with DTR; rplidar-roboticia toggles it
through pyserial. `LidarSerial` is pyserial's Serial with one difference: where the port
has no modem lines (a pty, i.e. drivers/sim/lidar_fake.py) the DTR level is sent to the
fake's side-band socket `<port>.dtr` instead of failing with ENOTTY. On a real CP2102 the
ioctl works and the side band is never used.
"""
from __future__ import annotations

import errno
import logging
import math
import os
import socket
import threading
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import serial
from rplidar import STOP_BYTE, RPLidar, RPLidarException

from drivers.stream_bridge import LatestBridge
from runtime.clock import Clock
from runtime.config import LidarConfig
from runtime.types import Scan

log = logging.getLogger(__name__)

# rplidar-roboticia logs every motor start and health query at INFO; on a robot that
# restarts scans after each fault that is noise, so its logger starts at WARNING.
logging.getLogger(__name__ + ".rplidar").setLevel(logging.WARNING)

# Most nodes a revolution may hold before it is emitted anyway (a missing start flag
# must not grow the buffer without bound): the A1 gives about 360 per turn.
MAX_NODES_PER_REV = 4096


class LidarError(RuntimeError):
    """The RPLIDAR could not be opened, or reported a hardware failure."""


class LidarSerial(serial.Serial):
    """pyserial's Serial; on a port without modem lines DTR goes to `<port>.dtr`."""

    def _update_dtr_state(self) -> None:
        try:
            super()._update_dtr_state()
        except OSError as exc:
            if exc.errno not in (errno.ENOTTY, errno.EINVAL):
                raise
            self._dtr_sideband(bool(self._dtr_state))

    def _dtr_sideband(self, asserted: bool) -> None:
        path = str(self.port) + ".dtr"
        if not os.path.exists(path):
            log.debug("%s has no modem lines and no DTR side band; motor line not driven",
                      self.port)
            return
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.sendto(b"1" if asserted else b"0", path)
        except OSError as exc:
            log.debug("DTR side band %s: %s", path, exc)
        finally:
            sock.close()


class _RPLidar(RPLidar):
    """rplidar-roboticia's RPLidar opening its port as a LidarSerial (protocol unchanged)."""

    def connect(self) -> None:
        if self._serial is not None:
            self.disconnect()
        try:
            # exclusive: a second opener (grip doctor while the service runs) must not
            # send STOP into a running scan; it gets "could not exclusively lock" instead.
            self._serial = LidarSerial(self.port, self.baudrate, parity=serial.PARITY_NONE,
                                       stopbits=serial.STOPBITS_ONE, timeout=self.timeout,
                                       exclusive=True)
        except serial.SerialException as err:
            raise RPLidarException("Failed to connect to the sensor due to: %s" % err)


def open_lidar(port: str, baudrate: int = 115200, timeout: float = 1.0) -> RPLidar:
    """An rplidar-roboticia RPLidar on `port` (raises RPLidarException if it cannot open)."""
    return _RPLidar(port, baudrate=baudrate, timeout=timeout,
                    logger=logging.getLogger(__name__ + ".rplidar"))


def _query(lidar: RPLidar, what: str) -> Any:
    """get_info / get_health, flushing a stream left running by a previous owner first."""
    fn = lidar.get_info if what == "info" else lidar.get_health
    out = fn()
    if isinstance(out, str):  # rplidar-roboticia returns a message when bytes are waiting
        lidar.stop()
        out = fn()
        if isinstance(out, str):
            raise LidarError("RPLIDAR keeps streaming; cannot read its %s" % what)
    if what == "health":
        # The health error code is a little-endian u16 on the wire (SLAMTEC SDK:
        # packed {u8 status; u16 error_code}); rplidar-roboticia 0.9.5 assembles it
        # big-endian, so swap its bytes back.
        status, code = out
        out = (status, ((code & 0xFF) << 8) | (code >> 8))
    return out


def probe(port: str, baudrate: int = 115200, timeout: float = 1.0,
          deadline_s: float = 3.0) -> Dict[str, Any]:
    """Open, read device info and health, close. Raises LidarError naming the problem.

    rplidar-roboticia waits for a reply without a time limit; a timer closes the port
    after `deadline_s` so a silent or foreign device cannot hang the caller.
    """
    if not os.path.exists(port):
        raise LidarError("%s does not exist" % port)
    try:
        lidar = open_lidar(port, baudrate, timeout)
    except RPLidarException as exc:
        raise LidarError(str(exc))
    expired = threading.Event()

    def _expire() -> None:
        expired.set()
        try:
            lidar._serial.close()
        except Exception:  # already closed
            pass

    timer = threading.Timer(deadline_s, _expire)
    timer.daemon = True
    timer.start()
    try:
        lidar.stop()
        info = _query(lidar, "info")
        status, code = _query(lidar, "health")
        return {"model": info["model"], "firmware": "%d.%02d" % info["firmware"],
                "hardware": info["hardware"], "serial": info["serialnumber"],
                "health": status, "error_code": code}
    except Exception as exc:  # whatever the library raises on garbage or a closed port
        # A short descriptor means the serial read timed out: nothing answered.
        if expired.is_set() or "Descriptor length mismatch" in str(exc):
            raise LidarError("%s gave no RPLIDAR reply within %.1f s (is it an RPLIDAR, "
                             "at %d baud?)" % (port, min(deadline_s, timeout) if not
                                               expired.is_set() else deadline_s, baudrate))
        raise LidarError("%s answered badly: %s: %s" % (port, type(exc).__name__, exc))
    finally:
        timer.cancel()
        try:
            lidar.disconnect()
        except Exception:
            pass


class RplidarA1:
    """Streams Scans from an RPLIDAR A1 (or the pty fake) and survives losing it."""

    def __init__(self, config: LidarConfig, clock: Clock, *, port: Optional[str] = None,
                 reconnect_s: Optional[float] = None, stall_timeout_s: Optional[float] = None,
                 max_buf_bytes: int = 3000) -> None:
        self.config = config
        self.clock = clock
        self.port = port or config.port
        self.reconnect_s = config.reconnect_s if reconnect_s is None else reconnect_s
        # Clock seconds (a time-scaled clock runs faster than the device's real-time steps).
        self.stall_timeout_s = (config.stall_timeout_s if stall_timeout_s is None
                                else stall_timeout_s)
        self.max_buf_bytes = max_buf_bytes
        self.scans: LatestBridge[Scan] = LatestBridge(clock, "LiDAR scan")
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._lidar: Optional[RPLidar] = None
        self._lidar_lock = threading.Lock()
        self._progress = 0  # bumped per node and per session step; the watchdog reads it
        self.state = "stopped"
        self.info: Dict[str, Any] = {}
        self.health_status: Tuple[str, int] = ("unknown", 0)
        self.counters = {"scans": 0, "resyncs": 0, "reconnects": 0, "errors": 0}
        self.last_error = ""

    # --- public ------------------------------------------------------------------------

    def start(self, loop: Optional[Any] = None) -> None:
        if loop is not None:
            self.scans.attach(loop)
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="rplidar", daemon=True)
        self._thread.start()

    async def next_scan(self, timeout: Optional[float] = None) -> Scan:
        return await self.scans.next(timeout)

    def close(self) -> None:
        """Stop scanning and the motor, release the port. Safe to call more than once."""
        self._stop.set()
        t = self._thread
        if t is not None:
            t.join(timeout=1.5)
            if t.is_alive():  # stuck inside the library waiting for bytes: pull the port
                self._force_close()
                t.join(timeout=2.0)
        self._thread = None
        self.state = "stopped"

    def status(self) -> Dict[str, Any]:
        return {"state": self.state, "port": self.port, "info": dict(self.info),
                "health": self.health_status[0], "error_code": self.health_status[1],
                "last_error": self.last_error, **self.counters}

    # --- reader thread -----------------------------------------------------------------

    def _run(self) -> None:
        watchdog = threading.Thread(target=self._watchdog, name="rplidar-watchdog",
                                    daemon=True)
        watchdog.start()
        outage_logged = False
        while not self._stop.is_set():
            try:
                self._session()
                outage_logged = False
            except (RPLidarException, LidarError) as exc:
                if not os.path.exists(self.port):
                    self.state = "disconnected"
                    if not outage_logged:
                        log.warning("RPLIDAR at %s is gone (%s); waiting for it", self.port, exc)
                        outage_logged = True
                else:
                    self._note_error("RPLIDAR: %s" % exc)
            except (serial.SerialException, OSError, TypeError, ValueError, IndexError) as exc:
                # TypeError/ValueError: the port was closed under the library by the
                # watchdog or an unplug; IndexError: a truncated reply.
                self.state = "disconnected"
                if not self._stop.is_set():  # closing pulls the port from under the library
                    self._note_error("RPLIDAR link lost: %s: %s" % (type(exc).__name__, exc))
            finally:
                self._release()
            if not self._stop.is_set():
                self.counters["reconnects"] += 1
                self._stop.wait(self.reconnect_s)
        watchdog.join(timeout=1.0)

    def _note_error(self, msg: str) -> None:
        self.counters["errors"] += 1
        if msg != self.last_error:
            log.warning("%s", msg)
        self.last_error = msg

    def _session(self) -> None:
        self.state = "connecting"
        lidar = open_lidar(self.port, self.config.baudrate, self.config.timeout)
        with self._lidar_lock:
            self._lidar = lidar
        self._progress += 1
        lidar.stop()  # a stream left running by a previous owner would garble replies
        info = _query(lidar, "info")
        self.info = {"model": info["model"], "firmware": "%d.%02d" % info["firmware"],
                     "hardware": info["hardware"], "serial": info["serialnumber"]}
        status, code = _query(lidar, "health")
        if status == "Error":
            log.warning("RPLIDAR health Error (code %d): resetting its core", code)
            lidar.reset()
            status, code = _query(lidar, "health")
            if status == "Error":
                self.health_status = (status, code)
                raise LidarError("RPLIDAR hardware failure, error code %d after reset" % code)
        self.health_status = (status, code)
        log.info("RPLIDAR on %s: model %d firmware %s hardware %d serial %s, health %s",
                 self.port, info["model"], self.info["firmware"], info["hardware"],
                 info["serialnumber"], status)
        while not self._stop.is_set():
            try:
                self._stream(lidar)
            except RPLidarException as exc:
                # Descriptor or node error: the byte stream lost its framing. Restart the
                # scan on the open port (STOP, flush, health, SCAN).
                self.counters["resyncs"] += 1
                self._note_error("RPLIDAR stream out of sync (%s); restarting the scan" % exc)
                lidar.stop()
                self._progress += 1

    def _stream(self, lidar: RPLidar) -> None:
        self.state = "scanning"
        rev: List[Tuple[float, float, int]] = []
        append = rev.append
        # iter_measures starts the motor and the scan, and restarts the scan itself when
        # more than max_buf_bytes wait (the consumer fell behind; 0 disables that).
        for new_scan, quality, angle, distance in lidar.iter_measures("normal",
                                                                      self.max_buf_bytes):
            self._progress += 1
            if (new_scan and rev) or len(rev) >= MAX_NODES_PER_REV:
                self._publish(rev)
                rev.clear()
                if self._stop.is_set():
                    return
            append((angle, distance, quality))

    def _publish(self, rev: List[Tuple[float, float, int]]) -> None:
        if len(rev) < 5:  # a fragment around a restart is not a revolution
            return
        a = np.asarray(rev, dtype=np.float64)
        angles = (np.radians(-a[:, 0]) + math.pi) % (2.0 * math.pi) - math.pi
        d = a[:, 1]
        ranges = np.where(d > 0, d / 1000.0, np.inf)
        scan = Scan(stamp=self.clock.now(), angles=angles, ranges=ranges,
                    quality=a[:, 2].astype(np.uint8), range_min=self.config.range_min,
                    range_max=self.config.range_max)
        self.counters["scans"] += 1
        self.scans.publish(scan)

    def _watchdog(self) -> None:
        seen, since = -1, self.clock.now()
        while not self._stop.wait(0.25):
            now = self.clock.now()
            if self._progress != seen or self.state not in ("scanning", "connecting"):
                seen, since = self._progress, now
            elif now - since > self.stall_timeout_s:
                log.warning("RPLIDAR silent for %.1f s: closing the port to recover",
                            self.stall_timeout_s)
                since = now
                self._force_close()

    def _force_close(self) -> None:
        with self._lidar_lock:
            lidar = self._lidar
        if lidar is not None and lidar._serial is not None:
            try:
                lidar._serial.close()
            except Exception:  # closing a dead port may fail in many ways; all mean closed
                pass

    def _release(self) -> None:
        with self._lidar_lock:
            lidar, self._lidar = self._lidar, None
        if lidar is None:
            return
        ser = lidar._serial
        if ser is not None and ser.is_open and os.path.exists(self.port):
            try:
                lidar._send_cmd(STOP_BYTE)  # no 0.1 s flush wait: we are leaving
                lidar.stop_motor()
            except Exception:  # the device may be gone; releasing must not raise
                pass
        try:
            lidar.disconnect()
        except Exception:
            pass
