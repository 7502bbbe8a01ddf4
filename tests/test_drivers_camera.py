"""Camera: the driver's pipe read path against the camera fake process, restarts, files."""
from __future__ import annotations

import asyncio
import os
import signal
import sys
import threading

import numpy as np
import pytest

from drivers.imx219 import Camera, csi_pipeline, gst_launch_argv, sim_argv
from drivers.sim.camera_fake import FrameServer, frame_counter
from runtime.clock import RealClock
from runtime.config import CameraConfig

pytestmark = pytest.mark.timeout(60)


def test_csi_pipeline_is_the_jetson_one():
    cfg = CameraConfig(width=1280, height=720, fps=7.5, sensor_id=1, flip=2)
    argv = gst_launch_argv(cfg)
    assert argv[:2] == ["gst-launch-1.0", "-q"]  # -q: no messages on the frame pipe
    desc = " ".join(argv[3:])
    assert desc == csi_pipeline(cfg)
    for part in ("nvarguscamerasrc sensor-id=1", "width=1280,height=720,framerate=15/2",
                 "nvvidconv flip-method=2", "format=BGRx ! videoconvert",
                 "video/x-raw,format=BGR ! fdsink fd=1"):
        assert part in desc
    assert "appsink" in csi_pipeline(cfg, "appsink drop=true")


def cam_cfg(**kw):
    base = dict(source="sim", width=64, height=48, fps=30.0, restart_backoff_s=0.1)
    base.update(kw)
    return CameraConfig(**base)


async def test_frames_arrive_through_the_pipe_newest_only():
    cam = Camera(cam_cfg(), RealClock())
    cam.start(asyncio.get_running_loop())
    try:
        f1 = await cam.next_frame(timeout=5.0)
        assert f1.image.shape == (48, 64, 3) and f1.image.dtype == np.uint8
        await asyncio.sleep(0.4)  # a slow consumer: ~12 frames go by
        f2 = await cam.next_frame(timeout=2.0)
        assert frame_counter(f2.image) - frame_counter(f1.image) > 5
        assert f2.seq > f1.seq and f2.stamp > f1.stamp
        assert cam.status()["state"] == "streaming" and cam.status()["transport"] == "pipe"
    finally:
        cam.close()
    assert cam.pid == -1


async def test_killed_pipeline_is_restarted():
    cam = Camera(cam_cfg(), RealClock())
    cam.start(asyncio.get_running_loop())
    try:
        await cam.next_frame(timeout=5.0)
        pid = cam.pid
        os.kill(pid, signal.SIGKILL)
        f = await cam.next_frame(timeout=5.0)
        f = await cam.next_frame(timeout=5.0)  # frames resume from a new process
        assert cam.restarts >= 1 and cam.pid not in (pid, -1)
        assert frame_counter(f.image) < 100  # a fresh counter: the new process
        assert "ended" in cam.status()["last_error"]
    finally:
        cam.close()


