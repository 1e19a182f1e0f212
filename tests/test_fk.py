"""FK of every joint kind against independent references, plus batch/jit/vmap/grad/dtype.

References here are written with scipy's Rotation and plain numpy 4x4 products, not jaxkin's
own FK; the URDF/Pinocchio oracle lives in test_urdf.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin.model.robot import RobotBuilder
from tests.helpers import BATCH_SHAPES, DTYPES, tol


def _T(R=None, p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = p
    return T


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * angle).as_matrix()


def _random_origin(rng):
    return _T(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))


RNG = np.random.default_rng(42)
ORIGINS = [_random_origin(RNG) for _ in range(12)]
OBLIQUE = np.array([0.3, -0.5, 0.8])
U2 = np.cross(OBLIQUE, [1.0, 0, 0])

# (kind, builder kwargs, reference motion M(q) as a numpy function of that joint's coordinates)
JOINT_CASES = {
    "revolute_z": ("revolute", dict(axis=(0, 0, 1)), lambda q: _T(_rot([0, 0, 1], q[0]))),
    "revolute_-y": ("revolute", dict(axis=(0, -1, 0)), lambda q: _T(_rot([0, -1, 0], q[0]))),
    "revolute_oblique": ("revolute", dict(axis=OBLIQUE), lambda q: _T(_rot(OBLIQUE, q[0]))),
    "continuous_x": ("continuous", dict(axis=(1, 0, 0)), lambda q: _T(_rot([1, 0, 0], q[0]))),
    "prismatic_x": ("prismatic", dict(axis=(1, 0, 0)), lambda q: _T(p=[q[0], 0, 0])),
    "prismatic_oblique": (
        "prismatic",
        dict(axis=2 * OBLIQUE),  # non-unit: normalised by the builder
        lambda q: _T(p=q[0] * OBLIQUE / np.linalg.norm(OBLIQUE)),
    ),
    "helical": (
        "helical",
        dict(axis=OBLIQUE, pitch=0.05),
        lambda q: _T(_rot(OBLIQUE, q[0]), 0.05 * q[0] * OBLIQUE / np.linalg.norm(OBLIQUE)),
    ),
    "cylindrical": (
        "cylindrical",
        dict(axis=(0, 1, 0)),
        lambda q: _T(_rot([0, 1, 0], q[0]), [0, q[1], 0]),
    ),
    "universal": (
        "universal",
        dict(axis=OBLIQUE, axis2=U2),
        lambda q: _T(_rot(OBLIQUE, q[0]) @ _rot(U2, q[1])),
    ),
    "spherical": (
        "spherical",
        {},
        lambda q: _T(Rotation.from_rotvec(q[:3]).as_matrix()),
    ),
    "planar": (
        "planar",
        dict(axis=(0, 0, 1), axis2=(1, 0, 0)),
        lambda q: _T(_rot([0, 0, 1], q[2]), [q[0], q[1], 0]),
    ),
    "free": (
        "free",
        {},
        lambda q: _T(Rotation.from_rotvec(q[3:6]).as_matrix(), q[:3]),
    ),
    "fixed": ("fixed", {}, lambda q: np.eye(4)),
}


def _chain(kind, kwargs, origin_a, origin_b):
    """base -j0(revolute z)-> a -joint under test-> b -fixed-> tip."""
    b = RobotBuilder("case")
    b.add_joint("j0", "revolute", "base", "a", origin=origin_a, axis=(0, 0, 1))
    b.add_joint("jt", kind, "a", "b", origin=origin_b, **kwargs)
    b.add_joint("tip", "fixed", "b", "tip", origin=ORIGINS[5])
    return b.build()


_fk = jax.jit(jaxkin.forward_kinematics)


@pytest.mark.parametrize("case", sorted(JOINT_CASES))
def test_joint_kind_against_reference(case):
    kind, kwargs, motion = JOINT_CASES[case]
    robot = _chain(kind, kwargs, ORIGINS[0], ORIGINS[1])
    rng = np.random.default_rng(0)
    qs = rng.uniform(-2.0, 2.0, size=(4, robot.num_joints))
    X = np.asarray(_fk(robot, jnp.asarray(qs)))
    for q, Xq in zip(qs, X, strict=True):
        Ta = ORIGINS[0] @ _T(_rot([0, 0, 1], q[0]))
        Tb = Ta @ ORIGINS[1] @ motion(q[1:])
        Ttip = Tb @ ORIGINS[5]
        for name, ref in (("a", Ta), ("b", Tb), ("tip", Ttip)):
            np.testing.assert_allclose(Xq[robot.link_index(name)], ref, atol=1e-12)


def test_rolling_contact_rolls_without_slipping():
    """The child's material point at the contact has zero velocity (Handbook 1.3.2)."""
    rp, rc = 0.3, 0.1
    b = RobotBuilder("roller")
    b.add_joint("roll", "rolling", "base", "disc", radius=(rp, rc))
    robot = b.build()
    for theta in (0.0, 0.7, -2.1):
        T = lambda t: jaxkin.link_pose(robot, jnp.array([t]), "disc")  # noqa: E731
        contact = np.array([rp * np.cos(theta), rp * np.sin(theta), 0.0, 1.0])
        # The contact point lies on both discs.
        T0 = np.asarray(T(theta))
        assert np.isclose(np.linalg.norm(T0[:3, 3] - contact[:3]), rc)
        # Its material point on the child disc is momentarily at rest.
        material = np.linalg.inv(T0) @ contact
        velocity = jax.jacfwd(lambda t, T=T, m=material: T(t) @ m)(theta)
        np.testing.assert_allclose(velocity, 0.0, atol=1e-12)


