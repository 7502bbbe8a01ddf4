"""grip eval report / compare and grip sim episode's argument errors."""
import json
import os
import sys

import cv2
import pytest

from runtime.cli import main
from runtime.config import Settings
from runtime.eval import metrics as M
from runtime.eval.engine import run_jobs
from runtime.eval.episodes import generate_episodes
from runtime.eval.report import EPISODES, append_record, load_records
from runtime.eval.variants import get_variant

sys.path.insert(0, os.path.dirname(__file__))
from eval_scripted import FalseClaimEpisode, ScriptedEpisode  # noqa: E402


@pytest.fixture(scope="module")
def eval_dirs(tmp_path_factory):
    s = Settings()
    specs = generate_episodes([1001], 4, s)
    a = tmp_path_factory.mktemp("a")
    b = tmp_path_factory.mktemp("b")
    for d, factory in ((a, FalseClaimEpisode), (b, ScriptedEpisode)):
        for v in ("full", "frontier"):
            for rec in run_jobs([(sp, get_variant(v)) for sp in specs], s, "clean",
                                episode_factory=factory):
                append_record(str(d / EPISODES), rec)
    return str(a), str(b)


def test_report_renders_summary_markdown_and_pictures(eval_dirs, capsys):
    _, b = eval_dirs
    assert main(["eval", "report", b]) == 0
    with open(os.path.join(b, "summary.json")) as fh:
        summary = json.load(fh)["variants"]
    recs = [r for r in load_records(b) if r.variant == "full"]
    assert summary["full"]["all"]["n"] == 4
    assert summary["full"]["all"]["sr"] == pytest.approx(M.sr(recs))
    assert summary["full"]["all"]["spl"] == pytest.approx(M.spl(recs))
    lo, hi = summary["full"]["all"]["spl_ci"]
    assert lo <= summary["full"]["all"]["spl"] <= hi
    md = open(os.path.join(b, "report.md")).read()
    assert "| Method | n | ALL SR |" in md and "| full | 4 |" in md
    assert "## Ablations" in md and "85.64 / 61.03 / 67.06" in md
    for name in ("bars.png", "bars_long.png", "spl_vs_geodesic.png", "trajectories.png"):
        img = cv2.imread(os.path.join(b, name))
        assert img is not None and img.shape[0] > 100 and img.std() > 5
    out = capsys.readouterr().out
    assert "full" in out and "frontier" in out


def test_compare_reports_paired_differences(eval_dirs, capsys):
    a, b = eval_dirs
    assert main(["eval", "compare", a, b, "--variant", "full"]) == 0
    out = capsys.readouterr().out
    assert "paired by episode" in out and "SR   A   0.0  B 100.0  diff +100.0" in out


def test_bad_invocations_say_what_is_wrong(tmp_path, capsys):
    assert main(["eval", "report", str(tmp_path)]) == 1
    assert "has no episodes.jsonl" in capsys.readouterr().err
    assert main(["eval", "compare", str(tmp_path)]) == 1
    assert "expected two directories" in capsys.readouterr().err
    assert main(["eval", "--split", "5-3", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "--split" in err or "navigation loop" in err
    assert main(["eval", "--variants", "fulll", "--out", str(tmp_path)]) == 1
    assert "variant 'fulll'" in capsys.readouterr().err


def test_sim_episode_rejects_bad_targets_before_any_motion(capsys):
    assert main(["sim", "episode", "--seed", "1001", "--target", "flurbo"]) == 1
    assert "flurbo" in capsys.readouterr().err
    assert main(["sim", "episode", "--seed", "1001", "--target", "giraffe"]) == 1
    assert "not in scene apt-01001" in capsys.readouterr().err
    assert main(["sim", "episode", "--seed", "1001", "--target", "tv",
                 "--start=-50,0,0"]) == 1
    assert "--start" in capsys.readouterr().err


def test_report_paired_keeps_only_episodes_every_variant_ran(eval_dirs, tmp_path):
    _, b = eval_dirs
    recs = load_records(b)
    cut = tmp_path / "cut"
    cut.mkdir()
    dropped = next(r for r in recs if r.variant == "frontier")
    for r in recs:
        if r is not dropped:
            append_record(str(cut / EPISODES), r)
    assert main(["eval", "report", str(cut), "--paired"]) == 0
    with open(str(cut / "summary.json")) as fh:
        summary = json.load(fh)["variants"]
    assert summary["full"]["all"]["n"] == summary["frontier"]["all"]["n"] == 3


def test_compare_two_variants_of_one_run(eval_dirs, capsys):
    _, b = eval_dirs
    assert main(["eval", "compare", b, "--variant", "full,frontier"]) == 0
    out = capsys.readouterr().out
    assert "frontier - full" in out and "4 shared episodes" in out and "diff  +0.0" in out
    assert main(["eval", "compare", b, "--variant", "full,nope"]) == 1
    assert "no variant 'nope'" in capsys.readouterr().err


def test_only_replays_one_episode_of_a_run_exactly(tmp_path, capsys):
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    run = ["eval", "--split", "1001", "--episodes", "3", "--max-steps", "12",
           "--noise", "realistic"]
    assert main(run + ["--out", a]) == 0
    recs = load_records(a)
    pick = recs[1].episode_id
    assert main(run + ["--only", pick, "--out", b, "--trace"]) == 0
    (again,) = load_records(b)
    timing = ("wall_s", "cpu_s", "wall_components", "time_s", "trace")
    want = {k: v for k, v in vars(recs[1]).items() if k not in timing}
    got = {k: v for k, v in vars(again).items() if k not in timing}
    assert got == want and 0 < again.primitives <= 12
    assert os.listdir(os.path.join(b, "traces"))
    capsys.readouterr()
    assert main(run + ["--only", "s1001-nothing-00", "--out", str(tmp_path / "c")]) == 1
    err = capsys.readouterr().err
    assert "--only: no episode 's1001-nothing-00'" in err and "ids look like s1001-" in err
    assert not os.path.exists(str(tmp_path / "c"))
