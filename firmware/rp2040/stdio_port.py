# The host link over stdin/stdout: USB CDC on the RP2040, a pty in the unix port.
# Reads never block (poll before every byte: MicroPython's read(n) waits for all n), and
# writes only happen when the line can take them, so a host that stops reading can never
# stall the control loop; frames that cannot be sent are dropped and counted.

import sys
import select
import time


class StdioPort:
    def __init__(self, max_queue=32):
        self._in = sys.stdin.buffer
        self._out = sys.stdout.buffer
        self._rpoll = select.poll()
        self._rpoll.register(sys.stdin, select.POLLIN)
        self._wpoll = select.poll()
        self._wpoll.register(sys.stdout, select.POLLOUT)
        self._byte = bytearray(1)
        self.queue = []
        self.max_queue = max_queue
        self.tx_dropped = 0
        self.hup = False      # the other side is gone (pty closed): do not spin on poll

    def read(self, limit=256):
        """Bytes available now (at most `limit`), b"" when none."""
        out = bytearray()
        poll = self._rpoll.poll
        b = self._byte
        while len(out) < limit:
            ev = poll(0)
            if not ev:
                break
            flags = ev[0][1]
            if not flags & select.POLLIN:
                self.hup = bool(flags & (select.POLLHUP | select.POLLERR))
                break
            try:
                n = self._in.readinto(b)
            except OSError:      # EIO: pty slave closed
                self.hup = True
                break
            if not n:
                self.hup = True
                break
            self.hup = False
            out.append(b[0])
        return bytes(out)

    def send(self, data):
        if len(self.queue) >= self.max_queue:
            self.queue.pop(0)
            self.tx_dropped += 1
        self.queue.append(data)

    def flush(self):
        while self.queue:
            if not self._wpoll.poll(0):
                return
            try:
                self._out.write(self.queue[0])
            except OSError:
                self.tx_dropped += 1
            self.queue.pop(0)

    def wait(self, timeout_ms, extra=None):
        """Sleep until input arrives or timeout_ms passes (real milliseconds)."""
        if timeout_ms <= 0:
            return
        if self.hup:
            time.sleep_ms(timeout_ms)
            return
        ev = self._rpoll.poll(timeout_ms)
        if ev and not ev[0][1] & select.POLLIN:
            # Hang-up reported without data: sleep the rest instead of spinning.
            self.hup = True
            time.sleep_ms(timeout_ms)
