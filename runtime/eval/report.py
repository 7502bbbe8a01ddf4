"""An evaluation directory: episodes.jsonl in, summary.json, report.md and PNGs out.

    DIR/run.json         how the run was made (command, seeds, variants, noise, versions)
    DIR/episodes.jsonl   one EpisodeRecord per line, appended as episodes finish
    DIR/summary.json     per variant: SR / SPL / SAE for ALL and L >= 5 with 95 % intervals,
                         and per target
    DIR/report.md        the paper's table layouts (ALL and L >= 5; ablations; per object;
                         real-robot replica and failure cases when the run was --paper-table)
    DIR/*.png            bars per variant, SPL against geodesic, a few trajectories

`render(DIR)` rebuilds everything after the run from episodes.jsonl alone.
"""
from __future__ import annotations

import json
import logging
import os
from typing import Dict, List, Optional, Sequence

from runtime.atomicio import atomic_open
from runtime.eval import metrics as M
from runtime.eval.runner import EpisodeRecord
from runtime.eval.variants import ABLATIONS, VARIANTS

log = logging.getLogger(__name__)

EPISODES = "episodes.jsonl"
RUN = "run.json"
SUMMARY = "summary.json"
REPORT = "report.md"

# The paper's published numbers (percent), for reference beside ours.
PAPER_ABLATION = {  # Table "Ablation on GRIP-F (RoboTHOR)": SR, SPL, SAE
    "full": (85.64, 61.03, 67.06), "no-kg": (42.56, 28.93, 20.41),
    "no-relay": (40.00, 29.08, 27.70), "random-relay": (34.18, 23.92, 18.01),
    "oracle-grid": (95.38, 94.69, 73.01)}
PAPER_REAL_ROBOT = {  # Table "GRIP-R Real-World Performance": SR, SPL, SAE
    "laptop": (86.67, 91.00, 82.00), "tv": (93.33, 90.00, 91.00),
    "refrigerator": (100.00, 97.00, 98.00), "sports ball": (93.33, 93.39, 97.61),
    "backpack": (93.33, 90.00, 84.00)}


# --- records -------------------------------------------------------------------------

