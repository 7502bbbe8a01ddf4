# Board entry point (runs at boot on the RP2040). The firmware does not start when
# fwconfig's safe_pin is held low at power-on, once after a REPL request (the flag file
# hal_rp2 leaves before resetting), or when fwconfig is broken: the prompt is then free for
# mpremote, and the hardware watchdog was never started.
#
# First of all, on every one of those paths: every H-bridge input is driven low, whatever
# state an earlier run (a soft reset, a crash) left the pins in, so no path into the REPL
# can leave a motor driven.
from machine import Pin

# The shipped fwconfig's bridge pins: used only when fwconfig itself cannot be imported.
_FALLBACK_BRIDGE_PINS = (2, 3, 6, 7)


def _bridge_low(pins):
    for pid in pins:
        try:
            Pin(pid, Pin.OUT, value=0)
        except Exception as exc:
            print("grip firmware: bridge pin %r: %r" % (pid, exc))


try:
    import fwconfig
    _pins = tuple(fwconfig.DEFAULTS["left_pins"]) + tuple(fwconfig.DEFAULTS["right_pins"])
except Exception as exc:
    fwconfig = None
    _pins = _FALLBACK_BRIDGE_PINS
    print("grip firmware: fwconfig unreadable (%r); bridge pins %r low" % (exc, _pins))
_bridge_low(_pins)

import os

_flag = False
try:
    os.stat("grip_safe.flag")
    os.remove("grip_safe.flag")
    _flag = True
except OSError:
    pass

cfg = None
if fwconfig is not None:
    try:
        cfg = fwconfig.make()
    except Exception as exc:
        print("grip firmware: fwconfig error, not starting: %s" % (exc,))

if cfg is None:
    pass
elif _flag:
    print("grip firmware: REPL requested, not starting (reset to run)")
elif cfg["safe_pin"] is not None and Pin(cfg["safe_pin"], Pin.IN, Pin.PULL_UP).value() == 0:
    print("grip firmware: safe pin low, not starting")
else:
    from hal_rp2 import Rp2Hal
    import app
    app.run(cfg, Rp2Hal(cfg))
