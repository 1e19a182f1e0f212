"""examples/resolved_rate.py at a small size: it tracks the circle and respects the limits."""

import pytest

from tests.helpers import load_example


def _load():
    return load_example("resolved_rate")


def test_resolved_rate_tracks_circle_within_limits(capsys):
    summary = _load().main(["--small"])
    out = capsys.readouterr().out
    assert "max position tracking error" in out and "joint limits respected: True" in out
    assert summary["steps"] == 100 and summary["dtype"] == "float64"
    # A 10 cm circle in 100 steps (6 mm of path per 40 ms step): still sub-millimetre.
    assert summary["max_position_error"] < 1e-3
    assert summary["max_orientation_error"] < 1e-3
    assert summary["joint_limits_ok"] and summary["min_limit_margin"] > 0.05
    assert summary["max_velocity_ratio"] < 1.0


def test_resolved_rate_rejects_bad_flags():
    with pytest.raises(SystemExit):
        _load().main(["--steps", "many"])
    with pytest.raises(SystemExit):
        _load().main(["--order", "3"])


def test_acceleration_level_law_tracks_circle_within_limits(capsys):
    """--order 2: qddot = J^+ (xddot_d + Kd e-dot + Kp e - J-dot qdot) with J-dot qdot from
    `jaxkin.link_acceleration`, q-ddot held over each 40 ms step. With the exact bias the
    error stays at tens of micrometres (27 um measured); with the J-dot q-dot term dropped it
    was 0.51 mm, so the bound below fails without the bias."""
    summary = _load().main(["--small", "--order", "2"])
    out = capsys.readouterr().out
    assert "acceleration level" in out and "joint limits respected: True" in out
    assert summary["order"] == 2 and summary["steps"] == 100
    assert summary["max_position_error"] < 2e-4
    assert summary["max_orientation_error"] < 2e-4
    assert summary["joint_limits_ok"] and summary["min_limit_margin"] > 0.05
    assert summary["max_velocity_ratio"] < 1.0
