"""grip eval: run the evaluation harness, re-render a report, compare two runs.

    grip eval --split val|test|train|SEEDS --episodes N --variants LIST --noise PRESET
              [--workers K] [--backend local|ray] [--address ADDR] --out DIR
    grip eval --paper-table --out DIR        the real-robot table replica (three-room test
                                             apartments; laptop, tv, refrigerator, sports
                                             ball, backpack; 15 trials each)
    grip eval report DIR [--paired]          summary.json, report.md, PNGs from episodes.jsonl
    grip eval compare A B [--variant NAME]   B - A with bootstrap intervals
    grip eval compare DIR --variant V1,V2    V2 - V1 within one run (paired by episode)
    grip eval variants                       what each variant name means

SEEDS: a range such as 5000-5019 or a comma list. Episodes are appended to DIR/episodes.jsonl
as they finish; --resume skips those already there.
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys

ACTIONS = ("run", "report", "compare", "variants")


def register(sub: argparse._SubParsersAction) -> None:
    from runtime.cli.common import config_number_arg, number_arg
    p = sub.add_parser("eval", help="evaluation harness: episodes, SR / SPL / SAE",
                       description=__doc__.split("\n\n", 1)[0],
                       epilog="Without an action, runs episodes (the run options below).",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", nargs="?", default="run", choices=ACTIONS,
                   help="run (default), report DIR, compare A B, variants")
    p.add_argument("dirs", nargs="*", help="report: DIR; compare: A B")
    p.add_argument("--split", default="val",
                   help="train, val, test, a seed range 5000-5019 or a comma list (default val)")
    p.add_argument("--episodes", type=number_arg(int, lo=1, hi=100000), default=None,
                   help="episodes per variant (150; with --paper-table: trials per target, 15)")
    p.add_argument("--variants", default="full",
                   help="comma list of variant names, or 'all' (see `grip eval variants`)")
    p.add_argument("--noise", default="realistic", help="clean, realistic or harsh")
    p.add_argument("--targets", default="", help="comma list: only these target labels")
    p.add_argument("--only", default="", help="comma list of episode ids (s1006-bed-03, as in "
                   "episodes.jsonl): run just these of the episodes the other options draw, "
                   "exactly as in the full run (with --trace, to replay one)")
    p.add_argument("--seed", type=number_arg(int, lo=0, hi=2**31 - 1), default=0, help="episode sampling seed (0)")
    p.add_argument("--workers", type=number_arg(int, lo=1, hi=256), default=1, help="parallel episodes (1: in process)")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help="local process pool (default) or a Ray cluster")
    p.add_argument("--address", default=None, help="Ray cluster address (default: local)")
    p.add_argument("--out", default=None, help="output directory")
    p.add_argument("--resume", action="store_true",
                   help="append to an existing --out, skipping episodes already recorded")
    p.add_argument("--trace", action="store_true", help="write each episode's decision trace "
                   "under DIR/traces/")
    p.add_argument("--max-steps", type=config_number_arg("nav.max_steps"), default=None,
                   help="primitive budget per episode (default nav.max_steps)")
    p.add_argument("--paper-table", action="store_true",
                   help="the paper's real-robot table replica (test split, 15 per target)")
    p.add_argument("--variant", default=None, help="compare: only this variant (two dirs), "
                   "or V1,V2 to compare two variants of one dir")
    p.add_argument("--paired", action="store_true", help="report: only the episodes every "
                   "variant finished (after a run was cut short)")
    p.add_argument("--config", default=None, help="config file (default: $GRIP_CONFIG)")
    p.set_defaults(func=_main)


def _fail(msg: str) -> int:
    sys.stderr.write("grip eval: %s\n" % msg)
    return 1


def _main(args: argparse.Namespace) -> int:
    try:
        if args.action == "variants":
            from runtime.eval.variants import VARIANTS, describe
            sys.stdout.write(describe(list(VARIANTS.values())) + "\n")
            return 0
        if args.action == "report":
            return _report(args)
        if args.action == "compare":
            return _compare(args)
        if args.dirs:
            return _fail("unexpected arguments %s (run takes options only; did you mean "
                         "`grip eval report DIR`?)" % " ".join(args.dirs))
        return _run(args)
    except (ValueError, FileNotFoundError, OSError) as exc:
        return _fail(str(exc))


def _report(args: argparse.Namespace) -> int:
    if len(args.dirs) != 1:
        return _fail("report: expected one DIR, got %d" % len(args.dirs))
    from runtime.eval.report import REPORT, render
    summary = render(args.dirs[0], paired=args.paired)
    _print_summary(summary)
    sys.stdout.write("wrote %s\n" % os.path.join(args.dirs[0], REPORT))
    return 0


def _compare(args: argparse.Namespace) -> int:
    from runtime.eval.report import compare_dirs, compare_variants
    if len(args.dirs) == 1 and args.variant and args.variant.count(",") == 1:
        a, b = [v.strip() for v in args.variant.split(",")]
        sys.stdout.write("\n".join(compare_variants(args.dirs[0], a, b)) + "\n")
        return 0
    if len(args.dirs) != 2:
        return _fail("compare: expected two directories A B (or one DIR with --variant A,B), "
                     "got %d" % len(args.dirs))
    sys.stdout.write("\n".join(compare_dirs(args.dirs[0], args.dirs[1], args.variant)) + "\n")
    return 0


def _print_summary(summary: dict) -> None:
    for name, s in summary.items():
        a, b = s["all"], s["long"]
        sys.stdout.write("%-13s n=%-4d SR %5.1f  SPL %5.1f  SAE %5.1f   L>=5 n=%-4d SR %5.1f"
                         "  SPL %5.1f  SAE %5.1f\n" % (
                             name, a["n"], 100 * a["sr"], 100 * a["spl"], 100 * a["sae"],
                             b["n"], 100 * (b["sr"] or 0), 100 * (b["spl"] or 0),
                             100 * (b["sae"] or 0)))


def _run(args: argparse.Namespace) -> int:
    from runtime import __version__
    from runtime.config import ConfigError, load_settings
    from runtime.eval.engine import Progress, core_log_level_during, run_jobs
    from runtime.eval.episodes import (PAPER_TABLE_TRIALS, generate_episodes, parse_seeds,
                                       paper_table_episodes, seed_text)
    from runtime.eval.report import EPISODES, RUN, append_record, load_records, render, \
        write_json
    from runtime.eval.runner import NavNotAvailable, default_episode_factory
    from runtime.eval.variants import apply_overrides, parse_variants
    from drivers.sim.noise import PRESETS
    if not args.out:
        return _fail("--out DIR is required (where episodes.jsonl and the report go)")
    if args.noise not in PRESETS:
        return _fail("--noise: got %r, expected one of %s" % (args.noise, ", ".join(PRESETS)))
    try:
        settings = load_settings(args.config)
    except ConfigError as exc:
        return _fail(str(exc))
    if args.max_steps is not None:
        settings = apply_overrides(settings, {"nav.max_steps": args.max_steps}, "--max-steps")
    variants = parse_variants(args.variants)
    try:
        default_episode_factory()
    except NavNotAvailable as exc:
        return _fail(str(exc))
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    if args.paper_table:
        split = "test"
        specs = paper_table_episodes(settings, base_seed=args.seed,
                                     trials=PAPER_TABLE_TRIALS if args.episodes is None
                                     else args.episodes)
        seeds = sorted({sp.seed for sp in specs})
    else:
        split = args.split
        seeds = parse_seeds(args.split)
        specs = generate_episodes(seeds, 150 if args.episodes is None else args.episodes,
                                  settings, base_seed=args.seed,
                                  targets=targets or None)
    only = [t.strip() for t in args.only.split(",") if t.strip()]
    if only:
        ids = {sp.episode_id for sp in specs}
        unknown = [t for t in only if t not in ids]
        if unknown:
            return _fail("--only: no episode %s among the %d these options draw (ids look "
                         "like %s; the same --split, --episodes, --seed and --targets as the "
                         "run that recorded them draw the same ids)"
                         % (", ".join(repr(t) for t in unknown), len(specs),
                            sorted(ids)[0] if ids else "s1000-cup-00"))
        wanted = set(only)
        specs = [sp for sp in specs if sp.episode_id in wanted]
    from drivers.sim.splits import split_of
    if split == "test" or any(split_of(s) == "test" for s in seeds):
        sys.stderr.write("grip eval: note: test-split scenes: report these numbers once and "
                         "never tune on them\n")
    os.makedirs(args.out, exist_ok=True)
    ep_path = os.path.join(args.out, EPISODES)
    done = set()
    if os.path.exists(ep_path):
        if not args.resume:
            return _fail("%s exists: pass --resume to continue that run, or another --out"
                         % ep_path)
        done = {(r.episode_id, r.variant) for r in load_records(args.out)}
    run = {"command": "grip eval " + " ".join(shlex.quote(a) for a in sys.argv[2:])
           if len(sys.argv) > 2 else "grip eval", "split": split,
           "seeds": seeds, "seeds_text": seed_text(seeds), "episodes": len(specs),
           "variants": [v.name for v in variants], "noise": args.noise,
           "base_seed": args.seed, "backend": args.backend, "workers": args.workers,
           "paper_table": bool(args.paper_table), "version": __version__,
           "max_steps": settings.nav.max_steps, "targets": targets, "only": only}
    write_json(os.path.join(args.out, RUN), run)
    # Episode-major order: a run cut short still holds the same episodes for every variant.
    jobs = [(sp, v) for sp in specs for v in variants if (sp.episode_id, v.name) not in done]
    sys.stderr.write("grip eval: %d episodes x %d variants (%d to run) on %s, noise %s, "
                     "%s backend, %d worker%s -> %s\n" % (
                         len(specs), len(variants), len(jobs), seed_text(seeds), args.noise,
                         args.backend, args.workers, "" if args.workers == 1 else "s",
                         args.out))
    trace_dir = os.path.join(args.out, "traces") if args.trace else None
    quiet = logging.ERROR if getattr(args, "log_level", None) is None else None
    with core_log_level_during(quiet):
        run_jobs(jobs, settings, args.noise, workers=args.workers, backend=args.backend,
                 trace_dir=trace_dir, progress=Progress(len(jobs)), address=args.address,
                 on_record=lambda r: append_record(ep_path, r))
    summary = render(args.out)
    _print_summary(summary)
    sys.stdout.write("wrote %s\n" % os.path.join(args.out, "report.md"))
    sys.stdout.write(json.dumps({"out": args.out, "variants": {
        k: {"sr": v["all"]["sr"], "spl": v["all"]["spl"], "sae": v["all"]["sae"],
            "n": v["all"]["n"]} for k, v in summary.items()}}) + "\n")
    return 0