async def test_rendered_frames_come_from_the_frame_server(tmp_path):
    def render(w, h):
        img = np.zeros((h, w, 3), dtype=np.uint8)
        img[:, :, 2] = 200
        img[h // 2:, :, 0] = 77
        return img

    srv = FrameServer(render, str(tmp_path / "frames.sock")).start()
    cfg = cam_cfg()
    cam = Camera(cfg, RealClock(), argv=sim_argv(cfg, srv.path))
    cam.start(asyncio.get_running_loop())
    try:
        f = await cam.next_frame(timeout=5.0)
        assert np.array_equal(f.image, render(64, 48))
        assert srv.served >= 1
    finally:
        cam.close()
        srv.close()


async def test_a_broken_command_is_retried_without_crashing():
    cam = Camera(cam_cfg(), RealClock(), argv=[sys.executable, "-c", "import sys; "
                                               "sys.stdout.buffer.write(b'x' * 100)"])
    cam.start(asyncio.get_running_loop())
    try:
        with pytest.raises(asyncio.TimeoutError):
            await cam.next_frame(timeout=0.8)
        assert cam.restarts >= 2 and "ended" in cam.status()["last_error"]
    finally:
        cam.close()


async def test_video_file_source_loops(tmp_path):
    cv2 = pytest.importorskip("cv2")
    path = str(tmp_path / "clip.avi")
    w = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (80, 60))
    for i in range(5):
        w.write(np.full((60, 80, 3), 40 * i, dtype=np.uint8))
    w.release()
    cam = Camera(CameraConfig(source="file", device=path, width=40, height=30, fps=50.0,
                              restart_backoff_s=0.05), RealClock())
    cam.start(asyncio.get_running_loop())
    try:
        seen = [await cam.next_frame(timeout=3.0) for _ in range(8)]
        assert seen[0].image.shape == (30, 40, 3)  # resized to the configured size
        assert cam.restarts >= 1  # reached the end and reopened
    finally:
        cam.close()
    missing = Camera(CameraConfig(source="file", device=str(tmp_path / "none.avi")),
                     RealClock(), restart_backoff_s=0.05)
    missing.start()
    await asyncio.sleep(0.2)
    missing.close()
    assert "not found" in missing.last_error


async def test_a_silent_pipeline_is_killed_and_restarted():
    cam = Camera(cam_cfg(), RealClock(), stall_timeout_s=0.5,
                 argv=[sys.executable, "-c", "import time; time.sleep(60)"])
    cam.start(asyncio.get_running_loop())
    try:
        await asyncio.sleep(1.6)
        assert cam.restarts >= 1 and "silent" in cam.status()["last_error"]
    finally:
        cam.close()


def clip_bytes(path, bgr, n):
    """An MJPG AVI of n 64x48 frames of one colour, as bytes (a real OpenCV stream)."""
    cv2 = pytest.importorskip("cv2")
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    for _ in range(n):
        w.write(np.full((48, 64, 3), bgr, dtype=np.uint8))
    w.release()
    with open(str(path), "rb") as fh:
        return fh.read()


class FifoFeeder:
    """Writes a video into a named pipe, then keeps the pipe open without writing: the
    OpenCV capture reading it blocks in read(2), as on a hung camera or stream."""

    def __init__(self, fifo, data):
        self.fifo, self.data = fifo, data
        self.fd = None
        self.opened = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        self.fd = os.open(self.fifo, os.O_WRONLY)  # waits for the capture to open it
        self.opened.set()
        os.write(self.fd, self.data)

    def finish(self, more=b""):
        """Write `more`, then close: the blocked read returns."""
        if self.fd is not None:
            if more:
                os.write(self.fd, more)
            os.close(self.fd)
            self.fd = None


def colour(frame):
    b, g, r = (float(frame.image[..., k].mean()) for k in range(3))
    return "red" if r > 150 > g else "green" if g > 150 > r else "?"


async def wait_until(pred, timeout=10.0):
    for _ in range(int(timeout / 0.05)):
        if pred():
            return True
        await asyncio.sleep(0.05)
    return pred()


