"""`grip doctor`: check what the robot needs, one row per item, never crash.

Each check returns a Check with status "ok", "missing" (not there) or "fail" (there but
not working), a detail saying what was found and a hint saying what to do. A check that
raises is reported as "fail" with the exception, so one broken device never hides the
others. Device checks that need a driver import it lazily.
"""
from __future__ import annotations

import glob
import os
import shutil
import stat
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from typing import Callable, List

from runtime.config import Settings
from runtime.paths import resolve

OK, MISSING, FAIL = "ok", "missing", "fail"

# MPU-9250 WHO_AM_I (register 0x75) answers: 0x71 (MPU-9250), 0x73 (MPU-9255).
WHO_AM_I_REG = 0x75
WHO_AM_I_VALUES = (0x71, 0x73)


@dataclass
class Check:
    name: str
    status: str
    detail: str
    hint: str = ""


def _char_device(path: str) -> bool:
    try:
        return stat.S_ISCHR(os.stat(path).st_mode)
    except OSError:
        return False


def _serial_candidates() -> List[str]:
    return sorted(glob.glob("/dev/ttyUSB*") + glob.glob("/dev/ttyACM*")
                  + glob.glob("/dev/serial/by-id/*"))


def check_serial(name: str, port: str, what: str) -> Check:
    if not os.path.exists(port):
        seen = ", ".join(_serial_candidates()) or "none"
        return Check(name, MISSING, "%s not found (serial devices present: %s)" % (port, seen),
                     "plug in the %s, or set the port in the config" % what)
    if not os.access(port, os.R_OK | os.W_OK):
        return Check(name, FAIL, "%s exists but is not readable and writable" % port,
                     "add the service user to the dialout group")
    return Check(name, OK, "%s present" % port)


def check_i2c(settings: Settings) -> List[Check]:
    imu = settings.hardware.imu
    dev = "/dev/i2c-%d" % imu.i2c_bus
    if not _char_device(dev):
        return [Check("i2c bus", MISSING, "%s not found" % dev,
                      "enable I2C (Jetson: pins 3/5 are bus 1), or set hardware.imu.i2c_bus"),
                Check("imu who_am_i", MISSING, "no I2C bus to ask", "fix the I2C bus first")]
    rows = [Check("i2c bus", OK, "%s present" % dev)]
    try:
        from smbus2 import SMBus
        with SMBus(imu.i2c_bus) as bus:
            who = bus.read_byte_data(imu.address, WHO_AM_I_REG)
    except OSError as exc:
        rows.append(Check("imu who_am_i", FAIL, "no answer at 0x%02x on %s (%s)"
                          % (imu.address, dev, exc), "check the MPU-9250 wiring and address"))
        return rows
    if who in WHO_AM_I_VALUES:
        rows.append(Check("imu who_am_i", OK, "WHO_AM_I = 0x%02x at 0x%02x" % (who, imu.address)))
    else:
        rows.append(Check("imu who_am_i", FAIL, "WHO_AM_I = 0x%02x, expected 0x71 or 0x73" % who,
                          "another device answers at 0x%02x" % imu.address))
    return rows


def check_camera(settings: Settings) -> Check:
    cam = settings.hardware.camera
    if cam.source == "csi":
        gst = shutil.which("gst-inspect-1.0")
        if gst is None:
            return Check("camera", MISSING, "gst-inspect-1.0 not found",
                         "install GStreamer (JetPack ships it) or use camera.source = 'v4l2'")
        res = subprocess.run([gst, "nvarguscamerasrc"], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, timeout=10)
        if res.returncode != 0:
            return Check("camera", MISSING, "GStreamer has no nvarguscamerasrc element",
                         "this is not a Jetson (use camera.source = 'v4l2' or 'file')")
        return Check("camera", OK, "nvarguscamerasrc available (sensor-id %d)" % cam.sensor_id)
    if cam.source in ("v4l2", "file"):
        if os.path.exists(cam.device):
            return Check("camera", OK, "%s present" % cam.device)
        nodes = ", ".join(sorted(glob.glob("/dev/video*"))) or "none"
        return Check("camera", MISSING, "%s not found (video nodes: %s)" % (cam.device, nodes),
                     "connect the camera or set hardware.camera.device")
    return Check("camera", OK, "simulated camera")


def check_model(settings: Settings) -> Check:
    path = resolve(settings.perception.model_path)
    if not os.path.isfile(path):
        return Check("model", MISSING, "%s not found" % path,
                     "export yolov8n to ONNX (see models/README.md) and set perception.model_path")
    size = os.path.getsize(path)
    if size < 1024:
        return Check("model", FAIL, "%s is only %d bytes" % (path, size),
                     "the file is truncated: export it again")
    return Check("model", OK, "%s (%.1f MB)" % (path, size / 1e6))


def check_numba_cache() -> Check:
    cache_dir = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    try:
        os.makedirs(cache_dir, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=cache_dir, prefix=".doctor-"):
            pass
    except OSError as exc:
        return Check("numba cache", FAIL, "%s not writable (%s)" % (cache_dir, exc.strerror),
                     "set NUMBA_CACHE_DIR to a writable directory (the unit file does)")
    try:
        import numba
    except ImportError:
        return Check("numba cache", MISSING, "numba not installed", "pip install -e .")
    return Check("numba cache", OK, "%s writable (numba %s)" % (cache_dir, numba.__version__))


def check_onnxruntime(settings: Settings) -> Check:
    try:
        import onnxruntime as ort
    except ImportError:
        return Check("onnxruntime", MISSING, "onnxruntime not installed",
                     "pip install onnxruntime (on the Jetson: NVIDIA's onnxruntime-gpu wheel)")
    available = ort.get_available_providers()
    wanted = settings.perception.providers
    usable = [p for p in wanted if p in available]
    if not usable:
        return Check("onnxruntime", FAIL, "none of %s available (have %s)" % (wanted, available),
                     "add CPUExecutionProvider to perception.providers")
    first = usable[0]
    hint = "" if first == wanted[0] else "preferred %s is not available here" % wanted[0]
    return Check("onnxruntime", OK, "%s will run (available: %s)" % (first, ", ".join(available)),
                 hint)


def check_python() -> Check:
    v = sys.version_info
    if v < (3, 8):
        return Check("python", FAIL, "Python %d.%d" % v[:2], "GRIP-R needs Python 3.8 or newer")
    return Check("python", OK, "Python %d.%d.%d" % v[:3])


def run_checks(settings: Settings) -> List[Check]:
    hw = settings.hardware
    steps: List[Callable[[], object]] = [
        check_python,
        lambda: check_serial("lidar port", hw.lidar.port, "RPLIDAR A1"),
        lambda: check_serial("rp2040 port", hw.rp2040.port, "RP2040 motor board"),
        lambda: check_i2c(settings),
        lambda: check_camera(settings),
        lambda: check_model(settings),
        check_numba_cache,
        lambda: check_onnxruntime(settings),
    ]
    rows: List[Check] = []
    for step in steps:
        try:
            out = step()
        except Exception as exc:  # a broken check is a row, never a crash
            out = Check(getattr(step, "__name__", "check"), FAIL,
                        "check crashed: %s: %s" % (type(exc).__name__, exc), "report this")
        rows.extend(out if isinstance(out, list) else [out])
    return rows


def as_dicts(rows: List[Check]) -> List[dict]:
    return [asdict(r) for r in rows]
