"""Bundled robots against their published parameters and independent FK implementations.

The DH tables below are typed in again from the sources cited in `jaxkin.robots` (not read
from the library), so a transcription error on either side fails a test. FK oracles: numpy
DH products (tests/test_dh_poe.py), `modern_robotics`, and Pinocchio (a model built from the
robot's placements with Pinocchio's own joint models, Franka's URDF kinematics, and, where
`jaxkin.model.urdf.to_urdf` exists, the robot exported to URDF).

Every FK call uses a batch of 4 (or 1), so JAX's per-operation caches are shared across robots.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import robots
from jaxkin.kinematics.fk import forward_kinematics, link_pose
from jaxkin.model.poe import to_poe
from jaxkin.model.robot import RobotBuilder
from tests.helpers import assert_close
from tests.test_dh_poe import UR5_M, UR5_S, dh_frames_np

mr = pytest.importorskip("modern_robotics")

NAMES = robots.list_robots()
PI2 = np.pi / 2


def random_q(robot, rng, batch=4):
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lo, hi, (batch, robot.num_joints))


# ---- registry ------------------------------------------------------------------------------


def test_registry_and_end_effectors():
    assert NAMES == tuple(sorted(robots.END_EFFECTOR))
    assert set(NAMES) >= {"ur5", "panda", "puma560", "stanford_arm", "iiwa14", "planar_3r"}
    for name in NAMES:
        robot = robots.get(name)
        assert robot.name == name
        ee = robots.end_effector(name)
        assert ee == robots.end_effector(robot) and ee in robot.link_names
    with pytest.raises(KeyError, match="closest: \\['panda'"):
        robots.get("pandaa")
    with pytest.raises(KeyError, match="unknown robot"):
        robots.end_effector("ur10")
    arm = robots.panda(hand=False)
    assert arm.link_names[-1] == "panda_link8" and robots.end_effector(arm) == "panda_link8"
    # Every Robot now carries its tip link; for a tree without one it is the deepest link of
    # the longest chain (ties: the first in storage order).
    b = RobotBuilder("y", root="r")
    b.add_joint("a", "revolute", "r", "a")
    b.add_joint("b", "revolute", "r", "b")
    assert robots.end_effector(b.build()) == "a"
    assert robots.get("planar_3r", l1=2.0).name == "planar_3r"


# ---- UR5 (Modern Robotics Example 4.5) -------------------------------------------------------


def test_ur5_is_modern_robotics_example_4_5():
    robot = robots.ur5()
    T = link_pose(robot, np.array([[0, -PI2, 0, 0, PI2, 0]]), "ee")[0]
    book = np.array([[0, -1, 0, 0.095], [1, 0, 0, 0.109], [0, 0, 1, 0.988], [0, 0, 0, 1]])
    np.testing.assert_allclose(np.asarray(T), book, atol=1e-12)
    q = random_q(robot, np.random.default_rng(0))
    want = np.stack([mr.FKinSpace(UR5_M, UR5_S.T, qi) for qi in q])
    assert_close(link_pose(robot, q, "ee"), want)
    S, M = to_poe(robot)
    assert_close(S, UR5_S)
    assert_close(M, UR5_M)
    np.testing.assert_allclose(np.asarray(robot.upper), 2 * np.pi)


# ---- Franka Emika Panda ---------------------------------------------------------------------

# Franka FCI documentation, "Denavit-Hartenberg parameters" (Craig): a, d, alpha per joint.
FRANKA_DH = np.array(
    [
        [0.0, 0.333, 0.0],
        [0.0, 0.0, -PI2],
        [0.0, 0.316, PI2],
        [0.0825, 0.0, PI2],
        [-0.0825, 0.384, -PI2],
        [0.0, 0.0, PI2],
        [0.088, 0.0, PI2],
    ]
)
FRANKA_FLANGE = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.107], [0, 0, 0, 1]])
FRANKA_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
FRANKA_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def test_panda_flange_at_home_from_the_dh_table():
    robot = robots.panda()
    Ts = np.asarray(forward_kinematics(robot, np.zeros((1, 7))))[0]
    flange = Ts[robot.link_index("panda_link8")]
    np.testing.assert_allclose(flange[:3, 3], [0.088, 0.0, 0.926], atol=1e-9)
    np.testing.assert_allclose(flange[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    tcp = Ts[robot.link_index("panda_hand_tcp")]
    np.testing.assert_allclose(tcp[:3, 3], [0.088, 0.0, 0.926 - 0.1034], atol=1e-9)
    R_tcp = np.diag([1.0, -1.0, -1.0]) @ _rz(-np.pi / 4)[:3, :3]
    np.testing.assert_allclose(tcp[:3, :3], R_tcp, atol=1e-12)


def test_panda_ready_pose():
    # Franka's "ready" configuration (the start pose of libfranka's examples): the hand points
    # straight down with its TCP about 0.307 m in front of the base and 0.487 m high.
    robot = robots.panda()
    q = np.array([[0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, PI2, np.pi / 4]])
    T = np.asarray(link_pose(robot, q, "panda_hand_tcp"))[0]
    np.testing.assert_allclose(T[:3, 3], [0.306891, 0.0, 0.486882], atol=1e-6)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_panda_matches_franka_dh_table_and_limits():
    robot = robots.panda()
    a, d, alpha = FRANKA_DH.T
    table = (a, alpha, d, np.zeros(7))
    q = random_q(robot, np.random.default_rng(1))
    got = np.asarray(forward_kinematics(robot, q))
    names = [f"panda_link{i}" for i in range(9)] + ["panda_hand", "panda_hand_tcp"]
    idx = [robot.link_index(n) for n in names]
    tcp_in_hand = np.eye(4)
    tcp_in_hand[2, 3] = 0.1034
    for qi, Ti in zip(q, got, strict=True):
        frames = dh_frames_np(table, qi, "RRRRRRR", "modified", tool=FRANKA_FLANGE)
        hand = frames[-1] @ _rz(-np.pi / 4)
        want = np.concatenate([frames, [hand, hand @ tcp_in_hand]])
        assert_close(Ti[idx], want)
    np.testing.assert_array_equal(np.asarray(robot.lower), FRANKA_Q_MIN)
    np.testing.assert_array_equal(np.asarray(robot.upper), FRANKA_Q_MAX)
    np.testing.assert_array_equal(np.asarray(robot.effort_limit), [87.0] * 4 + [12.0] * 3)
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))


# Kinematics-only excerpt of franka_description's panda arm + hand (joint origins and axes).
PANDA_URDF = """<?xml version="1.0"?>
<robot name="panda">
  <link name="panda_link0"/><link name="panda_link1"/><link name="panda_link2"/>
  <link name="panda_link3"/><link name="panda_link4"/><link name="panda_link5"/>
  <link name="panda_link6"/><link name="panda_link7"/><link name="panda_link8"/>
  <link name="panda_hand"/><link name="panda_hand_tcp"/>
  {joints}
  <joint name="panda_joint8" type="fixed"><parent link="panda_link7"/>
    <child link="panda_link8"/><origin xyz="0 0 0.107" rpy="0 0 0"/></joint>
  <joint name="panda_hand_joint" type="fixed"><parent link="panda_link8"/>
    <child link="panda_hand"/><origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/></joint>
  <joint name="panda_hand_tcp_joint" type="fixed"><parent link="panda_hand"/>
    <child link="panda_hand_tcp"/><origin xyz="0 0 0.1034" rpy="0 0 0"/></joint>