async def test_a_blocked_opencv_capture_is_abandoned_and_a_fresh_one_streams(tmp_path):
    red = clip_bytes(tmp_path / "red.avi", (0, 0, 220), 60)
    green = clip_bytes(tmp_path / "green.avi", (0, 220, 0), 400)
    fifo = str(tmp_path / "cam.fifo")
    os.mkfifo(fifo)
    first = FifoFeeder(fifo, red[:len(red) // 3])  # ~20 frames, then the stream hangs
    cam = Camera(CameraConfig(source="file", device=fifo, width=64, height=48, fps=50.0,
                              restart_backoff_s=0.05), RealClock(), stall_timeout_s=1.0)
    assert cam.transport == "opencv"
    cam.start(asyncio.get_running_loop())
    second = None
    try:
        assert colour(await cam.next_frame(timeout=10.0)) == "red"
        # the restarted capture will open a fresh pipe at the same path; the hung one
        # keeps the old pipe (as a hung V4L2 read keeps its device)
        os.unlink(fifo)
        os.mkfifo(fifo)
        second = FifoFeeder(fifo, green)
        f = await cam.next_frame(timeout=15.0)
        while colour(f) == "red":  # the rest of the buffered red frames
            f = await cam.next_frame(timeout=15.0)
        assert colour(f) == "green"
        st = cam.status()
        assert "silent" in st["last_error"] and st["restarts"] >= 1
        assert st["abandoned_readers"] == 1  # really blocked, still in cap.read()
        assert st["state"] == "streaming"
        # the hung read now returns with more red frames: they must not be published
        seen = []
        first.finish(red[len(red) // 3:])
        assert await wait_until(lambda: cam.status()["abandoned_readers"] == 0)
        for _ in range(10):
            seen.append(colour(await cam.next_frame(timeout=5.0)))
        assert set(seen) == {"green"}
    finally:
        cam.close()
        first.finish()
        if second is not None:
            second.finish()
    assert cam.state == "stopped" and cam.pid == -1


async def test_close_returns_while_an_opencv_read_is_blocked(tmp_path):
    red = clip_bytes(tmp_path / "red.avi", (0, 0, 220), 30)
    fifo = str(tmp_path / "cam.fifo")
    os.mkfifo(fifo)
    feeder = FifoFeeder(fifo, red[:len(red) // 2])
    cam = Camera(CameraConfig(source="file", device=fifo, width=64, height=48, fps=100.0,
                              restart_backoff_s=0.05), RealClock(), stall_timeout_s=60.0)
    cam.start(asyncio.get_running_loop())
    try:
        await cam.next_frame(timeout=10.0)
        # wait until every buffered frame is read and the capture blocks on the pipe
        seq = -1
        while cam.seq != seq:
            seq = cam.seq
            await asyncio.sleep(0.5)
        cam.close()  # must not wait for the blocked read
        assert cam.state == "stopped" and cam._thread is None
        assert cam.status()["abandoned_readers"] == 1
        feeder.finish(red[len(red) // 2:])
        assert await wait_until(lambda: cam.status()["abandoned_readers"] == 0)
        assert cam.seq == seq  # its late frames were dropped
    finally:
        cam.close()
        feeder.finish()


def release_fifo_openers(fifo):
    """Open and close the writing end: every capture blocked opening the pipe returns."""
    fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)  # succeeds only with a reader waiting
    os.close(fd)


async def test_captures_blocked_in_open_are_capped_then_recovered(tmp_path):
    pytest.importorskip("cv2")
    fifo = str(tmp_path / "cam.fifo")
    os.mkfifo(fifo)  # nobody writes: every cv2.VideoCapture(fifo) blocks in open(2)
    cam = Camera(CameraConfig(source="file", device=fifo, width=64, height=48, fps=30.0,
                              restart_backoff_s=0.05), RealClock(), stall_timeout_s=0.3)
    cam.start(asyncio.get_running_loop())
    try:
        assert await wait_until(lambda: cam.state == "stalled")
        st = cam.status()
        assert st["abandoned_readers"] == Camera.MAX_ABANDONED
        assert "blocked in the driver" in st["last_error"]
        restarts = cam.restarts
        await asyncio.sleep(0.5)
        assert cam.restarts == restarts  # no further readers pile up
        # OpenCV's FFmpeg backend opens one capture at a time (a global lock), so the
        # blocked opens return one per writer that comes and goes
        def released():
            try:
                release_fifo_openers(fifo)
            except OSError:
                pass
            return cam.status()["abandoned_readers"] == 0 and cam.state != "stalled"
        assert await wait_until(released)
        assert await wait_until(lambda: cam.restarts > restarts)  # trying again
    finally:
        cam.close()
        for _ in range(50):  # free whatever is still blocked opening the pipe
            try:
                release_fifo_openers(fifo)
            except OSError:
                break
            await asyncio.sleep(0.05)
