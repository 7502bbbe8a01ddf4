"""Firmware link benchmarks: `python bench/bench_firmware.py [--quick]`.

1. Codec: our host-side frame + parse (CRC-8) against pynmea2 (NMEA 0183, XOR) on the same
   kind of short sentence, and our CRC-8 against crcmod-plus's C extension.
2. Link over a pty to the real firmware in MicroPython: command round trip (HB -> ACK)
   through Rp2040Link (asyncio + reader/writer threads) against a bare synchronous
   pyserial client on the same firmware, and pipelined ACK throughput.
3. Primitive durations and the watchdog stop latency in real time (the safety number).
Peers (bench extras): pynmea2, crcmod-plus.
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import statistics
import sys
import time
import timeit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from drivers.rp2040 import Rp2040Link, checksum, frame, parse_frame  # noqa: E402
from drivers.sim.firmware_sim import FirmwareSim  # noqa: E402
from drivers.sim.plant_link import PlantLink  # noqa: E402
from runtime.clock import RealClock  # noqa: E402
from runtime.config import Rp2040Config  # noqa: E402
from runtime.types import Primitive  # noqa: E402


def _pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def bench_codec(n: int) -> None:
    print("== codec (per message, CPython %s)" % sys.version.split()[0])
    body = "DONE,4712,done,686,686,782,ok"
    line = frame(body)
    ours = min(timeit.repeat(lambda: parse_frame(frame(body)), number=n, repeat=3)) / n
    try:
        import pynmea2
        nmea = pynmea2.GGA("GP", "GGA", ("184353.07", "1929.045", "S", "02410.506", "E", "1",
                                         "04", "2.6", "100.00", "M", "-33.9", "M", "", "0000"))
        s = str(nmea)
        peer = min(timeit.repeat(lambda: str(pynmea2.parse(s, check=True)), number=n,
                                 repeat=3)) / n
        print("  frame+parse ours     %7.2f us   pynmea2 render+parse %7.2f us   ratio %.2fx"
              % (ours * 1e6, peer * 1e6, peer / ours))
    except ImportError:
        print("  frame+parse ours     %7.2f us   (pynmea2 not installed)" % (ours * 1e6))
    raw = line[1:-5]
    c_ours = min(timeit.repeat(lambda: checksum(raw), number=n, repeat=3)) / n
    try:
        import crcmod
        crc8 = crcmod.mkCrcFun(0x107, initCrc=0, rev=False, xorOut=0)
        assert crc8(b"123456789") == checksum(b"123456789") == 0xF4
        c_peer = min(timeit.repeat(lambda: crc8(raw), number=n, repeat=3)) / n
        print("  CRC-8 %d B ours       %7.2f us   crcmod-plus (C)      %7.2f us   ratio %.2fx"
              % (len(raw), c_ours * 1e6, c_peer * 1e6, c_peer / c_ours))
    except ImportError:
        print("  CRC-8 ours %7.2f us (crcmod-plus not installed)" % (c_ours * 1e6))


async def _link_roundtrip(path: str, n: int):
    link = Rp2040Link(path, Rp2040Config(heartbeat_s=0.2), RealClock())
    await link.connect()
    lat = []
    for _ in range(n):
        t = time.perf_counter()
        await link._command("HB,%d")
        lat.append(time.perf_counter() - t)
    # Pipelined: fire a burst, count ACKs (the firmware answers every HB).
    burst = 2000
    acks0 = link.counters["acks"]
    t = time.perf_counter()
    for _ in range(burst):
        link._write(frame("HB,%d" % link._next_seq()))
    while link.counters["acks"] - acks0 < burst and time.perf_counter() - t < 20:
        await asyncio.sleep(0.001)
    rate = (link.counters["acks"] - acks0) / (time.perf_counter() - t)
    await link.close()
    return lat, rate


def _raw_roundtrip(path: str, n: int):
    import serial
    ser = serial.Serial(path, timeout=1.0)
    ser.reset_input_buffer()
    ser.write(frame("HELLO,1,1"))
    ser.readline(), ser.readline()
    lat = []
    for i in range(n):
        t = time.perf_counter()
        ser.write(frame("HB,%d" % (i + 2)))
        line = ser.readline()
        lat.append(time.perf_counter() - t)
        assert parse_frame(line) == "ACK,%d" % (i + 2), line
    ser.write(frame("BYE,%d" % (n + 2)))
    ser.close()
    return lat


_MP_RX = r"""
import time, protocol
from dispatcher import Dispatcher
import fwconfig
import sys
sys.path.insert(0, "tests")
from vhal import VirtualHal
cfg = fwconfig.make()
hal = VirtualHal(cfg)
sent = []
d = Dispatcher(cfg, hal, sent.append)
rx = protocol.Receiver(cfg["max_frame"])
d.handle("HELLO,1,1", 0)
data = b"".join(protocol.frame("HB,%%d" %% (i + 2)) for i in range(%(n)d))
t = time.ticks_us()
for i in range(0, len(data), 256):      # as the main loop reads: 256 bytes at a time
    for b in rx.feed(data[i:i + 256]):
        d.handle(b, 0)
    del sent[:]
