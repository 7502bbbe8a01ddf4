# The desktop HAL's plant link, run inside MicroPython: a held wheel's encoder is silent
# while the HAL keeps reporting the drive's push, each tick waits for the world's answer to
# it and the encoders count only the travel the world accepted; a silent world means no
# counted travel (answers from a UDP "world" served by the test on its own thread).
import _thread
import select
import socket
import time

import fwconfig
from hal_sim import MotorModel, PlantClient, parse_answer, plant_step


def _cfg():
    return fwconfig.make({})


def _server():
    # The unix port's sockets have no getsockname(): find a free port by trying.
    for port in range(47310, 47510):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(socket.getaddrinfo("127.0.0.1", port)[0][-1])
        except OSError:
            s.close()
            continue
        s.setblocking(False)
        return s, "127.0.0.1:%d" % port
    raise AssertionError("no free UDP port for the test world")


class _World:
    """A UDP world on its own thread: handler(fields of a W datagram) -> answers to send."""

    def __init__(self, handler):
        self.sock, self.addr = _server()
        self.handler = handler
        self.ticks = []            # fields of every W datagram, in arrival order
        self.events = []           # fields of every E datagram
        self.error = None
        self._stop = False
        self._done = False
        _thread.start_new_thread(self._serve, ())

    def _serve(self):
        p = select.poll()
        p.register(self.sock, select.POLLIN)
        try:
            while not self._stop:
                if not p.poll(10):
                    continue
                try:
                    data, peer = self.sock.recvfrom(128)
                except OSError:
                    continue
                f = data.decode().split(",")
                if f[0] == "W":
                    self.ticks.append(f)
                    for out in self.handler(f):
                        self.sock.sendto(out, peer)
                else:
                    self.events.append(f)
        except Exception as exc:      # surfaced by close(): a broken world fails the test
            self.error = exc
        finally:
            self._done = True

    def close(self):
        self._stop = True
        while not self._done:
            time.sleep_ms(5)
        self.sock.close()
        assert self.error is None, self.error


