# Link watchdog: the host must show it is alive (any valid frame, heartbeats included)
# at least every `timeout_ms` while the wheels are commanded, or the motors stop.


class Watchdog:
    def __init__(self, timeout_ms):
        self.timeout_ms = timeout_ms
        self.last_ms = None
        self.trips = 0

    def feed(self, now_ms):
        # Never backwards: frames may be fed with their (earlier) arrival time.
        if self.last_ms is None or now_ms > self.last_ms:
            self.last_ms = now_ms

    def expired(self, now_ms):
        """True when nothing fed it for longer than the timeout (or it was never fed)."""
        return self.last_ms is None or now_ms - self.last_ms > self.timeout_ms

    def age(self, now_ms):
        return -1 if self.last_ms is None else now_ms - self.last_ms
