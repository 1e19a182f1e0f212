"""`load_urdf` / `to_urdf` against Pinocchio and an independent numpy URDF FK.

Oracles, never jaxkin's own code:

* Pinocchio's URDF parser (``pin.buildModelFromXML(xml, mimic=True)``), every link's BODY
  frame after ``forwardKinematics`` + ``updateFramePlacements``. Pinocchio orders q by its own
  traversal and uses other coordinates for some joints, so q is converted by joint name:
  continuous joints take (cos, sin), planar joints (x, y, cos, sin) in the xy-plane (Pinocchio
  ignores a planar joint's axis), floating joints (x, y, z, qx, qy, qz, qw) from our
  exponential coordinates, and mimic joints take none (Pinocchio 3+ computes them from
  their source when ``mimic=True``).
* `_reference_fk`: a plain chain of 4x4 products read from the XML with xml.etree, for what
  Pinocchio rejects (continuous mimic joints, mimic chains, a mimicked joint visited after its
  mimic, planar joints with other normals).

XLA takes seconds to compile the FK of one tree, so the oracle sweeps run FK eagerly, op by op
(`ours`; each new shape compiles only small primitives); the same code under `jax.jit`, with
the robot as a traced argument, is checked against it on fixtures covering every URDF type.
"""

from __future__ import annotations

import math
import pathlib
import re
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin.model.robot import RobotBuilder
from jaxkin.model.urdf import load_urdf, to_urdf
from tests.urdf_gen import random_urdf

pin = pytest.importorskip("pinocchio")

FIXTURES = pathlib.Path(__file__).parent / "fixtures"
BAD = FIXTURES / "bad"
ALL_FIXTURES = sorted(p.name for p in FIXTURES.glob("*.urdf"))
PIN_FIXTURES = [f for f in ALL_FIXTURES if f != "mimic.urdf"]  # continuous mimic: not in pin
N_Q = 4  # configurations per robot
TOL = {np.float64: 1e-9, np.float32: 1e-4}

FK = jax.jit(jaxkin.forward_kinematics)


# ------------------------------------------------------------------------------------------------
# Helpers (numpy only)
# ------------------------------------------------------------------------------------------------


def _rotvec_matrix(r) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(r, dtype=np.float64)).as_matrix()


def random_q(robot, rng: np.random.Generator, n: int = N_Q) -> np.ndarray:
    """(n, num_joints) configurations inside the limits, angles wrapping for continuous."""
    lower, upper = np.asarray(robot.lower, np.float64), np.asarray(robot.upper, np.float64)
    q = np.zeros((n, robot.num_joints))
    for info in robot.joints:
        idx = list(info.q_index)
        if not idx:  # fixed and mimic joints
            continue
        if info.kind in ("revolute", "prismatic"):
            (i,) = idx
            bound = math.pi if info.kind == "revolute" else 1.0
            q[:, i] = rng.uniform(max(lower[i], -bound), min(upper[i], bound), size=n)
        elif info.kind == "continuous":
            q[:, idx[0]] = rng.uniform(-2 * math.pi, 2 * math.pi, size=n)
        elif info.kind == "free":
            q[:, idx[:3]] = rng.uniform(-1, 1, size=(n, 3))
            axis = rng.normal(size=(n, 3))
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            q[:, idx[3:]] = axis * rng.uniform(0, math.pi, size=(n, 1))
        elif info.kind == "planar":
            q[:, idx[:2]] = rng.uniform(-1, 1, size=(n, 2))
            q[:, idx[2]] = rng.uniform(-math.pi, math.pi, size=n)
        else:
            q[:, idx] = rng.uniform(-1, 1, size=(n, len(idx)))
    return q


def _xml_mimics(xml: str) -> dict[str, tuple[str, float, float]]:
    """{joint: (target, multiplier, offset)} for the <mimic> elements of non-fixed joints that
    name an existing joint, read from the XML (what a mimic-aware parser honours)."""
    joints = {el.get("name"): el for el in ET.fromstring(xml).findall("joint")}
    out = {}
    for name, el in joints.items():
        m = el.find("mimic")
        if m is not None and el.get("type") != "fixed" and m.get("joint") in joints:
            out[name] = (m.get("joint"), float(m.get("multiplier", 1.0)),
                         float(m.get("offset", 0.0)))
    return out


