"""World side of the firmware's plant link (hardware-in-the-loop, docs/architecture.md).

The firmware's simulated HAL (firmware/rp2040/hal_sim.py) sends one UDP datagram per
control tick and the world answers each one (ASCII, one message per datagram, SI units):

    firmware -> world   W,<n>,<t_ms>,<d_left_m>,<d_right_m>,<duty_left>,<duty_right>
                        E,<t_ms>,<name>,<frame body>     (BOOT, DONE, WATCHDOG, FAULT, PLANT ...)
    world -> firmware   B,<n>,<blocked_left 0|1>,<blocked_right 0|1>,<moved_left_m>,<moved_right_m>

``n`` counts the firmware's ticks from 1. ``d_*`` is the travel each wheel's drive turns
in that tick (intended travel): for a free wheel what its motor model turned; for a wheel
the world holds, what the drive would turn it by from rest, so the world keeps seeing the
robot push while the duty (``duty_*``, signed, -1..1) is applied. The answer to tick n
carries the travel the world accepted (``moved_*``) and whether it holds each wheel.

The world is authoritative. The HAL waits for the answer to each tick (at most
``sim_plant_timeout_ms`` of real time, fwconfig) and its encoders count only ``moved_*``;
it never counts travel the world has not confirmed. A tick not answered in time counts no
travel (the firmware reports ``E,<t_ms>,PLANT,TIMEOUT,...`` once per run of timeouts and
``PLANT,ANSWERING,...`` when answers resume); its answer, if it still comes within 64
ticks, counts then, since the world did move the robot. Duplicate and unknown answers are
dropped. So a slow world slows the robot's counted motion and a silent one stalls it: the
firmware's stall detection ends the primitive, it can never complete on phantom travel.
The world must therefore answer every tick, promptly: this server does so from its own
thread, one reply per W datagram, before anything else. A held wheel stands still, its
encoder is silent and the stall detection ends the primitive (STALLED / BLOCKED). Zero
intended travel (no drive, or a duty inside the motor's deadband) is no push: the world
answers not blocked and the wheel is free again.

`PlantLink` serves that on localhost from a thread and calls the user's
``apply(d_left_m, d_right_m)`` for every tick (the HIL rig plugs ``SimWorld.move_wheels``
in here; it runs before the reply, so it must be quick). It returns ``(blocked_left, blocked_right, moved_left_m, moved_right_m)``, or
just ``(blocked_left, blocked_right)``, meaning a blocked wheel moved 0 and a free one
its whole travel. Without a callback the wheels turn freely. It also keeps what a test
needs to see the firmware from the outside: the travel totals the world accepted, the
newest duties, and events stamped with their local arrival time.
"""
from __future__ import annotations

import collections
import logging
import math
import socket
import threading
import time
from dataclasses import dataclass
from typing import Callable, Deque, List, Optional, Tuple

log = logging.getLogger(__name__)

# apply(d_left_m, d_right_m) -> (bl, br) or (bl, br, moved_left_m, moved_right_m)
ApplyFn = Callable[[float, float], Tuple]


@dataclass(frozen=True)
class PlantTick:
    recv_t: float          # time.monotonic() when it arrived
    n: int
    fw_ms: int             # firmware time (ms, possibly time-scaled)
    d_left: float          # m
    d_right: float
    duty_left: float
    duty_right: float
    blocked: Tuple[bool, bool]
    moved: Tuple[float, float] = (0.0, 0.0)   # m the world accepted

    @property
    def driven(self) -> bool:
        return self.duty_left != 0.0 or self.duty_right != 0.0


@dataclass(frozen=True)
class PlantEvent:
    recv_t: float
    fw_ms: int
    name: str
    detail: str


