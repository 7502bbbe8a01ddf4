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
import threading
from dataclasses import asdict, dataclass
from typing import Any, Callable, List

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


def check_lidar(settings: Settings, rig: Any = None) -> List[Check]:
    """The port, then device info and health through the RPLIDAR driver."""
    cfg = settings.hardware.lidar
    port = rig.lidar_port if rig is not None else cfg.port
    row = check_serial("lidar port", port, "RPLIDAR A1")
    if rig is not None and row.status == OK:
        row.detail += " (HIL fake)"
    if row.status != OK:
        return [row, Check("lidar", MISSING, "no port to ask", "fix the lidar port first")]
    from drivers.rplidar_a1 import LidarError, probe
    try:
        info = probe(port, cfg.baudrate, cfg.timeout)
    except LidarError as exc:
        return [row, Check("lidar", FAIL, str(exc),
                           "check the cable and hardware.lidar.baudrate; is another "
                           "process using the port?")]
    detail = "model %d, firmware %s, hardware %d, serial %s, health %s" % (
        info["model"], info["firmware"], info["hardware"], info["serial"], info["health"])
    if info["health"] == "Error":
        return [row, Check("lidar", FAIL, detail + " (code 0x%04x)" % info["error_code"],
                           "power-cycle the RPLIDAR; a persistent Error is a hardware fault")]
    hint = "" if info["health"] == "Good" else "health warning code 0x%04x" % info["error_code"]
    return [row, Check("lidar", OK, detail, hint)]


def _hello(port: str, settings: Settings, timeout: float) -> Any:
    """HELLO through the real link driver, then BYE (stops the motors); FirmwareInfo."""
    import asyncio

    from drivers.rp2040 import Rp2040Link
    from runtime.clock import RealClock

    async def run() -> Any:
        link = Rp2040Link(port, settings.hardware.rp2040, RealClock(), geometry=settings.robot)
        try:
            return await asyncio.wait_for(link.connect(), timeout)
        finally:
            await link.close()
    return asyncio.run(run())


def check_rp2040(settings: Settings, sim: bool = False, timeout: float = 5.0) -> List[Check]:
    """The port, then the firmware's HELLO (protocol version, geometry) through the driver.

    With sim, the firmware runs in the MicroPython unix port on a pty, as in HIL runs.
    The port is opened exclusively, so a running service is never disturbed.
    """
    from drivers.rp2040 import LinkError
    fw = None
    if sim:
        from drivers.sim.firmware_sim import FirmwareSim, FirmwareSimError, install_hint
        try:
            fw = FirmwareSim()
            port = fw.start()
        except FirmwareSimError as exc:
            if fw is not None:
                fw.close()  # its temporary log directory too
            return [Check("rp2040 port", MISSING, str(exc), "the MicroPython unix port: "
                          + install_hint())]
        row = Check("rp2040 port", OK, "%s (firmware in MicroPython, HIL)" % port)
    else:
        port = settings.hardware.rp2040.port
        row = check_serial("rp2040 port", port, "RP2040 motor board")
        if row.status != OK:
            return [row, Check("rp2040 firmware", MISSING, "no port to ask",
                               "fix the rp2040 port first")]
    try:
        info = _hello(port, settings, timeout)
    except LinkError as exc:
        return [row, Check("rp2040 firmware", FAIL, str(exc),
                           "flash the firmware (grip firmware flash --port PORT); is another "
                           "process using the port?")]
    except Exception as exc:  # asyncio.TimeoutError and friends
        return [row, Check("rp2040 firmware", FAIL, "no HELLO answer within %.0f s (%s)"
                           % (timeout, type(exc).__name__),
                           "flash the firmware (grip firmware flash --port PORT)")]
    finally:
        if fw is not None:
            fw.kill()
            fw.close()  # removes the firmware's temporary log directory
    return [row, Check("rp2040 firmware", OK, "firmware %s, protocol %d, %d ticks/rev, "
                       "watchdog %.0f ms" % (info.firmware, info.protocol, info.ticks_per_rev,
                                             1000 * info.watchdog_s))]


