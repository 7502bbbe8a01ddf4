# Board entry point (runs at boot on the RP2040). The firmware does not start when
# fwconfig's safe_pin is held low at power-on, or once after a REPL request (the flag file
# hal_rp2 leaves before resetting): the prompt is then free for mpremote, and the hardware
# watchdog was never started.
import os

import fwconfig

cfg = fwconfig.make()
from machine import Pin

_flag = False
try:
    os.stat("grip_safe.flag")
    os.remove("grip_safe.flag")
    _flag = True
except OSError:
    pass

if _flag:
    print("grip firmware: REPL requested, not starting (reset to run)")
elif cfg["safe_pin"] is not None and Pin(cfg["safe_pin"], Pin.IN, Pin.PULL_UP).value() == 0:
    print("grip firmware: safe pin low, not starting")
else:
    from hal_rp2 import Rp2Hal
    import app
    app.run(cfg, Rp2Hal(cfg))