def test_mimic_joint_follows_its_driver():
    b = RobotBuilder("mimic")
    b.add_joint("j1", "revolute", "base", "a", origin=ORIGINS[0], axis=(1, 0, 0))
    b.add_joint("j2", "revolute", "a", "b", origin=ORIGINS[1], axis=OBLIQUE,
                mimic=("j1", -1.5, 0.2))
    b.add_joint("j3", "prismatic", "a", "c", origin=ORIGINS[2], axis=(0, 0, 1),
                mimic=("j1", 0.5, 0.0))
    robot = b.build()
    assert robot.joint_names == ("j1",)
    q = 0.8
    X = np.asarray(_fk(robot, jnp.array([q])))
    Ta = ORIGINS[0] @ _T(_rot([1, 0, 0], q))
    np.testing.assert_allclose(X[robot.link_index("b")],
                               Ta @ ORIGINS[1] @ _T(_rot(OBLIQUE, -1.5 * q + 0.2)), atol=1e-12)
    np.testing.assert_allclose(X[robot.link_index("c")],
                               Ta @ ORIGINS[2] @ _T(p=[0, 0, 0.5 * q]), atol=1e-12)


def _tree():
    b = RobotBuilder("tree")
    b.add_joint("torso", "revolute", "base", "torso", origin=ORIGINS[0], axis=(0, 0, 1))
    for side, k in (("l", 1), ("r", 4)):
        b.add_joint(f"{side}1", "revolute", "torso", f"{side}_upper", origin=ORIGINS[k],
                    axis=(0, 1, 0))
        b.add_joint(f"{side}2", "revolute", f"{side}_upper", f"{side}_lower",
                    origin=ORIGINS[k + 1], axis=OBLIQUE)
        b.add_joint(f"{side}_hand", "fixed", f"{side}_lower", f"{side}_hand",
                    origin=ORIGINS[k + 2])
    return b.build()


TREE = _tree()


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("batch", BATCH_SHAPES)
def test_batch_jit_vmap_dtype(batch, dtype):
    rng = np.random.default_rng(1)
    q = jnp.asarray(rng.uniform(-2, 2, size=(*batch, TREE.num_joints)), dtype=dtype)
    robot = TREE.astype(dtype)
    X = _fk(robot, q)
    assert X.shape == (*batch, TREE.num_links, 4, 4)
    assert X.dtype == dtype
    flat = q.reshape(-1, TREE.num_joints)
    per = jax.vmap(lambda qq: jaxkin.forward_kinematics(robot, qq))(flat)
    np.testing.assert_allclose(np.asarray(X).reshape(per.shape), per, atol=tol(dtype))
    eager = jaxkin.forward_kinematics(robot, q)
    np.testing.assert_allclose(eager, X, atol=tol(dtype))
    # The float32 answer agrees with float64 to float32 accuracy.
    ref = _fk(TREE.astype(jnp.float64), q.astype(jnp.float64))
    np.testing.assert_allclose(X, ref, atol=10 * tol(dtype))


def test_float64_robot_float32_q_gives_float32():
    q = jnp.zeros((2, TREE.num_joints), jnp.float32)
    assert jaxkin.forward_kinematics(TREE.astype(jnp.float64), q).dtype == jnp.float32


def test_link_pose_matches_fk_and_skips_other_links():
    q = jnp.asarray(np.random.default_rng(2).uniform(-1, 1, (5, TREE.num_joints)))
    X = _fk(TREE, q)
    for name in ("l_hand", "r_lower", "base", "torso"):
        np.testing.assert_allclose(jaxkin.link_pose(TREE, q, name), X[:, TREE.link_index(name)])
    both = jaxkin.link_poses(TREE, q, ["r_hand", "l_hand"])
    np.testing.assert_allclose(both[:, 0], X[:, TREE.link_index("r_hand")])
    # Only the ancestors are traced: the left hand's program does not touch the right arm.
    n_one = _count_eqns(jax.make_jaxpr(lambda q: jaxkin.link_pose(TREE, q, "l_hand"))(q).jaxpr)
    n_all = _count_eqns(jax.make_jaxpr(lambda q: jaxkin.forward_kinematics(TREE, q))(q).jaxpr)
    assert n_one < 0.75 * n_all


