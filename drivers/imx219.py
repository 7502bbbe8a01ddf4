"""IMX219 camera on a Jetson (GStreamer), or any V4L2 camera / video file (OpenCV).

CSI path: a gst-launch-1.0 child process runs

    nvarguscamerasrc sensor-id=N ! video/x-raw(memory:NVMM),width=W,height=H,framerate=F
      ! nvvidconv flip-method=M ! video/x-raw,format=BGRx ! videoconvert
      ! video/x-raw,format=BGR ! fdsink fd=1

and the driver reads raw frames of exactly W*H*3 bytes from its stdout (`-q` keeps
gst-launch's own messages off that pipe). Where OpenCV is built with GStreamer the same
pipeline can end in appsink and be opened with cv2.CAP_GSTREAMER instead
(`csi_transport`). On a desktop the sim source runs drivers/sim/camera_fake.py in place
of gst-launch: the same pipe, the same raw format, the same read path.

A reader thread keeps only the newest frame (LatestBridge): a slow consumer gets fresh
frames, never a backlog. When the pipeline dies (EOF, short read, process exit) it is
started again after a back-off; a file source loops when it reaches its end. A source
silent for `stall_timeout_s` (a hung pipe, or an OpenCV read or open that never returns)
has its reader abandoned and a fresh one started (see the thread notes in Camera).
"""
from __future__ import annotations

import fractions
import logging
import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from typing import Any, Dict, List, Optional

import numpy as np

from drivers.stream_bridge import LatestBridge
from runtime.clock import Clock
from runtime.config import CameraConfig
from runtime.types import Frame

log = logging.getLogger(__name__)


def _framerate(fps: float) -> str:
    f = fractions.Fraction(fps).limit_denominator(1001)
    return "%d/%d" % (f.numerator, f.denominator)


def csi_pipeline(cfg: CameraConfig, sink: str = "fdsink fd=1") -> str:
    """The GStreamer pipeline for the IMX219 through nvarguscamerasrc."""
    return ("nvarguscamerasrc sensor-id=%d ! video/x-raw(memory:NVMM),width=%d,height=%d,"
            "framerate=%s,format=NV12 ! nvvidconv flip-method=%d ! video/x-raw,width=%d,"
            "height=%d,format=BGRx ! videoconvert ! video/x-raw,format=BGR ! %s"
            % (cfg.sensor_id, cfg.width, cfg.height, _framerate(cfg.fps), cfg.flip,
               cfg.width, cfg.height, sink))


def gst_launch_argv(cfg: CameraConfig, gst_launch: str = "gst-launch-1.0") -> List[str]:
    """argv of the gst-launch child; it splits the description on whitespace itself."""
    return [gst_launch, "-q", "-e"] + csi_pipeline(cfg).split()


def sim_argv(cfg: CameraConfig, socket_path: str = "", time_scale: float = 1.0) -> List[str]:
    """argv of the camera fake writing the same raw BGR stream (drivers/sim/camera_fake)."""
    argv = [sys.executable, "-m", "drivers.sim.camera_fake", "--width", str(cfg.width),
            "--height", str(cfg.height), "--fps", repr(cfg.fps),
            "--time-scale", repr(time_scale)]
    if socket_path:
        argv += ["--socket", socket_path]
    return argv


def opencv_has_gstreamer() -> bool:
    try:
        import cv2
    except ImportError:
        return False
    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GStreamer:"):
            return "YES" in line
    return False


def _is_fifo(path: str) -> bool:
    """A named pipe another process writes a video stream into is a file source too."""
    try:
        return stat.S_ISFIFO(os.stat(path).st_mode)
    except OSError:
        return False


class PipeReader:
    """A child process writing raw BGR frames to its stdout."""

    def __init__(self, argv: List[str], width: int, height: int) -> None:
        if not argv:
            raise ValueError("camera pipeline command is empty")
        self.argv = argv
        self.frame_bytes = width * height * 3
        self.shape = (height, width, 3)
        self.last_stderr = ""
        env = dict(os.environ)
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     stdin=subprocess.DEVNULL, bufsize=0,
                                     start_new_session=True, env=env)
        self._err = threading.Thread(target=self._drain_stderr, daemon=True,
                                     name="camera-stderr")
        self._err.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _drain_stderr(self) -> None:
        assert self.proc.stderr is not None
        for raw in iter(self.proc.stderr.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip()
            if line:
                self.last_stderr = line
                log.warning("camera pipeline: %s", line)

    def read(self) -> Optional[np.ndarray]:
        """One frame, or None when the pipe ended (the process died or closed it)."""
        assert self.proc.stdout is not None
        img = np.empty(self.shape, dtype=np.uint8)
        view = memoryview(img.reshape(-1))
        got = 0
        while got < self.frame_bytes:
            n = self.proc.stdout.readinto(view[got:])
            if not n:
                if got:
                    log.warning("camera pipe ended mid-frame (%d of %d bytes)", got,
                                self.frame_bytes)
                return None
            got += n
        return img

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=2.0)
            except (ProcessLookupError, PermissionError):
                pass
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=2.0)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()


