"""load_mjcf against MuJoCo itself: mj_kinematics poses and mj_jacBody/mj_jacSite Jacobians.

Models: every MJCF file gymnasium ships (its MuJoCo assets; hinge, slide and free joints) and a
hand-written fixture (tests/fixtures/mjcf/features.xml) that exercises what those lack: degrees
and eulerseq, classes and childclass, <include>, <frame>, every orientation form, several
joints with pos offsets in one body, ref, ball joints, sites and joint couplings (mimic).

Configurations are random MuJoCo qpos within the joint ranges (uniform on [-pi, pi] for
unlimited hinges, Haar-random quaternions for ball and free joints), passed through `from_qpos`
and `to_qpos` so that both sides see the same state. Jacobians: MuJoCo's are in qvel, ours in
q-dot; the map between them is the identity for hinge/slide, s for a mimic joint, and the SO(3)
right Jacobian for ball and free rotations (`so3.right_jacobian`, itself checked against its
power series in test_so3).
"""

from __future__ import annotations

import importlib.util
import json
import pathlib
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin import cli, so3
from jaxkin.model import mjcf

mujoco = pytest.importorskip("mujoco")

ROOT = pathlib.Path(__file__).resolve().parent
FEATURES = ROOT / "fixtures" / "mjcf" / "features.xml"
_GYM = importlib.util.find_spec("gymnasium")
GYM_ASSETS = (
    pathlib.Path(_GYM.origin).parent / "envs" / "mujoco" / "assets" if _GYM else pathlib.Path()
)
GYM_FILES = sorted(GYM_ASSETS.glob("*.xml")) if _GYM else []
BATCH = 6
# Jacobians on the gymnasium models that differ in kind (free root and several joints per body
# with pos offsets; slides and ref; a 3-D arm with fixed bodies; ref on a planar arm); the
# others add compile time, not coverage. The feature fixture adds ball joints, mimics, sites.
JACOBIAN_MODELS = ("humanoid", "hopper", "pusher", "reacher")
TOL = 1e-9
FREE, BALL = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)

_FROM = jax.jit(jaxkin.from_qpos)
_TO = jax.jit(jaxkin.to_qpos)