def _pin_q(model, robot, q: np.ndarray, mimics: dict | None = None) -> np.ndarray:
    """Our q (num_joints,) as Pinocchio's q (model.nq,), matched by joint name.

    `mimics` (from `_xml_mimics`) is for a model built with mimic=False, where Pinocchio
    gives every mimic joint its own coordinate: it is set to multiplier * q_target + offset.
    """

    def scalar(name):
        if mimics and name in mimics:
            target, mult, off = mimics[name]
            return mult * scalar(target) + off
        return q[robot.joint_index(name)]

    out = np.full(model.nq, np.nan)
    for jid in range(1, model.njoints):
        name = model.names[jid]
        short = model.joints[jid].shortname()
        i0, nq = model.idx_qs[jid], model.nqs[jid]
        if "Mimic" in short:
            continue
        if "FreeFlyer" in short:
            c = q[[robot.joint_index(f"{name}:{s}") for s in ("x", "y", "z", "rx", "ry", "rz")]]
            out[i0 : i0 + 7] = np.r_[c[:3], Rotation.from_rotvec(c[3:]).as_quat()]  # xyzw
        elif "Planar" in short:
            x, y, t = q[[robot.joint_index(f"{name}:{s}") for s in ("x", "y", "theta")]]
            out[i0 : i0 + 4] = [x, y, math.cos(t), math.sin(t)]
        elif "Unbounded" in short or short.startswith("JointModelRUB"):
            t = scalar(name)
            out[i0 : i0 + 2] = [math.cos(t), math.sin(t)]
        else:
            assert nq == 1, short
            out[i0] = scalar(name)
    assert not np.isnan(out).any(), "a Pinocchio coordinate was not set"
    return out


def pin_poses(xml: str, robot, qs: np.ndarray, mimic: bool = True) -> dict[str, np.ndarray]:
    """Pinocchio's world pose of every link of `robot`: {link: (n, 4, 4)}.

    mimic=False builds Pinocchio's model without mimic joints (for files whose mimic joints
    Pinocchio 3 refuses, e.g. one mimicking a joint later in its traversal): their
    coordinates are then set from the XML's <mimic> elements.
    """
    model = pin.buildModelFromXML(xml, mimic=mimic)
    mimics = None if mimic else _xml_mimics(xml)
    data = model.createData()
    fids = {link: model.getFrameId(link, pin.BODY) for link in robot.link_names}
    assert all(f < len(model.frames) for f in fids.values())
    out = {link: np.zeros((len(qs), 4, 4)) for link in robot.link_names}
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, _pin_q(model, robot, q, mimics))
        pin.updateFramePlacements(model, data)
        for link, fid in fids.items():
            out[link][k] = data.oMf[fid].homogeneous
    return out


def _floats(text, default):
    return np.array([float(t) for t in (default if text is None else text).split()])


def _origin(el) -> np.ndarray:
    T = np.eye(4)
    o = el.find("origin")
    if o is not None:
        r, p, y = _floats(o.get("rpy"), "0 0 0")
        T[:3, :3] = (Rotation.from_euler("z", y) * Rotation.from_euler("y", p)
                     * Rotation.from_euler("x", r)).as_matrix()
        T[:3, 3] = _floats(o.get("xyz"), "0 0 0")
    return T