</robot>
"""
PANDA_URDF_ORIGINS = [
    ("0 0 0.333", "0 0 0"),
    ("0 0 0", "-1.5707963267948966 0 0"),
    ("0 -0.316 0", "1.5707963267948966 0 0"),
    ("0.0825 0 0", "1.5707963267948966 0 0"),
    ("-0.0825 0.384 0", "-1.5707963267948966 0 0"),
    ("0 0 0", "1.5707963267948966 0 0"),
    ("0.088 0 0", "1.5707963267948966 0 0"),
]


def _pin_frames(model, q_by_joint, frame_names):
    pin = pytest.importorskip("pinocchio")
    q = pin.neutral(model)
    for name, value in q_by_joint.items():
        jid = model.getJointId(name)
        k, nq = model.idx_qs[jid], model.nqs[jid]
        q[k : k + nq] = value if nq == 1 else (np.cos(value), np.sin(value))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.stack([data.oMf[model.getFrameId(n)].homogeneous for n in frame_names])


def test_panda_matches_pinocchio_on_franka_urdf():
    pin = pytest.importorskip("pinocchio")
    joints = "".join(
        f'<joint name="panda_joint{i + 1}" type="revolute"><parent link="panda_link{i}"/>'
        f'<child link="panda_link{i + 1}"/><origin xyz="{xyz}" rpy="{rpy}"/>'
        f'<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
        for i, (xyz, rpy) in enumerate(PANDA_URDF_ORIGINS)
    )
    model = pin.buildModelFromXML(PANDA_URDF.format(joints=joints))
    robot = robots.panda()
    q = random_q(robot, np.random.default_rng(2))
    got = np.asarray(forward_kinematics(robot, q))
    for qi, Ti in zip(q, got, strict=True):
        want = _pin_frames(model, dict(zip(robot.joint_names, qi, strict=True)), robot.link_names)
        assert_close(Ti, want)


# ---- PUMA 560, Stanford arm, iiwa 14, planar 3R ---------------------------------------------


def test_puma560_against_corke_table():
    robot = robots.puma560()
    T0 = np.asarray(link_pose(robot, np.zeros((1, 6)), "link6"))[0]
    np.testing.assert_allclose(T0[:3, 3], [0.4521, -0.15005, 0.4318], atol=1e-12)  # "qz"
    np.testing.assert_allclose(T0[:3, :3], np.eye(3), atol=1e-12)
    table = (
        np.array([0, 0.4318, 0.0203, 0, 0, 0]),
        np.array([PI2, 0, -PI2, PI2, -PI2, 0]),
        np.array([0, 0, 0.15005, 0.4318, 0, 0]),
        np.zeros(6),
    )
    q = random_q(robot, np.random.default_rng(3))
    got = np.asarray(forward_kinematics(robot, q))
    for qi, Ti in zip(q, got, strict=True):
        assert_close(Ti, dh_frames_np(table, qi, "RRRRRR", "standard"))
    deg = np.pi / 180
    lower = np.array([-160, -45, -225, -110, -100, -266])
    upper = np.array([160, 225, 45, 170, 100, 266])
    np.testing.assert_allclose(np.asarray(robot.lower), lower * deg)
    np.testing.assert_allclose(np.asarray(robot.upper), upper * deg)


def test_stanford_arm_against_corke_table():
    robot = robots.stanford_arm()
    assert [j.kind for j in robot.joints] == ["revolute"] * 2 + ["prismatic"] + ["revolute"] * 3
    table = (
        np.zeros(6),
        np.array([-PI2, PI2, 0, -PI2, PI2, 0]),
        np.array([0.412, 0.154, 0, 0, 0, 0.263]),
        np.array([0, 0, -PI2, 0, 0, 0]),
    )
    q = random_q(robot, np.random.default_rng(4))
    assert np.all((q[:, 2] >= 0.3048) & (q[:, 2] <= 1.27))
    got = np.asarray(forward_kinematics(robot, q))
    for qi, Ti in zip(q, got, strict=True):
        assert_close(Ti, dh_frames_np(table, qi, "RRPRRR", "standard"))


def test_iiwa14_against_kst_table_and_published_screws():
    robot = robots.iiwa14()
    table = (
        np.zeros(7),
        np.array([0, -PI2, PI2, PI2, -PI2, -PI2, PI2]),
        np.array([0.36, 0, 0.42, 0, 0.4, 0, 0.126]),
        np.zeros(7),
    )
    q = random_q(robot, np.random.default_rng(5))
    got = np.asarray(forward_kinematics(robot, q))
    for qi, Ti in zip(q, got, strict=True):
        assert_close(Ti, dh_frames_np(table, qi, "R" * 7, "modified"))
    # Screw axes at q = 0 as tabulated by the Explicit robotics project (rows (omega, v)).
    S, M = to_poe(robot)
    z, y = [0, 0, 1], [0, 1, 0]
    want = np.array(
        [
            [*z, 0, 0, 0],
            [*y, -0.36, 0, 0],
            [*z, 0, 0, 0],
            [0, -1, 0, 0.78, 0, 0],
            [*z, 0, 0, 0],
            [*y, -1.18, 0, 0],
            [*z, 0, 0, 0],
        ]
    )
    assert_close(S, want)
    assert_close(M, np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.306], [0, 0, 0, 1.0]]))
    q_max = np.array([170, 120, 170, 120, 170, 120, 175]) * np.pi / 180
    np.testing.assert_allclose(np.asarray(robot.upper), q_max)
    np.testing.assert_allclose(np.asarray(robot.lower), -q_max)


def test_planar_3r_closed_form():
    l1, l2, l3 = 0.7, 0.5, 0.3
    robot = robots.planar_3r(l1, l2, l3)
    q = np.random.default_rng(6).uniform(-np.pi, np.pi, (4, 3))
    T = np.asarray(link_pose(robot, q, "link3"))
    c = np.cumsum(q, axis=1)
    x = l1 * np.cos(c[:, 0]) + l2 * np.cos(c[:, 1]) + l3 * np.cos(c[:, 2])
    y = l1 * np.sin(c[:, 0]) + l2 * np.sin(c[:, 1]) + l3 * np.sin(c[:, 2])
    assert_close(T[:, :3, 3], np.stack([x, y, np.zeros(4)], axis=1))
    assert_close(T[:, 0, :2], np.stack([np.cos(c[:, 2]), -np.sin(c[:, 2])], axis=1))


def test_two_arm_torso_is_a_branching_tree():
    robot = robots.two_arm_torso()
    chest = robot.link_index("chest")
    assert len(robot.children("chest")) == 3
    assert sum(j.kind == "fixed" for j in robot.joints) == 4
    assert robot.num_joints == 8
    left, right = robot.chain_coordinates("left_hand"), robot.chain_coordinates("right_hand")
    assert len(left) == 5 and len(right) == 4 and set(left) & set(right) == {0}
    assert chest in robot.ancestors("left_hand") and chest in robot.ancestors("right_hand")
    # The hands move only with their own arm (and the torso).
    q = np.zeros((4, 8))
    q[1, robot.joint_index("right_elbow")] = 1.0
    q[2, robot.joint_index("left_elbow")] = -1.0
    q[3, robot.joint_index("torso_yaw")] = 0.5
    Ts = [np.asarray(link_pose(robot, q, hand)) for hand in ("left_hand", "right_hand")]
    np.testing.assert_allclose(Ts[0][1], Ts[0][0], atol=1e-15)
    np.testing.assert_allclose(Ts[1][2], Ts[1][0], atol=1e-15)
    assert not np.allclose(Ts[0][3], Ts[0][0]) and not np.allclose(Ts[1][3], Ts[1][0])


# ---- every bundled robot against Pinocchio --------------------------------------------------


def _pin_model_from_robot(robot):
    """Pinocchio model with the same placements and axes, using Pinocchio's joint models.

    Fixed joints become frames; a joint's post-transform (standard DH) is folded into its
    children's placements and its link frame, since Pinocchio joints have no post-transform.
    """
    pin = pytest.importorskip("pinocchio")
    model = pin.Model()
    Tpj, Tjc = np.asarray(robot.T_parent_joint), np.asarray(robot.T_joint_child)
    axes = np.asarray(robot.axis)
    at = {0: (0, np.eye(4))}  # link -> (pinocchio joint id, pose of the link in that joint)
    for link in range(1, robot.num_links):
        j = robot.link_joint[link]
        info = robot.joints[j]
        parent_joint, T_parent = at[info.parent]
        placement = T_parent @ Tpj[j]
        post = Tjc[j] if info.has_post else np.eye(4)
        if info.kind == "fixed":
            at[link] = (parent_joint, placement @ post)
            continue
        joint_model = {
            "revolute": pin.JointModelRevoluteUnaligned,
            "prismatic": pin.JointModelPrismaticUnaligned,
        }[info.kind](axes[j])
        jid = model.addJoint(parent_joint, joint_model, pin.SE3(placement), info.name)
        at[link] = (jid, post)
    for link, (jid, T) in at.items():
        model.addFrame(pin.Frame(robot.link_names[link], jid, pin.SE3(T), pin.FrameType.OP_FRAME))
    return model


@pytest.mark.parametrize("name", NAMES)
def test_bundled_robot_matches_pinocchio(name):
    robot = robots.get(name)
    model = _pin_model_from_robot(robot)
    q = random_q(robot, np.random.default_rng(7))
    got = np.asarray(forward_kinematics(robot, q))
    offset = np.asarray(robot.q_offset)
    for qi, Ti in zip(q, got, strict=True):
        values = {j.name: qi[j.q_index[0]] + offset[k]
                  for k, j in enumerate(robot.joints) if j.kind != "fixed"}
        assert_close(Ti, _pin_frames(model, values, robot.link_names))


@pytest.mark.parametrize("name", NAMES)
def test_bundled_robot_urdf_export_matches_pinocchio(name):
    pin = pytest.importorskip("pinocchio")
    urdf = pytest.importorskip("jaxkin.model.urdf", reason="jaxkin.model.urdf not written yet")
    if not hasattr(urdf, "to_urdf"):
        pytest.skip("jaxkin.model.urdf.to_urdf is not available yet")
    robot = robots.get(name)
    model = pin.buildModelFromXML(urdf.to_urdf(robot))
    q = random_q(robot, np.random.default_rng(8))
    got = np.asarray(forward_kinematics(robot, q))
    for qi, Ti in zip(q, got, strict=True):
        values = {robot.joint_names[k]: qi[k] for k in range(robot.num_joints)}
        assert_close(Ti, _pin_frames(model, values, robot.link_names))


# ---- jit and float32, once per robot --------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_bundled_robot_jit_float32(name):
    robot = robots.get(name)
    ee = robots.end_effector(name)
    q = random_q(robot, np.random.default_rng(9))
    want = link_pose(robot, q, ee)
    r32 = robots.get(name, dtype=jnp.float32)
    assert r32.dtype == jnp.float32
    T32 = jax.jit(lambda r, q: link_pose(r, q, ee))(r32, jnp.asarray(q, jnp.float32))
    assert T32.dtype == jnp.float32
    assert_close(T32, want, jnp.float32, scale=10)
