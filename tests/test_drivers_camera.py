"""Camera: the driver's pipe read path against the camera fake process, restarts, files."""
from __future__ import annotations

import asyncio
import os
import signal
import sys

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