def _reference_fk(xml: str, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """URDF FK as a chain of 4x4 products, straight from the XML.

    `values` maps each independent joint name to its coordinates (1 for scalar joints,
    (x, y, z, rx, ry, rz) for floating, (x, y, theta) for planar joints with axis z).
    """
    root = ET.fromstring(xml)
    joints = {el.get("name"): el for el in root.findall("joint")}
    by_child = {el.find("child").get("link"): el for el in joints.values()}

    def value(name):
        m = joints[name].find("mimic")
        if m is None:
            return values[name]
        mult = float(m.get("multiplier", 1.0))
        off = float(m.get("offset", 0.0))
        return mult * value(m.get("joint")) + off

    world: dict[str, np.ndarray] = {}

    def pose(link):
        if link in world:
            return world[link]
        if link not in by_child:
            world[link] = np.eye(4)
            return world[link]
        el = by_child[link]
        jtype = el.get("type")
        axis_el = el.find("axis")
        a = _floats(None if axis_el is None else axis_el.get("xyz"), "1 0 0")
        M = np.eye(4)
        if jtype in ("revolute", "continuous"):
            M[:3, :3] = _rotvec_matrix(a / np.linalg.norm(a) * value(el.get("name"))[0])
        elif jtype == "prismatic":
            M[:3, 3] = a / np.linalg.norm(a) * value(el.get("name"))[0]
        elif jtype == "floating":
            v = values[el.get("name")]
            M[:3, :3], M[:3, 3] = _rotvec_matrix(v[3:]), v[:3]
        elif jtype == "planar":
            assert np.allclose(a / np.linalg.norm(a), [0, 0, 1])
            x, y, t = values[el.get("name")]
            M[:3, :3], M[:3, 3] = _rotvec_matrix([0, 0, t]), [x, y, 0]
        world[link] = pose(el.find("parent").get("link")) @ _origin(el) @ M
        return world[link]

    for el in root.findall("link"):
        pose(el.get("name"))
    return world


def _values(robot, q: np.ndarray) -> dict[str, np.ndarray]:
    """Our q as {independent joint name: coordinates} for `_reference_fk`."""
    return {info.name: q[list(info.q_index)] for info in robot.joints if info.q_index}


def reference_poses(xml: str, robot, qs: np.ndarray) -> dict[str, np.ndarray]:
    refs = [_reference_fk(xml, _values(robot, q)) for q in qs]
    return {link: np.stack([r[link] for r in refs]) for link in robot.link_names}


def ours(robot, qs, dtype=None) -> dict[str, np.ndarray]:
    """Our FK of every link, {link: (n, 4, 4)}, run eagerly (see the module docstring)."""
    dtype = robot.dtype if dtype is None else dtype
    T = jaxkin.forward_kinematics(robot, jnp.asarray(qs, dtype=dtype))
    assert T.dtype == dtype
    T = np.asarray(T, dtype=np.float64)
    return {link: T[:, i] for i, link in enumerate(robot.link_names)}


def assert_poses(actual: dict, expected: dict, tol: float, links=None) -> None:
    for link in links or actual:
        np.testing.assert_allclose(actual[link], expected[link], atol=tol, rtol=tol,
                                   err_msg=f"link {link!r}")


def fixture_xml(name: str) -> str:
    return (FIXTURES / name).read_text()


# ------------------------------------------------------------------------------------------------
# Oracle agreement
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", PIN_FIXTURES)
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_fixture_matches_pinocchio(name, dtype):
    xml = fixture_xml(name)
    robot = load_urdf(FIXTURES / name, dtype=dtype)
    qs = random_q(robot, np.random.default_rng(0))
    assert_poses(ours(robot, qs, dtype), pin_poses(xml, robot, qs), TOL[dtype])


@pytest.mark.parametrize("name", ALL_FIXTURES)
def test_fixture_matches_numpy_reference(name):
    xml = fixture_xml(name)
    robot = load_urdf(xml)
    qs = random_q(robot, np.random.default_rng(1))
    assert_poses(ours(robot, qs), reference_poses(xml, robot, qs), 1e-9)


RANDOM_CASES = [
    dict(seed=0, n_links=8),
    dict(seed=1, n_links=12),
    dict(seed=2, n_links=15, p_fixed=0.4),
    dict(seed=3, n_links=10, p_mimic=0.4),
    dict(seed=4, n_links=12, floating_root=True),
    dict(seed=5, n_links=10, planar=True),
    dict(seed=6, n_links=14, p_branch=0.7),
    dict(seed=7, n_links=9, floating=True, planar=True),
    dict(seed=8, n_links=6, shuffle=False),
    dict(seed=9, n_links=16, p_mimic=0.3, floating_root=True),
]


@pytest.mark.parametrize(
    ("case", "dtype"),
    [(c, np.float64) for c in RANDOM_CASES] + [(c, np.float32) for c in RANDOM_CASES[::3]],
    ids=lambda x: f"seed{x['seed']}" if isinstance(x, dict) else np.dtype(x).name,
)
def test_random_tree_matches_pinocchio(case, dtype):
    xml = random_urdf(**case)
    robot = load_urdf(xml, dtype=dtype)
    assert robot.num_links == case["n_links"] + case.get("floating_root", False)
    qs = random_q(robot, np.random.default_rng(case["seed"] + 100))
    assert_poses(ours(robot, qs, dtype), pin_poses(xml, robot, qs), TOL[dtype])


@pytest.mark.parametrize("seed", [20, 21, 22, 23])
def test_random_tree_beyond_pinocchio_matches_reference(seed):
    """Mimic chains, continuous mimics, mimicked joints after their mimics, planar normals."""
    xml = random_urdf(seed, 12, p_mimic=0.5, planar=False, pin_compatible=False)
    robot = load_urdf(xml)
    qs = random_q(robot, np.random.default_rng(seed))
    assert_poses(ours(robot, qs), reference_poses(xml, robot, qs), 1e-9)


def test_generator_covers_the_features():
    xmls = [random_urdf(**c) for c in RANDOM_CASES]
    text = "".join(xmls)
    for kind in ("revolute", "continuous", "prismatic", "fixed", "floating", "planar"):
        assert f'type="{kind}"' in text
    assert "<mimic" in text and 'multiplier="' in text
    pitches = [float(m.split()[1]) for m in re.findall(r'rpy="([^"]+)"', text)]
    assert any(abs(abs(p) - math.pi / 2) < 1e-6 for p in pitches)  # gimbal lock
    # Some link has two children (branching) and some fixed joint has a fixed parent (chain).
    root = ET.fromstring(random_urdf(2, 15, p_fixed=0.4))
    parents = [el.find("parent").get("link") for el in root.findall("joint")]
    assert max(parents.count(p) for p in parents) >= 2
    fixed_children = {el.find("child").get("link") for el in root.findall("joint")
                      if el.get("type") == "fixed"}
    assert any(el.get("type") == "fixed" and el.find("parent").get("link") in fixed_children
               for el in root.findall("joint"))


def test_mimic_semantics_and_limits():
    robot = load_urdf(FIXTURES / "mimic.urdf")
    assert robot.joint_names == ("wrist_joint", "left_finger_joint")
    q = np.array([0.3, 0.5])
    T = ours(robot, q[None])
    # right finger mirrors the left one: rotation about x by -0.5.
    R_wrist = T["wrist"][0, :3, :3]
    R_rel = R_wrist.T @ T["right_finger"][0, :3, :3]
    np.testing.assert_allclose(R_rel, _rotvec_matrix([-0.5, 0, 0]), atol=1e-12)
    # spinner: continuous mimic, multiplier 2.5 and offset 0.4 of the wrist joint.
    info = robot.joint_info("spinner_joint")
    assert info.kind == "continuous" and info.mimic == robot.joint_index("wrist_joint")
    j = robot.all_joint_names.index("spinner_joint")
    assert float(robot.q_scale[j]) == 2.5 and float(robot.q_offset[j]) == 0.4
    j = robot.all_joint_names.index("left_tip_joint")  # defaults 1 and 0
    assert float(robot.q_scale[j]) == 1.0 and float(robot.q_offset[j]) == 0.0


def test_limits_and_kinds():
    robot = load_urdf(FIXTURES / "arm6.urdf")
    i = robot.joint_index("wrist_1_joint")
    assert float(robot.lower[i]) == -6.2832 and float(robot.upper[i]) == 6.2832
    assert float(robot.effort_limit[i]) == 28 and float(robot.velocity_limit[i]) == 6.28
    cont = load_urdf(FIXTURES / "continuous.urdf")
    i = cont.joint_index("left_wheel_joint")
    assert np.isinf(cont.lower[i]) and np.isinf(cont.upper[i]) and cont.continuous[i]
    assert float(cont.effort_limit[i]) == 5 and float(cont.velocity_limit[i]) == 10
    assert np.isinf(cont.effort_limit[cont.joint_index("right_wheel_joint")])  # no <limit>
    fb = load_urdf(FIXTURES / "floating_base.urdf")
    assert fb.root_link == "world" and fb.joint_info("root_joint").kind == "free"
    assert fb.joint_names[:6] == tuple(f"root_joint:{s}" for s in ("x", "y", "z", "rx", "ry", "rz"))
    pl = load_urdf(FIXTURES / "planar_joint.urdf")
    assert pl.joint_info("base_planar").kind == "planar"
    tree = load_urdf(FIXTURES / "tree_fixed.urdf")
    assert "camera_optical" in tree.link_names and tree.num_joints == 6
    assert tree.joint_info("camera_adapter_joint").kind == "fixed"


def test_planar_joint_with_other_normal():
    """URDF planar axis = plane normal: rotation about it, translation orthogonal to it."""
    n = np.array([1.0, 2.0, -0.5])
    xml = f"""<robot name="p"><link name="a"/><link name="b"/>
      <joint name="pl" type="planar"><parent link="a"/><child link="b"/>
      <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="{n[0]} {n[1]} {n[2]}"/>
      </joint></robot>"""
    robot = load_urdf(xml)
    x, y, t = 0.4, -0.7, 1.1
    T = ours(robot, np.array([[x, y, t]]))["b"][0]
    T0 = _origin(ET.fromstring(xml).find("joint"))
    M = np.linalg.inv(T0) @ T
    a = n / np.linalg.norm(n)
    np.testing.assert_allclose(M[:3, :3], _rotvec_matrix(a * t), atol=1e-12)
    assert abs(M[:3, 3] @ a) < 1e-12
    assert abs(np.linalg.norm(M[:3, 3]) - math.hypot(x, y)) < 1e-12


# ------------------------------------------------------------------------------------------------
# Sources and options
# ------------------------------------------------------------------------------------------------


def test_sources_agree():
    path = FIXTURES / "arm6.urdf"
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    robots = [load_urdf(path), load_urdf(str(path)), load_urdf(path.read_text()),
              load_urdf(path.read_bytes()), load_urdf(urdf)]
    qs = random_q(robots[0], np.random.default_rng(3))
    expected = ours(robots[0], qs)
    for r in robots[1:]:
        assert r.link_names == robots[0].link_names
        assert_poses(ours(r, qs), expected, 1e-12)


def test_dtype_option():
    r32 = load_urdf(FIXTURES / "planar_2r.urdf", dtype=jnp.float32)
    r64 = load_urdf(FIXTURES / "planar_2r.urdf", dtype=jnp.float64)
    assert r32.T_parent_joint.dtype == jnp.float32 and r64.T_parent_joint.dtype == jnp.float64
    assert jaxkin.forward_kinematics(r32, jnp.zeros(2, jnp.float32)).dtype == jnp.float32


def test_root_option_loads_a_subtree():
    full = load_urdf(FIXTURES / "tree_fixed.urdf")
    sub = load_urdf(FIXTURES / "tree_fixed.urdf", root="head")
    assert sub.root_link == "head"
    assert set(sub.link_names) == {"head", "camera_mount", "camera_adapter", "camera_optical"}
    q = np.zeros((1, full.num_joints))
    T_full, T_sub = ours(full, q), ours(sub, np.zeros((1, 0)))
    rel = np.linalg.inv(T_full["head"][0]) @ T_full["camera_optical"][0]
    np.testing.assert_allclose(T_sub["camera_optical"][0], rel, atol=1e-12)
    two = load_urdf(BAD / "two_roots.urdf", root="table")
    assert two.link_names == ("table", "table_top")
    with pytest.raises(KeyError, match="camera_mount"):
        load_urdf(FIXTURES / "tree_fixed.urdf", root="camera_mnt")


def test_builder_robot_equals_urdf_robot():
    """The planar 2R built by hand with RobotBuilder has the FK of the URDF fixture."""
    b = RobotBuilder("planar_2r", root="base")
    T1 = np.eye(4)
    T1[0, 3] = 1.0
    T2 = np.eye(4)
    T2[0, 3] = 0.5
    b.add_joint("shoulder", "revolute", "base", "link1", axis=(0, 0, 1), lower=-3.14159,
                upper=3.14159)
    b.add_joint("elbow", "revolute", "link1", "link2", origin=T1, axis=(0, 0, 1), lower=-2.5,
                upper=2.5)
    b.add_joint("tool_joint", "fixed", "link2", "tool", origin=T2)
    built = b.build(jnp.float64)
    loaded = load_urdf(FIXTURES / "planar_2r.urdf")
    qs = random_q(loaded, np.random.default_rng(4))
    assert_poses(ours(built, qs), ours(loaded, qs), 1e-12)
    th1, th2 = qs[0]
    tool = ours(loaded, qs[:1])["tool"][0, :3, 3]
    expected = [math.cos(th1) + 0.5 * math.cos(th1 + th2),
                math.sin(th1) + 0.5 * math.sin(th1 + th2)]
    np.testing.assert_allclose(tool[:2], expected, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# Export
# ------------------------------------------------------------------------------------------------


def _assert_same_fk(r1, r2, seed: int = 0, tol: float = 1e-9) -> None:
    """Same FK on r1's links, with q mapped by coordinate name (helper links reorder q)."""
    assert set(r1.joint_names) == set(r2.joint_names)
    assert set(r1.link_names) <= set(r2.link_names)
    qs = random_q(r1, np.random.default_rng(seed))
    qs2 = qs[:, [r1.joint_index(n) for n in r2.joint_names]]
    assert_poses(ours(r2, qs2), ours(r1, qs), tol, links=r1.link_names)


@pytest.mark.parametrize("name", ALL_FIXTURES)
def test_round_trip_fixture(name):
    r1 = load_urdf(FIXTURES / name)
    xml = to_urdf(r1)
    r2 = load_urdf(xml)
    assert r2.link_names == r1.link_names and r2.joint_names == r1.joint_names
    assert [j.kind for j in r2.joints] == [j.kind for j in r1.joints]
    for leaf in ("lower", "upper", "velocity_limit", "effort_limit", "q_scale", "q_offset"):
        np.testing.assert_array_equal(getattr(r2, leaf), getattr(r1, leaf), err_msg=leaf)
    _assert_same_fk(r1, r2)
    # The exported text is a URDF that Pinocchio reads with the same FK.
    if name in PIN_FIXTURES:
        qs = random_q(r2, np.random.default_rng(5))
        assert_poses(ours(r2, qs), pin_poses(xml, r2, qs), 1e-9)


@pytest.mark.parametrize("case", RANDOM_CASES[3:6], ids=lambda c: f"seed{c['seed']}")
def test_round_trip_random(case):
    r1 = load_urdf(random_urdf(**case))
    r2 = load_urdf(to_urdf(r1, name="again"))
    assert r2.name == "again"
    _assert_same_fk(r1, r2, seed=case["seed"])


def _pose(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-0.5, 0.5, size=3)
    return T


def _exotic_robot() -> jaxkin.Robot:
    """Every exportable kind, with post-transforms, offsets and mimics."""
    rng = np.random.default_rng(7)
    ob = np.array([0.3, -0.5, 0.8])
    b = RobotBuilder("exotic", root="base")
    b.add_joint("rev", "revolute", "base", "l1", origin=_pose(rng), axis=ob, post=_pose(rng),
                offset=0.3, lower=-2, upper=2, velocity=3, effort=4)
    b.add_joint("pri", "prismatic", "l1", "l2", origin=_pose(rng), axis=(0, 0, 1), offset=-0.2,
                lower=-1, upper=1)
    b.add_joint("hel", "helical", "l2", "l3", origin=_pose(rng), axis=ob, pitch=0.07,
                offset=0.4, post=_pose(rng), lower=-3, upper=3)
    b.add_joint("uni", "universal", "l3", "l4", origin=_pose(rng), axis=(0, 0, 1),
                axis2=(1, 0, 0), lower=[-1, -2], upper=[1, 2])
    b.add_joint("cyl", "cylindrical", "l4", "l5", origin=_pose(rng), axis=-ob,
                post=_pose(rng))
    b.add_joint("roll", "rolling", "l5", "l6", origin=_pose(rng), radius=(0.3, 0.1),
                offset=0.2)
    b.add_joint("pl", "planar", "base", "p1", origin=_pose(rng), axis=(0, 1, 1),
                axis2=(1, 0, 0), post=_pose(rng))
    b.add_joint("pl_z", "planar", "p1", "p2", origin=_pose(rng), axis=(0, 0, 1))
    b.add_joint("free", "free", "p2", "f1", origin=_pose(rng), post=_pose(rng))
    b.add_joint("fix", "fixed", "f1", "f2", origin=_pose(rng), post=_pose(rng))
    b.add_joint("mim", "revolute", "f2", "m1", origin=_pose(rng), axis=(1, 0, 0),
                mimic=("rev", -0.5, 0.1), post=_pose(rng))
    b.add_joint("mim_hel", "helical", "m1", "m2", origin=_pose(rng), axis=(0, 1, 0), pitch=-0.2,
                mimic=("pri", 2.0, 0.3))
    b.add_joint("mim_roll", "rolling", "m2", "m3", origin=_pose(rng), radius=(-0.5, 0.2),
                mimic=("hel", 0.5, -0.1))
    b.add_joint("mim_cont", "continuous", "m3", "m4", origin=_pose(rng), axis=ob,
                mimic=("roll", 1.5, 0.2))
    return b.build(jnp.float64)


def test_round_trip_exotic_kinds():
    r1 = _exotic_robot()
    xml = to_urdf(r1)
    r2 = load_urdf(xml)
    assert {j.kind for j in r2.joints} <= {"revolute", "continuous", "prismatic", "fixed",
                                           "free", "planar"}
    _assert_same_fk(r1, r2)
    # Limits survive per coordinate name.
    for n in ("rev", "uni:theta1", "uni:theta2", "hel"):
        i1, i2 = r1.joint_index(n), r2.joint_index(n)
        assert float(r2.lower[i2]) == float(r1.lower[i1])
        assert float(r2.upper[i2]) == float(r1.upper[i1])
    i1, i2 = r1.joint_index("rev"), r2.joint_index("rev")
    assert float(r2.velocity_limit[i2]) == 3 and float(r2.effort_limit[i2]) == 4
    assert np.isinf(r2.upper[r2.joint_index("cyl:d")])  # unbounded survives via float max


def test_exported_exotic_urdf_matches_pinocchio():
    """The helper-link encodings are plain URDF: Pinocchio agrees (planar normal z only)."""
    b = RobotBuilder("exotic_pin", root="base")
    rng = np.random.default_rng(11)
    b.add_joint("hel", "helical", "base", "l1", origin=_pose(rng), axis=(0.3, -0.5, 0.8),
                pitch=0.07, lower=-3, upper=3, post=_pose(rng))
    b.add_joint("uni", "universal", "l1", "l2", origin=_pose(rng), axis=(0, 0, 1),
                axis2=(0, 1, 0))
    b.add_joint("cyl", "cylindrical", "l2", "l3", origin=_pose(rng), axis=(1, 1, 0))
    b.add_joint("roll", "rolling", "l3", "l4", origin=_pose(rng), radius=(0.3, 0.1))
    b.add_joint("rev", "revolute", "l4", "l5", origin=_pose(rng), axis=(0, 1, 0), offset=0.5,
                post=_pose(rng), lower=-2, upper=2)
    r1 = b.build(jnp.float64)
    xml = to_urdf(r1)
    r2 = load_urdf(xml)
    qs = random_q(r2, np.random.default_rng(12))
    assert_poses(ours(r2, qs), pin_poses(xml, r2, qs), 1e-9)


def test_export_gimbal_lock_origins():
    rng = np.random.default_rng(13)
    b = RobotBuilder("gimbal", root="l0")
    rots = [Rotation.from_euler("ZYX", [0.3, s * math.pi / 2, -1.2]) for s in (1, -1)]
    rots += [Rotation.from_euler("ZYX", [0.3, math.pi / 2 - 1e-9, -1.2]), Rotation.identity()]
    rots += [Rotation.from_rotvec([math.pi, 0, 0]), Rotation.random(random_state=rng)]
    for k, rot in enumerate(rots):
        T = np.eye(4)
        T[:3, :3] = rot.as_matrix()
        T[:3, 3] = rng.normal(size=3)
        b.add_joint(f"j{k}", "fixed", f"l{k}", f"l{k + 1}", origin=T)
    r1 = b.build(jnp.float64)
    r2 = load_urdf(to_urdf(r1))
    np.testing.assert_allclose(r2.T_parent_joint, r1.T_parent_joint, atol=1e-14)


def test_export_errors():
    b = RobotBuilder("sph", root="base")
    b.add_joint("ball", "spherical", "base", "l1")
    with pytest.raises(ValueError, match="'ball'.*spherical"):
        to_urdf(b.build())
    robot = load_urdf(FIXTURES / "planar_2r.urdf")
    with pytest.raises(ValueError, match="outside jit"):
        jax.jit(lambda r: to_urdf(r) and 0.0)(robot)
    stacked = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), robot)
    with pytest.raises(ValueError, match="batched"):
        to_urdf(stacked)