def append_record(path: str, rec: EpisodeRecord) -> None:
    """Append one record as a JSON line and flush it to disk (a crash loses nothing
    that finished)."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(rec.to_dict(), sort_keys=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def load_records(directory: str) -> List[EpisodeRecord]:
    path = os.path.join(directory, EPISODES)
    if not os.path.isfile(path):
        raise FileNotFoundError("%s has no %s (is it a `grip eval --out` directory?)"
                                % (directory, EPISODES))
    out = []
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                out.append(EpisodeRecord.from_dict(json.loads(line)))
            except (ValueError, TypeError) as exc:
                # A line cut by a crash mid-write is the only expected damage: say where.
                raise ValueError("%s line %d is not an episode record: %s" % (path, n, exc))
    return out


def load_run(directory: str) -> dict:
    path = os.path.join(directory, RUN)
    if not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def write_json(path: str, data) -> None:
    with atomic_open(path, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=True)
        fh.write("\n")


def by_variant(records: Sequence[EpisodeRecord]) -> Dict[str, List[EpisodeRecord]]:
    """Records grouped per variant (noise preset appended when a dir mixes several), in
    the order of VARIANTS."""
    noises = {r.noise for r in records}
    out: Dict[str, List[EpisodeRecord]] = {}
    for r in records:
        key = r.variant if len(noises) == 1 else "%s@%s" % (r.variant, r.noise)
        out.setdefault(key, []).append(r)
    order = list(VARIANTS)
    return dict(sorted(out.items(), key=lambda kv: (
        order.index(kv[0].split("@")[0]) if kv[0].split("@")[0] in order else 99, kv[0])))


def summarize(records: Sequence[EpisodeRecord]) -> Dict[str, dict]:
    return {k: M.full_summary(v) for k, v in by_variant(records).items()}


# --- markdown ------------------------------------------------------------------------

def _pct(s: dict, k: str, ci: bool = True) -> str:
    if s.get(k) is None:
        return "-"
    if not ci:
        return "%.1f" % (100 * s[k])
    lo, hi = s[k + "_ci"]
    return "%.1f [%.1f, %.1f]" % (100 * s[k], 100 * lo, 100 * hi)


def _main_table(summary: Dict[str, dict]) -> List[str]:
    lines = ["| Method | n | ALL SR | ALL SPL | ALL SAE | L>=5 n | L>=5 SR | L>=5 SPL | "
             "L>=5 SAE |", "|---|---|---|---|---|---|---|---|---|"]
    for name, s in summary.items():
        a, b = s["all"], s["long"]
        lines.append("| %s | %d | %s | %s | %s | %d | %s | %s | %s |" % (
            name, a["n"], _pct(a, "sr"), _pct(a, "spl"), _pct(a, "sae"), b["n"],
            _pct(b, "sr"), _pct(b, "spl"), _pct(b, "sae")))
    return lines


def _ablation_table(summary: Dict[str, dict]) -> List[str]:
    rows = [n for n in ABLATIONS if n in summary]
    if not rows:
        return []
    lines = ["| Model variant | SR (%) | SPL (%) | SAE (%) | paper SR / SPL / SAE (RoboTHOR) |",
             "|---|---|---|---|---|"]
    for n in rows:
        a = summary[n]["all"]
        p = PAPER_ABLATION.get(n)
        lines.append("| %s (%s) | %s | %s | %s | %s |" % (
            n, VARIANTS[n].paper_row or VARIANTS[n].doc, _pct(a, "sr"), _pct(a, "spl"),
            _pct(a, "sae"), "%.2f / %.2f / %.2f" % p if p else "-"))
    return lines


def _per_object(summary: Dict[str, dict]) -> List[str]:
    lines: List[str] = []
    for name, s in summary.items():
        lines += ["", "#### %s" % name, "",
                  "| Target | n | SR (%) | SPL (%) | SAE (%) |", "|---|---|---|---|---|"]
        for t, ts in s["per_target"].items():
            a = ts["all"]
            lines.append("| %s | %d | %s | %s | %s |" % (t, a["n"], _pct(a, "sr", False),
                                                        _pct(a, "spl", False),
                                                        _pct(a, "sae", False)))
    return lines


def failure_kind(rec: EpisodeRecord) -> str:
    if rec.success:
        return "success"
    if rec.failure.startswith("declared"):
        return "declared far from the target"
    if rec.failure.startswith("error"):
        return "error"
    return rec.end_reason


def _failures(records_by: Dict[str, List[EpisodeRecord]]) -> List[str]:
    kinds = sorted({failure_kind(r) for rs in records_by.values() for r in rs} - {"success"})
    if not kinds:
        return []
    extra = ("failed but ended within the radius", "used relays (all episodes)",
             "median final distance of failures (m)")
    lines = ["| Variant | " + " | ".join(kinds + list(extra)) + " |",
             "|---" * (len(kinds) + len(extra) + 1) + "|"]
    for name, rs in records_by.items():
        fails = [r for r in rs if not r.success]
        near = sum(1 for r in fails if r.final_distance <= r.success_radius)
        relays = sum(1 for r in rs if r.chain)
        dists = sorted(r.final_distance for r in fails)
        med = "%.2f" % dists[len(dists) // 2] if dists else "-"
        lines.append("| %s | " % name + " | ".join(
            str(sum(1 for r in rs if failure_kind(r) == k)) for k in kinds) +
            " | %d | %d of %d | %s |" % (near, relays, len(rs), med))
    return lines


def _throughput(records_by: Dict[str, List[EpisodeRecord]]) -> List[str]:
    """Per variant: wall and CPU seconds per episode, episodes per minute per core (from
    CPU time, which other jobs on a shared machine do not inflate) and per primitive."""
    lines = ["| Variant | episodes | wall s / episode | CPU s / episode | episodes / min / core "
             "(CPU) | primitives / episode | CPU ms / primitive |",
             "|---|---|---|---|---|---|---|"]
    for name, rs in records_by.items():
        n = len(rs)
        wall = sum(r.wall_s for r in rs) / n
        cpu = sum(r.cpu_s for r in rs) / n
        prims = sum(r.primitives for r in rs) / n
        lines.append("| %s | %d | %.1f | %.1f | %s | %.0f | %s |" % (
            name, n, wall, cpu, "%.2f" % (60.0 / cpu) if cpu > 0 else "-", prims,
            "%.1f" % (1000 * cpu / prims) if cpu > 0 and prims > 0 else "-"))
    return lines


def _paper_replica(summary: Dict[str, dict], records_by: Dict[str, List[EpisodeRecord]]
                   ) -> List[str]:
    lines: List[str] = []
    for name, s in summary.items():
        lines += ["", "#### %s beside the paper's GRIP-R real-robot table" % name, "",
                  "| Target | n | SR (%) | SPL (%) | SAE (%) | paper SR / SPL / SAE |",
                  "|---|---|---|---|---|---|"]
        for t, p in PAPER_REAL_ROBOT.items():
            ts = s["per_target"].get(t)
            if ts is None:
                lines.append("| %s | 0 | - | - | - | %.2f / %.2f / %.2f |" % ((t,) + p))
                continue
            a = ts["all"]
            lines.append("| %s | %d | %s | %s | %s | %.2f / %.2f / %.2f |" % (
                (t, a["n"], _pct(a, "sr"), _pct(a, "spl"), _pct(a, "sae")) + p))
        fails = [r for r in records_by[name] if not r.success]
        lines += ["", "Failure cases (%s): %d of %d" % (name, len(fails),
                                                         len(records_by[name])), "",
                  "| Case | Target | Outcome | Path (m) | Act. | Chain | Diagnosis |",
                  "|---|---|---|---|---|---|---|"]
        for r in fails:
            lines.append("| %s | %s | %s | %.1f | %d | %s | %s |" % (
                r.episode_id, r.target, failure_kind(r), r.path_length, r.primitives,
                " -> ".join(r.chain) or "-", r.failure.replace("|", "/")[:160]))
    return lines


def markdown(records: Sequence[EpisodeRecord], summary: Dict[str, dict], run: dict
             ) -> str:
    records_by = by_variant(records)
    out = ["# Evaluation report", ""]
    if run.get("command"):
        out += ["Command: `%s`" % run["command"], ""]
    meta = [("split", run.get("split")), ("scene seeds", run.get("seeds_text")),
            ("episodes per variant", run.get("episodes")), ("noise", run.get("noise")),
            ("episode seed", run.get("base_seed")), ("engine", run.get("backend")),
            ("reported", "only episodes every variant finished" if run.get("paired_only")
             else None),
            ("version", run.get("version"))]
    out += ["- %s: %s" % (k, v) for k, v in meta if v not in (None, "")]
    if run.get("split") == "test":
        out += ["", "**Test split: report once; never tune on these numbers.**"]
    thr = M.LONG_THRESHOLD
    out += ["", "Metrics are the paper's (runtime/eval/metrics.py): SR = declared success "
            "and truly within %s m of an instance centre; SPL = mean S l / max(p, l) in "
            "metres; SAE = mean S l / max(a, l) in primitives. L>=5: l_i >= %d primitives. "
            "Values in %%, 95 %% bootstrap interval in brackets." % (
                _radius_text(records), thr), "",
            "## SR / SPL / SAE (ALL and L >= 5)", ""] + _main_table(summary)
    if all(v["long"]["n"] == v["all"]["n"] for v in summary.values()):
        out += ["", "Every episode here has l_i >= %d primitives (starts are at least 2 m "
                "of geodesic away, i.e. 20 forward steps of 10 cm), so L >= 5 equals ALL; "
                "the paper's AI2-THOR episodes include much shorter ones." % thr]
    abl = _ablation_table(summary)
    if abl:
        out += ["", "## Ablations", ""] + abl
    if run.get("paper_table"):
        out += ["", "## Replica of the paper's real-robot table (three-room test apartments)"
                ] + _paper_replica(summary, records_by)
    fl = _failures(records_by)
    if fl:
        out += ["", "## Why episodes failed", ""] + fl
    out += ["", "## Per object"] + _per_object(summary)
    out += ["", "## Harness throughput (this run)", ""] + _throughput(records_by)
    out += ["", "## Pictures", "", "![bars](bars.png)", "", "![bars L>=5](bars_long.png)", "",
            "![SPL against geodesic](spl_vs_geodesic.png)", "",
            "![trajectories](trajectories.png)", ""]
    return "\n".join(out)


def _radius_text(records: Sequence[EpisodeRecord]) -> str:
    radii = sorted({r.success_radius for r in records})
    return "/".join("%g" % r for r in radii) or "?"


# --- pictures ------------------------------------------------------------------------

def _pick_examples(records_by: Dict[str, List[EpisodeRecord]], n_each: int = 2
                   ) -> List[EpisodeRecord]:
    """A few successes and failures of the first variant (longest chains first)."""
    if not records_by:
        return []
    recs = next(iter(records_by.values()))
    ok = sorted([r for r in recs if r.success], key=lambda r: (-len(r.chain), r.episode_id))
    bad = sorted([r for r in recs if not r.success], key=lambda r: (-len(r.chain),
                                                                    r.episode_id))
    return ok[:n_each] + bad[:n_each]


def pictures(directory: str, records: Sequence[EpisodeRecord], summary: Dict[str, dict]
             ) -> List[str]:
    from drivers.sim.generator import generate_scene
    from runtime.eval import plots
    out = []
    records_by = by_variant(records)
    for name, subset in (("bars.png", "all"), ("bars_long.png", "long")):
        plots.write_png(os.path.join(directory, name), plots.bars(summary, subset))
        out.append(name)
    plots.write_png(os.path.join(directory, "spl_vs_geodesic.png"),
                    plots.spl_vs_geodesic(records_by))
    out.append("spl_vs_geodesic.png")
    ex = [plots.episode(generate_scene(r.seed), r, px_per_m=45.0)
          for r in _pick_examples(records_by)]
    plots.write_png(os.path.join(directory, "trajectories.png"), plots.mosaic(ex))
    out.append("trajectories.png")
    return out


def paired_only(records: Sequence[EpisodeRecord]) -> List[EpisodeRecord]:
    """Only the episodes recorded for every variant present (a run cut short)."""
    groups = by_variant(records)
    common = set.intersection(*[{r.episode_id for r in rs} for rs in groups.values()])
    return [r for r in records if r.episode_id in common]


def render(directory: str, records: Optional[Sequence[EpisodeRecord]] = None,
           paired: bool = False) -> dict:
    """(Re)write summary.json, report.md and the pictures of an eval directory.
    paired: report only the episodes every variant has (after an interrupted run)."""
    records = list(records) if records is not None else load_records(directory)
    if paired and records:
        n0 = len(records)
        records = paired_only(records)
        log.info("paired: %d of %d records are episodes every variant ran", len(records), n0)
    if not records:
        raise ValueError("%s: no episode records to report on" % directory)
    run = dict(load_run(directory))
    if paired:
        run["paired_only"] = True
        run["episodes"] = len({r.episode_id for r in records})
    summary = summarize(records)
    write_json(os.path.join(directory, SUMMARY), {"variants": summary, "run": run})
    pictures(directory, records, summary)
    with atomic_open(os.path.join(directory, REPORT), "w") as fh:
        fh.write(markdown(records, summary, run))
    return summary


def compare_dirs(a: str, b: str, variant: Optional[str] = None) -> List[str]:
    """Lines describing B - A per variant both directories hold (paired by episode)."""
    ra, rb = by_variant(load_records(a)), by_variant(load_records(b))
    names = [n for n in ra if n in rb and (variant is None or n == variant)]
    if not names:
        raise ValueError("%s and %s share no variant%s (A: %s; B: %s)" % (
            a, b, " %r" % variant if variant else "", ", ".join(ra), ", ".join(rb)))
    lines = ["B - A  (A = %s, B = %s; 95 %% bootstrap interval of the difference)" % (a, b)]
    for n in names:
        lines += _diff_lines(n, ra[n], rb[n])
    lines.append("(* the interval excludes 0)")
    return lines


def compare_variants(directory: str, a: str, b: str) -> List[str]:
    """Lines describing variant b - variant a within one run (paired by episode)."""
    groups = by_variant(load_records(directory))
    for n in (a, b):
        if n not in groups:
            raise ValueError("%s has no variant %r (it has: %s)" % (directory, n,
                                                                    ", ".join(groups)))
    ids = {r.episode_id for r in groups[a]} & {r.episode_id for r in groups[b]}
    ra = [r for r in groups[a] if r.episode_id in ids]
    rb = [r for r in groups[b] if r.episode_id in ids]
    lines = ["%s - %s in %s (%d shared episodes; 95 %% bootstrap interval of the "
             "difference)" % (b, a, directory, len(ids))]
    lines += _diff_lines("%s vs %s" % (b, a), ra, rb)
    lines.append("(* the interval excludes 0)")
    return lines


def _diff_lines(name: str, ra: Sequence[EpisodeRecord], rb: Sequence[EpisodeRecord]
                ) -> List[str]:
    d = M.compare(ra, rb)
    lines = ["%s  (n %d vs %d, %s)" % (name, d["sr"]["n_a"], d["sr"]["n_b"],
                                        "paired by episode" if d["sr"]["paired"]
                                        else "unpaired")]
    for k in ("sr", "spl", "sae"):
        e = d[k]
        lines.append("  %-3s  A %5.1f  B %5.1f  diff %+5.1f  [%+5.1f, %+5.1f]%s" % (
            k.upper(), 100 * e["a"], 100 * e["b"], 100 * e["diff"], 100 * e["ci"][0],
            100 * e["ci"][1], "  *" if e["significant"] else ""))
    return lines


__all__ = ["append_record", "load_records", "load_run", "render", "summarize", "paired_only",
           "compare_dirs", "compare_variants", "markdown", "by_variant", "failure_kind", "write_json",
           "EPISODES", "RUN", "SUMMARY", "REPORT"]