dt = time.ticks_diff(time.ticks_us(), t) / 1e6
print("%%d %%d %%.6f" %% (len(data), rx.frames, dt))
"""


def bench_firmware_rx(n: int) -> None:
    import subprocess
    from drivers.sim.firmware_sim import find_micropython
    from runtime.paths import FIRMWARE_DIR
    r = subprocess.run([find_micropython(), "-X", "heapsize=32M", "-c", _MP_RX % {"n": n}],
                       capture_output=True, text=True, cwd=FIRMWARE_DIR, timeout=120)
    nbytes, frames, dt = r.stdout.split()
    nbytes, frames, dt = int(nbytes), int(frames), float(dt)
    print("== firmware receive path in MicroPython (unix port, this CPU)")
    print("  %d HB frames (%d bytes) framed, checked, dispatched and ACKed in %.3f s: "
          "%.0f frames/s, %.0f kB/s (a 115200-baud UART carries 11.5 kB/s)"
          % (frames, nbytes, dt, frames / dt, nbytes / dt / 1000))


def bench_link(n: int) -> None:
    print("== link over a pty to the firmware in micropython (%d round trips)" % n)
    sim = FirmwareSim(time_scale=1.0)
    path = sim.start()
    try:
        raw = _raw_roundtrip(path, n)
        lat, rate = asyncio.run(_link_roundtrip(path, n))
    finally:
        sim.close()
    m_raw, m_link = statistics.median(raw), statistics.median(lat)
    print("  HB->ACK  Rp2040Link  median %.3f ms  p95 %.3f ms" % (m_link * 1e3,
                                                                _pct(lat, 0.95) * 1e3))
    print("  HB->ACK  bare pyserial median %.3f ms  p95 %.3f ms   link/bare %.2fx"
          % (m_raw * 1e3, _pct(raw, 0.95) * 1e3, m_link / m_raw))
    print("  pipelined ACKs through Rp2040Link: %.0f /s" % rate)


async def _primitives():
    with PlantLink() as plant:
        sim = FirmwareSim(plant=plant.address, time_scale=1.0)
        path = sim.start()
        link = Rp2040Link(path, Rp2040Config(), RealClock())
        await link.connect()
        rows = []
        for p in (Primitive.forward(0.10), Primitive.rotate(math.pi / 2),
                  Primitive.rotate(-math.pi / 2)):
            t = time.perf_counter()
            r = await link.execute(p)
            rows.append((str(p), r.outcome.value, r.ticks, r.duration,
                         time.perf_counter() - t))
        await link.close()
        sim.close()
    return rows


def _watchdog_latency(trials: int):
    out = []
    with PlantLink() as plant:
        sim = FirmwareSim(plant=plant.address, time_scale=1.0)
        path = sim.start()
        try:
            import serial
            for k in range(trials):
                ser = serial.Serial(path, timeout=0.2)
                ser.reset_input_buffer()
                base = 100 * (k + 1)
                ser.write(frame("HELLO,%d,1" % base) + frame("FWD,%d,1000" % (base + 1)))
                t_end = time.monotonic() + 5
                seq = base + 2
                while time.monotonic() < t_end and not (plant.last_tick() and
                                                        plant.last_tick().driven):
                    ser.write(frame("HB,%d" % seq))
                    seq += 1
                    time.sleep(0.05)
                time.sleep(0.2)
                ser.write(frame("HB,%d" % seq))
                t0 = time.monotonic()
                ser.close()                       # host goes silent mid-motion
                plant.wait_for(lambda p: any(t.recv_t > t0 and not t.driven
                                             for t in p.ticks), 3.0)
                stop = min(t.recv_t for t in list(plant.ticks) if t.recv_t > t0
                           and not t.driven)
                out.append(stop - t0)
                time.sleep(0.6)                   # let the wheels spin down
        finally:
            sim.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer iterations")
    args = ap.parse_args()
    bench_codec(5000 if args.quick else 50000)
    bench_firmware_rx(5000 if args.quick else 20000)
    bench_link(200 if args.quick else 1000)
    print("== primitives in real time (firmware control loop + plant link)")
    for name, outcome, ticks, fw_s, wall in asyncio.run(_primitives()):
        print("  %-18s %-7s ticks %5d %5d  firmware %.3f s  host %.3f s"
              % (name, outcome, ticks[0], ticks[1], fw_s, wall))
    wd = _watchdog_latency(3 if args.quick else 8)
    print("== watchdog stop latency after the host goes silent (watchdog 300 ms), %d trials"
          % len(wd))
    print("  min %.0f ms  median %.0f ms  max %.0f ms   (bound checked in tests: 500 ms)"
          % (min(wd) * 1e3, statistics.median(wd) * 1e3, max(wd) * 1e3))
    return 0


if __name__ == "__main__":
    sys.exit(main())