# ------------------------------------------------------------------------------------------------
# JAX behaviour
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["mimic.urdf", "floating_base.urdf", "planar_joint.urdf",
                                  "prismatic.urdf", "continuous.urdf"])
def test_jit_with_traced_robot_matches(name):
    """FK jitted with the robot as an argument equals the eager FK used by the sweeps."""
    robot = load_urdf(FIXTURES / name)
    qs = random_q(robot, np.random.default_rng(9))
    T = np.asarray(FK(robot, jnp.asarray(qs)))
    expected = ours(robot, qs)
    for i, link in enumerate(robot.link_names):
        np.testing.assert_allclose(T[:, i], expected[link], atol=1e-12, err_msg=link)


@pytest.mark.parametrize("batch", [(), (1,), (3, 1, 2)])
def test_batch_shapes_jit_vmap(batch):
    robot = load_urdf(FIXTURES / "planar_joint.urdf")
    rng = np.random.default_rng(6)
    q = random_q(robot, rng, n=int(np.prod(batch))).reshape(*batch, robot.num_joints)
    T = FK(robot, q)
    assert T.shape == (*batch, robot.num_links, 4, 4)
    flat = q.reshape(-1, robot.num_joints)
    eager = np.stack([ours(robot, flat)[link] for link in robot.link_names], axis=1)
    vm = jax.jit(jax.vmap(jaxkin.forward_kinematics, in_axes=(None, 0)))(robot, flat)
    np.testing.assert_allclose(np.asarray(T).reshape(eager.shape), eager, atol=1e-12)
    np.testing.assert_allclose(vm, eager, atol=1e-12)
    pose = jax.jit(jaxkin.link_pose, static_argnums=2)(robot, q, "arm")
    assert pose.shape == (*batch, 4, 4)
    np.testing.assert_allclose(pose, np.asarray(T)[..., robot.link_index("arm"), :, :],
                               atol=1e-12)