def check_i2c(settings: Settings, rig: Any = None) -> List[Check]:
    """The I2C bus, then WHO_AM_I through the MPU-9250 driver (no reset, no writes)."""
    imu = settings.hardware.imu
    from drivers.mpu9250 import ImuError, Mpu9250
    if rig is not None:
        bus, dev, close = rig.imu_bus, "the HIL register fake", False
        rows = [Check("i2c bus", OK, "MPU-9250 register fake (HIL)")]
    else:
        dev = "/dev/i2c-%d" % imu.i2c_bus
        if not _char_device(dev):
            return [Check("i2c bus", MISSING, "%s not found" % dev,
                          "enable I2C (Jetson: pins 3/5 are bus 1), or set hardware.imu.i2c_bus"),
                    Check("imu who_am_i", MISSING, "no I2C bus to ask", "fix the I2C bus first")]
        rows = [Check("i2c bus", OK, "%s present" % dev)]
        try:
            from smbus2 import SMBus
            bus, close = SMBus(imu.i2c_bus), True
        except OSError as exc:
            rows.append(Check("imu who_am_i", FAIL, "cannot open %s (%s)" % (dev, exc),
                              "add the service user to the i2c group"))
            return rows
    try:
        who = Mpu9250(bus, imu).probe()
        rows.append(Check("imu who_am_i", OK, "WHO_AM_I = 0x%02x at 0x%02x" % (who, imu.address)))
    except ImuError as exc:
        if "WHO_AM_I" in str(exc):
            rows.append(Check("imu who_am_i", FAIL, str(exc),
                              "another device answers at 0x%02x" % imu.address))
        else:
            rows.append(Check("imu who_am_i", FAIL, "no answer at 0x%02x on %s (%s)"
                              % (imu.address, dev, exc), "check the MPU-9250 wiring and address"))
    finally:
        if close:
            bus.close()
    return rows


def _grab_one_frame(settings: Settings, timeout: float = 5.0) -> str:
    """Open the configured V4L2 node or file with the camera driver's reader; one frame."""
    from drivers.imx219 import CaptureReader
    import cv2
    cam = settings.hardware.camera
    out: List[Any] = []

    def grab() -> None:
        try:
            backend = cv2.CAP_V4L2 if cam.source == "v4l2" else None
            reader = CaptureReader(cam.device, cam.width, cam.height, backend)
            try:
                out.append(reader.read())
            finally:
                reader.close()
        except Exception as exc:  # reported as the check's result
            out.append(exc)

    t = threading.Thread(target=grab, daemon=True)
    t.start()
    t.join(timeout)
    if not out:
        raise RuntimeError("no frame within %.0f s" % timeout)
    if isinstance(out[0], Exception):
        raise out[0]
    if out[0] is None:
        raise RuntimeError("opened, but no frame could be read")
    return "%dx%d" % (out[0].shape[1], out[0].shape[0])


def _sim_camera(settings: Settings, rig: Any, timeout: float = 10.0) -> Check:
    """One frame from the camera fake process through the driver's pipe reader."""
    from drivers.imx219 import PipeReader
    cam = settings.hardware.camera
    out: List[Any] = []
    reader = PipeReader(rig.camera_argv(), cam.width, cam.height)
    t = threading.Thread(target=lambda: out.append(reader.read()), daemon=True)
    t.start()
    t.join(timeout)
    reader.close()
    if not out or out[0] is None:
        return Check("camera", FAIL, "the camera fake gave no %dx%d frame within %.0f s (%s)"
                     % (cam.width, cam.height, timeout, reader.last_stderr or "no message"),
                     "run python -m drivers.sim.camera_fake --width 64 --height 48 by hand")
    return Check("camera", OK, "HIL camera fake: %dx%d BGR frames through the pipe"
                 % (cam.width, cam.height))


