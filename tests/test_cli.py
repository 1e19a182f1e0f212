"""The command line end to end (subprocesses without x64, run side by side) and in-process.

Subprocesses run without x64 (float32, as users get it) and with the compilation cache in a
temporary directory; their JSON is checked against the library in float64 here, against scipy
for quaternions, numpy's angle for wrapping, and published dimensions of the robots.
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
CONTINUOUS = ROOT / "tests" / "fixtures" / "continuous.urdf"
Q_IK = [0.0, 0.0, 3.0, -2.5]  # castor swivel near pi: wrapping matters


def _quat_wxyz(R) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(np.asarray(R, np.float64)).as_quat()
    return np.array([w, x, y, z])


def _same_quat(a, b, atol):
    a, b = np.asarray(a), np.asarray(b)
    assert min(np.abs(a - b).max(), np.abs(a + b).max()) < atol, (a, b)


# One process runs most commands one after another, each with its own stdout and stderr, so
# JAX's start-up (about 2 s a process) is paid once instead of per command; the commands that
# are about processes (the entry point's exit status, the cache's env switch, a warm second
# run) still start `python -m jaxkin` of their own.
_DRIVER = r"""
import contextlib, io, json, sys
from jaxkin import cli

results = {}
for name, argv in json.loads(sys.argv[1]).items():
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except SystemExit as e:
            rc = e.code
    results[name] = [rc, out.getvalue(), err.getvalue()]
