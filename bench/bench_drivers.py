"""Drivers and fakes: LiDAR scan rate and decode capacity, IMU read cost and I2C bus
budget, camera pipe throughput; each against a peer measured in the same run.

    python bench/bench_drivers.py [--quick]

LiDAR   real-time stream through the pty fake and RplidarA1 (revolutions/s, samples/s,
        line use at 115200 baud); decode capacity (nodes/s a consumer keeps up with when
        the fake offers far more than it can take) for RplidarA1, bare rplidar-roboticia
        iter_measures, and pyrplidar's scan generator.
IMU     samples/s through Mpu9250.sample() on the register fake vs mpu9250-jmdev's
        getAllData() on the same fake, and the I2C traffic each needs per sample (counted on
        the fake) turned into bus time at 400 kHz: what bounds the rate on a real bus.
camera  640x480 BGR frames/s through PipeReader vs a bare read()+frombuffer loop on the
        same fake process writing as fast as it can.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import socket
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.imx219 import PipeReader, sim_argv  # noqa: E402
from drivers.mpu9250 import Mpu9250  # noqa: E402
from drivers.rplidar_a1 import RplidarA1, open_lidar  # noqa: E402
from drivers.sim.box_room import BoxRoom  # noqa: E402
from drivers.sim.lidar_fake import RplidarFake  # noqa: E402
from drivers.sim.mpu9250_fake import Mpu9250Bus  # noqa: E402
from runtime.clock import RealClock  # noqa: E402
from runtime.config import CameraConfig, ImuConfig, LidarConfig  # noqa: E402
from runtime.types import Pose  # noqa: E402


def room_source():
    room = BoxRoom(4.0, 3.0, Pose(1.3, 1.1, 0.3))

    def src():
        s = room.lidar_scan(0.0)
        return s.angles, s.ranges
    return src


# --- LiDAR ----------------------------------------------------------------------------

def lidar_realtime(workdir: str, seconds: float) -> dict:
    fake = RplidarFake(room_source(), os.path.join(workdir, "ttyRT")).start()

    async def run():
        drv = RplidarA1(LidarConfig(port=fake.device_path), RealClock())
        drv.start(asyncio.get_running_loop())
        try:
            await drv.next_scan(timeout=5.0)
            b0, t0, n0 = fake.stats["bytes_out"], time.monotonic(), drv.counters["scans"]
            beams = 0
            while time.monotonic() - t0 < seconds:
                beams += len((await drv.next_scan(timeout=5.0)).angles)
            dt = time.monotonic() - t0
            return {"rev_hz": (drv.counters["scans"] - n0) / dt, "samples_s": beams / dt,
                    "bytes_s": (fake.stats["bytes_out"] - b0) / dt}
        finally:
            drv.close()
    try:
        out = asyncio.run(run())
    finally:
        fake.close()
    out["line_use"] = out["bytes_s"] / (115200 / 10.0)
    return out


def _motor_on(fake: RplidarFake) -> None:
    """What the adapter's DTR line does, for drivers that cannot drive it on a pty."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.sendto(b"0", fake.device_path + ".dtr")
    s.close()


def lidar_capacity(workdir: str, which: str, seconds: float, scale: float) -> float:
    fake = RplidarFake(room_source(), os.path.join(workdir, "tty" + which),
                       time_scale=scale, lossless=True).start()
    try:
        if which == "driver":
            async def run():
                drv = RplidarA1(LidarConfig(port=fake.device_path), RealClock(),
                                max_buf_bytes=0, stall_timeout_s=30.0)
                drv.start(asyncio.get_running_loop())
                try:
                    await drv.next_scan(timeout=5.0)
                    t0, n = time.monotonic(), 0
                    while time.monotonic() - t0 < seconds:
                        n += len((await drv.next_scan(timeout=5.0)).angles)
                    return n / (time.monotonic() - t0)
                finally:
                    drv.close()
            return asyncio.run(run())
        if which == "roboticia":
            lidar = open_lidar(fake.device_path)
            try:
                it = lidar.iter_measures("normal", False)
                next(it)
                t0, n = time.monotonic(), 0
                while time.monotonic() - t0 < seconds:
                    for _ in range(500):
                        next(it)
                    n += 500
                rate = n / (time.monotonic() - t0)
                lidar.stop()
                lidar.stop_motor()
                return rate
            finally:
                lidar.disconnect()
        if which == "pyrplidar":
            import contextlib
            import io
            from pyrplidar import PyRPlidar
            with contextlib.redirect_stdout(io.StringIO()):  # it print()s on connect
                lidar = PyRPlidar()
                lidar.connect(port=fake.device_path, baudrate=115200, timeout=3)
            _motor_on(fake)
            try:
                gen = lidar.start_scan()()
                next(gen)
                t0, n = time.monotonic(), 0
                while time.monotonic() - t0 < seconds:
                    for _ in range(500):
                        next(gen)
                    n += 500
                rate = n / (time.monotonic() - t0)
                lidar.stop()
                return rate
            finally:
                with contextlib.redirect_stdout(io.StringIO()):
                    lidar.disconnect()
        raise ValueError(which)
    finally:
        fake.close()