class CaptureReader:
    """cv2.VideoCapture: a V4L2 node, a video file (looped), or a GStreamer appsink."""

    def __init__(self, what: str, width: int, height: int, backend: Optional[int] = None,
                 pace_s: float = 0.0) -> None:
        import cv2
        self._cv2 = cv2
        self.cap = cv2.VideoCapture(what) if backend is None else cv2.VideoCapture(what, backend)
        if not self.cap.isOpened():
            raise OSError("OpenCV could not open %r" % what)
        if backend == cv2.CAP_V4L2:
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self.size = (width, height)
        self.pace_s = pace_s
        self._next = time.monotonic()
        self.pid = -1

    def read(self) -> Optional[np.ndarray]:
        if self.pace_s:  # a file reads instantly: deliver it at the configured rate
            delay = self._next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self._next = max(self._next + self.pace_s, time.monotonic())
        ok, img = self.cap.read()
        if not ok or img is None:
            return None
        if (img.shape[1], img.shape[0]) != self.size:
            img = self._cv2.resize(img, self.size, interpolation=self._cv2.INTER_AREA)
        return img

    def close(self) -> None:
        self.cap.release()


class Camera:
    """Frames from the configured source, newest only, restarted when the source dies."""

    def __init__(self, config: CameraConfig, clock: Clock, *, argv: Optional[List[str]] = None,
                 restart_backoff_s: Optional[float] = None, stall_timeout_s: float = 5.0,
                 time_scale: float = 1.0) -> None:
        self.config = config
        self.clock = clock
        self.argv = argv
        self.restart_backoff_s = (config.restart_backoff_s if restart_backoff_s is None
                                  else restart_backoff_s)
        self.stall_timeout_s = stall_timeout_s
        self.time_scale = time_scale
        self.frames: LatestBridge[Frame] = LatestBridge(clock, "camera frame")
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._reader: Any = None
        self._reader_lock = threading.Lock()
        self._last_frame_mono = time.monotonic()
        self.seq = 0
        self.restarts = 0
        self.state = "stopped"
        self.last_error = ""
        self._gen = 0  # reader generation: frames from an older one are dropped
        self._reader_thread: Optional[threading.Thread] = None
        self._abandoned: List[threading.Thread] = []
        self.transport = self._transport()

    def _transport(self) -> str:
        c = self.config
        if self.argv is not None or c.source == "sim":
            return "pipe"
        if c.source == "csi":
            want = c.csi_transport
            if want == "auto":
                return "opencv-gstreamer" if opencv_has_gstreamer() else "pipe"
            return "opencv-gstreamer" if want == "opencv" else "pipe"
        return "opencv"

    def _open(self) -> Any:
        c = self.config
        if self.transport == "pipe":
            if self.argv is not None:
                argv = self.argv
            elif c.source == "sim":
                argv = sim_argv(c, time_scale=self.time_scale)
            else:
                exe = shutil.which("gst-launch-1.0")
                if exe is None:
                    raise OSError("gst-launch-1.0 not found (install GStreamer, or set "
                                  "hardware.camera.source = 'v4l2' or 'file')")
                argv = gst_launch_argv(c, exe)
            return PipeReader(argv, c.width, c.height)
        import cv2
        if self.transport == "opencv-gstreamer":
            sink = "appsink drop=true max-buffers=1 sync=false"
            return CaptureReader(csi_pipeline(c, sink), c.width, c.height, cv2.CAP_GSTREAMER)
        if c.source == "v4l2":
            return CaptureReader(c.device, c.width, c.height, cv2.CAP_V4L2)
        if not (os.path.isfile(c.device) or _is_fifo(c.device)):
            raise OSError("video file %s not found (expected a file or a named pipe)"
                          % c.device)
        return CaptureReader(c.device, c.width, c.height,
                             pace_s=1.0 / (c.fps * self.time_scale))

    # --- public ------------------------------------------------------------------------

    def start(self, loop: Optional[Any] = None) -> None:
        if loop is not None:
            self.frames.attach(loop)
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
            self._thread.start()

    async def next_frame(self, timeout: Optional[float] = None) -> Frame:
        return await self.frames.next(timeout)

    @property
    def pid(self) -> int:
        r = self._reader
        return getattr(r, "pid", -1) if r is not None else -1

    def close(self) -> None:
        """Stop streaming. Returns promptly even when a capture read is blocked: that
        reader is abandoned (a daemon thread) and closes its source if it ever returns."""
        self._stop.set()
        with self._reader_lock:
            gen = self._gen
        self._abandon(gen)
        if self._thread is not None:
            self._thread.join(timeout=3.0)
            self._thread = None
        t = self._reader_thread
        if t is not None:
            t.join(timeout=1.0)  # a reader that is not stuck finishes its read and exits
            if t.is_alive():
                log.warning("camera reader is blocked in the driver; abandoned (daemon)")
                self._abandoned.append(t)
            self._reader_thread = None
        self.state = "stopped"

    def status(self) -> Dict[str, Any]:
        return {"state": self.state, "source": self.config.source, "transport": self.transport,
                "size": [self.config.width, self.config.height], "frames": self.seq,
                "restarts": self.restarts, "last_error": self.last_error,
                "abandoned_readers": sum(1 for t in self._abandoned if t.is_alive())}

    # --- threads -----------------------------------------------------------------------
    #
    # The supervisor (_run) starts one reader thread per attempt, numbered by a generation
    # counter, and watches it: a reader that ends is restarted after the back-off; one
    # silent for stall_timeout_s (a blocked pipe read, a cv2 VideoCapture.read() or open
    # that never returns) is abandoned: the generation moves on, so anything it reads later
    # is dropped, a pipeline child is killed, and a fresh reader starts after the
    # back-off. A blocked OpenCV capture is not released from here: cv2 is not
    # thread-safe, and releasing under a read in progress can crash the process; the
    # stuck thread (a daemon) releases its own capture if its read ever returns. At most MAX_ABANDONED stuck readers are kept
    # before the camera stops starting new ones ("stalled"): each may hold the device, and
    # OpenCV's FFmpeg backend opens one capture at a time, so a hung open queues the rest.

    MAX_ABANDONED = 3

    def _run(self) -> None:
        warned_stuck = False
        while not self._stop.is_set():
            self._abandoned = [t for t in self._abandoned if t.is_alive()]
            if len(self._abandoned) >= self.MAX_ABANDONED:
                msg = ("%d camera readers are blocked in the driver and never returned; "
                       "not opening another until one does" % len(self._abandoned))
                if not warned_stuck:
                    log.error("%s", msg)
                    warned_stuck = True
                # the reason before the state: status() read from another thread never
                # shows "stalled" with the previous reader's error (seen in CI under load)
                self.last_error = msg
                self.state = "stalled"
                self._stop.wait(max(self.restart_backoff_s, 0.25))
                continue
            warned_stuck = False
            self.state = "starting"
            done = threading.Event()
            with self._reader_lock:
                self._gen += 1
                gen = self._gen
            self._last_frame_mono = time.monotonic()
            t = threading.Thread(target=self._read_loop, args=(gen, done), daemon=True,
                                 name="camera-reader-%d" % gen)
            self._reader_thread = t
            t.start()
            while not done.wait(0.1) and not self._stop.is_set():
                silent = time.monotonic() - self._last_frame_mono
                if silent > self.stall_timeout_s:
                    self._note("camera silent for %.1f s: reader abandoned and restarted"
                               % self.stall_timeout_s)
                    self._abandon(gen)
                    if t.is_alive():
                        self._abandoned.append(t)
                    break
            if self._stop.is_set():
                break
            self.state = "restarting"
            self.restarts += 1
            self._stop.wait(self.restart_backoff_s)

    def _read_loop(self, gen: int, done: threading.Event) -> None:
        reader = None
        try:
            reader = self._open()
            with self._reader_lock:
                if gen != self._gen:
                    return  # abandoned while opening (the finally closes it)
                self._reader = reader
            while True:
                img = reader.read()
                if img is None:
                    break
                with self._reader_lock:
                    if gen != self._gen:
                        return  # abandoned: a late frame from a stuck read is dropped
                    self._last_frame_mono = time.monotonic()
                    self.state = "streaming"
                    self.seq += 1
                    self.frames.publish(Frame(self.clock.now(), img, self.seq))
            if gen == self._gen and not self._stop.is_set():
                err = getattr(reader, "last_stderr", "")
                self._note("camera source ended%s" % (": " + err if err else ""))
        except Exception as exc:  # a failed start is retried, never fatal
            if gen == self._gen and not self._stop.is_set():
                self._note("camera source failed to start: %s" % exc)
        finally:
            with self._reader_lock:
                if self._reader is reader:
                    self._reader = None
            if reader is not None:
                try:
                    reader.close()  # in this thread: never concurrent with its read()
                except Exception:
                    pass
            if gen != self._gen and not self._stop.is_set():
                log.info("abandoned camera reader %d returned and closed its source", gen)
            done.set()

    def _note(self, msg: str) -> None:
        if msg != self.last_error:
            log.warning("%s; restarting in %.1f s", msg, self.restart_backoff_s)
        self.last_error = msg

    def _abandon(self, gen: int) -> None:
        """Make reader `gen` stale (its frames are dropped from now on) and kill its
        pipeline child, which ends a blocked pipe read; an OpenCV read is left to return."""
        with self._reader_lock:
            if self._gen == gen:
                self._gen += 1
            reader, self._reader = self._reader, None
        if isinstance(reader, PipeReader) and reader.proc.poll() is None:
            try:
                os.killpg(reader.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
