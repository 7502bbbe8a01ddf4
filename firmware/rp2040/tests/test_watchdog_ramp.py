from watchdog import Watchdog
from controller import Ramp


def test_watchdog():
    w = Watchdog(300)
    assert w.expired(0)          # never fed: expired (no motion without a live host)
    w.feed(1000)
    assert not w.expired(1300)
    assert w.expired(1301)
    assert w.age(1250) == 250


def test_ramp_profile():
    r = Ramp(100.0, 200.0, 600.0, 30.0)
    vmax = 0.0
    prev_v = 0.0
    t = 0
    while r.s < r.d and t < 5000:
        s, v = r.step(0.01)
        assert v <= 200.0 + 1e-9
        # Acceleration limited (after the first step, which starts at v_min).
        if t > 0 and v > prev_v:
            assert v - prev_v <= 600.0 * 0.01 + 1e-6, (t, v, prev_v)
        vmax = max(vmax, v)
        prev_v = v
        t += 10
    assert abs(r.s - 100.0) < 1e-9
    assert vmax > 150.0              # it did reach cruise-ish speed on 10 cm
    assert prev_v < 80.0             # and braked before the end
    nominal = r.nominal_ms()
    assert abs(t - nominal) < 150, (t, nominal)


def test_ramp_short_distance_never_stalls():
    r = Ramp(1.0, 200.0, 600.0, 30.0)
    for _ in range(100):
        r.step(0.01)
    assert r.s == 1.0
