"""Every number on the command line is checked before anything runs: finite, the right
kind, within the range of the config key it overrides; empty lists are refused."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest

from runtime.cli import build_parser, main
from runtime.cli.common import config_number_arg, number_arg
from runtime.paths import PROJECT_DIR

LONG = "9" * 5000


def test_number_arg_accepts_the_range_and_refuses_the_rest():
    top = config_number_arg("planning.relay_top_k")
    assert top("7") == 7 and isinstance(top("7"), int)
    pen = config_number_arg("planning.relay_hop_penalty")
    assert pen("0.25") == 0.25 and pen("1") == 1.0
    for conv, text, expected in [
            (top, "0", "an integer in [1, 50] (planning.relay_top_k)"),
            (top, "1000000000", "an integer in [1, 50]"),
            (top, "2.5", "an integer in [1, 50]"),
            (top, LONG, "an integer in [1, 50]"),
            (pen, "nan", "a finite number in [0, 1] (planning.relay_hop_penalty)"),
            (pen, "inf", "a finite number in [0, 1]"),
            (pen, "1e999", "a finite number in [0, 1]"),
            (pen, "-0.1", "a finite number in [0, 1]"),
            (pen, "lots", "a finite number in [0, 1]"),
            (number_arg(float, lo=0.0), "-1", "a finite number >= 0"),
            (number_arg(int, hi=3), "4", "an integer <= 3")]:
        with pytest.raises(argparse.ArgumentTypeError) as err:
            conv(text)
        msg = str(err.value)
        assert expected in msg and len(msg) < 200, msg


def test_config_number_arg_needs_a_numeric_key():
    with pytest.raises(KeyError, match="no config key"):
        config_number_arg("planning.no_such_key")
    with pytest.raises(TypeError, match="not a number"):
        config_number_arg("planning.planner")


def _number_actions(parser, where="grip"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _number_actions(sub, where + " " + name)
        elif action.type in (int, float):
            yield where, action.option_strings or [action.dest]


def test_no_subcommand_takes_an_unchecked_number():
    assert list(_number_actions(build_parser())) == []


@pytest.mark.parametrize("argv,message", [
    (["kg", "explain", "cup", "--hop-penalty", "nan"], "argument --hop-penalty: got 'nan'"),
    (["kg", "explain", "cup", "--top", "10000000000"], "argument --top: got '10000000000', "
     "expected an integer in [1, 50]"),
    (["kg", "explain", "cup", "--top", LONG], "argument --top: got '99999999999999999999..."),
    (["kg", "explain", "cup", "--max-hops", "-1"], "argument --max-hops"),
    (["kg", "scene", "--min-confidence", "inf"], "argument --min-confidence"),
    (["hil", "--time-scale", "nan"], "argument --time-scale: got 'nan'"),
    (["hil", "--time-scale", "1000"], "argument --time-scale: got '1000'"),
    (["hil", "--time-scale", "50"], "got '50', expected a finite number in [0.05, 10] "
     "(sim.time_scale)"),
    (["firmware", "sim", "--time-scale", "20"], "expected a finite number in [0.05, 10]"),
    (["hil", "--seed", "-1"], "argument --seed: got '-1', expected an integer in [0, "),
    (["firmware", "sim", "--time-scale", "0"], "argument --time-scale: got '0'"),
    (["sim", "scene", "--seed", "-4", "--json", "x.json"], "argument --seed: got '-4'"),
    (["sim", "view", "--pose", "0,0,0", "--png", "x.png", "--width", "1e9"],
     "argument --width"),
    (["hil", "--moves", ""], "--moves: got '', expected at least one move"),
    (["hil", "--moves", " , ,"], "expected at least one move"),
    (["firmware", "frame", ""], "got an empty BODY"),
    (["firmware", "frame", "   "], "got an empty BODY"),
])
def test_bad_numbers_and_empty_lists_exit_2_before_anything_runs(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert len(err) < 2000 and "Traceback" not in err


def test_a_failed_firmware_sim_start_leaves_nothing_behind(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=PROJECT_DIR)
    res = subprocess.run([sys.executable, "-m", "runtime", "firmware", "sim", "--link",
                          str(tmp_path / "no-such-dir" / "ttyGRIP")], cwd=PROJECT_DIR,
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         timeout=60)
    assert res.returncode == 1, res.stderr
    assert "grip firmware sim:" in res.stderr and "No such file" in res.stderr
    assert os.listdir(tmp) == []  # the firmware's log directory is gone