# --- IMU ------------------------------------------------------------------------------

class CountingBus:
    """Wraps the register fake and counts I2C transactions and payload bytes."""

    def __init__(self, bus: Mpu9250Bus) -> None:
        self.bus = bus
        self.tx = 0
        self.bytes = 0

    def reset(self) -> None:
        self.tx = self.bytes = 0

    def read_byte_data(self, a, r, force=None):
        self.tx += 1
        self.bytes += 1
        return self.bus.read_byte_data(a, r)

    def write_byte_data(self, a, r, v, force=None):
        self.tx += 1
        self.bytes += 1
        return self.bus.write_byte_data(a, r, v)

    def read_i2c_block_data(self, a, r, n, force=None):
        self.tx += 1
        self.bytes += n
        return self.bus.read_i2c_block_data(a, r, n)

    def write_i2c_block_data(self, a, r, d, force=None):
        self.tx += 1
        self.bytes += len(d)
        return self.bus.write_i2c_block_data(a, r, d)

    def close(self):
        pass


def bus_time_s(tx: int, payload: int, khz: float = 400.0) -> float:
    """I2C time for register reads: START, addr+W, reg, RESTART, addr+R, data, STOP
    (9 bits per byte with ACK, ~2 bit times of start/stop)."""
    bits = tx * (4 * 9 + 2) + payload * 9
    return bits / (khz * 1000.0)


def imu_bench(seconds: float) -> dict:
    motion = lambda: ((0.0, 0.0, 9.80665), (0.0, 0.0, 0.5), (20.0, 0.0, -44.0), 25.0)
    out = {}
    # GRIP-R driver: data-ready poll, 14-byte burst, 8-byte AK8963 burst.
    cb = CountingBus(Mpu9250Bus(motion, time_scale=1000.0))
    imu = Mpu9250(cb, ImuConfig(rate_hz=100), sleep=lambda s: None)
    imu.configure()
    cb.reset()
    t0, n = time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        imu.data_ready()
        imu.sample(0.0)
        n += 1
    out["driver_hz"] = n / (time.monotonic() - t0)
    out["driver_tx"], out["driver_bytes"] = cb.tx / n, cb.bytes / n
    # Peer: mpu9250-jmdev getAllData() (accel, gyro, mag, temp, also through the bypass).
    try:
        import contextlib
        import io
        with contextlib.redirect_stdout(io.StringIO()):
            from mpu9250_jmdev.mpu_9250 import MPU9250
            from mpu9250_jmdev.registers import AK8963_ADDRESS, MPU9050_ADDRESS_68
        peer = MPU9250(address_ak=AK8963_ADDRESS, address_mpu_master=MPU9050_ADDRESS_68,
                       bus=None)  # smbus2.SMBus(None) opens nothing; the fake goes in below
        cb2 = CountingBus(Mpu9250Bus(motion, time_scale=1000.0))
        peer.bus = cb2
        peer.configure()
        cb2.reset()
        t0, n = time.monotonic(), 0
        while time.monotonic() - t0 < seconds:
            peer.getAllData()
            n += 1
        out["peer_hz"] = n / (time.monotonic() - t0)
        out["peer_tx"], out["peer_bytes"] = cb2.tx / n, cb2.bytes / n
    except ImportError:
        out["peer_hz"] = float("nan")
        out["peer_tx"] = out["peer_bytes"] = float("nan")
    return out


