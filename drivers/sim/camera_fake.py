"""The camera fake: a process writing raw BGR frames to stdout, as gst-launch's fdsink does.

    python -m drivers.sim.camera_fake --width 640 --height 480 --fps 15 [--socket PATH]

With --socket it asks a FrameServer (run by the HIL rig beside the simulated world) for
each frame: request b"F" + width, height (u16 LE each), reply width*height*3 bytes of BGR.
Without it, it writes a test pattern (moving bars) whose first 8 bytes carry the frame
counter (u64 LE), so tests can tell frames apart. Frames are paced at --fps (scaled by
--time-scale). The process exits quietly when the reader closes the pipe.
"""
from __future__ import annotations

import argparse
import logging
import os
import socket
import struct
import sys
import threading
import time
from typing import Callable, Optional

import numpy as np

log = logging.getLogger(__name__)

REQUEST = b"F"


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = sock.recv_into(view[got:])
        if not k:
            raise ConnectionError("frame server closed after %d of %d bytes" % (got, n))
        got += k
    return bytes(buf)


class FrameServer:
    """Serves rendered frames over a Unix stream socket (one thread per client)."""

    def __init__(self, render: Callable[[int, int], np.ndarray], path: str) -> None:
        self.render = render
        self.path = path
        self._sock: Optional[socket.socket] = None
        self._stop = threading.Event()
        self.served = 0

    def start(self) -> "FrameServer":
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.bind(self.path)
        self._sock.listen(4)
        self._sock.settimeout(0.2)
        threading.Thread(target=self._accept, name="frame-server", daemon=True).start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass

    def _accept(self) -> None:
        while not self._stop.is_set():
            sock = self._sock
            if sock is None:
                return
            try:
                conn, _ = sock.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            threading.Thread(target=self._client, args=(conn,), daemon=True,
                             name="frame-client").start()

    def _client(self, conn: socket.socket) -> None:
        with conn:
            while not self._stop.is_set():
                try:
                    head = _recv_exact(conn, 5)
                except (ConnectionError, OSError):
                    return
                if head[:1] != REQUEST:
                    log.warning("frame server: bad request %r; closing", head)
                    return
                w, h = struct.unpack("<HH", head[1:])
                try:
                    img = np.ascontiguousarray(self.render(w, h), dtype=np.uint8)
                    if img.shape != (h, w, 3):
                        raise ValueError("renderer gave %s, expected (%d, %d, 3)"
                                         % (img.shape, h, w))
                except Exception:
                    log.exception("frame server: render failed; sending grey")
                    img = np.full((h, w, 3), 128, dtype=np.uint8)
                self.served += 1  # counted first: the client may show the frame before
                try:                # sendall returns here
                    conn.sendall(img.tobytes())
                except OSError:
                    return


def pattern(width: int, height: int, seq: int) -> np.ndarray:
    img = np.empty((height, width, 3), dtype=np.uint8)
    x = (np.arange(width) + 4 * seq) % 256
    img[:] = x[None, :, None].astype(np.uint8)
    img[:, :, 1] = 255 - img[:, :, 0]
    img.reshape(-1)[:8] = np.frombuffer(struct.pack("<Q", seq), dtype=np.uint8)
    return img


def frame_counter(img: np.ndarray) -> int:
    """The counter a pattern frame carries in its first 8 bytes."""
    return struct.unpack("<Q", img.reshape(-1)[:8].tobytes())[0]


def main(argv: Optional[list] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, required=True)
    ap.add_argument("--height", type=int, required=True)
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--time-scale", type=float, default=1.0)
    ap.add_argument("--socket", default="", help="FrameServer socket; test pattern if empty")
    ap.add_argument("--frames", type=int, default=0, help="stop after this many (0: never)")
    args = ap.parse_args(argv)
    if not (16 <= args.width <= 8192 and 16 <= args.height <= 8192):
        ap.error("frame size %dx%d outside 16..8192" % (args.width, args.height))
    if args.fps <= 0 or args.time_scale <= 0:
        ap.error("--fps and --time-scale must be > 0")
    conn = None
    if args.socket:
        conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        conn.connect(args.socket)
    out = sys.stdout.buffer
    period = 1.0 / (args.fps * args.time_scale)
    n = args.width * args.height * 3
    req = REQUEST + struct.pack("<HH", args.width, args.height)
    nxt = time.monotonic()
    seq = 0
    try:
        while args.frames <= 0 or seq < args.frames:
            if conn is not None:
                conn.sendall(req)
                data = _recv_exact(conn, n)
            else:
                data = pattern(args.width, args.height, seq).tobytes()
            out.write(data)
            out.flush()
            seq += 1
            nxt += period
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                nxt = time.monotonic()
    except (BrokenPipeError, ConnectionError, KeyboardInterrupt):
        pass
    finally:
        try:
            sys.stdout = None  # type: ignore[assignment]  # no flush error at exit
        except Exception:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