def test_fk_with_numpy_leaves():
    """`jax.device_get(robot)` (numpy leaves) must give the same FK."""
    robot = load_urdf(FIXTURES / "arm6.urdf")
    q = jnp.asarray(random_q(robot, np.random.default_rng(10), n=1))
    host = jax.device_get(robot)
    np.testing.assert_allclose(jaxkin.forward_kinematics(host, q),
                               jaxkin.forward_kinematics(robot, q), atol=1e-12)


def test_new_q_does_not_retrace():
    robot = load_urdf(FIXTURES / "planar_2r.urdf")
    traces = []

    @jax.jit
    def fk(r, q):
        traces.append(1)  # runs only while tracing
        return jaxkin.forward_kinematics(r, q)

    rng = np.random.default_rng(8)
    for q in random_q(robot, rng, n=3):
        fk(robot, jnp.asarray(q)).block_until_ready()
    # New geometry values (same topology) do not retrace either.
    moved = robot.replace(T_parent_joint=robot.T_parent_joint * 1.0 + 0.0)
    fk(moved, jnp.asarray(random_q(robot, rng, n=1)[0])).block_until_ready()
    assert len(traces) == 1
    fk(robot, jnp.zeros((2, robot.num_joints)))  # a new batch shape does retrace
    assert len(traces) == 2