# --- camera ---------------------------------------------------------------------------

def camera_bench(seconds: float) -> dict:
    cfg = CameraConfig(source="sim", width=640, height=480, fps=1000.0)
    out = {}
    r = PipeReader(sim_argv(cfg), cfg.width, cfg.height)
    try:
        r.read()
        t0, n = time.monotonic(), 0
        while time.monotonic() - t0 < seconds:
            if r.read() is None:
                break
            n += 1
        out["driver_fps"] = n / (time.monotonic() - t0)
    finally:
        r.close()
    # Peer: the simplest reader there is, read(n) then a numpy view.
    import subprocess
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    p = subprocess.Popen(sim_argv(cfg), stdout=subprocess.PIPE, bufsize=-1, env=env)
    nbytes = cfg.width * cfg.height * 3
    try:
        p.stdout.read(nbytes)
        t0, n = time.monotonic(), 0
        while time.monotonic() - t0 < seconds:
            b = p.stdout.read(nbytes)
            if len(b) < nbytes:
                break
            np.frombuffer(b, np.uint8).reshape(cfg.height, cfg.width, 3)
            n += 1
        out["peer_fps"] = n / (time.monotonic() - t0)
    finally:
        p.kill()
        p.wait()
    out["mb_s"] = out["driver_fps"] * nbytes / 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    args = ap.parse_args()
    sec = 1.5 if args.quick else 4.0
    work = tempfile.mkdtemp(prefix="bench-drivers-")
    print("== LiDAR, real time (5.5 Hz x 360 nodes, pty fake -> RplidarA1) ==")
    rt = lidar_realtime(work, sec)
    print("revolutions %.2f Hz  samples %.0f /s  line %.0f B/s = %.0f %% of 115200 8N1"
          % (rt["rev_hz"], rt["samples_s"], rt["bytes_s"], 100 * rt["line_use"]))
    scale = 120.0
    rounds = 3
    print("== LiDAR decode capacity (fake offers %.0f nodes/s; median of %d interleaved "
          "rounds) ==" % (5.5 * 360 * scale, rounds))
    runs: dict = {w: [] for w in ("roboticia", "driver", "pyrplidar")}
    for _ in range(rounds):  # interleaved: a busy neighbour hurts every contender alike
        for w in runs:
            runs[w].append(lidar_capacity(work, w, sec / 2, scale))
    cap = {w: float(np.median(v)) for w, v in runs.items()}
    for w, v in cap.items():
        print("%-10s %8.0f nodes/s  %5.2fx rplidar-roboticia  %5.1fx the A1's 1980/s"
              % (w, v, v / cap["roboticia"], v / 1980.0))
    print("== IMU (register fake, time-scaled so data is always ready; median of %d) =="
          % rounds)
    ims = [imu_bench(sec / 2) for _ in range(rounds)]
    im = {k: float(np.median([r[k] for r in ims])) for k in ims[0]}
    for who in ("driver", "peer"):
        bt = bus_time_s(im[who + "_tx"], im[who + "_bytes"])
        print("%-6s %8.0f samples/s in Python  %4.1f transactions, %4.1f bytes per sample  "
              "-> %.2f ms at 400 kHz (max %.0f Hz)" % (who, im[who + "_hz"], im[who + "_tx"],
                                                       im[who + "_bytes"], bt * 1e3,
                                                       1.0 / bt if bt else math.nan))
    print("driver/peer rate %.2fx, bus time peer/driver %.2fx"
          % (im["driver_hz"] / im["peer_hz"],
             bus_time_s(im["peer_tx"], im["peer_bytes"])
             / bus_time_s(im["driver_tx"], im["driver_bytes"])))
    print("== camera pipe, 640x480 BGR, fake uncapped; median of %d ==" % rounds)
    cms = [camera_bench(sec / 2) for _ in range(rounds)]
    cm = {k: float(np.median([r[k] for r in cms])) for k in cms[0]}
    print("PipeReader %.0f fps (%.0f MB/s)  bare read %.0f fps  ratio %.2fx"
          % (cm["driver_fps"], cm["mb_s"], cm["peer_fps"], cm["driver_fps"] / cm["peer_fps"]))


if __name__ == "__main__":
    main()
