import asyncio

import pytest

from runtime.clock import RealClock, VirtualClock


async def test_virtual_clock_advance_wakes_in_order():
    clock = VirtualClock()
    woke = []

    async def sleeper(name, dt):
        await clock.sleep(dt)
        woke.append((name, clock.now()))

    tasks = [asyncio.ensure_future(sleeper("b", 2.0)), asyncio.ensure_future(sleeper("a", 1.0))]
    await asyncio.sleep(0)
    clock.advance(0.5)
    await asyncio.sleep(0)
    assert woke == [] and clock.now() == 0.5
    clock.advance(1.0)
    await asyncio.sleep(0)
    # a sleeper woken by a coarse advance sees the advanced time, never an earlier one
    assert woke == [("a", 1.5)]
    clock.advance(0.5)
    await asyncio.gather(*tasks)
    assert woke == [("a", 1.5), ("b", 2.0)]
    assert clock.now() == 2.0


async def test_virtual_clock_auto_runs_fast_and_in_order():
    clock = VirtualClock(auto=True)
    log = []

    async def ticker(name, period, n):
        for _ in range(n):
            await clock.sleep(period)
            log.append((round(clock.now(), 6), name))

    await asyncio.gather(ticker("fast", 0.1, 30), ticker("slow", 1.0, 3))
    times = [t for t, _ in log]
    assert times == sorted(times)
    assert clock.now() == pytest.approx(3.0)
    assert (1.0, "slow") in log and len(log) == 33


async def test_virtual_clock_never_goes_back_and_zero_sleep_yields():
    clock = VirtualClock(start=10.0)
    with pytest.raises(ValueError):
        clock.advance(-1.0)
    await clock.sleep(0)
    assert clock.now() == 10.0


async def test_cancelled_sleeper_does_not_block_auto_clock():
    clock = VirtualClock(auto=True)
    t = asyncio.ensure_future(clock.sleep(100.0))
    await asyncio.sleep(0)
    t.cancel()
    await clock.sleep(1.0)
    assert clock.now() == pytest.approx(1.0)


async def test_real_clock_is_monotonic_and_scaled():
    clock = RealClock(time_scale=50.0)
    t0 = clock.now()
    await clock.sleep(0.5)  # 10 ms of wall time
    assert clock.now() - t0 >= 0.45
    with pytest.raises(ValueError):
        RealClock(0)