with open(sys.argv[2], "w") as f:
    json.dump(results, f)
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Start the processes at once (JAX start-up dominates), then collect them."""
    tmp = tmp_path_factory.mktemp("cli")
    robot = jaxkin.load_urdf(CONTINUOUS)
    T_ik = np.asarray(jaxkin.link_pose(robot, jnp.asarray(Q_IK), "castor_wheel"))
    target = [float(v) for v in (*T_ik[:3, 3], *_quat_wxyz(T_ik[:3, :3]))]
    ik = ["ik", str(CONTINUOUS), "--link", "castor_wheel", "--target", *map(repr, target),
          "--json"]
    commands = {  # in the driver; ik first, so that every program it needs is cached by it
        "ik": ik,
        "info": ["info", "--json"],
        "fk": ["fk", "panda", "--q", *map(str, Q), "--link", "panda_link8", "--json"],
        "workspace": ["workspace", "planar_3r", "--samples", "5000", "--voxel-size", "0.25",
                      "--seed", "4", "--out", str(tmp / "map.npz"), "--plot",
                      str(tmp / "map.png"), "--json", "--progress"],
        "demo": ["demo", "panda", "--samples", "256", "--ik-samples", "0", "--json"],
        "bench": ["bench", "planar_3r", "--batch", "64", "256", "--ik-batch", "16",
                  "--repeats", "2", "--json", "--out", str(tmp / "bench.json")],
        "error_json": ["fk", str(tmp / "missing.urdf"), "--json"],
    }
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu",
           "JAXKIN_CACHE_DIR": str(tmp / "cache")}
    env.pop("JAX_ENABLE_X64", None)
    env.pop("JAXKIN_NO_CACHE", None)

    def start(argv, **kw):
        return subprocess.Popen([sys.executable, *argv], cwd=ROOT, env={**env, **kw},
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def finish(p):
        stdout, stderr = p.communicate(timeout=600)
        return p.returncode, stdout, stderr

    driver = start(["-c", _DRIVER, json.dumps(commands), str(tmp / "driver.json")])
    procs = {"error": start(["-m", "jaxkin", "fk", str(tmp / "missing.urdf")]),
             "fk_no_cache": start(["-m", "jaxkin", "fk", "ur5", "--json"],
                                  JAXKIN_NO_CACHE="1", JAXKIN_CACHE_DIR=str(tmp / "unused"))}
    out = {k: finish(p) for k, p in procs.items()}
    rc, _, stderr = finish(driver)
    assert rc == 0, stderr
    out.update({k: tuple(v) for k, v in json.loads((tmp / "driver.json").read_text()).items()})
    # The same IK again: every program it needs is in the cache now, so nothing is written.
    before = sorted(os.listdir(tmp / "cache"))
    out["ik_warm"] = finish(start(["-m", "jaxkin", *ik]))
    out["cache_files"] = (before, sorted(os.listdir(tmp / "cache")))
    return out, tmp, T_ik


def _json(runs, name):
    rc, stdout, stderr = runs[0][name]
    assert rc == 0, stderr
    return json.loads(stdout)


def test_info_lists_the_tree_and_the_grubler_dof(runs):
    r = _json(runs, "info")
    panda = jaxkin.robots.panda()
    assert r["robot"] == "panda" and r["links"] == list(panda.link_names)
    assert r["num_joints"] == panda.num_joints == r["grubler"]["dof"] == 7
    assert r["num_tree_joints"] == 10  # 7 revolute, 3 fixed (flange, hand, tcp)
    assert r["configuration_space"] == "I^7"  # seven limited revolute joints (MR 2.3)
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


def test_ik_reaches_the_target_with_continuous_angles_wrapped(runs):
    r = _json(runs, "ik")
    _, _, T_ik = runs
    assert r["success"] and r["position_error"] < 1e-4 and r["link"] == "castor_wheel"
    assert r["status"] in ("converged", "converged_singular") and r["reason"].startswith("conv")
    assert r["target_distance"] <= r["reach"] + 1e-4  # a reachable target is within reach
    q = np.asarray(r["q"])
    robot = jaxkin.load_urdf(CONTINUOUS)
    assert all(robot.continuous) and np.all(q > -np.pi) and np.all(q <= np.pi)
    T = np.asarray(jaxkin.link_pose(robot, jnp.asarray(q), "castor_wheel"))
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
    # The volume says how it depends on sampling; the estimate only adds unseen voxels.
    v = r["volume_m3"]
    assert v["observed"] == pytest.approx(r["voxels_reached"] * 0.25**3, rel=1e-6)
    assert v["estimate"] >= v["observed"] and v["standard_error"] >= 0
    assert "Chao1" in v["method"] and "--samples" in r["sampled"]
    assert "workspace planar_3r:link3" in runs[0]["workspace"][2]  # --progress: a bar


def test_demo_reports_reach_from_the_first_joint_as_workspace_does(runs):
    r = _json(runs, "demo")
    for key in ("robot", "link", "samples", "device", "dtype", "fk_all_links",
                "fk_end_effector", "jacobian", "manipulability", "reach_m", "mu3_linear",
                "fraction_near_singular", "singular_tol"):
        assert key in r
    assert r["samples"] == 256 and r["dtype"] == "float32" and "ik" not in r
    # Franka's DH table: joint 1 sits d1 = 0.333 m above the base; reach is measured there.
    np.testing.assert_allclose(r["reach_m"]["from"], [0.0, 0.0, 0.333], atol=1e-6)
    panda = jaxkin.robots.panda()
    centre, _ = ws.first_joint_axis(panda, r["link"])
    np.testing.assert_allclose(r["reach_m"]["from"], centre, atol=1e-6)
    assert 0 < r["reach_m"]["min"] < r["reach_m"]["max"] < 1.2
    assert runs[0]["demo"][2] == ""  # stderr is not a terminal: no progress


def test_bench_reports_throughput_per_batch_and_writes_json(runs):
    r = _json(runs, "bench")
    _, tmp, _ = runs
    names = {(v["name"], v["batch"]) for v in r["results"]}
    assert names == {(n, b) for n in ("fk_all_links", "fk_end_effector", "jacobian")
                     for b in (64, 256)} | {("ik", 16)}
    for v in r["results"]:
        assert v["per_s"] > 0 and v["seconds"] > 0 and v["compile_s"] >= 0
    (ik,) = (v for v in r["results"] if v["name"] == "ik")
    assert ik["success_rate"] >= 0.9  # FK poses of random configurations: all reachable
    curve = ik["success_vs_tolerance"]
    fractions = [t["fraction"] for t in curve]
    assert fractions == sorted(fractions) and fractions[-1] >= ik["success_rate"]
    assert [t["pos_tol_m"] for t in curve] == sorted(t["pos_tol_m"] for t in curve)
    assert json.loads((tmp / "bench.json").read_text()) == r


def test_errors_are_one_line_without_traceback(runs):
    rc, stdout, stderr = runs[0]["error"]
    assert rc == 2 and stdout == ""
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr
    assert "missing.urdf" in stderr and "does not exist" in stderr
    rc, stdout, stderr = runs[0]["error_json"]
    assert rc == 2 and stderr == ""
    err = json.loads(stdout)
    assert err["command"] == "fk" and "does not exist" in err["error"]


def test_json_floats_carry_no_float32_noise(runs):
    """Every float in float32 output is the shortest decimal that reads back as its float32."""
    r = _json(runs, "fk")

    def floats(x):
        if isinstance(x, dict):
            return [f for v in x.values() for f in floats(v)]
        if isinstance(x, list):
            return [f for v in x for f in floats(v)]
        return [x] if isinstance(x, float) else []

    values = floats({k: r[k] for k in ("position", "quaternion_wxyz", "matrix")})
    assert len(values) == 3 + 4 + 16
    for v in values:
        assert repr(v) == repr(float(str(np.float32(v)))), v


def test_the_compilation_cache_makes_the_second_run_compile_nothing(runs):
    before, after = runs[0]["cache_files"]
    assert len(before) > 3 and after == before  # everything was found, nothing written
    assert _json(runs, "ik_warm")["success"]
    _, tmp, _ = runs
    assert _json(runs, "fk_no_cache")["robot"] == "ur5" and not (tmp / "unused").exists()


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
    assert cli.main(["info", "planar_3r"]) == 0
    assert "C-space T^3" in capsys.readouterr().out  # three continuous joints: a torus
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


# ---- the front door: help before JAX, usage, defaults, JSON errors, output checks ----------


def test_help_and_version_do_not_import_jax():
    code = ("import sys, time\n"
            "t0 = time.perf_counter()\n"
            "from jaxkin import cli\n"
            "for argv in (['--help'], ['ik', '--help'], ['view', '--help'], ['--version']):\n"
            "    try:\n"
            "        cli.main(argv)\n"
            "    except SystemExit:\n"
            "        pass\n"
            "assert not any(m == 'jax' or m.startswith('jax.') for m in sys.modules), 'jax'\n"
            "print(time.perf_counter() - t0, file=sys.stderr)\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=60)
    assert p.returncode == 0, p.stderr
    assert f"jaxkin {jaxkin.__version__}" in p.stdout and "--target" in p.stdout
    # ~0.02 s measured on 2 busy cores (the 0.5 s budget is mostly Python's own start-up);
    # the bound leaves room for a loaded CI machine.
    assert float(p.stderr.strip().splitlines()[-1]) < 2.0


def test_jaxkin_alone_prints_usage(capsys):
    assert cli.main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: jaxkin") and all(c in out for c in cli._COMMANDS)


def test_every_option_with_a_default_shows_it_in_help():
    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, cli.argparse._SubParsersAction))
    assert set(sub.choices) == set(cli._COMMANDS)
    for name, p in sub.choices.items():
        text = p.format_help()
        for action in p._actions:
            d = action.default
            if d is None or d is False or d == cli.argparse.SUPPRESS:
                continue
            shown = " ".join(map(str, d)) if isinstance(d, list) else str(d)
            assert f"default: {shown}" in " ".join(text.split()), (name, action.dest)
    assert "``" not in parser.format_help() + sub.choices["bench"].format_help()
    assert "Panda" not in sub.choices["bench"].format_help()


@pytest.mark.parametrize("argv", [["ik", "--target", "1", "2", "--json"],
                                  ["fk", "--q", "1", "2", "--json"],
                                  ["fk", "nosuchrobot", "--json"]])
def test_json_mode_reports_errors_as_json(argv, capsys):
    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    out, err = capsys.readouterr()
    assert rc == 2 and err == ""
    r = json.loads(out)
    assert r["exit_status"] == 2 and r["command"] == argv[0] and r["error"]


@pytest.mark.parametrize("argv, needle", [
    (["workspace", "--out", "/nonexistent/dir/m.npz"], "does not exist"),
    (["workspace", "--out", "map.txt"], ".npz"),
    (["workspace", "--plot", "/nonexistent/m.png"], "does not exist"),
    (["workspace", "--plot", "map.xyz"], ".png"),
    (["bench", "--out", "/nonexistent/b.json"], "does not exist"),
])
def test_output_paths_are_checked_before_any_work(argv, needle, monkeypatch, capsys):
    def no_work(*args, **kwargs):
        raise AssertionError("computed before checking the output path")

    monkeypatch.setattr(ws, "reachability_map", no_work)
    monkeypatch.setattr(cli, "_load_robot", no_work)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err


def test_continuous_angles_wrap_to_minus_pi_exclusive_pi_inclusive():
    robot = jaxkin.load_urdf(CONTINUOUS)  # four continuous joints
    q = np.array([-6.07, 2.0, -9.0, 7 * np.pi + 0.25])
    w = cli._wrap_continuous(robot, q)
    np.testing.assert_allclose(w, np.angle(np.exp(1j * q)), atol=1e-12)  # (-pi, pi]
    edges = cli._wrap_continuous(robot, np.array([np.pi, -np.pi, 3 * np.pi, 0.0]))
    np.testing.assert_allclose(edges, [np.pi, np.pi, np.pi, 0.0], atol=1e-12)
    panda = jaxkin.robots.panda()  # no continuous joints: nothing changes
    q7 = np.linspace(-2.5, 2.5, 7)
    assert np.array_equal(cli._wrap_continuous(panda, q7), q7)


def test_quaternion_matches_scipy_on_every_branch():
    Rs = list(Rotation.random(50, random_state=4).as_matrix())
    Rs += [Rotation.from_rotvec(np.pi * a).as_matrix() for a in np.eye(3)]  # w = 0 cases
    for R in Rs + [np.eye(3)]:
        q = cli._quat_wxyz(R)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        _same_quat(q, _quat_wxyz(R), 1e-12)


def test_progress_shows_with_flag_and_hides_with_quiet(capsys):
    argv = ["workspace", "planar_3r", "--samples", "3000", "--chunk-size", "1000",
            "--voxel-size", "0.5", "--json"]
    assert cli.main([*argv, "--progress"]) == 0
    err = capsys.readouterr().err
    assert "workspace planar_3r:link3" in err
    assert cli.main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().err == ""
