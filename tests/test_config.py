import dataclasses

import pytest

from runtime import config as cfg
from runtime.config import ConfigError, Settings, load_settings, parse_file, settings_from_dict, to_toml
from runtime.paths import PROJECT_DIR

EXAMPLE = PROJECT_DIR + "/examples/grip.toml"


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return str(p)


def test_defaults_are_valid():
    s, problems = settings_from_dict({})
    assert problems == []
    assert s.mapping.resolution == 0.05
    assert s.nav.forward_step == 0.10 and s.nav.rotate_step_deg == 90.0
    assert s.nav.success_radius == 1.0
    assert s.introspection.enabled is False


def test_overrides_and_int_to_float(tmp_path):
    s = load_settings(write(tmp_path, "[mapping]\nsize = 30\n[hardware.lidar]\nport = '/dev/x'\n"))
    assert s.mapping.size == 30.0 and isinstance(s.mapping.size, float)
    assert s.hardware.lidar.port == "/dev/x"
    assert s.hardware.rp2040.port == "/dev/ttyACM0"  # untouched default


@pytest.mark.parametrize("text,path,expect", [
    ("[mapping]\nresolution = 'fine'\n", "mapping.resolution", "a number"),
    ("[mapping]\nresolution = 2.0\n", "mapping.resolution", "[0.01, 0.5]"),
    ("[hardware]\nbackend = 'rover'\n", "hardware.backend", "'jetbot', 'sim'"),
    ("[nav]\nsucess_radius = 1.0\n", "nav.sucess_radius", "no such key"),
    ("[navv]\n", "navv", "no such key"),
    ("[nav]\nmax_steps = true\n", "nav.max_steps", "an integer"),
    ("[nav]\nmax_steps = 1.5\n", "nav.max_steps", "an integer"),
    ("[perception]\nproviders = ['CPU', 3]\n", "perception.providers", "a list of a string"),
    ("nav = 3\n", "nav", "a table"),
    ("[mapping]\nfree_threshold = 0.5\noccupied_threshold = 0.5\ninflation_radius = 0.2\n"
     "[robot]\nradius = 0.1\n", "mapping.free_threshold", "less than"),
    ("[mapping]\ninflation_radius = 0.05\n", "mapping.inflation_radius", "robot.radius"),
    ("[introspection]\nenabled = true\nmode = 'llm'\nmodel = 'm'\n", "introspection.endpoint",
     "URL"),
])
def test_each_kind_of_problem_names_key_value_and_expectation(tmp_path, text, path, expect):
    _, problems = parse_file(write(tmp_path, text))
    assert [p.path for p in problems] == [path], problems
    assert expect in problems[0].expected


def test_all_problems_reported_at_once(tmp_path):
    path = write(tmp_path, "[mapping]\nresolution = 9.0\n[nav]\nbogus = 1\n"
                 "[hardware.imu]\naddress = 0x70\n")
    with pytest.raises(ConfigError) as err:
        load_settings(path)
    paths = {p.path for p in err.value.problems}
    assert paths == {"mapping.resolution", "nav.bogus", "hardware.imu.address"}
    assert "3 problems" in str(err.value)


def test_malformed_toml_and_missing_file(tmp_path):
    _, problems = parse_file(write(tmp_path, "[mapping\nresolution = 0.05\n"))
    assert len(problems) == 1 and "valid TOML" in problems[0].expected
    _, problems = parse_file(str(tmp_path / "nope.toml"))
    assert len(problems) == 1 and "existing config file" in problems[0].expected


def test_toml_round_trip_preserves_every_value(tmp_path):
    s, _ = settings_from_dict({"nav": {"max_steps": 42}, "perception": {"providers": ["A"]}})
    again = load_settings(write(tmp_path, to_toml(s, with_docs=True)))
    assert dataclasses.asdict(again) == dataclasses.asdict(s)


def test_every_field_is_documented():
    def walk(cls):
        for f in dataclasses.fields(cls):
            assert f.metadata.get("doc"), "%s.%s has no doc" % (cls.__name__, f.name)
            if dataclasses.is_dataclass(f.type if not isinstance(f.type, str) else
                                        getattr(cfg, f.type, None)):
                walk(getattr(cfg, f.type) if isinstance(f.type, str) else f.type)
    walk(Settings)


def test_shipped_example_is_valid_and_current():
    _, problems = parse_file(EXAMPLE)
    assert problems == []
    with open(EXAMPLE) as fh:
        assert fh.read() == to_toml(Settings(), with_docs=True), (
            "examples/grip.toml is out of date: grip config show --docs > examples/grip.toml")


def test_env_var_selects_config(tmp_path, monkeypatch):
    monkeypatch.setenv("GRIP_CONFIG", write(tmp_path, "[nav]\nmax_steps = 7\n"))
    assert load_settings().nav.max_steps == 7
