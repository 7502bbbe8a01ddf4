"""The firmware's own unit tests, run inside the real MicroPython interpreter."""
import os
import re
import subprocess

import pytest

from drivers.sim.firmware_sim import find_micropython
from runtime.paths import FIRMWARE_DIR

pytestmark = pytest.mark.firmware


def _run(*args):
    return subprocess.run([find_micropython(), "-X", "heapsize=4M",
                           os.path.join(FIRMWARE_DIR, "tests", "run_tests.py")] + list(args),
                          capture_output=True, text=True, timeout=120, cwd=FIRMWARE_DIR)


def test_all_firmware_unit_tests_pass_in_micropython():
    r = _run()
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    m = re.search(r"(\d+) passed, (\d+) failed", out)
    assert m and int(m.group(2)) == 0, out
    # Every module contributed (protocol, watchdog/ramp, controller, dispatcher, fuzz).
    for mod in ("test_protocol", "test_watchdog_ramp", "test_controller", "test_dispatcher",
                "test_fuzz", "test_hal_rp2", "test_app", "test_hal_sim", "test_main",
                "test_hardening"):
        assert "ok   %s." % mod in out, (mod, out)
    assert int(m.group(1)) >= 30
    assert "fuzz: 30000 items" in out


def test_runner_reports_failures():
    # The runner itself must fail loudly: run a module that does not exist.
    r = _run("test_no_such_module")
    assert r.returncode != 0


def test_every_firmware_module_compiles_in_micropython():
    # main.py and hal_rp2.py only run on the board; they must still be valid MicroPython.
    names = sorted(n for n in os.listdir(FIRMWARE_DIR) if n.endswith(".py"))
    code = ("import sys\nfor n in %r:\n    compile(open(n).read(), n, 'exec')\n"
            "print('compiled', len(%r))" % (names, names))
    r = subprocess.run([find_micropython(), "-c", code], capture_output=True, text=True,
                       timeout=60, cwd=FIRMWARE_DIR)
    assert r.returncode == 0 and "compiled %d" % len(names) in r.stdout, r.stdout + r.stderr
