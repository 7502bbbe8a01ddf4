"""Compile (or load from numba's cache) every mapping and planning kernel up front.

The first call of a numba kernel compiles it unless the on-disk cache (cache=True) already
holds it. warm_up() runs the mapping and planning entries of the kernel registry
(runtime/warmup.py, which also covers memory, perception and, on request, the simulator);
`grip warmup` fills the cache at install time, and the service calls this at start in an
executor so the first scan or plan of an episode does not stall the loop.
"""
from __future__ import annotations

import logging
import time

log = logging.getLogger(__name__)


def warm_up() -> float:
    """Run every mapping and planning kernel once on a tiny map; returns the seconds."""
    from runtime.warmup import MAPPING_AND_PLANNING, warm_up_some
    t0 = time.perf_counter()
    warm_up_some(MAPPING_AND_PLANNING)
    dt = time.perf_counter() - t0
    log.info("mapping and planning kernels ready in %.1f s", dt)
    return dt