def _count_eqns(jaxpr) -> int:
    """Equations of a jaxpr, counting those inside nested (jit) sub-jaxprs."""
    n = 0
    for eqn in jaxpr.eqns:
        inner = eqn.params.get("jaxpr")
        n += _count_eqns(getattr(inner, "jaxpr", inner)) if inner is not None else 1
    return n


def test_new_q_does_not_retrace():
    traces = []

    @jax.jit
    def f(robot, q):
        traces.append(1)
        return jaxkin.forward_kinematics(robot, q)

    for seed in range(3):
        f(TREE, jnp.asarray(np.random.default_rng(seed).normal(size=(3, TREE.num_joints))))
    assert len(traces) == 1


def test_gradients_wrt_q_and_robot():
    q = jnp.asarray(np.random.default_rng(3).uniform(-1, 1, TREE.num_joints))

    def hand_x(robot, q):
        return jaxkin.link_pose(robot, q, "l_hand")[0, 3]

    gq = jax.grad(hand_x, argnums=1)(TREE, q)
    eps = 1e-6
    fd = [(hand_x(TREE, q.at[i].add(eps)) - hand_x(TREE, q.at[i].add(-eps))) / (2 * eps)
          for i in range(TREE.num_joints)]
    np.testing.assert_allclose(gq, fd, atol=1e-7)
    # Right-arm joints do not move the left hand.
    assert gq[TREE.joint_index("r1")] == 0 and gq[TREE.joint_index("r2")] == 0
    grobot = jax.grad(hand_x)(TREE, q)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree_util.tree_leaves(grobot))
    assert np.abs(grobot.T_parent_joint).max() > 0


def test_gradient_step_on_model_reduces_pose_error():
    """Calibration sanity check: descend on joint placements and offsets."""
    rng = np.random.default_rng(4)
    qs = jnp.asarray(rng.uniform(-1.5, 1.5, (16, TREE.num_joints)))
    true = TREE.replace(
        q_offset=TREE.q_offset + 0.05 * jnp.asarray(rng.normal(size=TREE.q_offset.shape)),
        T_parent_joint=TREE.T_parent_joint.at[:, :3, 3].add(
            0.02 * jnp.asarray(rng.normal(size=(len(TREE.joints), 3)))),
    )
    measured = jaxkin.link_poses(true, qs, ["l_hand", "r_hand"])

    @jax.jit
    def loss(robot):
        err = jaxkin.link_poses(robot, qs, ["l_hand", "r_hand"]) - measured
        return jnp.mean(err * err)

    robot = TREE
    l0 = loss(robot)
    for _ in range(5):
        g = jax.grad(loss)(robot)
        robot = robot.replace(q_offset=robot.q_offset - 0.5 * g.q_offset,
                              T_parent_joint=robot.T_parent_joint - 0.5 * g.T_parent_joint)
    assert loss(robot) < 0.5 * l0


def test_bad_q_shape_names_num_joints():
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 5\).*num_joints"):
        jaxkin.forward_kinematics(TREE, jnp.zeros((2, 4)))
    with pytest.raises(KeyError, match="l_hand"):
        jaxkin.link_pose(TREE, jnp.zeros(5), "l_hnd")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(kind="screw"), "unsupported joint type 'screw'"),
        (dict(kind="revolute", axis=(0, 0, 0)), "zero length"),
        (dict(kind="revolute", origin=np.full((4, 4), np.nan)), "non-finite"),
        (dict(kind="revolute", lower=1.0, upper=-1.0), "above upper"),
        (dict(kind="spherical", mimic=("j0", 1.0, 0.0)), "only 1-DOF joints can mimic"),
    ],
)
def test_builder_rejects_bad_joints(kwargs, match):
    b = RobotBuilder("bad", source="bad.urdf")
    b.add_joint("j0", "revolute", "base", "a")
    kind = kwargs.pop("kind")
    with pytest.raises(ValueError, match=match) as info:
        b.add_joint("j1", kind, "a", "b", **kwargs)
        b.build()
    assert "bad.urdf" in str(info.value) and "j1" in str(info.value)


def test_builder_rejects_bad_trees():
    b = RobotBuilder("two_roots")
    b.add_joint("j0", "revolute", "base", "a")
    b.add_joint("j1", "revolute", "other", "b")
    with pytest.raises(ValueError, match="2 root links"):
        b.build()
    b = RobotBuilder("cycle")
    b.add_joint("j0", "revolute", "base", "a")
    b.add_joint("j1", "revolute", "a", "b")
    b.add_joint("j2", "revolute", "b", "c")
    b.add_joint("j3", "revolute", "c", "b2")
    b._joints[3].child = "a"  # a -> b -> c -> a: bypasses add_joint's own check
    with pytest.raises(ValueError, match="cycle|root"):
        b.build()
    b = RobotBuilder("mimic")
    b.add_joint("j0", "revolute", "base", "a")
    b.add_joint("j1", "revolute", "a", "b", mimic=("j9", 1.0, 0.0))
    with pytest.raises(ValueError, match="mimics unknown joint 'j9'"):
        b.build()
