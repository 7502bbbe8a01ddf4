"""Engines that run many episodes: in process, on a local process pool, or on Ray.

Every engine calls the same runner.run_episode with the same (spec, settings, variant,
noise), so the same seeds give the same records everywhere (wall times aside); results come
back in job order whatever order they finish in. Progress (episodes done, SR so far, ETA)
goes to stderr.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import sys
import time
from typing import Callable, Iterator, List, Optional, Sequence, TextIO, Tuple

from runtime.config import Settings
from runtime.eval.episodes import EpisodeSpec
from runtime.eval.runner import EpisodeRecord, run_episode, trace_file
from runtime.eval.variants import Variant

log = logging.getLogger(__name__)

BACKENDS = ("local", "ray")
Job = Tuple[EpisodeSpec, Variant]


class Progress:
    """One status line: done / total, SR so far, ETA (rewritten in place on a tty)."""

    def __init__(self, total: int, stream: Optional[TextIO] = None, label: str = "eval"
                 ) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.done = 0
        self.successes = 0
        self.t0 = time.monotonic()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = 0.0

    def update(self, rec: EpisodeRecord) -> None:
        self.done += 1
        self.successes += 1 if rec.success else 0
        now = time.monotonic()
        if not self._tty and self.done < self.total and now - self._last < 10.0:
            return   # a log file gets a line every 10 s, a terminal every episode
        self._last = now
        el = now - self.t0
        eta = el / self.done * (self.total - self.done)
        line = "%s: %d/%d episodes, SR so far %.2f, %s elapsed, ETA %s" % (
            self.label, self.done, self.total, self.successes / self.done, _hms(el),
            _hms(eta))
        if self._tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return "%dh%02dm" % (s // 3600, s % 3600 // 60) if s >= 3600 else \
        "%dm%02ds" % (s // 60, s % 60)


# The navigation core's own chatter (a planner's "no lattice route" warning, say) is per
# step; over hundreds of episodes it drowns the progress line. The records keep why each
# episode ended; --log-level DEBUG or INFO brings the chatter back.
CORE_LOGGERS = ("runtime.nav", "runtime.planning", "runtime.mapping", "runtime.perception",
                "runtime.memory", "runtime.introspection", "drivers.sim")


def core_log_level(level: int) -> None:
    for name in CORE_LOGGERS:
        logging.getLogger(name).setLevel(level)


@contextlib.contextmanager
def core_log_level_during(level: Optional[int]) -> Iterator[None]:
    """core_log_level(level) for the with block only (None: leave them); an in-process
    caller keeps its own levels afterwards."""
    saved = [(name, logging.getLogger(name).level) for name in CORE_LOGGERS]
    if level is not None:
        core_log_level(level)
    try:
        yield
    finally:
        for name, old in saved:
            logging.getLogger(name).setLevel(old)


def _init_worker(level: int, core_level: int) -> None:
    root = logging.getLogger()
    root.setLevel(level)
    if not root.handlers:
        logging.basicConfig(level=level, format="%(processName)s %(levelname)s %(name)s: "
                            "%(message)s")
    core_log_level(core_level)


def _pool_run(args) -> EpisodeRecord:
    return _run_one(*args)


def _run_one(spec, settings, variant, noise, trace_dir, factory) -> EpisodeRecord:
    # One episode (top-level arguments: Ray resolves the settings ObjectRef only there).
    path = None
    if trace_dir:
        os.makedirs(trace_dir, exist_ok=True)
        path = trace_file(trace_dir, spec, variant)
    return run_episode(spec, settings, variant, noise, trace_path=path,
                       episode_factory=factory)


def run_jobs(jobs: Sequence[Job], settings: Settings, noise: str = "realistic",
             workers: int = 1, backend: str = "local", trace_dir: Optional[str] = None,
             episode_factory: Optional[Callable] = None, progress: Optional[Progress] = None,
             address: Optional[str] = None,
             on_record: Optional[Callable[[EpisodeRecord], None]] = None
             ) -> List[EpisodeRecord]:
    """Run (spec, variant) jobs; records in job order. workers=1 with the local backend
    runs in this process. on_record sees each record as it finishes (e.g. to append it
    to episodes.jsonl so an interrupted run loses nothing finished)."""
    if backend not in BACKENDS:
        raise ValueError("--backend: got %r, expected one of %s" % (backend,
                                                                     ", ".join(BACKENDS)))
    if workers < 1:
        raise ValueError("--workers: got %r, expected at least 1" % (workers,))
    jobs = list(jobs)

    def done(rec: EpisodeRecord) -> None:
        if progress is not None:
            progress.update(rec)
        if on_record is not None:
            on_record(rec)

    if backend == "ray":
        return _run_ray(jobs, settings, noise, workers, trace_dir, episode_factory, done,
                        address)
    if workers == 1:
        out = []
        for spec, variant in jobs:
            rec = _run_one(spec, settings, variant, noise, trace_dir, episode_factory)
            done(rec)
            out.append(rec)
        return out
    results: List[Optional[EpisodeRecord]] = [None] * len(jobs)
    # spawn: a clean interpreter per worker (no forked event loop, threads or locks).
    ctx = multiprocessing.get_context("spawn")
    level = logging.getLogger().getEffectiveLevel()
    core = logging.getLogger(CORE_LOGGERS[0]).getEffectiveLevel()
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                initializer=_init_worker, initargs=(level, core)) as pool:
        futs = {pool.submit(_pool_run, (spec, settings, variant, noise, trace_dir,
                                        episode_factory)): i
                for i, (spec, variant) in enumerate(jobs)}
        try:
            for fut in cf.as_completed(futs):
                rec = fut.result()
                results[futs[fut]] = rec
                done(rec)
        except BaseException:
            for f in futs:
                f.cancel()
            raise
    return [r for r in results if r is not None]


def ray_available() -> Tuple[bool, str]:
    """(True, version) if Ray imports, else (False, why)."""
    try:
        import ray  # noqa: F401
    except ImportError as exc:
        return False, "ray is not installed (pip install -e '.[ray]'): %s" % exc
    return True, getattr(ray, "__version__", "?")


def _run_ray(jobs, settings, noise, workers, trace_dir, factory, done, address
             ) -> List[EpisodeRecord]:
    ok, why = ray_available()
    if not ok:
        raise RuntimeError("--backend ray: " + why)
    import ray
    started = False
    if not ray.is_initialized():
        # Workers are started by this process's raylet and inherit its environment: make
        # sure they import this very tree (an editable install may point elsewhere).
        paths = [p for p in sys.path if p and os.path.isdir(p)]
        os.environ["PYTHONPATH"] = os.pathsep.join(
            paths + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
        kwargs = dict(include_dashboard=False, log_to_driver=False,
                      logging_level=logging.WARNING)
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=workers, **kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_run_one)
        s_ref = ray.put(settings)
        refs = [remote.remote(spec, s_ref, variant, noise, trace_dir, factory)
                for spec, variant in jobs]
        index = {r: i for i, r in enumerate(refs)}
        results: List[Optional[EpisodeRecord]] = [None] * len(refs)
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for r in ready:
                rec = ray.get(r)
                results[index[r]] = rec
                done(rec)
        return [r for r in results if r is not None]
    finally:
        if started:
            ray.shutdown()


__all__ = ["run_jobs", "Progress", "ray_available", "core_log_level", "core_log_level_during",
           "BACKENDS"]
