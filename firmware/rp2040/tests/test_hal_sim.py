# The desktop HAL's plant link, run inside MicroPython: a held wheel's encoder is silent
# while the HAL keeps reporting the drive's push, and the encoders end up counting exactly
# the travel the world accepted (answers from a UDP "world" served by the test itself).
import socket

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


def _ticks(sock):
    """Every W datagram waiting at the world: [(fields, peer)]."""
    out = []
    while True:
        try:
            data, peer = sock.recvfrom(128)
        except OSError:
            return out
        f = data.decode().split(",")
        if f[0] == "W":
            out.append((f, peer))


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


def test_client_corrects_counted_travel_to_the_accepted():
    srv, addr = _server()
    try:
        c = PlantClient(addr)
        c.send_tick(10, 0.002, 0.002, 0.5, 0.5, 2.0, 2.0)
        ((f, peer),) = _ticks(srv)
        assert f[:3] == ["W", "1", "10"] and float(f[3]) == 0.002 and f[5] == "0.500"
        srv.sendto(b"B,1,1,1,0.0005000,0.0005000", peer)
        corr, flags = c.poll()
        assert abs(corr[0] + 1.5) < 1e-9 and abs(corr[1] + 1.5) < 1e-9, corr
        assert flags == (True, True)
        # The same answer again (duplicate) corrects nothing and is not newer.
        srv.sendto(b"B,1,1,1,0.0005000,0.0005000", peer)
        srv.sendto(b"B,1,garbage", peer)
        corr, flags = c.poll()
        assert corr == [0.0, 0.0] and flags is None and c.bad == 1
        # An answer for a tick never sent (or long forgotten) only updates the flags.
        srv.sendto(b"B,9,0,0,0.0010000,0.0010000", peer)
        corr, flags = c.poll()
        assert corr == [0.0, 0.0] and flags == (False, False)
    finally:
        srv.close()


def test_driving_into_a_wall_counts_only_accepted_travel():
    # The world: a wall 30 mm ahead of both wheels. It answers every tick as SimWorld
    # does: travel up to the wall, held while pushing, free when there is no push.
    srv, addr = _server()
    try:
        m = MotorModel(_cfg())
        c = PlantClient(addr)
        room = [0.0, 0.0]          # mm each wheel got
        wall = 30.0
        answers = []

        def world():
            for f, peer in _ticks(srv):
                want = [float(f[3]) * 1000.0, float(f[4]) * 1000.0]
                got = [0.0, 0.0]
                held = [False, False]
                for w in (0, 1):
                    got[w] = min(want[w], wall - room[w])
                    held[w] = want[w] != 0.0 and got[w] < want[w]
                    room[w] += got[w]
                answers.append((want, held))
                srv.sendto(("B,%s,%d,%d,%.7f,%.7f" % (f[1], held[0], held[1], got[0] / 1000.0,
                                                      got[1] / 1000.0)).encode(), peer)

        def run(ms, t0):
            for k in range(ms // 10):
                plant_step(m, c, 10, t0 + 10 * k)
                world()
            return t0 + ms

        m.set_duty(0.6, 0.6)
        t = run(1000, 0)
        assert room == [wall, wall], room
        # The encoders counted what the world accepted, never what it refused.
        assert abs(m.pos[0] - wall) < 1e-3 and abs(m.pos[1] - wall) < 1e-3, m.pos
        ticks = m.read_ticks()
        del answers[:]
        t = run(500, t)
        assert m.read_ticks() == ticks                   # silent while pushing
        assert len(answers) == 50
        assert all(a[0][0] > 0 and a[1] == [True, True] for a in answers), answers[:3]
        # No push: the world lets go.
        m.set_duty(0.0, 0.0)
        t = run(30, t)
        assert m.blocked == [False, False]
        # Backing off is accepted and counted.
        m.set_duty(-0.6, -0.6)
        t = run(200, t)
        assert room[0] < wall - 5.0 and abs(m.pos[0] - room[0]) < 3.0, (room, m.pos)
        m.set_duty(0.0, 0.0)
        t = run(300, t)
        plant_step(m, c, 0, t)                           # take in the last answers
        assert abs(m.pos[0] - room[0]) < 1e-3 and abs(m.pos[1] - room[1]) < 1e-3
    finally:
        srv.close()
