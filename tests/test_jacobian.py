"""Closed-form Jacobians against autodiff, finite differences and frame identities.

Pinocchio and modern_robotics oracles for the bundled robots are in test_jacobian_oracles.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.kinematics import jacobian as jac
from jaxkin.kinematics import manipulability as manip
from jaxkin.kinematics import velocity as vel
from jaxkin.lie import se3
from jaxkin.model.robot import RobotBuilder
from tests.helpers import DTYPES, tol
from tests.test_fk import JOINT_CASES, ORIGINS, TREE, _chain

FRAMES = ("space", "body", "world_aligned")
_closed = jax.jit(jac.jacobian, static_argnames=("link", "frame"))
_auto = jax.jit(jac.jacobian_autodiff, static_argnames=("link", "frame"))


def _robots():
    out = {case: _chain(kind, kw, ORIGINS[0], ORIGINS[1])
           for case, (kind, kw, _) in JOINT_CASES.items()}
    b = RobotBuilder("roll_mimic")
    b.add_joint("j0", "revolute", "base", "a", origin=ORIGINS[0], axis=(0, 1, 0))
    b.add_joint("roll", "rolling", "a", "disc", origin=ORIGINS[1], radius=(0.3, 0.1))
    b.add_joint("m", "revolute", "disc", "tip", origin=ORIGINS[2], axis=(1, 2, 3),
                mimic=("j0", -0.7, 0.1))
    out["rolling+mimic"] = b.build()
    return out


ROBOTS = _robots()


@pytest.mark.parametrize("case", sorted(ROBOTS))
def test_closed_form_matches_autodiff(case):
    robot = ROBOTS[case]
    q = jnp.asarray(np.random.default_rng(0).uniform(-2, 2, (3, robot.num_joints)))
    for frame in FRAMES:
        np.testing.assert_allclose(_closed(robot, q, "tip", frame), _auto(robot, q, "tip", frame),
                                   atol=1e-12, err_msg=frame)


def test_frame_relations_and_finite_differences():
    q = jnp.asarray(np.random.default_rng(1).uniform(-2, 2, TREE.num_joints))
    T = jaxkin.link_pose(TREE, q, "l_hand")
    Js, Jb, Jw = (_closed(TREE, q, "l_hand", f) for f in FRAMES)
    np.testing.assert_allclose(Js, se3.adjoint(T) @ Jb, atol=1e-12)  # MR eq. 5.22
    # world_aligned: angular rows are the space ones; linear rows are d p_link / dq.
    np.testing.assert_allclose(Jw[:3], Js[:3], atol=1e-12)
    eps = 1e-6
    dp = np.stack([(jaxkin.link_pose(TREE, q.at[k].add(eps), "l_hand")[:3, 3]
                    - jaxkin.link_pose(TREE, q.at[k].add(-eps), "l_hand")[:3, 3]) / (2 * eps)
                   for k in range(TREE.num_joints)], axis=-1)
    np.testing.assert_allclose(Jw[3:], dp, atol=1e-8)
    # Columns of joints not on the path are zero.
    for name in ("r1", "r2"):
        assert np.all(Js[:, TREE.joint_index(name)] == 0)


def test_several_links_and_point_jacobian():
    q = jnp.asarray(np.random.default_rng(2).uniform(-2, 2, (4, TREE.num_joints)))
    both = jac.jacobians(TREE, q, ["l_hand", "r_hand"], "body")
    np.testing.assert_allclose(both[:, 1], _closed(TREE, q, "r_hand", "body"), atol=1e-12)
    point = jnp.array([0.1, -0.2, 0.3])
    Jp = jac.point_jacobian(TREE, q[0], "l_hand", point)
    f = lambda qq: se3.apply(jaxkin.link_pose(TREE, qq, "l_hand"), point)  # noqa: E731
    np.testing.assert_allclose(Jp[3:], jax.jacfwd(f)(q[0]), atol=1e-12)


def test_jacobian_dot_matches_finite_difference():
    rng = np.random.default_rng(3)
    q = jnp.asarray(rng.uniform(-2, 2, TREE.num_joints))
    qdot = jnp.asarray(rng.normal(size=TREE.num_joints))
    Jd = jac.jacobian_dot(TREE, q, "l_hand", qdot, "space")
    eps = 1e-6
    fd = (_closed(TREE, q + eps * qdot, "l_hand", "space")
          - _closed(TREE, q - eps * qdot, "l_hand", "space")) / (2 * eps)
    np.testing.assert_allclose(Jd, fd, atol=1e-7)


@pytest.mark.parametrize("dtype", DTYPES)
def test_batch_dtype_vmap(dtype):
    robot = TREE.astype(dtype)
    q = jnp.asarray(np.random.default_rng(4).uniform(-2, 2, (2, 3, TREE.num_joints)), dtype)
    J = _closed(robot, q, "r_hand", "world_aligned")
    assert J.shape == (2, 3, 6, TREE.num_joints) and J.dtype == dtype
    per = jax.vmap(jax.vmap(lambda qq: jac.jacobian(robot, qq, "r_hand", "world_aligned")))(q)
    np.testing.assert_allclose(J, per, atol=tol(dtype))


def test_bad_input():
    with pytest.raises(ValueError, match="frame: expected one of"):
        jac.jacobian(TREE, jnp.zeros(5), "l_hand", "world")
    with pytest.raises(KeyError, match="closest"):
        jac.jacobian(TREE, jnp.zeros(5), "lhand")
    with pytest.raises(ValueError, match=r"\(\.\.\., 5\)"):
        jac.jacobian(TREE, jnp.zeros(4), "l_hand")


def test_statics_power_balance_and_inverse_velocity():
    rng = np.random.default_rng(5)
    robot = ROBOTS["free"]  # 7 coordinates: redundant for 6-D twists
    q = jnp.asarray(rng.uniform(-1, 1, robot.num_joints))
    for frame in ("space", "body"):
        J = _closed(robot, q, "tip", frame)
        F = jnp.asarray(rng.normal(size=6))
        qdot = jnp.asarray(rng.normal(size=robot.num_joints))
        tau = vel.joint_torques(J, F)
        # Power balance tau . qdot = F . V (MR 5.2), V = J qdot in the same frame.
        np.testing.assert_allclose(tau @ qdot, F @ (J @ qdot), atol=1e-12)
        np.testing.assert_allclose(vel.wrench_from_torques(J, tau), F, atol=1e-9)
    J = _closed(robot, q, "tip", "space")
    V = jnp.asarray(rng.normal(size=6))
    for qd in (vel.pinv(J, V), vel.damped(J, V, 0.0), vel.weighted(J, V, jnp.ones(7)),
               vel.weighted(J, V, jnp.diag(jnp.arange(1.0, 8.0)))):
        np.testing.assert_allclose(J @ qd, V, atol=1e-9)
    np.testing.assert_allclose(vel.pinv(J, V), np.linalg.pinv(np.asarray(J)) @ np.asarray(V),
                               atol=1e-10)
    N = vel.nullspace_projector(J)
    z = jnp.asarray(rng.normal(size=7))
    np.testing.assert_allclose(J @ (vel.pinv(J, V) + N @ z), V, atol=1e-9)
    # Weighted solution minimises qdot^T W qdot among exact solutions.
    W = jnp.arange(1.0, 8.0)
    qw = vel.weighted(J, V, W)
    qalt = qw + N @ z
    assert qw @ (W * qw) <= qalt @ (W * qalt) + 1e-12
    Jsq = J[:, :6]
    np.testing.assert_allclose(Jsq @ vel.exact(Jsq, V), V, atol=1e-9)


def test_singular_jacobian_is_finite():
    # Planar 2R arm stretched straight: rank 1 in the plane.
    b = RobotBuilder("2r")
    b.add_joint("j1", "revolute", "base", "l1")
    b.add_joint("j2", "revolute", "l1", "l2", origin=np.r_[np.c_[np.eye(3), [1, 0, 0]],
                                                          [[0, 0, 0, 1]]])
    b.add_joint("tip", "fixed", "l2", "tip", origin=np.r_[np.c_[np.eye(3), [1, 0, 0]],
                                                         [[0, 0, 0, 1]]])
    robot = b.build()
    q = jnp.zeros(2)
    J = _closed(robot, q, "tip", "world_aligned")
    Jxy = J[3:5]
    assert manip.rank(Jxy) == 1 and manip.is_singular(Jxy)
    m = manip.measures(J, "linear")
    assert all(np.all(np.isfinite(x)) for x in m)
    assert np.all(np.isfinite(vel.damped(Jxy, jnp.array([1.0, 1.0]))))
    assert np.all(np.isfinite(vel.pinv(Jxy, jnp.array([1.0, 1.0]))))
    e = manip.ellipsoid(J, "linear", "force")
    assert np.all(np.isfinite(e.lengths))
    # mu3 of the (x, y) block is l1 l2 |sin q2| (closed form for the planar 2R arm).
    for q2 in (0.3, 1.2, 2.5):
        Jq = _closed(robot, jnp.array([0.4, q2]), "tip", "world_aligned")[3:5]
        np.testing.assert_allclose(manip.yoshikawa(Jq), abs(np.sin(q2)), atol=1e-12)


def test_gradient_ascent_raises_mu3():
    robot = ROBOTS["free"]

    def mu3(q):
        return manip.measures(jac.jacobian(robot, q, "tip", "world_aligned"), "linear").mu3

    q = jnp.asarray(np.random.default_rng(6).uniform(-1, 1, robot.num_joints))
    g = jax.jit(jax.grad(mu3))
    m0 = mu3(q)
    for _ in range(5):
        q = q + 0.05 * g(q)
    assert mu3(q) > m0
    for f in (lambda q: manip.measures(jac.jacobian(robot, q, "tip"), "angular").mu1,
              lambda q: manip.measures(jac.jacobian(robot, q, "tip"), "linear").mu2):
        assert np.all(np.isfinite(jax.grad(f)(q)))
