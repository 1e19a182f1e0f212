"""The command line end to end (one subprocess per subcommand, run side by side) and in-process.

Subprocesses run without x64 (float32, as users get it); their JSON is checked against the
library in float64 here, and against scipy for quaternions.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin import cli
from jaxkin import workspace as ws

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAD = ROOT / "tests" / "fixtures" / "bad"
Q = [0.3, -0.4, 0.2, -2.0, 0.1, 1.5, 0.7]
Q_IK = [0.4, -0.9, 1.1]  # planar_3r: its IK compiles faster than the Panda's


def _quat_wxyz(R) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(np.asarray(R, np.float64)).as_quat()
    return np.array([w, x, y, z])


def _same_quat(a, b, atol):
    a, b = np.asarray(a), np.asarray(b)
    assert min(np.abs(a - b).max(), np.abs(a + b).max()) < atol, (a, b)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Start every subprocess at once (JAX start-up dominates), then collect them."""
    tmp = tmp_path_factory.mktemp("cli")
    T_ik = np.asarray(jaxkin.link_pose(jaxkin.robots.planar_3r(), jnp.asarray(Q_IK), "link3"))
    target = [float(v) for v in (*T_ik[:3, 3], *_quat_wxyz(T_ik[:3, :3]))]
    commands = {
        "info": ["info", "--json"],
        "fk": ["fk", "panda", "--q", *map(str, Q), "--link", "panda_link8", "--json"],
        "ik": ["ik", "planar_3r", "--target", *map(repr, target), "--json"],
        "workspace": ["workspace", "planar_3r", "--samples", "5000", "--voxel-size", "0.25",
                      "--seed", "4", "--out", str(tmp / "map.npz"), "--plot",
                      str(tmp / "map.png"), "--json"],
        "demo": ["demo", "planar_3r", "--samples", "2000", "--ik-samples", "50", "--json"],
        "bench": ["bench", "planar_3r", "--batch", "256", "--ik-batch", "0", "--repeats", "2",
                  "--json"],
        "error": ["fk", str(tmp / "missing.urdf")],
    }
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_ENABLE_X64", None)
    procs = {k: subprocess.Popen([sys.executable, "-m", "jaxkin", *argv], cwd=ROOT, env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k, argv in commands.items()}
    out = {}
    for k, p in procs.items():
        stdout, stderr = p.communicate(timeout=600)
        out[k] = (p.returncode, stdout, stderr)
    return out, tmp, T_ik


def _json(runs, name):
    rc, stdout, stderr = runs[0][name]
    assert rc == 0, stderr
    return json.loads(stdout)


def test_info_lists_the_tree_and_the_grubler_dof(runs):
    r = _json(runs, "info")
    panda = jaxkin.robots.panda()
    assert r["robot"] == "panda" and r["links"] == list(panda.link_names)
    assert r["num_coordinates"] == panda.num_joints == r["grubler"]["dof"]
    g = r["grubler"]
    assert g["dof"] == jaxkin.grubler(g["N"], [1] * 7 + [0] * (g["J"] - 7))
    coords = [c for j in r["joints"] for c in j["coordinates"]]
    assert [c["name"] for c in coords] == list(panda.joint_names)
    np.testing.assert_allclose([c["lower"] for c in coords], panda.lower, atol=1e-6)
    np.testing.assert_allclose([c["upper"] for c in coords], panda.upper, atol=1e-6)


def test_fk_equals_link_pose(runs):
    r = _json(runs, "fk")
    T = np.asarray(jaxkin.link_pose(jaxkin.robots.panda(), jnp.asarray(Q), "panda_link8"))
    assert r["link"] == "panda_link8" and r["q"] == Q
    np.testing.assert_allclose(r["matrix"], T, atol=1e-5)
    np.testing.assert_allclose(r["position"], T[:3, 3], atol=1e-5)
    _same_quat(r["quaternion_wxyz"], _quat_wxyz(T[:3, :3]), 1e-5)


def test_ik_reaches_the_target(runs):
    r = _json(runs, "ik")
    _, _, T_ik = runs
    assert r["success"] and r["position_error"] < 1e-4 and r["link"] == "link3"
    q = np.asarray(r["q"])
    T = np.asarray(jaxkin.link_pose(jaxkin.robots.planar_3r(), jnp.asarray(q), "link3"))
    np.testing.assert_allclose(T[:3, 3], T_ik[:3, 3], atol=1e-4)
    np.testing.assert_allclose(T[:3, :3], T_ik[:3, :3], atol=1e-4)


def test_workspace_writes_the_map_and_the_plot(runs):
    r = _json(runs, "workspace")
    _, tmp, _ = runs
    m = ws.ReachabilityMap.load(tmp / "map.npz")
    assert (m.robot, m.link, m.samples, m.seed) == ("planar_3r", "link3", 5000, 4)
    assert m.counts.sum() + m.outside == 5000 and r["outside_grid"] == m.outside
    assert r["voxels_reached"] == int(m.reachable.sum()) and r["grid_shape"] == list(m.shape)
    assert abs(r["reach_m"] - m.reach) < 1e-6 and m.reach <= 3.0 + 1e-5  # l1 + l2 + l3
    assert m.reach > 2.9  # 5000 samples of 3 joints come within 0.1 m of full stretch
    assert abs(r["boundary_radius_m"]["max"] - m.reach) < 1e-6
    assert np.all(m.lower >= m.origin) and np.all(m.upper < m.origin + m.voxel_size *
                                                  np.array(m.shape))
    png = (tmp / "map.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 3000


def test_demo_keeps_its_keys_and_adds_ik(runs):
    r = _json(runs, "demo")
    for key in ("robot", "link", "samples", "device", "dtype", "fk_all_links",
                "fk_end_effector", "jacobian", "manipulability", "reach_m", "mu3_linear",
                "fraction_near_singular", "singular_tol"):
        assert key in r
    assert r["samples"] == 2000 and r["dtype"] == "float32" and r["robot"] == "planar_3r"
    assert r["ik"]["targets"] == 50 and r["ik"]["success_rate"] >= 0.9
    assert r["ik"]["solves_per_s"] > 0


def test_bench_reports_throughput(runs):
    r = _json(runs, "bench")
    assert set(r["results"]) == {"fk_all_links", "fk_end_effector", "jacobian"}
    for v in r["results"].values():
        assert v["batch"] == 256 and v["per_s"] > 0 and v["seconds"] > 0


def test_errors_are_one_line_without_traceback(runs):
    rc, stdout, stderr = runs[0]["error"]
    assert rc == 2 and stdout == ""
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr
    assert "missing.urdf" in stderr and "does not exist" in stderr


# ---- in process: parsing, printing and the other error paths ------------------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["info", "pandaa"], "unknown robot 'pandaa'"),
        (["fk", "--link", "panda_hnd"], "unknown link 'panda_hnd'"),
        (["fk", "--q", "1", "2"], "expected 7 joint values"),
        (["ik", "--target", "0.4", "0", "0.5", "0", "2", "0", "0"], "unit norm"),
        (["fk", str(BAD / "cycle.urdf")], "cycle"),
        (["workspace", "--samples", "0"], "--samples"),
    ],
)
def test_user_errors_exit_2_with_one_line(argv, needle, capsys):
    assert cli.main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1 and needle in err
    assert err.startswith(f"jaxkin {argv[0]}: error:")


def test_argument_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["ik", "--target", "1", "2"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--target" in err


def test_human_readable_info_and_fk(capsys):
    assert cli.main(["info", "two_arm_torso"]) == 0
    out = capsys.readouterr().out
    robot = jaxkin.robots.two_arm_torso()
    assert "DOF by Grübler" in out and out.rstrip().endswith("right_hand")
    for name in robot.link_names:
        assert name in out
    assert cli.main(["fk", "planar_3r", "--q", "0", "0", "0"]) == 0
    out = capsys.readouterr().out
    assert "position         3.000000  0.000000  0.000000" in out


def test_workspace_plot_without_matplotlib_fails_before_sampling(monkeypatch, capsys):
    import builtins

    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name.startswith("matplotlib"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    def no_sampling(*args, **kwargs):
        raise AssertionError("sampled before checking for matplotlib")

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    monkeypatch.setattr(ws, "reachability_map", no_sampling)
    assert cli.main(["workspace", "--plot", "map.png"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "pip install 'jaxkin[plot]'" in err
