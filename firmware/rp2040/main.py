# Board entry point (runs at boot on the RP2040). Holding fwconfig's safe_pin low at
# power-on skips the firmware and leaves the REPL free (recovery, flashing).
import fwconfig

cfg = fwconfig.make()
from machine import Pin

if cfg["safe_pin"] is not None and Pin(cfg["safe_pin"], Pin.IN, Pin.PULL_UP).value() == 0:
    print("grip firmware: safe pin low, not starting")
else:
    from hal_rp2 import Rp2Hal
    import app
    app.run(cfg, Rp2Hal(cfg))