def test_wrong_q_size_raises():
    robot = load_urdf(FIXTURES / "arm6.urdf")
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\).*num_joints"):
        jaxkin.forward_kinematics(robot, jnp.zeros((2, 5)))
    with pytest.raises(ValueError, match="num_joints"):
        FK(robot, jnp.zeros(7))


def test_link_typo_lists_close_names():
    robot = load_urdf(FIXTURES / "arm6.urdf")
    with pytest.raises(KeyError, match="wrist_2_link"):
        jaxkin.link_pose(robot, jnp.zeros(6), "wrist_2_lnk")
    with pytest.raises(KeyError, match="elbow_joint"):
        robot.joint_index("elbow_jont")


# ------------------------------------------------------------------------------------------------
# Bad input: every message names the file (or "<string>") and the joint or link
# ------------------------------------------------------------------------------------------------

BAD_FIXTURES = {
    "malformed_xml.urdf": ["malformed XML", "mismatched tag"],
    "missing_link.urdf": ["'elbow'", "'forarm'", "'forearm'"],
    "cycle.urdf": ["cycle", "'a'", "'b'", "'c'"],
    "two_roots.urdf": ["2 root links", "'base'", "'table'"],
    "unknown_type.urdf": ["'hip'", "'ball'"],
    "mimic_missing.urdf": ["'finger_b'", "'finger_x'", "'finger_a'"],
    "nan_origin.urdf": ["'j1'", "origin xyz", "non-finite"],
    "revolute_no_limit.urdf": ["'j1'", "<limit>"],
    "zero_axis.urdf": ["'spin'", "zero length"],
}


