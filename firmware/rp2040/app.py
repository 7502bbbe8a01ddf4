# The firmware main loop, shared by the board and the desktop sim:
#   read whatever bytes the host sent -> frames -> dispatcher
#   every control period: motor model / encoders, watchdog, primitive controller
#   flush replies, then sleep until input or the next period.
# Any exception inside the loop stops the motors, ends the session and is reported
# (EVT FAULT); the loop itself keeps running. Only REPL (or Ctrl-C in the sim) leaves it.

import micropython

import protocol
from dispatcher import Dispatcher
import fwconfig


# Bytes read per loop pass. A read that returns this many leaves more waiting: the loop
# is behind its input, and what it reads next may have arrived long ago.
READ_LIMIT = 256


def run(cfg, hal):
    hal.set_duty(0.0, 0.0)
    # Binary noise on the line (0x03) must not interrupt the firmware: Ctrl-C is off
    # while it runs. `grip firmware flash` sends REPL first to get the prompt back.
    micropython.kbd_intr(-1)
    port = hal.port
    rx = protocol.Receiver(cfg["max_frame"], cfg["frame_gap_ms"])

    def send(body):
        port.send(protocol.frame(body))
        if body.startswith("DONE") or body.startswith("EVT"):
            hal.event(body.split(",")[0], body)

    disp = Dispatcher(cfg, hal, send)

    def counters():
        out = [("ok", rx.frames)]
        for r in protocol.DROP_REASONS:
            out.append((r, rx.drops[r]))
        out.append(("txdrop", port.tx_dropped))
        return out

    disp.rx_counters = counters
    period = max(1, 1000 // cfg["control_hz"])
    now = hal.now_ms()
    last = now
    next_t = now + period
    # The watchdog counts from a frame's arrival. The loop cannot see when buffered bytes
    # came, only when the input was last seen empty (drained_at): a frame read now arrived
    # after that, at the earliest then, and that is what feeds the watchdog. While caught
    # up that is the previous pass (one period, or however long the loop stalled); while
    # behind (a host flooding the line) the last time the line was drained.
    drained_at = now
    send("EVT,0,BOOT,fw=%s,proto=%d" % (fwconfig.FW_VERSION, fwconfig.PROTOCOL_VERSION))
    hal.log("boot: fw %s protocol %d" % (fwconfig.FW_VERSION, fwconfig.PROTOCOL_VERSION))
    try:
        while not disp.request_repl:
            try:
                t_read = hal.now_ms()
                data = port.read(READ_LIMIT)
                if data:
                    for body in rx.feed(data, t_read):
                        disp.handle(body, hal.now_ms(), drained_at)
                caught_up = len(data) < READ_LIMIT
                if caught_up:
                    drained_at = t_read
                    rx.idle(t_read)     # a half frame silent for frame_gap_ms is dropped
                now = hal.now_ms()
                if now >= next_t:
                    dt = now - last
                    last = now
                    hal.control_step(dt)
                    disp.tick(now, dt)
                    next_t += period
                    if next_t <= now:
                        next_t = now + period
                port.flush()
                hal.wait(next_t - hal.now_ms())
            except KeyboardInterrupt:
                raise
            except Exception as exc:
                disp.fault(exc, hal.now_ms())
                hal.log("fault: %r" % (exc,))
                port.flush()
                hal.wait(period)
    finally:
        hal.set_duty(0.0, 0.0)
        micropython.kbd_intr(3)
    port.flush()
    hal.log("left the main loop (REPL requested)")
    if hasattr(hal, "leave_to_repl"):
        hal.leave_to_repl()
