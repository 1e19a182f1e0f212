"""The examples/ scripts at their --small size: each pipeline reaches what only a working one can.

Each example is imported from its file and run in-process (``main(["--small"])``, float64 from
conftest); the assertions are on the figures it returns, against bounds set by the physics of
the problem (noise levels, the untrained/unoptimised starting point, an independent oracle),
not on recorded outputs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.helpers import load_example


def test_learned_ik_training_through_fk_beats_the_untrained_net(capsys):
    s = load_example("learned_ik").main(["--small"])
    assert "trained net" in capsys.readouterr().out
    assert s["dtype"] == "float64" and s["all_finite"]
    # The untrained net answers ~ the centre pose: targets are 0.1-0.3 m away from it.
    assert s["init_median_position_error"] > 0.1
    assert s["median_position_error"] < 0.2 * s["init_median_position_error"]
    assert s["median_position_error"] < 0.03
    assert s["median_rotation_error"] < 0.5 * s["init_median_rotation_error"]
    assert s["last_loss"] < 0.1 * s["first_loss"]


def test_learned_ik_rejects_bad_flags():
    with pytest.raises(SystemExit):
        load_example("learned_ik").main(["--steps", "0"])


def test_calibration_recovers_dh_errors_to_the_noise_level(capsys):
    s = load_example("calibration").main(["--small"])
    out = capsys.readouterr().out
    assert "recovered" in out and "calibrated model" in out
    assert len(s["names"]) == 23 and "d_2" not in s["names"]
    # True errors are ~1e-2 rad / 2e-3 m; with 0.1 mm / 0.1 mrad noise on 40 poses the
    # estimate's standard deviation is ~2e-5, so 2e-4 is ~10 sigma.
    assert s["max_initial_error"] > 5e-3
    assert s["max_abs_error_angle"] < 2e-4 and s["max_abs_error_length"] < 2e-4
    # Every parameter within 5 predicted sigmas ((J^T J)^-1 of the unit-variance residuals).
    assert s["max_error_over_sigma"] < 5.0
    # At the optimum the weighted cost is chi-square with (6 N - 23) degrees of freedom.
    dof = s["dof_residual"]
    assert abs(s["final_cost"] - dof) < 5 * np.sqrt(2 * dof)
    assert s["condition"] < 1e3  # the 23 kept parameters are identifiable
    assert s["rms_position_nominal"] > 3e-3 and s["rms_position_calibrated"] < 3e-4


def test_trajectory_optimisation_tracks_the_circle_inside_limits(capsys):
    module = load_example("trajectory_optimization")
    s = module.main(["--small"])
    assert "min manipulability" in capsys.readouterr().out
    assert s["all_finite"] and s["barrier"]
    # The start (solve_ik_path along the circle from the ready pose) is on it already: every
    # waypoint solved (to 1e-5 m), and inside the limits.
    assert s["init"] == "ik" and s["ik_solved"] == s["waypoints"]
    assert s["initial"]["max_position_error"] < 2e-5
    assert s["initial"]["limit_violation"] == 0.0
    assert s["max_position_error"] < 3e-3 and s["rms_position_error"] < 1e-3
    assert s["max_rotation_error"] < 0.02
    # Projection keeps every waypoint at least LIMIT_MARGIN inside the limits.
    assert s["limit_violation"] == 0.0
    assert s["min_limit_margin"] >= module.LIMIT_MARGIN - 1e-12
    assert s["min_manipulability"] > 0.05
    # Neighbouring waypoints stay close: a smooth path, not a jump between IK branches.
    assert s["max_joint_step"] < 0.3


def test_from_modern_robotics_matches_the_package():
    pytest.importorskip("modern_robotics")
    s = load_example("from_modern_robotics").main(["--small"])
    assert s["have_modern_robotics"] and s["n"] == 200
    assert len(s["example_diffs"]) == 8
    for name, diff in s["example_diffs"].items():
        assert diff < 1e-9, name
    assert s["FKinSpace_max_diff"] < 1e-9 and s["JacobianSpace_max_diff"] < 1e-9
    assert s["native_fk_max_diff"] < 1e-9 and s["native_jacobian_max_diff"] < 1e-9
    assert "IKinBody" in s["ik"]  # IKinSpace too at full size
    for name, record in s["ik"].items():
        # Both stop once the twist error is under (eomg, ev) = (0.01, 0.001), so neither
        # answer is exact; jaxkin's must be as close to the target as MR's, or within ev.
        assert record["success"] and record["mr_success"], name
        bound = max(1e-3, 2 * record["mr_position_error"])
        assert record["position_error"] < bound, name
        assert record["max_theta_diff"] < 1e-9, name  # the same Newton-Raphson iterates


def test_pick_grid_numerical_ik_lands_on_analytic_branches(capsys):
    s = load_example("pick_grid").main(["--small"])
    assert "agreement" in capsys.readouterr().out
    assert s["targets"] == 50
    # Closed form: every grasp of this grid is reachable, and each valid branch reproduces
    # its target by FK to rounding.
    assert s["analytic_reachable"] == 1.0 and s["analytic_mean_branches"] > 4
    assert s["analytic_max_pose_error"] < 1e-9
    # Numerical: solves (nearly) all of them, to its tolerance, never where no branch exists,
    # and each answer is one of the analytic branches (mod 2 pi).
    assert s["numerical_success"] >= 0.95
    assert s["numerical_max_pose_error"] < 1e-5
    assert s["numerical_success_where_unreachable"] == 0
    assert s["agreement"] >= 0.95 and s["max_disagreement"] < 1e-3


def test_workspace_map_respects_the_reach_bound_and_plots(tmp_path):
    module = load_example("workspace_map")
    s = module.main(["--small", "--out", str(tmp_path)])
    # Triangle inequality on the DH table: no sample may lie beyond it (the grid is the box
    # around that ball, so none falls outside), and 20,000 samples get within a few percent
    # of it (the distance is flat near the stretched pose).
    assert s["samples"] == 20_000 and s["outside"] == 0 and s["counted"] == 20_000
    assert np.allclose(s["centre"], module.SHOULDER)
    bound = s["reach_bound"]
    assert s["reach"] <= bound + 1e-9 and s["reach"] > 0.95 * bound
    assert s["radial_reach"] <= s["reach"] + 1e-12
    centre = np.asarray(s["centre"])
    assert np.all(np.asarray(s["lower"]) >= centre - bound - 1e-9)
    assert np.all(np.asarray(s["upper"]) <= centre + bound + 1e-9)
    assert 0 < s["max_manipulability"] < 1 and s["voxels_reached"] > 1000
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert s["figures"] == []
    else:
        assert len(s["figures"]) == 2
        for path in s["figures"]:
            assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