# Files Pinocchio loads with a repair: errors only with strict=True (warnings otherwise, see
# test_urdf_wild.py). Every other bad input raises in both modes.
REPAIRED = {"mimic_missing.urdf", "mimic_missing"}


def _modes(cases) -> list:
    return [(c, strict) for c in sorted(cases) for strict in (False, True)
            if strict or c not in REPAIRED]


@pytest.mark.parametrize(("name", "strict"), _modes(BAD_FIXTURES))
def test_bad_fixture(name, strict):
    path = BAD / name
    with pytest.raises(ValueError) as info:
        load_urdf(path, strict=strict)
    msg = str(info.value)
    assert str(path) in msg
    for part in BAD_FIXTURES[name]:
        assert part in msg, (part, msg)


def _one_joint(joint_body: str, jtype: str = "revolute", extra: str = "") -> str:
    return f"""<robot name="r"><link name="base"/><link name="tip"/>{extra}
      <joint name="j" type="{jtype}"><parent link="base"/><child link="tip"/>
      {joint_body}</joint></robot>"""


LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
BAD_STRINGS = {
    "nan_rpy": (_one_joint(f'<origin rpy="0 NaN 0"/>{LIMIT}'), ["origin rpy", "non-finite"]),
    "inf_xyz": (_one_joint(f'<origin xyz="inf 0 0"/>{LIMIT}'), ["origin xyz", "non-finite"]),
    "inf_axis": (_one_joint(f'<axis xyz="0 -inf 1"/>{LIMIT}'), ["axis xyz", "non-finite"]),
    "nan_limit": (_one_joint('<limit lower="nan" upper="1" effort="1" velocity="1"/>'),
                  ["limit lower", "non-finite"]),
    "inf_limit": (_one_joint('<limit lower="-1" upper="1" effort="inf" velocity="1"/>'),
                  ["limit effort", "non-finite"]),
    "nan_mimic": (_one_joint(f'{LIMIT}<mimic joint="k" multiplier="nan"/>'),
                  ["mimic multiplier", "non-finite"]),
    "bad_number": (_one_joint(f'<origin xyz="0 zero 0"/>{LIMIT}'), ["origin xyz", "'0 zero 0'"]),
    "two_numbers": (_one_joint(f'<axis xyz="0 1"/>{LIMIT}'), ["axis xyz", "expected 3"]),
    "zero_axis": (_one_joint(f'<axis xyz="0 0 0"/>{LIMIT}', "prismatic"), ["zero length"]),
    "prismatic_no_limit": (_one_joint("", "prismatic"), ["prismatic", "<limit>"]),
    "unknown_type": (_one_joint("", "spherical"), ["'spherical'", "unknown joint type"]),
    "no_parent": ("""<robot name="r"><link name="a"/><joint name="j" type="fixed">
                  <child link="a"/></joint></robot>""", ["<parent"]),
    "missing_parent_link": (_one_joint(LIMIT).replace('parent link="base"',
                                                      'parent link="bsae"'),
                            ["parent link 'bsae'", "'base'"]),
    "mimic_missing": (_one_joint(f'{LIMIT}<mimic joint="jj"/>'), ["'jj'", "does not exist",
                                                                   "strict=True"]),
    "mimic_cycle": (_one_joint(f'{LIMIT}<mimic joint="k"/>', extra="""<link name="t2"/>
      <joint name="k" type="revolute"><parent link="base"/><child link="t2"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j"/></joint>"""),
                    ["cycle"]),
    "two_parents": (_one_joint(LIMIT, extra="""<link name="t2"/>
      <joint name="k" type="fixed"><parent link="t2"/><child link="tip"/></joint>"""),
                    ["'tip'", "already has parent joint"]),
    "several_roots": ("""<robot name="r"><link name="a"/><link name="b"/></robot>""",
                      ["2 root links", "'a'", "'b'"]),
    "duplicate_link": ("""<robot name="r"><link name="a"/><link name="a"/></robot>""",
                       ["'a'", "twice"]),
    "not_a_robot": ("<model name='x'/>", ["<model>", "<robot>"]),
    "empty_cycle": ("""<robot name="r"><link name="a"/><link name="b"/>
      <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
      <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>""",
                    ["no root link", "cycle"]),
    "truncated": ("<robot name='r'><link name='a'>", ["malformed XML"]),
}


