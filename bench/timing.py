"""Wall-clock timing shared by the bench scripts: one warm-up call, then `repeat` timed
calls (the median is the figure reported; the minimum is the least disturbed run)."""
from __future__ import annotations

import statistics
import time
from typing import Callable, List


def samples(fn: Callable[[], object], repeat: int) -> List[float]:
    """Seconds of each of `repeat` calls of fn, after one untimed warm-up call."""
    fn()
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def median_s(fn: Callable[[], object], repeat: int) -> float:
    """Median seconds per call."""
    return statistics.median(samples(fn, repeat))