def check_camera(settings: Settings, rig: Any = None) -> Check:
    cam = settings.hardware.camera
    if rig is not None:
        return _sim_camera(settings, rig)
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
        if not os.path.exists(cam.device):
            nodes = ", ".join(sorted(glob.glob("/dev/video*"))) or "none"
            return Check("camera", MISSING, "%s not found (video nodes: %s)"
                         % (cam.device, nodes), "connect the camera or set hardware.camera.device")
        try:
            size = _grab_one_frame(settings)
        except Exception as exc:
            return Check("camera", FAIL, "%s present but gives no frames (%s)" % (cam.device, exc),
                         "is another process using the camera? is it a video device?")
        return Check("camera", OK, "%s gives %s frames (delivered as %dx%d)"
                     % (cam.device, size, cam.width, cam.height))
    return Check("camera", OK, "simulated camera (the HIL camera fake process)")


def check_model(settings: Settings) -> Check:
    """The model opened and checked exactly as the detector does at service start (input,
    output head, labels, a warm-up inference), on the CPU provider so that no TensorRT
    engine is built just to look at it."""
    p = settings.perception
    path = resolve(p.model_path)
    if not os.path.isfile(path):
        return Check("model", MISSING, "%s not found" % path,
                     "export yolov8n to ONNX (see models/README.md) and set perception.model_path")
    try:
        import onnxruntime  # noqa: F401  (the detector's dependency)
    except ImportError:
        return Check("model", MISSING, "%s present, but onnxruntime is not installed to "
                     "load it" % path, "pip install onnxruntime (on the Jetson: NVIDIA's "
                     "onnxruntime-gpu wheel)")
    from runtime.perception.detector import Detector, ModelError
    try:
        det = Detector(p, providers=["CPUExecutionProvider"])
    except ModelError as exc:
        return Check("model", FAIL, str(exc), exc.hint or "see models/README.md")
    out = det.session.get_outputs()[0]
    return Check("model", OK, "%s (%.1f MB): input %dx%d, output %s, %d classes from %s; "
                 "a test inference ran (on the CPU)"
                 % (path, os.path.getsize(path) / 1e6, det.input_w, det.input_h,
                    "x".join(str(d) for d in out.shape), det.num_classes, det.labels_source))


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


def _start_sim_rig(settings: Settings) -> Any:
    """backend = "sim": the HIL device fakes (no firmware) around a box room, so the
    checks below go through the same drivers as on the robot."""
    from drivers.sim.box_room import BoxRoom
    from drivers.sim.hil import HilRig
    return HilRig(settings, BoxRoom(), firmware=False).start()


def run_checks(settings: Settings) -> List[Check]:
    hw = settings.hardware
    rows: List[Check] = []
    rig = None
    if hw.backend == "sim":
        try:
            rig = _start_sim_rig(settings)
            rows.append(Check("hil rig", OK, "device fakes up in %s" % rig.workdir))
        except Exception as exc:
            rows.append(Check("hil rig", FAIL, "could not start the device fakes: %s: %s"
                              % (type(exc).__name__, exc), "report this"))
    rp2040 = (lambda: check_rp2040(settings, sim=hw.backend == "sim"))
    steps: List[Callable[[], object]] = [
        check_python,
        lambda: check_lidar(settings, rig),
        rp2040,
        lambda: check_i2c(settings, rig),
        lambda: check_camera(settings, rig),
        lambda: check_model(settings),
        check_numba_cache,
        lambda: check_onnxruntime(settings),
    ]
    try:
        for step in steps:
            try:
                out = step()
            except Exception as exc:  # a broken check is a row, never a crash
                out = Check(getattr(step, "__name__", "check"), FAIL,
                            "check crashed: %s: %s" % (type(exc).__name__, exc), "report this")
            rows.extend(out if isinstance(out, list) else [out])
    finally:
        if rig is not None:
            rig.close()
    return rows


def as_dicts(rows: List[Check]) -> List[dict]:
    return [asdict(r) for r in rows]