@pytest.mark.parametrize(("case", "strict"), _modes(BAD_STRINGS))
def test_bad_string(case, strict):
    xml, parts = BAD_STRINGS[case]
    with pytest.raises(ValueError) as info:
        load_urdf(xml, strict=strict)
    msg = str(info.value)
    assert msg.startswith("<string>"), msg
    for part in parts:
        assert part in msg, (part, msg)
    if "joint name=\"j\"" in xml and case not in ("two_parents", "mimic_cycle"):
        assert "'j'" in msg, msg


def test_bad_yourdfpy_object():
    """A yourdfpy.URDF is checked from the parsed model (no XML to read)."""
    urdf = yourdfpy.URDF.load(str(FIXTURES / "planar_2r.urdf"), build_scene_graph=False,
                              load_meshes=False)
    urdf.robot.joints[1].child = "lnk2"
    with pytest.raises(ValueError, match=r"<yourdfpy.URDF 'planar_2r'>.*'elbow'.*'link2'"):
        load_urdf(urdf)
    urdf.robot.joints[1].child = "link2"
    urdf.robot.joints[1].type = "ball"
    with pytest.raises(ValueError, match="'elbow'.*'ball'"):
        load_urdf(urdf)
    urdf.robot.joints[1].type = "revolute"
    urdf.robot.joints[1].axis = np.array([0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="'elbow'.*axis.*non-finite"):
        load_urdf(urdf)
    urdf.robot.joints[1].axis = np.zeros(3)
    with pytest.raises(ValueError, match="'elbow'.*zero length"):
        load_urdf(urdf)


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="no_such.urdf"):
        load_urdf(FIXTURES / "no_such.urdf")
    with pytest.raises(TypeError):
        load_urdf(42)
