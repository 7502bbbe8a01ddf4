# main.py, the board's boot script, run by MicroPython against a stand-in `machine` that
# logs every pin operation: on every boot path (normal, REPL flag, safe pin, broken
# fwconfig) the H-bridge pins are driven low before anything else touches the hardware.
import os
import random
import sys
import time

import fwconfig

LOG = []
BRIDGE = tuple(fwconfig.DEFAULTS["left_pins"]) + tuple(fwconfig.DEFAULTS["right_pins"])


class _Pin:
    IN = 0
    OUT = 1
    PULL_UP = 1
    levels = {}         # pin id -> level read by value()

    def __init__(self, pid, mode=None, pull=None, value=None):
        self.id = pid
        LOG.append(("pin", pid, mode, value))

    def value(self, v=None):
        LOG.append(("read", self.id))
        return _Pin.levels.get(self.id, 1)


class _Machine:
    Pin = _Pin


class _App:
    def run(self, cfg, hal):
        LOG.append(("app.run",))


class _HalRp2:
    def Rp2Hal(self, cfg):
        LOG.append(("hal",))
        return "hal"


class _BadConfig:
    DEFAULTS = fwconfig.DEFAULTS

    def make(self, overrides=None):
        raise ValueError("fwconfig max_duty: got 7, expected 0 < max_duty <= 1")


def _main_src():
    for d in sys.path:
        try:
            if os.stat(d + "/main.py") and os.stat(d + "/dispatcher.py"):
                return open(d + "/main.py").read()
        except OSError:
            pass
    raise AssertionError("main.py not found on %r" % (sys.path,))


def _boot(flag=False, safe_level=1, config=None):
    """Run main.py in a fresh per-run temp directory; returns the pin log."""
    saved = {k: sys.modules.get(k) for k in ("machine", "app", "hal_rp2", "fwconfig")}
    here = os.getcwd()
    tmp = "/tmp/grip-fw-main-%d-%d" % (time.ticks_us(), random.getrandbits(24))
    os.mkdir(tmp)
    del LOG[:]
    _Pin.levels = {fwconfig.DEFAULTS["safe_pin"]: safe_level}
    try:
        sys.modules["machine"] = _Machine()
        sys.modules["app"] = _App()
        sys.modules["hal_rp2"] = _HalRp2()
        if config is not None:
            sys.modules["fwconfig"] = config
        os.chdir(tmp)
        if flag:
            open("grip_safe.flag", "w").close()
        exec(_main_src(), {"__name__": "__main__"})
        flag_left = "grip_safe.flag" in os.listdir(".")
    finally:
        os.chdir(here)
        for name in os.listdir(tmp):
            os.remove(tmp + "/" + name)
        os.rmdir(tmp)
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    return list(LOG), flag_left


def _bridge_low_first(log):
    first = log[:len(BRIDGE)]
    assert [e[1] for e in first] == list(BRIDGE), log
    for e in first:
        assert e[0] == "pin" and e[2] == _Pin.OUT and e[3] == 0, log


def test_normal_boot_bridge_low_then_firmware():
    log, _ = _boot()
    _bridge_low_first(log)
    assert log[-1] == ("app.run",) and ("read", fwconfig.DEFAULTS["safe_pin"]) in log


def test_repl_flag_boot_bridge_low_and_no_firmware():
    log, flag_left = _boot(flag=True)
    _bridge_low_first(log)
    assert ("app.run",) not in log and ("hal",) not in log
    assert not flag_left                   # consumed: the next boot runs the firmware


def test_safe_pin_boot_bridge_low_and_no_firmware():
    log, _ = _boot(safe_level=0)
    _bridge_low_first(log)
    assert ("app.run",) not in log
    assert log.index(("read", fwconfig.DEFAULTS["safe_pin"])) > len(BRIDGE) - 1


def test_fwconfig_error_boot_bridge_low_and_no_firmware():
    log, _ = _boot(config=_BadConfig())
    _bridge_low_first(log)
    assert ("app.run",) not in log and ("hal",) not in log
    assert len(log) == len(BRIDGE), log    # nothing else touched the hardware
