"""grip warmup [--sim] [--json]: compile (or load) every numba kernel into numba's cache.

Run once at install time (and after every upgrade: a new release's kernels are new cache
entries) so the service never compiles at boot; safe as a systemd ExecStartPre=, where a
full cache makes it a ~2 s load. Exit 0 when every kernel is ready, 1 if one failed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("warmup", help="compile the numba kernels into the cache (install time)",
                       description="Compile every numba kernel of the runtime (and with --sim "
                       "the simulator's) into numba's on-disk cache, or load it from there, "
                       "printing one line per kernel: name, seconds, compiled or cached. The "
                       "cache is NUMBA_CACHE_DIR if set, else __pycache__ beside the sources.")
    p.add_argument("--sim", action="store_true",
                   help="also the simulator's kernels (ray casting, camera rasteriser, "
                   "ground truth: the desktop twin and the HIL rig)")
    p.add_argument("--json", action="store_true",
                   help="print {kernels: [{name, seconds, compiled}], total_s, ...} as JSON")
    p.set_defaults(func=_warmup)


def _warmup(args: argparse.Namespace) -> int:
    from runtime.warmup import WarmupError, warm_up_all
    if args.sim:
        from drivers.sim.warmup import register_sim_kernels
        register_sim_kernels()
    rows = []

    def progress(name: str, seconds: float, compiled: bool) -> None:
        # (the registry logs each kernel itself: one progress line each on stderr)
        rows.append({"name": name, "seconds": round(seconds, 3), "compiled": compiled})

    t0 = time.perf_counter()
    try:
        warm_up_all(sim=args.sim, progress=progress)
    except WarmupError as exc:   # a kernel that does not compile: a broken install
        sys.stderr.write("grip warmup: %s (%d kernels were ready before it)\n"
                         % (exc, len(rows)))
        return 1
    total = time.perf_counter() - t0
    import numba
    cache = os.environ.get("NUMBA_CACHE_DIR") or "__pycache__ beside the sources"
    if args.json:
        json.dump({"kernels": rows, "total_s": round(total, 3),
                   "compiled": sum(r["compiled"] for r in rows), "numba": numba.__version__,
                   "cache": cache}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        sys.stdout.write("%d kernels ready in %.1f s (%d compiled, numba %s, cache: %s)\n"
                         % (len(rows), total, sum(r["compiled"] for r in rows),
                            numba.__version__, cache))
    return 0
