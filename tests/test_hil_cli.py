"""grip hil: the real drivers over the HIL fakes, primitives moving the simulated world."""
import re
import subprocess
import sys

import pytest

from runtime.cli.hil import parse_moves
from runtime.paths import PROJECT_DIR


def test_parse_moves_rejects_unknown_with_the_expected_set():
    assert parse_moves("f, L,r,b") == ["f", "l", "r", "b"]
    with pytest.raises(ValueError, match=r"unknown move 'x'.*f \(forward\)"):
        parse_moves("f,x")


@pytest.mark.hil
def test_grip_hil_moves_the_world_as_the_encoders_say(tmp_path):
    cfg = tmp_path / "c.toml"
    # No slip: the world's 2 % chance a primitive slips is drawn from the RNG the LiDAR
    # noise also draws from, so whether it comes up depends on timing (a CI run drew one:
    # a 64 deg turn, flagged IMU_DISAGREES). test_hil_imu covers slipping turns.
    cfg.write_text("[hardware.imu]\ncalibration_s = 0.5\n[sim]\nslip_prob = 0.0\n")
    res = subprocess.run([sys.executable, "-m", "runtime", "hil", "--config", str(cfg),
                          "--seed", "3", "--time-scale", "2", "--moves", "f,l"],
                         cwd=PROJECT_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    poses = [tuple(float(v) for v in m) for m in
             re.findall(r"pose x=(-?[\d.]+) y=(-?[\d.]+) theta=(-?[\d.]+) deg", res.stdout)]
    assert len(poses) == 3  # start, after f, after l
    (x0, y0, _), (x1, y1, t1), (x2, y2, t2) = poses
    assert abs(((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 - 0.10) < 0.02
    assert abs(((t2 - t1 + 180) % 360 - 180) - 90) < 10
    assert "IMU_DISAGREES" not in res.stdout
    assert res.stdout.count(" done ") == 2
    assert "returns, nearest" in res.stdout


def test_grip_hil_bad_arguments_exit_2(capsys):
    from runtime.cli import main
    assert main(["hil", "--moves", "f,zz"]) == 2
    assert "unknown move 'zz'" in capsys.readouterr().err
    assert main(["hil", "--seed", "-1"]) == 2