class PlantLink:
    """UDP server for one firmware instance. ``address`` is what the firmware is given."""

    def __init__(self, apply: Optional[ApplyFn] = None, host: str = "127.0.0.1",
                 port: int = 0, history: int = 5000) -> None:
        self.apply = apply
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self._sock.settimeout(0.05)
        self.host, self.port = self._sock.getsockname()[:2]
        self.ticks: Deque[PlantTick] = collections.deque(maxlen=history)
        self.events: List[PlantEvent] = []
        self.travel = [0.0, 0.0]        # metres the world let each wheel move
        self.n_ticks = 0
        self.bad_datagrams = 0
        self.apply_errors = 0
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    @property
    def address(self) -> str:
        return "%s:%d" % (self.host, self.port)

    def start(self) -> "PlantLink":
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="plant-link",
                                            daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> "PlantLink":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- queries (thread-safe) -------------------------------------------------------

    def last_tick(self) -> Optional[PlantTick]:
        with self._cond:
            return self.ticks[-1] if self.ticks else None

    def wait_for(self, predicate: Callable[["PlantLink"], bool], timeout: float) -> bool:
        """Block until predicate(self) holds (checked on every datagram) or timeout."""
        end = time.monotonic() + timeout
        with self._cond:
            while not predicate(self):
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def events_named(self, name: str) -> List[PlantEvent]:
        with self._cond:
            return [e for e in self.events if e.name == name]

    # -- server ------------------------------------------------------------------------

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, peer = self._sock.recvfrom(512)
            except socket.timeout:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                raise
            now = time.monotonic()
            try:
                fields = data.decode("ascii").split(",")
                kind = fields[0]
                if kind == "W" and len(fields) == 7:
                    self._tick(now, fields, peer)
                elif kind == "E" and len(fields) >= 3:
                    ev = PlantEvent(now, int(fields[1]), fields[2], ",".join(fields[3:]))
                    with self._cond:
                        self.events.append(ev)
                        self._cond.notify_all()
                    log.debug("firmware event %s %s", ev.name, ev.detail)
                else:
                    raise ValueError("unknown message")
            except (ValueError, UnicodeDecodeError) as exc:
                self.bad_datagrams += 1
                log.warning("plant link: dropped datagram %r from %s (%s); expected "
                            "W,<n>,<t_ms>,<dl>,<dr>,<duty_l>,<duty_r> or E,<t_ms>,<name>,...",
                            data[:60], peer, exc)

    def _tick(self, now: float, f: List[str], peer) -> None:
        n, fw_ms = int(f[1]), int(f[2])
        dl, dr, ul, ur = float(f[3]), float(f[4]), float(f[5]), float(f[6])
        if not all(math.isfinite(v) for v in (dl, dr, ul, ur)):
            raise ValueError("non-finite travel or duty")
        blocked, moved = (False, False), (dl, dr)
        if self.apply is not None:
            try:
                blocked, moved = _answer(self.apply(dl, dr), dl, dr)
            except Exception:
                # The world could not move the robot: say so (both held), keep serving.
                self.apply_errors += 1
                log.exception("plant link: apply(%g, %g) failed; reporting both wheels "
                              "blocked", dl, dr)
                blocked, moved = (True, True), (0.0, 0.0)
        self.travel[0] += moved[0]
        self.travel[1] += moved[1]
        reply = "B,%d,%d,%d,%.7f,%.7f" % (n, blocked[0], blocked[1], moved[0], moved[1])
        try:
            self._sock.sendto(reply.encode(), peer)
        except OSError as exc:
            log.debug("plant link: reply to %s failed: %s", peer, exc)
        with self._cond:
            self.n_ticks += 1
            self.ticks.append(PlantTick(now, n, fw_ms, dl, dr, ul, ur, blocked, moved))
            self._cond.notify_all()


def _answer(res: Tuple, dl: float, dr: float
            ) -> Tuple[Tuple[bool, bool], Tuple[float, float]]:
    """Normalise what apply() returned to ((blocked_l, blocked_r), (moved_l, moved_r))."""
    if not isinstance(res, tuple) or len(res) not in (2, 4):
        raise TypeError("apply() returned %r; expected (blocked_left, blocked_right) or "
                        "(blocked_left, blocked_right, moved_left_m, moved_right_m)" % (res,))
    bl, br = bool(res[0]), bool(res[1])
    if len(res) == 2:
        return (bl, br), (0.0 if bl else dl, 0.0 if br else dr)
    ml, mr = float(res[2]), float(res[3])
    if not (math.isfinite(ml) and math.isfinite(mr)):
        raise ValueError("apply() returned non-finite travel %r" % (res,))
    return (bl, br), (ml, mr)
