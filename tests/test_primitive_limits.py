"""The one shared primitive validator refuses what the drive cannot execute, and the
config refuses settings that would make the motor link or the primitives fail."""
import math

import pytest

from runtime.config import settings_from_dict
from runtime.primitive_limits import PrimitiveLimits, check_primitive, rejected
from runtime.types import Outcome, Primitive


@pytest.mark.parametrize("p", [Primitive.forward(0.004), Primitive.forward(-0.003),
                               Primitive.rotate(math.radians(3.0)),
                               Primitive.rotate(math.radians(-4.9)), Primitive.forward(0.0),
                               # accepted once, and a third of them timed out on the HIL
                               Primitive.forward(0.005), Primitive.forward(-0.0079),
                               Primitive.rotate(math.radians(5.0)),
                               Primitive.rotate(math.radians(-7.9))])
def test_moves_below_the_deadband_are_refused_with_the_reason(p):
    err = check_primitive(p, PrimitiveLimits())
    assert err is not None and "below what the drive can execute" in err, err
    r = rejected(p, PrimitiveLimits())
    assert r.outcome is Outcome.ERROR and r.detail == "rejected: " + err


def test_the_smallest_executable_moves_pass():
    lim = PrimitiveLimits()
    for p in (Primitive.forward(0.008), Primitive.forward(-0.008),
              Primitive.rotate(math.radians(8.0)), Primitive.rotate(math.radians(-8.0)),
              Primitive.forward(1.0), Primitive.rotate(math.pi)):
        assert check_primitive(p, lim) is None, p
    err = check_primitive(Primitive.forward(1.5), lim)
    assert "0.008 <= |d| <= 1 m" in err and "deadband" not in err, err


def _problems(data):
    return [str(p) for p in settings_from_dict(data)[1]]


def test_heartbeat_slower_than_half_the_firmware_watchdog_is_refused():
    probs = _problems({"hardware": {"rp2040": {"heartbeat_s": 0.5}}})
    assert len(probs) == 1 and probs[0].startswith("hardware.rp2040.heartbeat_s: got 0.5"), probs
    assert "watchdog" in probs[0] and "0.15 s" in probs[0], probs
    assert _problems({"hardware": {"rp2040": {"heartbeat_s": 0.15}}}) == []
    assert _problems({}) == []


def test_primitive_steps_the_validator_would_refuse_are_config_errors():
    assert "nav.rotate_step_deg" in _problems({"nav": {"rotate_step_deg": 2.0}})[0]
    probs = _problems({"nav": {"rotate_step_deg": 90.0, "max_rotation_deg": 45.0}})
    assert len(probs) == 1 and probs[0].startswith("nav.rotate_step_deg: got 90"), probs
    probs = _problems({"nav": {"forward_step": 0.5, "max_forward_m": 0.2}})
    assert len(probs) == 1 and probs[0].startswith("nav.forward_step: got 0.5"), probs
