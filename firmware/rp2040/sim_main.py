# Desktop entry point: the firmware in the MicroPython unix port with the simulated HAL,
# talking to the host over stdin/stdout (a pty, see drivers/sim/firmware_sim.py).
# Environment: GRIP_FW_CONFIG  JSON object of fwconfig overrides
#              GRIP_FW_PLANT   host:port of the world's plant link (same as sim_plant)
import json
import os
import sys

import fwconfig


def main():
    overrides = {}
    text = os.getenv("GRIP_FW_CONFIG")
    if text:
        try:
            overrides = json.loads(text)
        except ValueError:
            sys.stderr.write("GRIP_FW_CONFIG: not valid JSON: %r\n" % (text,))
            sys.exit(2)
        if not isinstance(overrides, dict):
            sys.stderr.write("GRIP_FW_CONFIG: expected a JSON object, got %r\n" % (text,))
            sys.exit(2)
    plant = os.getenv("GRIP_FW_PLANT")
    if plant:
        overrides["sim_plant"] = plant
    try:
        cfg = fwconfig.make(overrides)
    except ValueError as exc:
        sys.stderr.write("%s\n" % exc)
        sys.exit(2)
    from hal_sim import SimHal
    import app
    import time
    app.run(cfg, SimHal(cfg))
    # REPL requested. A board keeps its USB port and shows the prompt; here the process
    # ends, and a pty loses unread data when its master closes: linger so the host reads
    # the last replies first.
    time.sleep_ms(500)


main()
