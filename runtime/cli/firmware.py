"""grip firmware sim | flash | test | frame  (the RP2040 motor board firmware)

  sim    run the firmware in the MicroPython unix port on a pty and print the device path
  flash  copy the firmware to a board with mpremote, verified, main.py last
  test   run the firmware's unit tests inside MicroPython
  frame  print a protocol frame for BODY (type commands into a serial terminal by hand)
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Dict, List, Optional

# Copied to the board (main.py last, see _flash). The sim-only modules stay on the desktop.
SIM_ONLY = ("hal_sim.py", "sim_main.py")
ENTRY = "main.py"


def board_files(firmware_dir: str) -> List[str]:
    """Firmware modules for the board, in copy order (main.py excluded: it goes last)."""
    names = sorted(n for n in os.listdir(firmware_dir)
                   if n.endswith(".py") and n not in SIM_ONLY and n != ENTRY)
    return names


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("firmware", help="RP2040 firmware: flash a board, run it simulated",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    fsub = p.add_subparsers(dest="firmware_command", metavar="ACTION")

    s = fsub.add_parser("sim", help="run the firmware in micropython on a pty; print its path")
    s.add_argument("--plant", metavar="HOST:PORT",
                   help="world side of the plant link (UDP); default: wheels turn freely")
    from runtime.cli.common import config_number_arg
    s.add_argument("--time-scale", type=config_number_arg("sim.time_scale"), default=1.0,
                   help="simulated time runs this many times faster (default 1; the range "
                   "of sim.time_scale)")
    s.add_argument("--link", metavar="PATH",
                   help="also create this stable symlink to the pty (like /dev/serial/by-id)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a fwconfig key (value as JSON), e.g. --set watchdog_ms=500")
    s.set_defaults(func=_sim)

    f = fsub.add_parser("flash", help="copy the firmware to a board with mpremote")
    f.add_argument("--port", required=True, help="serial device of the board, e.g. /dev/ttyACM0")
    f.add_argument("--no-reset", action="store_true", help="do not reset the board afterwards")
    f.add_argument("--mpremote", default=None, help="mpremote executable (default: on PATH)")
    f.set_defaults(func=_flash)

    t = fsub.add_parser("test", help="run the firmware unit tests inside MicroPython")
    t.add_argument("modules", nargs="*", help="test modules (default: all)")
    t.set_defaults(func=_test)

    fr = fsub.add_parser("frame", help="print the protocol frame for BODY, e.g. 'FWD,1,100'")
    fr.add_argument("body", help="message body without $ and checksum, e.g. FWD,1,100")
    fr.set_defaults(func=_frame)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), 2)[1])


# --- sim ------------------------------------------------------------------------------

def _parse_sets(items: List[str]) -> Dict[str, object]:
    out: Dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit("grip firmware sim: --set %r: expected KEY=VALUE" % item)
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value          # bare strings are fine: --set motor_mode=dir_pwm
    return out


def _sim(args: argparse.Namespace) -> int:
    from drivers.sim.firmware_sim import FirmwareSim, FirmwareSimError
    sim = None
    try:
        sim = FirmwareSim(plant=args.plant, time_scale=args.time_scale,
                          overrides=_parse_sets(args.set), link=args.link)
        path = sim.start()
    except BaseException as exc:  # Ctrl-C during boot too: leave nothing behind
        if sim is not None:
            _discard(sim)
        if isinstance(exc, (FirmwareSimError, ValueError, OSError)):
            sys.stderr.write("grip firmware sim: %s\n" % exc)
            return 1
        raise
    import signal

    def _term(signum, frame):   # systemd / kill: stop the firmware cleanly too
        raise KeyboardInterrupt
    # a Ctrl-C from the moment the path is out is a clean stop, so all of it is in the try
    try:
        signal.signal(signal.SIGTERM, _term)
        sys.stdout.write("%s\n" % path)
        sys.stdout.flush()
        sys.stderr.write("firmware running (pid %d, %s, time scale %g%s); Ctrl-C to stop. "
                         "Log: %s\n" % (sim.pid, sim.boot_line, args.time_scale,
                                        ", plant " + args.plant if args.plant else "",
                                        sim.log_path))
        sys.stderr.flush()   # Python < 3.9 block-buffers stderr into a pipe: say it now
        while sim.alive:
            time.sleep(0.2)
        sys.stderr.write("grip firmware sim: the firmware exited (code %s):\n%s\n"
                         % (sim.proc.returncode, sim.log_text()[-2000:]))
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        # a second Ctrl-C must not cut the firmware's stop short (motors, temp dir)
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            sim.close()
        finally:
            signal.signal(signal.SIGINT, old)


def _discard(sim) -> None:
    """After a failed start: stop the firmware and remove its temporary log directory;
    remove --link only if it is ours (points at this firmware's pty)."""
    if sim.link and not (sim.path and os.path.realpath(sim.link) == sim.path):
        sim.link = None
    sim.close()


# --- flash ----------------------------------------------------------------------------

class FlashError(RuntimeError):
    pass


def _find_mpremote(explicit: Optional[str]) -> str:
    import shutil
    if explicit:
        if not (os.path.exists(explicit) or shutil.which(explicit)):
            raise FlashError("mpremote %r not found" % explicit)
        return shutil.which(explicit) or explicit
    from runtime.paths import find_executable
    found = find_executable("mpremote")
    if found:
        return found
    raise FlashError("mpremote not found on PATH: install it with `pip install mpremote`")


def _mp(mpremote: str, port: str, *cmd: str, cwd: Optional[str] = None) -> str:
    r = subprocess.run([mpremote, "connect", port] + list(cmd), capture_output=True,
                       text=True, cwd=cwd, timeout=120)
    if r.returncode != 0:
        raise FlashError("`mpremote connect %s %s` failed (exit %d): %s" % (
            port, " ".join(cmd), r.returncode, (r.stderr or r.stdout).strip()[-500:]))
    return r.stdout


def _remote_hashes(mpremote: str, port: str, names: List[str]) -> List[str]:
    out = _mp(mpremote, port, "fs", "sha256sum", *[":" + n for n in names])
    digests = [ln.strip() for ln in out.splitlines()
               if len(ln.strip()) == 64 and all(c in "0123456789abcdef" for c in ln.strip())]
    if len(digests) != len(names):
        raise FlashError("could not read back the hashes of %s (got %r)" % (names, out[-300:]))
    return digests


def _release_repl(port: str) -> str:
    """Ask a running GRIP firmware to leave its loop (it ignores Ctrl-C by design)."""
    import serial
    from drivers.rp2040 import frame, parse_frame
    try:
        ser = serial.Serial(port, 115200, timeout=0.1)
    except (serial.SerialException, OSError) as exc:
        raise FlashError("cannot open %s: %s" % (port, exc))
    try:
        ser.reset_input_buffer()
        ser.write(frame("HELLO,1,1") + frame("REPL,2"))
        end = time.monotonic() + 1.5
        buf = b""
        gone = None
        while time.monotonic() < end and gone is None:
            try:
                buf += ser.read(256)
            except (serial.SerialException, OSError) as exc:
                gone = exc       # the sim firmware exits on REPL; its pty goes with it
            for line in buf.split(b"\n"):
                body = parse_frame(line)
                if body == "ACK,2":
                    return "the running GRIP firmware stopped its motors and left its loop"
                if body and body.startswith("NAK,2"):
                    raise FlashError("the firmware refused REPL (%s): is the robot moving?"
                                     % body)
        if gone is not None:
            raise FlashError("%s failed while asking the firmware to stop: %s" % (port, gone))
        return "no GRIP firmware answered; assuming the REPL is free"
    finally:
        ser.close()


def _await_port(port: str, timeout: float = 8.0) -> None:
    # A board whose hardware watchdog runs resets itself to reach the prompt (hal_rp2
    # leave_to_repl): its USB port vanishes and comes back.
    time.sleep(1.5)
    end = time.monotonic() + timeout
    while not os.path.exists(port):
        if time.monotonic() > end:
            raise FlashError("%s did not come back within %.0f s after the firmware left "
                             "its loop" % (port, timeout + 1.5))
        time.sleep(0.2)


def _flash(args: argparse.Namespace) -> int:
    import hashlib
    from runtime.paths import FIRMWARE_DIR
    copied: List[str] = []
    touched = False           # did we change anything on the board yet?
    try:
        mpremote = _find_mpremote(args.mpremote)
        if not os.path.exists(args.port):
            raise FlashError("serial port %s does not exist (is the board plugged in? "
                             "try `mpremote devs`)" % args.port)
        files = board_files(FIRMWARE_DIR)
        released = _release_repl(args.port)
        sys.stdout.write("%s\n" % released)
        if released.startswith("the running"):
            _await_port(args.port)
        # 1. Disarm: without main.py a half-written board boots to the REPL, motors off.
        touched = True
        try:
            _mp(mpremote, args.port, "fs", "rm", ":" + ENTRY)
            sys.stdout.write("removed the old %s (board will not boot a partial firmware)\n"
                             % ENTRY)
        except FlashError as exc:
            if "ENOENT" not in str(exc) and "No such file" not in str(exc):
                raise
        # 2. Modules, then verify every one by hash.
        _mp(mpremote, args.port, "fs", "cp", "--force", *files, ":", cwd=FIRMWARE_DIR)
        copied.extend(files)
        for name, digest in zip(files, _remote_hashes(mpremote, args.port, files)):
            with open(os.path.join(FIRMWARE_DIR, name), "rb") as fh:
                if hashlib.sha256(fh.read()).hexdigest() != digest:
                    raise FlashError("%s on the board differs from the local file after copy"
                                     % name)
        sys.stdout.write("copied and verified: %s\n" % ", ".join(files))
        # 3. Arm: main.py last, verified.
        _mp(mpremote, args.port, "fs", "cp", "--force", ENTRY, ":" + ENTRY, cwd=FIRMWARE_DIR)
        copied.append(ENTRY)
        with open(os.path.join(FIRMWARE_DIR, ENTRY), "rb") as fh:
            if _remote_hashes(mpremote, args.port, [ENTRY])[0] != \
                    hashlib.sha256(fh.read()).hexdigest():
                raise FlashError("%s on the board differs from the local file" % ENTRY)
        sys.stdout.write("copied and verified: %s; firmware installed (%d files)\n"
                         % (ENTRY, len(copied)))
        if not args.no_reset:
            _mp(mpremote, args.port, "reset")
            sys.stdout.write("board reset: the firmware starts now\n")
        return 0
    except (FlashError, subprocess.TimeoutExpired) as exc:
        sys.stderr.write("grip firmware flash: %s\n" % exc)
        if touched:
            sys.stderr.write("grip firmware flash: INCOMPLETE. Copied so far: %s. %s\n" % (
                ", ".join(copied) or "nothing",
                "main.py is installed" if ENTRY in copied else
                "main.py is NOT installed, so the board boots to the REPL with the motors "
                "off; run the flash again"))
        return 1


# --- test / frame ---------------------------------------------------------------------

def _test(args: argparse.Namespace) -> int:
    from drivers.sim.firmware_sim import FirmwareSimError, find_micropython
    from runtime.paths import FIRMWARE_DIR
    try:
        mp = find_micropython()
    except FirmwareSimError as exc:
        sys.stderr.write("grip firmware test: %s\n" % exc)
        return 1
    return subprocess.call([mp, "-X", "heapsize=4M",
                            os.path.join(FIRMWARE_DIR, "tests", "run_tests.py")] + args.modules,
                           cwd=FIRMWARE_DIR)


def _frame(args: argparse.Namespace) -> int:
    from drivers.rp2040 import frame
    body = args.body.strip()
    if not body:
        sys.stderr.write("grip firmware frame: got an empty BODY, expected a message like "
                         "'FWD,1,100'\n")
        return 2
    if body.startswith("$") or "*" in body or not all(32 <= ord(c) < 127 for c in body):
        sys.stderr.write("grip firmware frame: expected a bare BODY like 'FWD,1,100' "
                         "(printable ASCII, no '$' or '*'), got %r\n" % args.body)
        return 2
    sys.stdout.write(frame(body).decode("ascii").rstrip("\r\n") + "\n")
    return 0