def _until(pred, ms=2000):
    """Wait for the world thread to have seen something (datagrams take a moment)."""
    for _ in range(ms // 5):
        if pred():
            return True
        time.sleep_ms(5)
    return pred()


def _answer(n, held, moved_mm):
    return ("B,%s,%d,%d,%.7f,%.7f" % (n, held[0], held[1], moved_mm[0] / 1000.0,
                                      moved_mm[1] / 1000.0)).encode()


def test_held_wheel_is_silent_but_keeps_pushing():
    m = MotorModel(_cfg())
    m.set_duty(0.5, 0.5)
    m.blocked[0] = True
    for _ in range(20):
        intended, counted = m.step(10)
        assert counted[0] == 0.0 and intended[0] > 0.0, (intended, counted)
        assert counted[1] == intended[1]
    assert m.pos[0] == 0.0 and m.read_ticks()[0] == 0
    assert m.read_ticks()[1] > 0
    m.set_duty(-0.5, 0.5)
    intended, counted = m.step(10)
    assert intended[0] < 0.0 and counted[0] == 0.0      # pushing backwards, still held


def test_held_wheel_inside_the_deadband_does_not_push():
    m = MotorModel(_cfg())
    m.blocked[0] = m.blocked[1] = True
    m.set_duty(0.03, 0.0)
    intended, counted = m.step(10)
    assert intended == [0.0, 0.0] and counted == [0.0, 0.0]


def test_answers_are_parsed_strictly():
    assert parse_answer(b"B,7,1,0,0.0012000,-0.0005000") == (7, True, False, 0.0012, -0.0005)
    for bad in (b"B,7,1,0", b"B,7,2,0,0,0", b"B,x,1,0,0,0", b"B,7,1,0,nan,0",
                b"B,7,1,0,5.0,0", b"X,7,1,0,0,0", b"\xff\xfe", b""):
        assert parse_answer(bad) is None, bad


def test_client_waits_for_the_answer_to_its_tick():
    # The world answers an old tick and garbage first, then this tick with less travel.
    world = _World(lambda f: [b"B,99,0,0,0.0010000,0.0010000", b"B,1,garbage",
                              _answer(f[1], (True, True), (0.5, 0.5))])
    try:
        c = PlantClient(world.addr, 200)
        moved, flags = c.exchange(10, 0.002, 0.002, 0.5, 0.5)
        f = world.ticks[0]
        assert f[:3] == ["W", "1", "10"] and float(f[3]) == 0.002 and f[5] == "0.500"
        assert abs(moved[0] - 0.5) < 1e-9 and abs(moved[1] - 0.5) < 1e-9, moved
        assert flags == (True, True) and c.answered == 1 and c.timeouts == 0
        assert c.stale == 1 and c.bad == 1
    finally:
        world.close()


def test_unanswered_tick_counts_nothing_and_a_late_answer_counts_once():
    late = []

    def handler(f):
        if f[1] == "1":                 # tick 1: the world is slow, answers it later
            late.append(_answer("1", (False, False), (2.0, 2.0)))
            return []
        return late + [_answer(f[1], (False, False), (1.0, 1.0)),
                       _answer(f[1], (False, False), (1.0, 1.0))]     # a duplicate

    world = _World(handler)
    try:
        c = PlantClient(world.addr, 30)
        moved, _ = c.exchange(10, 0.002, 0.002, 0.5, 0.5)
        assert moved == [0.0, 0.0] and c.timeouts == 1
        assert _until(lambda: world.events), "no PLANT event"
        assert world.events[0][2:4] == ["PLANT", "TIMEOUT"], world.events
        # Tick 2: the late answer to tick 1 counts (the world did move) with tick 2's.
        moved, _ = c.exchange(20, 0.001, 0.001, 0.5, 0.5)
        assert abs(moved[0] - 3.0) < 1e-9 and c.late == 1 and c.answered == 1, moved
        # Tick 2's duplicate is stale and counts nothing, not even for tick 3.
        moved, _ = c.exchange(30, 0.001, 0.001, 0.5, 0.5)
        assert abs(moved[0] - 1.0) < 1e-9 and c.stale >= 1, (moved, c.stale)
        assert _until(lambda: len(world.events) >= 2)
        assert c.drain() == [0.0, 0.0]
        assert world.events[1][2:4] == ["PLANT", "ANSWERING"], world.events
    finally:
        world.close()


def test_bad_timeout_is_rejected_with_the_key_name():
    for bad in (0, -5, 10000, "100", None):
        try:
            PlantClient("127.0.0.1:47309", bad)
        except ValueError as exc:
            assert "sim_plant_timeout_ms" in str(exc), exc
        else:
            raise AssertionError("timeout %r accepted" % (bad,))


def _run(m, c, ms, t0):
    for k in range(ms // 10):
        plant_step(m, c, 10, t0 + 10 * k)
    return t0 + ms


def test_driving_into_a_wall_counts_only_accepted_travel():
    # The world: a wall 30 mm ahead of both wheels. It answers every tick as SimWorld
    # does: travel up to the wall, held while pushing, free when there is no push.
    room = [0.0, 0.0]          # mm each wheel got
    wall = 30.0
    answers = []

    def handler(f):
        want = [float(f[3]) * 1000.0, float(f[4]) * 1000.0]
        got = [0.0, 0.0]
        held = [False, False]
        for w in (0, 1):
            got[w] = min(want[w], wall - room[w])
            held[w] = want[w] != 0.0 and got[w] < want[w]
            room[w] += got[w]
        answers.append((want, held))
        return [_answer(f[1], held, got)]

    world = _World(handler)
    try:
        m = MotorModel(_cfg())
        c = PlantClient(world.addr, 200)
        m.set_duty(0.6, 0.6)
        t = _run(m, c, 1000, 0)
        assert room == [wall, wall], room
        # The encoders counted what the world accepted, never what it refused.
        assert abs(m.pos[0] - wall) < 1e-3 and abs(m.pos[1] - wall) < 1e-3, m.pos
        ticks = m.read_ticks()
        del answers[:]
        t = _run(m, c, 500, t)
        assert m.read_ticks() == ticks                   # silent while pushing
        assert len(answers) == 50
        assert all(a[0][0] > 0 and a[1] == [True, True] for a in answers), answers[:3]
        # No push: the world lets go.
        m.set_duty(0.0, 0.0)
        t = _run(m, c, 30, t)
        assert m.blocked == [False, False]
        # Backing off is accepted and counted, tick by tick.
        m.set_duty(-0.6, -0.6)
        t = _run(m, c, 200, t)
        assert room[0] < wall - 5.0, room
        assert abs(m.pos[0] - room[0]) < 1e-3 and abs(m.pos[1] - room[1]) < 1e-3
        assert c.timeouts == 0 and c.answered == 173
    finally:
        world.close()


def test_slow_world_still_counts_true_travel():
    # Every answer takes 15 ms real time: the HAL waits, nothing is counted ahead of it.
    room = [0.0]

    def handler(f):
        time.sleep_ms(15)
        got = min(float(f[3]) * 1000.0, 10.0 - room[0])
        room[0] += got
        held = got < float(f[3]) * 1000.0
        return [_answer(f[1], (held, held), (got, got))]

    world = _World(handler)
    try:
        m = MotorModel(_cfg())
        c = PlantClient(world.addr, 200)
        m.set_duty(0.8, 0.8)
        for k in range(20):
            plant_step(m, c, 10, 10 * k)
            assert abs(m.pos[0] - room[0]) < 1e-6, (k, m.pos, room)
        assert room[0] == 10.0 and m.blocked == [True, True] and c.timeouts == 0
    finally:
        world.close()


def test_silent_world_counts_no_travel():
    world = _World(lambda f: [])        # hears every tick, answers none
    try:
        m = MotorModel(_cfg())
        c = PlantClient(world.addr, 5)
        m.set_duty(0.8, 0.8)
        _run(m, c, 200, 0)
        assert m.pos == [0.0, 0.0] and m.read_ticks() == (0, 0), m.pos
        assert c.timeouts == 20 and c.answered == 0
        assert _until(lambda: len(world.ticks) == 20 and world.events)
        assert float(world.ticks[-1][3]) > 0                 # still driving
        # One TIMEOUT event for the whole run of timeouts, not one per tick.
        assert [e[2:4] for e in world.events] == [["PLANT", "TIMEOUT"]], world.events
    finally:
        world.close()


def test_world_not_listening_counts_no_travel():
    # Nobody bound to the port: ECONNREFUSED ends each wait at once, nothing counted.
    srv, addr = _server()
    srv.close()
    m = MotorModel(_cfg())
    c = PlantClient(addr, 100)
    m.set_duty(0.8, 0.8)
    _run(m, c, 100, 0)
    assert m.pos == [0.0, 0.0] and c.timeouts == 10 and c.answered == 0
