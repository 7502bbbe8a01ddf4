import json
import subprocess
import sys


from runtime import __version__
from runtime.cli import COMMANDS, EXIT_UNFINISHED, build_parser, main
from runtime.paths import PROJECT_DIR


def run_grip(*args):
    return subprocess.run([sys.executable, "-m", "runtime"] + list(args), cwd=PROJECT_DIR,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=120)


def test_version():
    res = run_grip("--version")
    assert res.returncode == 0 and res.stdout.strip() == "grip-r " + __version__


def test_every_documented_subcommand_exists():
    parser = build_parser()
    sub = [a for a in parser._actions if a.dest == "command"][0]
    assert set(sub.choices) == set(COMMANDS)
    for name in ("run", "sim", "hil", "shell", "bench", "eval", "kg", "doctor", "config",
                 "firmware"):
        assert name in sub.choices


def test_unfinished_subcommands_say_so_and_fail(capsys):
    import importlib.util
    unfinished = [n for n in COMMANDS if importlib.util.find_spec("runtime.cli." + n) is None]
    for name in unfinished:
        assert main([name]) == EXIT_UNFINISHED
        err = capsys.readouterr().err
        assert "not available yet" in err and "Nothing was done" in err


def test_no_subcommand_prints_help_and_fails(capsys):
    assert main([]) == EXIT_UNFINISHED
    assert "COMMAND" in capsys.readouterr().err


def test_config_check_three_mistakes():
    res = run_grip("config", "check", "examples/three-mistakes.toml")
    assert res.returncode == 1
    lines = [l.strip() for l in res.stderr.splitlines()[1:]]
    assert len(lines) == 3, res.stderr
    assert any(l.startswith("mapping.resolution: got 5.0, expected a value in [0.01, 0.5]")
               for l in lines)
    assert any(l.startswith("nav.success_raduis: got 1.0, expected no such key") for l in lines)
    assert any(l.startswith("hardware.backend: got 'rover', expected one of 'jetbot', 'sim'")
               for l in lines)


def test_config_check_example_ok():
    res = run_grip("config", "check", "examples/grip.toml")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith(": ok")


def test_config_show_merges_defaults(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text("[nav]\nmax_steps = 12\n")
    assert main(["config", "show", str(p)]) == 0
    out = capsys.readouterr().out
    assert "max_steps = 12" in out and "resolution = 0.05" in out


def test_config_show_bad_file_fails(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text("[nav]\nmax_steps = 'many'\n")
    assert main(["config", "show", str(p)]) == 1
    assert "nav.max_steps" in capsys.readouterr().err


def test_doctor_json_lists_checks_without_traceback():
    res = run_grip("doctor", "--json")
    assert res.returncode in (0, 1), res.stderr
    assert "Traceback" not in res.stderr
    report = json.loads(res.stdout)
    names = [c["name"] for c in report["checks"]]
    for needed in ("lidar port", "rp2040 port", "rp2040 firmware", "i2c bus", "imu who_am_i", "camera", "model",
                   "numba cache", "onnxruntime"):
        assert needed in names
    for c in report["checks"]:
        assert c["status"] in ("ok", "missing", "fail")
        assert c["status"] == "ok" or c["hint"], c
    assert report["ok"] == (res.returncode == 0)


def test_doctor_reports_bad_config(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[hardware]\nbackend = 3\n")
    res = run_grip("doctor", "--config", str(p))
    assert res.returncode == 1 and "hardware.backend" in res.stderr


def test_doctor_on_the_desktop_twin_is_all_ok():
    """backend = "sim": every check goes through the real drivers to the HIL fakes."""
    res = run_grip("doctor", "--json", "--config", "examples/sim.toml")
    report = json.loads(res.stdout)
    bad = [c for c in report["checks"] if c["status"] != "ok"]
    assert res.returncode == 0 and report["ok"] and not bad, bad
    names = {c["name"]: c["detail"] for c in report["checks"]}
    assert "health Good" in names["lidar"]
    assert "protocol" in names["rp2040 firmware"]
    assert "0x71" in names["imu who_am_i"]


def test_bench_lists_every_script_and_rejects_unknown(capsys):
    import glob
    import os
    assert main(["bench", "--list"]) == 0
    out = capsys.readouterr().out
    scripts = glob.glob(os.path.join(PROJECT_DIR, "bench", "bench_*.py"))
    assert len(scripts) >= 7
    for path in scripts:
        assert "bench/" + os.path.basename(path) in out
    assert main(["bench", "nope", "--", "--quick"]) == 2
    assert "unknown benchmark 'nope'" in capsys.readouterr().err
