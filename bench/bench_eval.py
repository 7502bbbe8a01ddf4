"""Evaluation harness throughput: episodes per minute per core, full vs frontier.

    python bench/bench_eval.py [--split val] [--episodes 8] [--variants full,frontier]
                               [--workers 1,2] [--noise realistic]

For each variant the same episodes run serially in this process (after one warm-up
episode, so compilation is not counted) and on the local process pool with each --workers
value. Reported: wall-clock episodes per minute per worker, CPU seconds per episode (this
process's, serial: robust to other jobs on a shared machine), and the mean primitives per
episode (throughput depends on how long episodes last: a failing variant runs to the
primitive budget). Records are checked identical between serial and pool.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from runtime.config import Settings  # noqa: E402
from runtime.eval.engine import core_log_level, run_jobs  # noqa: E402
from runtime.eval.episodes import generate_episodes, parse_seeds  # noqa: E402
from runtime.eval.runner import run_episode  # noqa: E402
from runtime.eval.variants import get_variant  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--split", default="val")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--variants", default="full,frontier")
    ap.add_argument("--workers", default="2", help="pool sizes to time, e.g. 1,2")
    ap.add_argument("--noise", default="realistic")
    args = ap.parse_args()
    import logging
    core_log_level(logging.ERROR)
    s = Settings()
    specs = generate_episodes(parse_seeds(args.split), args.episodes, s, base_seed=7)
    print("%d episodes of %s, noise %s, %d cores on the machine, load %s" % (
        len(specs), args.split, args.noise, os.cpu_count() or 0,
        " ".join("%.1f" % v for v in os.getloadavg())))
    for name in args.variants.split(","):
        v = get_variant(name)
        run_episode(specs[0], s, v, args.noise)   # warm-up (kernels, caches)
        c0, t0 = time.process_time(), time.perf_counter()
        serial = [run_episode(sp, s, v, args.noise) for sp in specs]
        cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        prims = sum(r.primitives for r in serial) / len(serial)
        sr = sum(r.success for r in serial) / len(serial)
        print("%-9s serial: %5.2f episodes/min (wall), %5.1f s CPU/episode -> %5.2f "
              "episodes/min per core (CPU), %.0f primitives/episode (%.1f ms CPU each), "
              "SR %.2f" % (name, 60 * len(specs) / wall, cpu / len(specs),
                            60 * len(specs) / cpu, prims, 1000 * cpu / max(1, prims *
                                                                           len(specs)), sr))
        for w in (int(x) for x in args.workers.split(",")):
            t0 = time.perf_counter()
            pool = run_jobs([(sp, v) for sp in specs], s, args.noise, workers=w)
            wall = time.perf_counter() - t0
            same = [r.comparable() for r in pool] == [r.comparable() for r in serial]
            print("%-9s pool x%d: %5.2f episodes/min (wall), %5.2f per worker; records "
                  "%s serial" % (name, w, 60 * len(specs) / wall, 60 * len(specs) / wall / w,
                                 "==" if same else "DIFFER from"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
