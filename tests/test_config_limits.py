"""Config values at and beyond the limits of Python's numbers: every one is an ordinary
problem naming its key, in the loader and in every command that takes a config."""
from __future__ import annotations

import pytest

from runtime.cli import main
from runtime.config import ConfigError, load_settings, parse_file

HUGE = "9" * 400        # float() overflows: OverflowError in math.isfinite before the fix
LONGER = "9" * 5000     # beyond int()'s 4300-digit limit: the TOML parser's ValueError


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("text,path,expected", [
    ("[mapping]\nresolution = %s\n" % HUGE, "mapping.resolution", "[0.01, 0.5] m"),
    ("[mapping]\nresolution = -%s\n" % HUGE, "mapping.resolution", "[0.01, 0.5] m"),
    ("[nav]\nmax_steps = %s\n" % HUGE, "nav.max_steps", "[1, 100000]"),
    ("[mapping]\nresolution = 0x%s\n" % ("f" * 400), "mapping.resolution", "[0.01, 0.5]"),
    ("[nav]\nmax_steps = 0x%s\n" % ("f" * 5000), "nav.max_steps", "[1, 100000]"),
    ("[mapping]\nresolution = %s\n" % LONGER, "mapping.resolution", "[0.01, 0.5] m"),
    ("[nav]\nmax_steps = -%s\n" % LONGER, "nav.max_steps", "[1, 100000]"),
    ("[mapping]\nresolution = 1%s\n" % ("_0" * 5000), "mapping.resolution", "[0.01, 0.5]"),
    ("[perception]\nproviders = ['CPU', %s]\n" % LONGER, "perception.providers",
     "a list of a string"),
    ("[hardware.lidar]\nport = %s\n" % LONGER, "hardware.lidar.port", "a string"),
    ("sim = {time_scale = %s}\n" % LONGER, "sim.time_scale", "[0.05,"),
])
def test_huge_integers_are_problems_with_their_key(tmp_path, text, path, expected):
    _, problems = parse_file(write(tmp_path, text))
    assert [p.path for p in problems] == [path], problems
    assert expected in problems[0].expected
    shown = str(problems[0])
    assert "digits" in shown and len(shown) < 200, shown  # the number is not echoed


def test_a_long_integer_does_not_hide_the_other_problems(tmp_path):
    path = write(tmp_path, "[mapping]\nresolution = %s\nsize = 'big'\n[nav]\nbogus = 1\n"
                 "max_steps = 12\n" % LONGER)
    with pytest.raises(ConfigError) as err:
        load_settings(path)
    assert {p.path for p in err.value.problems} == {"mapping.resolution", "mapping.size",
                                                    "nav.bogus"}


def test_long_digit_runs_inside_strings_and_floats_are_values(tmp_path):
    s = load_settings(write(tmp_path, "[memory]\npath = '/tmp/%s.json'\n[sim]\n"
                            "time_scale = 1.%s\n" % (LONGER, LONGER)))
    assert s.memory.path == "/tmp/%s.json" % LONGER
    assert s.sim.time_scale == pytest.approx(2.0)


def test_a_long_integer_the_recovery_cannot_place_is_still_one_problem(tmp_path):
    # the same digits sit inside a basic string too, where quoting them breaks the string
    _, problems = parse_file(write(tmp_path, "[memory]\npath = \"x %s\"\n[nav]\n"
                                   "max_steps = %s\n" % (LONGER, LONGER)))
    assert len(problems) == 1 and "valid TOML" in problems[0].expected
    assert "longer than 4300 digits" in problems[0].expected


def test_nesting_too_deep_is_a_toml_problem(tmp_path):
    _, problems = parse_file(write(tmp_path, "x = " + "[" * 50000 + "]" * 50000 + "\n"))
    assert len(problems) == 1 and "nested too deeply" in problems[0].expected


@pytest.mark.parametrize("argv", [
    ["config", "check", "{}"],
    ["config", "show", "{}"],
    ["doctor", "--config", "{}"],
    ["kg", "show", "--config", "{}"],
    ["hil", "--config", "{}", "--moves", "f"],
])
@pytest.mark.parametrize("number", [HUGE, LONGER])
def test_every_command_reports_the_key(tmp_path, capsys, argv, number):
    path = write(tmp_path, "[mapping]\nresolution = %s\n" % number)
    assert main([a.replace("{}", path) for a in argv]) == 1
    err = capsys.readouterr().err
    assert "mapping.resolution: got an integer of %d digits, expected a value in " \
        "[0.01, 0.5] m" % len(number) in err, err
    assert "Traceback" not in err and "Error" not in err.replace("error", "")


def test_time_scale_is_bounded_to_what_the_link_deadlines_survive(tmp_path):
    _, problems = parse_file(write(tmp_path, "[sim]\ntime_scale = 50\n"))
    assert [(p.path, p.expected) for p in problems] == [("sim.time_scale",
                                                         "a value in [0.05, 10]")]
    assert load_settings(write(tmp_path, "[sim]\ntime_scale = 10\n")).sim.time_scale == 10