ARM = """<mujoco model="arm3">
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1" range="-3 3"/>
      <geom size="0.02"/>
      <body name="l2" pos="0 0 0.3" euler="90 0 0">
        <joint name="j2" axis="0 0 1" range="-2 2"/>
        <geom size="0.02"/>
        <body name="l3" pos="0.3 0 0">
          <joint name="j3" axis="0 0 1" range="-2 2"/>
          <geom size="0.02"/>
          <site name="grip" pos="0.2 0 0" euler="0 90 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


# ---- helpers (independent of jaxkin's own mapping code) ------------------------------------------


def _link_names(m) -> tuple[list[str], list[str]]:
    """Link names of bodies and sites, by the rule the module docstring states."""
    bodies = [m.body(b).name or f"body{b}" for b in range(m.nbody)]
    sites = []
    for s in range(m.nsite):
        name = m.site(s).name or f"site{s}"
        sites.append(f"{name}_site" if name in bodies else name)
    return bodies, sites


def _random_qpos(m, n: int, seed: int) -> np.ndarray:
    """n random MuJoCo configurations within range; row 0 is the model's qpos0."""
    rng = np.random.default_rng(seed)
    out = np.tile(m.qpos0, (n, 1))
    for j in range(m.njnt):
        a, t = m.jnt_qposadr[j], int(m.jnt_type[j])
        quat = rng.normal(size=(n - 1, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        if t == FREE:
            out[1:, a : a + 3] = rng.normal(size=(n - 1, 3))
            out[1:, a + 3 : a + 7] = quat
        elif t == BALL:
            out[1:, a : a + 4] = quat
        else:
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.pi, np.pi)
            out[1:, a] = rng.uniform(lo, hi, n - 1)
    return out


def _qvel_map(robot, m, q: np.ndarray) -> np.ndarray:
    """B (nv, n) with qvel = B q-dot at configuration q (one configuration)."""
    B = np.zeros((m.nv, robot.num_joints))
    jnames = [m.joint(j).name or f"joint{j}" for j in range(m.njnt)]
    for j in range(m.njnt):
        info = robot.joint_info(jnames[j])
        ji = robot.all_joint_names.index(jnames[j])
        d, t = m.jnt_dofadr[j], int(m.jnt_type[j])
        if info.mimic >= 0:
            B[d, info.mimic] = float(robot.q_scale[ji])
        elif t == FREE:
            i = info.q_index[0]
            B[d : d + 3, i : i + 3] = np.eye(3)
            B[d + 3 : d + 6, i + 3 : i + 6] = np.asarray(so3.right_jacobian(q[i + 3 : i + 6]))
        elif t == BALL:
            i = info.q_index[0]
            B[d : d + 3, i : i + 3] = np.asarray(so3.right_jacobian(q[i : i + 3]))
        else:
            B[d, info.q_index[0]] = 1.0
    return B


def _compare(robot, m, qpos_raw: np.ndarray, jacobians: bool) -> float:
    """Largest deviation from MuJoCo over every body and site (poses, and Jacobians if asked)."""
    q = _FROM(robot, jnp.asarray(qpos_raw))
    qpos = np.asarray(_TO(robot, q))  # mimic joints set to satisfy their constraints
    bodies, sites = _link_names(m)
    links = bodies + sites
    idx = [robot.link_index(name) for name in links]
    # Eager (op-by-op) calls: one compile per primitive and shape, shared by all models, costs
    # less here than compiling a whole FK and Jacobian program per model.
    T = np.asarray(jaxkin.forward_kinematics(robot, q))[:, idx]
    # Jacobians of the leaves: together they have a column for every joint.
    leaves = [li for li, i in enumerate(idx) if not robot.children(i)]
    if jacobians:
        J = np.asarray(jaxkin.jacobians(robot, q, [links[li] for li in leaves], "world_aligned"))
    d = mujoco.MjData(m)
    err = 0.0
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for k in range(qpos.shape[0]):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pos = np.concatenate([d.xpos, d.site_xpos])
        mat = np.concatenate([d.xmat, d.site_xmat]).reshape(-1, 3, 3)
        err = max(err, np.abs(T[k, :, :3, 3] - pos).max(), np.abs(T[k, :, :3, :3] - mat).max())
        if not jacobians:
            continue
        B = _qvel_map(robot, m, np.asarray(q[k]))
        for n, li in enumerate(leaves):
            if li < m.nbody:
                mujoco.mj_jacBody(m, d, jacp, jacr, li)
            else:
                mujoco.mj_jacSite(m, d, jacp, jacr, li - m.nbody)
            err = max(err, np.abs(J[k, n] - np.vstack([jacr, jacp]) @ B).max())
    return err


@pytest.fixture(scope="module")
def features():
    m = mujoco.MjModel.from_xml_path(str(FEATURES))
    return jaxkin.load_mjcf(FEATURES, dtype=jnp.float64), m


# ---- agreement with MuJoCo -----------------------------------------------------------------------


@pytest.mark.skipif(not GYM_FILES, reason="gymnasium (its MuJoCo assets) not installed")
@pytest.mark.parametrize("path", GYM_FILES, ids=lambda p: p.stem)
def test_gymnasium_models_match_mujoco(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    robot = jaxkin.load_mjcf(path, dtype=jnp.float64)
    assert robot.num_links == m.nbody + m.nsite + int(np.maximum(m.body_jntnum - 1, 0).sum())
    jac = path.stem in JACOBIAN_MODELS
    assert _compare(robot, m, _random_qpos(m, BATCH, seed=len(path.stem)), jac) < TOL


def test_features_fixture_matches_mujoco(features):
    robot, m = features
    assert _compare(robot, m, _random_qpos(m, BATCH, seed=1), jacobians=True) < TOL


def test_sites_and_intermediate_links(features):
    robot, m = features
    names = robot.link_names
    # Sites hang off their body; a site named like a body gets "_site"; unnamed ones "site<id>".
    for site, body in (("tcp", "wrist"), ("wrist_site", "wrist"), ("site3", "wrist"),
                       ("tip", "ball"), ("world_marker", "world")):  # fmt: skip
        assert names[robot.link_parent[robot.link_index(site)]] == body
    # Two joints in one body: an intermediate link, then the body.
    assert robot.link_parent[robot.link_index("upper")] == robot.link_index("upper__shoulder")
    assert robot.joint_info("shoulder").child == robot.link_index("upper__shoulder")
    assert robot.joint_info("shoulder_roll").child == robot.link_index("upper")
    # q is MuJoCo's joint order with the coupled joints (fb, fc) left out.
    assert robot.joint_names[:8] == (
        "shoulder",
        "shoulder_roll",
        "elbow",
        "slider",
        "wrist_ball:rx",
        "wrist_ball:ry",
        "wrist_ball:rz",
        "fa",
    )
    assert mjcf.qpos_size(robot) == m.nq


def test_kinds_limits_and_ref(features):
    robot, m = features
    kinds = {
        name: robot.joint_info(name).kind
        for name in ("shoulder", "elbow", "slider", "wrist_ball", "box_free", "ball_free", "fb")
    }
    assert kinds == {"shoulder": "revolute", "elbow": "continuous", "slider": "prismatic",
                     "wrist_ball": "spherical", "box_free": "free", "ball_free": "free",
                     "fb": "revolute"}  # fmt: skip
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    for name in ("shoulder", "shoulder_roll", "slider", "fa"):  # ranges in qpos units
        i, j = robot.joint_index(name), m.joint(name).id
        np.testing.assert_allclose([lo[i], hi[i]], m.jnt_range[j], rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.jnt_range[m.joint("shoulder").id], np.deg2rad([-90, 120]))
    i = robot.joint_index("elbow")
    assert lo[i] == -np.inf and hi[i] == np.inf
    i = robot.joint_index("wrist_ball:rx")  # the box around the 60 degree cone
    np.testing.assert_allclose(hi[i : i + 3], np.deg2rad(60.0))
    # ref: q is qpos, so qpos0 (the pose as written) is q = ref, not q = 0.
    q0 = np.asarray(jaxkin.from_qpos(robot, m.qpos0))
    assert q0[robot.joint_index("shoulder")] == pytest.approx(np.deg2rad(15.0), abs=1e-15)
    assert q0[robot.joint_index("slider")] == pytest.approx(0.03, abs=1e-15)


def test_mimic_joints_satisfy_mujocos_equality_constraints(features):
    robot, m = features
    fb, fc, fe = (robot.joint_info(name) for name in ("fb", "fc", "fe"))
    assert fb.mimic == fc.mimic == robot.joint_index("fa")  # fc -> fb -> fa resolved
    assert fe.mimic == robot.joint_index("fd")  # the fixed tendon over fd and fe
    q = jaxkin.from_qpos(robot, _random_qpos(m, 4, seed=3))
    qpos = np.asarray(jaxkin.to_qpos(robot, q))
    d = mujoco.MjData(m)
    for row in qpos:
        d.qpos[:] = row
        mujoco.mj_forward(m, d)
        rows = d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert rows.sum() == 3
        np.testing.assert_allclose(d.efc_pos[: d.nefc][rows], 0.0, atol=1e-12)


def test_other_equality_constraints_are_named_in_a_warning():
    xml = """<mujoco model="eq"><worldbody>
      <body name="a"><joint name="ja"/><geom size=".1"/>
        <body name="b" pos="0 0 1"><joint name="jb"/><joint name="jc"/><geom size=".1"/>
          <body name="c" pos="0 0 1"><joint name="jd"/><geom size=".1"/></body></body></body>
      <body name="free"><freejoint/><geom size=".1"/></body></worldbody>
      <tendon><fixed name="three"><joint joint="ja" coef="1"/><joint joint="jb" coef="1"/>
        <joint joint="jd" coef="1"/></fixed></tendon>
      <equality><weld name="glue" body1="free" body2="c"/>
        <connect body1="a" body2="c" anchor="0 0 0"/>
        <joint name="square" joint1="jb" joint2="ja" polycoef="0 1 0.5 0 0"/>
        <joint name="lock" joint1="jc"/>
        <joint name="off" joint1="jd" joint2="ja" active="false"/>
        <tendon name="sum" tendon1="three"/></equality></mujoco>"""
    with pytest.warns(UserWarning, match="6 equality constraint") as record:
        robot = jaxkin.load_mjcf(xml)
    message = str(record[0].message)
    for part in (
        "weld 'glue'",
        "connect '#1'",
        "'square'",
        "not linear",
        "'lock'",
        "locked",
        "'off'",
        "inactive",
        "tendon 'sum' (not a fixed tendon over two joints)",
    ):
        assert part in message, part
    assert len(record) == 1 and message.count("\n") == 0
    assert all(robot.joint_info(j).mimic == -1 for j in ("jb", "jc", "jd"))
    assert robot.num_joints == 4 + 6


# ---- q <-> qpos ----------------------------------------------------------------------------------


def test_qpos_round_trips_batched_and_jitted(features):
    robot, m = features
    qpos = _random_qpos(m, 6, seed=4).reshape(2, 3, m.nq)
    q = _FROM(robot, qpos)
    assert q.shape == (2, 3, robot.num_joints)
    back = np.asarray(_TO(robot, q))
    # Quaternion blocks agree up to sign (rotation vectors have angle <= pi, so w >= 0).
    for j in range(m.njnt):
        a, t = m.jnt_qposadr[j], int(m.jnt_type[j])
        if t in (BALL, FREE):
            s = a + (3 if t == FREE else 0)
            sign = np.sign(qpos[..., s])[..., None]
            qpos[..., s : s + 4] *= sign
    coupled = [m.jnt_qposadr[m.joint(n).id] for n in ("fb", "fc", "fe")]
    keep = np.setdiff1d(np.arange(m.nq), coupled)
    np.testing.assert_allclose(back[..., keep], qpos[..., keep], rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.asarray(_FROM(robot, back)), np.asarray(q), atol=1e-12)
    # float32 in, float32 out; wrong widths are named.
    assert jaxkin.from_qpos(robot, qpos.astype(np.float32)).dtype == jnp.float32
    with pytest.raises(ValueError, match=f"qpos: expected shape \\(..., {m.nq}\\)"):
        jaxkin.from_qpos(robot, np.zeros(m.nq - 1))
    with pytest.raises(ValueError, match="q: expected shape"):
        jaxkin.to_qpos(robot, np.zeros(3))


def test_qpos_needs_a_mujoco_robot():
    b = jaxkin.RobotBuilder("slider_crank")
    b.add_joint("c", "cylindrical", "base", "tool")
    with pytest.raises(ValueError, match="'c' is 'cylindrical', which MuJoCo has not"):
        jaxkin.from_qpos(b.build(), np.zeros(2))


# ---- sites as targets, default site, CLI ---------------------------------------------------------


def test_default_site():
    assert mjcf.default_site(ARM) == "grip"  # the only site
    two = ARM.replace('<site name="grip"', '<site name="marker" pos="0 0 0"/><site name="grip"')
    assert mjcf.default_site(two) == "grip"  # the only one with an end-effector word
    assert mjcf.default_site(two.replace('"grip"', '"other"')) is None
    no_site = ARM.replace('<site name="grip" pos="0.2 0 0" euler="0 90 0"/>', "")
    assert mjcf.default_site(mujoco.MjModel.from_xml_string(no_site)) is None


def test_sources_text_bytes_assets_binary_and_no_sites(tmp_path):
    from_text = jaxkin.load_mjcf(ARM)
    assert jaxkin.load_mjcf(ARM.encode()).link_names == from_text.link_names
    assert jaxkin.load_mjcf(ARM, sites=False).link_names == ("world", "l1", "l2", "l3")
    parts = (FEATURES.parent / "parts.xml").read_bytes()
    text = (
        '<mujoco><default><geom size="0.02"/></default>'
        '<worldbody><include file="parts.xml"/></worldbody></mujoco>'
    )
    robot = jaxkin.load_mjcf(text, assets={"parts.xml": parts})
    assert robot.all_joint_names == ("box_free", "ball_free", "tip_site")
    m = mujoco.MjModel.from_xml_string(ARM)
    mujoco.mj_saveModel(m, str(tmp_path / "arm.mjb"), None)
    for source in (tmp_path / "arm.mjb", m):
        assert jaxkin.load_mjcf(source).link_names == from_text.link_names


def test_robot_files_dispatch_by_extension_and_root_element(tmp_path):
    for name, text, kind in (("a.xml", ARM, "arm3"), ("b.mjcf", ARM, "arm3"),
                             ("c.urdf", _URDF, "r"), ("d.urdf.xml", _URDF, "r")):  # fmt: skip
        (tmp_path / name).write_text(text)
        assert mjcf.load_robot_file(tmp_path / name).name == kind, name


def test_cli_on_an_mjcf_file_and_a_site_as_ik_target(tmp_path, capsys):
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    assert cli.main(["info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robot"] == "arm3"
    q = [0.4, -0.7, 1.1]
    assert cli.main(["fk", str(path), "--link", "grip", "--q", *map(str, q), "--json"]) == 0
    fk = json.loads(capsys.readouterr().out)
    m = mujoco.MjModel.from_xml_string(ARM)
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(fk["position"], d.site_xpos[0], atol=1e-12)
    np.testing.assert_allclose(np.asarray(fk["matrix"])[:3, :3].ravel(), d.site_xmat[0],
                               atol=1e-12)  # fmt: skip
    # IK to that site pose (the site is a link like any other).
    target = [*fk["position"], *fk["quaternion_wxyz"]]
    assert cli.main(["ik", str(path), "--link", "grip", "--target", *map(str, target),
                     "--json"]) == 0  # fmt: skip
    ik = json.loads(capsys.readouterr().out)
    assert ik["success"] and ik["position_error"] < 1e-6
    np.testing.assert_allclose(ik["pose"]["position"], d.site_xpos[0], atol=1e-6)
    bad = tmp_path / "bad.mjcf"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    assert cli.main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "XML parse error" in err and err.count("\n") == 1


# ---- bad input -----------------------------------------------------------------------------------


def _one_line_error(exc_info, *parts):
    e = exc_info.value
    text = str(e)
    assert "\n" not in text, text
    assert e.__cause__ is None and (e.__context__ is None or e.__suppress_context__)
    for part in parts:
        assert part in text, (part, text)


def test_bad_input_gives_one_clear_line(tmp_path):
    with pytest.raises(FileNotFoundError) as exc:
        jaxkin.load_mjcf(tmp_path / "missing.xml")
    _one_line_error(exc, "missing.xml", "does not exist")
    with pytest.raises(FileNotFoundError, match="is a directory"):
        jaxkin.load_mjcf(tmp_path)
    with pytest.raises(FileNotFoundError, match="empty path"):
        jaxkin.load_mjcf("")
    with pytest.raises(ValueError) as exc:
        jaxkin.load_mjcf("<mujoco><worldbody><body></mujoco>")
    _one_line_error(exc, "<string>", "XML parse error")
    nested_free = tmp_path / "nested.xml"
    nested_free.write_text(
        '<mujoco><worldbody><body><geom size=".1"/><body name="inner">'
        '<freejoint/><geom size=".1"/></body></body></worldbody></mujoco>'
    )
    with pytest.raises(ValueError) as exc:
        jaxkin.load_mjcf(nested_free)
    _one_line_error(exc, str(nested_free), "free joint can only be used on top level")
    include = tmp_path / "include.xml"
    include.write_text('<mujoco><include file="nowhere.xml"/></mujoco>')
    with pytest.raises(ValueError) as exc:
        jaxkin.load_mjcf(include)
    _one_line_error(exc, str(include), "nowhere.xml")
    with pytest.raises(ValueError, match="invalid keyword"):
        jaxkin.load_mjcf(
            "<mujoco><worldbody><body><joint type='twist'/></body></worldbody></mujoco>"
        )
    with pytest.raises(TypeError, match="source must be"):
        jaxkin.load_mjcf(42)


def test_missing_mujoco_gives_the_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match=r"pip install 'jaxkin\[mjcf\]'"):
        jaxkin.load_mjcf(ARM)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert jaxkin.to_qpos(jaxkin.load_urdf(_URDF), np.zeros(1)).shape == (1,)


_URDF = """<robot name="r"><link name="a"/><link name="b"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
  <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
