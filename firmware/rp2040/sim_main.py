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
    hal = SimHal(cfg)
    app.run(cfg, hal)
    # REPL requested. A board keeps its USB port and shows the MicroPython prompt; the sim
    # does the same (without a REPL behind it): the pty stays, input is discarded, the
    # motors stay off, until the process is stopped.
    hal.port.send(b"\r\nMicroPython (grip firmware sim: REPL requested, firmware stopped)\r\n>>> ")
    hal.port.flush()
    while True:
        hal.port.read(256)
        hal.port.wait(1000)


main()
