"""Batches of robots (jaxkin.stack), per-element bases (Robot.with_base) and the configuration
space (jaxkin.cspace), against Pinocchio, scipy's Rotation and float64 finite differences."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation, Slerp
from scipy.stats import kstest

import jaxkin
from jaxkin import cspace, se3
from jaxkin.model.robot import RobotBuilder

RNG = np.random.default_rng(7)


def _perturbed(robot, seed):
    """The robot with every joint placement moved by ~1 mm and ~1 mrad."""
    rng = np.random.default_rng(seed)
    xi = rng.normal(0.0, 1e-3, (len(robot.joints), 6))
    dT = se3.exp(jnp.asarray(xi, robot.dtype))
    return robot.replace(T_parent_joint=robot.T_parent_joint @ dT)


def _pin_model(robot):
    """A Pinocchio model of a serial revolute robot built from our placements (float64)."""
    model = pin.Model()
    parent = 0
    T = np.asarray(robot.T_parent_joint, np.float64)
    axes = np.asarray(robot.axis, np.float64)
    frames = {}
    for j, info in enumerate(robot.joints):
        M = pin.SE3(T[j][:3, :3], T[j][:3, 3])
        if info.kind == "fixed":
            frames[robot.link_names[info.child]] = (parent, M)
            continue
        parent = model.addJoint(parent, pin.JointModelRevoluteUnaligned(axes[j]), M, info.name)
        frames[robot.link_names[info.child]] = (parent, pin.SE3.Identity())
    return model, frames


@pytest.fixture(scope="module")
def ur5s():
    nominal = jaxkin.robots.ur5().astype(jnp.float64)
    return [nominal] + [_perturbed(nominal, s) for s in (1, 2)]


def test_stack_matches_pinocchio_per_robot(ur5s):
    stack = jaxkin.stack(ur5s)
    assert stack.stack_size == 3 and "stack of 3 robots" in repr(stack)
    q = RNG.uniform(-np.pi, np.pi, (3, 4, 6))
    T = np.asarray(jaxkin.link_pose(stack, q, "link6"))
    J = np.asarray(jaxkin.jacobian(stack, q, "link6", "world_aligned"))
    assert T.shape == (3, 4, 4, 4) and J.shape == (3, 4, 6, 6)
    for k, robot in enumerate(ur5s):
        model, frames = _pin_model(robot)
        data = model.createData()
        joint, _ = frames["link6"]
        for b in range(4):
            pin.forwardKinematics(model, data, q[k, b])
            pin.computeJointJacobians(model, data, q[k, b])
            np.testing.assert_allclose(T[k, b], data.oMi[joint].homogeneous, atol=1e-12)
            Jp = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(J[k, b], np.vstack([Jp[3:], Jp[:3]]), atol=1e-12)


def test_stack_gradient_wrt_the_stacked_parameters(ur5s):
    stack = jaxkin.stack(ur5s)
    q = jnp.asarray(RNG.uniform(-2, 2, (3, 2, 6)))

    def loss(T_pj):
        return jnp.sum(jaxkin.link_pose(stack.replace(T_parent_joint=T_pj), q)[..., :3, 3] ** 2)

    g = jax.grad(loss)(stack.T_parent_joint)
    assert g.shape == stack.T_parent_joint.shape
    eps, E = 1e-6, np.zeros(stack.T_parent_joint.shape)
    for idx in [(0, 1, 0, 3), (1, 3, 1, 3), (2, 4, 2, 1), (2, 2, 0, 0)]:
        E[:] = 0
        E[idx] = eps
        fd = (loss(stack.T_parent_joint + E) - loss(stack.T_parent_joint - E)) / (2 * eps)
        np.testing.assert_allclose(g[idx], fd, rtol=1e-6, atol=1e-8)


def test_stack_takes_the_general_form_where_specialisations_differ(ur5s):
    nominal = ur5s[0]
    j = next(i for i, info in enumerate(nominal.joints) if info.axis_code)
    tilted = dataclasses.replace(
        nominal,
        joints=tuple(dataclasses.replace(info, axis_code="") if i == j else info
                     for i, info in enumerate(nominal.joints)),
        axis=nominal.axis.at[j].set(jnp.array([0.0, 0.6, 0.8])))
    stack = jaxkin.stack([nominal, tilted])
    assert stack.joints[j].axis_code == ""
    q = jnp.asarray(RNG.uniform(-2, 2, (2, 3, 6)))
    T = jaxkin.forward_kinematics(stack, q)
    np.testing.assert_allclose(T[0], jaxkin.forward_kinematics(nominal, q[0]), atol=1e-13)
    np.testing.assert_allclose(T[1], jaxkin.forward_kinematics(tilted, q[1]), atol=1e-13)
    back = jaxkin.unstack(stack)
    assert len(back) == 2 and back[1].stack_size == 0
    np.testing.assert_array_equal(back[1].axis, tilted.axis)


def test_stack_errors_name_the_problem(ur5s):
    stack = jaxkin.stack(ur5s)
    with pytest.raises(ValueError, match="q: with a stack of 3 robots, expected a leading"):
        jaxkin.link_pose(stack, jnp.zeros((4, 6)))
    with pytest.raises(ValueError, match="differs from robots\\[0\\]"):
        jaxkin.stack([ur5s[0], jaxkin.robots.panda().astype(jnp.float64)])
    with pytest.raises(ValueError, match="at least one robot"):
        jaxkin.stack([])
    with pytest.raises(ValueError, match="already a stack"):
        jaxkin.stack([stack])


def test_with_base_poses_and_jacobians_in_every_frame():
    robot = jaxkin.robots.panda().astype(jnp.float64)
    q = jnp.asarray(RNG.uniform(robot.lower, robot.upper, (3, robot.num_joints)))
    xi = jnp.asarray(RNG.normal(size=(3, 6)))
    T_b = np.asarray(se3.exp(xi))
    based = robot.with_base(T_b)  # one base per configuration
    T = np.asarray(jaxkin.forward_kinematics(based, q))
    T0 = np.asarray(jaxkin.forward_kinematics(robot, q))
    np.testing.assert_allclose(T, np.einsum("bij,bljk->blik", T_b, T0), atol=1e-13)
    for traversal in ("unrolled", "levels"):
        np.testing.assert_allclose(
            jaxkin.link_pose(based, q, traversal=traversal), T[:, robot.tip], atol=1e-13)

    # Jacobians against central differences of the world pose (float64).
    eps = 1e-6
    for frame in ("space", "body", "world_aligned"):
        for traversal in ("unrolled", "levels"):
            J = np.asarray(jaxkin.jacobian(based, q, frame=frame, traversal=traversal))
            for k in range(robot.num_joints):
                dq = np.zeros(robot.num_joints)
                dq[k] = eps
                Tp = np.asarray(jaxkin.link_pose(based, q + dq))
                Tm = np.asarray(jaxkin.link_pose(based, q - dq))
                dT = (Tp - Tm) / (2 * eps)
                Tc = T[:, robot.tip]
                if frame == "space":
                    X = dT @ np.linalg.inv(Tc)
                    col = np.concatenate([_vee_so3(X), X[:, :3, 3]], -1)
                elif frame == "body":
                    X = np.linalg.inv(Tc) @ dT
                    col = np.concatenate([_vee_so3(X), X[:, :3, 3]], -1)
                else:
                    X = dT[:, :3, :3] @ np.swapaxes(Tc[:, :3, :3], -1, -2)
                    col = np.concatenate([_vee_so3(X), dT[:, :3, 3]], -1)
                np.testing.assert_allclose(J[..., k], col, atol=1e-7)

    # An unbatched base broadcasts; a base batch that does not fit q's batch is refused.
    np.testing.assert_allclose(jaxkin.link_pose(robot.with_base(T_b[0]), q),
                               T_b[0] @ T0[:, robot.tip], atol=1e-13)
    with pytest.raises(ValueError, match="T_world_base: its batch shape"):
        jaxkin.link_pose(robot.with_base(np.stack([T_b[0]] * 2)), q)
    with pytest.raises(ValueError, match=r"T_world_base: expected shape \(\.\.\., 4, 4\)"):
        robot.with_base(np.eye(3))


def _vee_so3(X):
    return np.stack([X[:, 2, 1], X[:, 0, 2], X[:, 1, 0]], -1)


def test_stack_of_robots_with_their_own_bases(ur5s):
    bases = np.asarray(se3.exp(jnp.asarray(RNG.normal(size=(3, 6)))))
    stack = jaxkin.stack(ur5s).with_base(bases)
    q = jnp.asarray(RNG.uniform(-2, 2, (3, 5, 6)))
    T = np.asarray(jaxkin.link_pose(stack, q))
    for k in range(3):
        np.testing.assert_allclose(T[k], bases[k] @ np.asarray(jaxkin.link_pose(ur5s[k], q[k])),
                                   atol=1e-12)


# ---- the configuration space ------------------------------------------------------------------


@pytest.fixture(scope="module")
def mixed():
    """A spherical joint, a continuous joint, a limited revolute and a free joint."""
    b = RobotBuilder("mixed")
    b.add_joint("ball", "spherical", "base", "a")
    b.add_joint("spin", "continuous", "a", "b", axis=(0, 0, 1))
    b.add_joint("elbow", "revolute", "b", "c", axis=(0, 1, 0), lower=-2.0, upper=2.5)
    b.add_joint("float", "free", "c", "d")
    return b.build(dtype=jnp.float64)


def test_topology_strings(mixed):
    assert cspace.topology(jaxkin.robots.panda()) == "I^7"
    assert cspace.topology(jaxkin.robots.planar_3r()) == "T^3"
    assert cspace.topology(mixed) == "R^3 x S^1 x I x SO(3)^2"
    b = RobotBuilder("planar")
    b.add_joint("p", "planar", "base", "a")
    assert cspace.topology(b.build()) == "R^2 x S^1"
    b = RobotBuilder("table")
    b.add_joint("f", "fixed", "base", "top")
    assert cspace.topology(b.build()) == "{pt}"


def test_difference_integrate_and_interpolate_follow_the_groups(mixed):
    key = jax.random.PRNGKey(3)
    q1, q2 = cspace.sample(mixed, key, (2, 64), unbounded_range=2.0)
    d = np.asarray(cspace.difference(mixed, q1, q2))
    q1n, q2n = np.array(q1), np.array(q2)
    # Spherical and free rotations: the body-frame relative rotation, by scipy.
    for sl in (slice(0, 3), slice(8, 11)):
        R1, R2 = Rotation.from_rotvec(q1n[:, sl]), Rotation.from_rotvec(q2n[:, sl])
        np.testing.assert_allclose(d[:, sl], (R1.inv() * R2).as_rotvec(), atol=1e-10)
    # The continuous joint takes the short way round; the others subtract.
    spin = np.angle(np.exp(1j * (q2n[:, 3] - q1n[:, 3])))
    np.testing.assert_allclose(d[:, 3], spin, atol=1e-12)
    np.testing.assert_allclose(d[:, 4:8], q2n[:, 4:8] - q1n[:, 4:8], atol=1e-12)
    # integrate undoes difference; interpolate is slerp on the rotations.
    back = np.asarray(cspace.integrate(mixed, q1, d))
    np.testing.assert_allclose(np.asarray(cspace.distance(mixed, back, q2)), 0.0, atol=1e-9)
    t = 0.3
    mid = np.array(cspace.interpolate(mixed, q1, q2, t))
    for sl in (slice(0, 3), slice(8, 11)):
        for b in range(4):
            slerp = Slerp([0, 1], Rotation.from_rotvec(np.stack([q1n[b, sl], q2n[b, sl]])))
            np.testing.assert_allclose(Rotation.from_rotvec(mid[b, sl]).as_matrix(),
                                       slerp([t])[0].as_matrix(), atol=1e-10)
    np.testing.assert_allclose(mid[:, 4:8], q1n[:, 4:8] + t * (q2n[:, 4:8] - q1n[:, 4:8]))
    # The spherical joint contributes its rotation angle to the distance.
    ang = (Rotation.from_rotvec(q1n[:, :3]).inv() * Rotation.from_rotvec(q2n[:, :3])).magnitude()
    only_ball = q1.at[:, 3:].set(q2[:, 3:])
    np.testing.assert_allclose(cspace.distance(mixed, only_ball, q2), ang, atol=1e-10)


def test_normalize_wraps_circles_and_rotation_angles(mixed):
    q = jnp.zeros(mixed.num_joints).at[3].set(7.0).at[0].set(4.0).at[4].set(3.0)
    n = np.array(cspace.normalize(mixed, q))
    assert np.isclose(n[3], 7.0 - 2 * np.pi) and np.isclose(n[4], 3.0)  # limited: kept
    assert np.linalg.norm(n[:3]) <= np.pi
    np.testing.assert_allclose(Rotation.from_rotvec(n[:3]).as_matrix(),
                               Rotation.from_rotvec([4.0, 0, 0]).as_matrix(), atol=1e-12)
    # Differentiable at the identity and at q1 == q2.
    g = jax.grad(lambda q: cspace.distance(mixed, q, q * 0.999).sum())(jnp.ones(11) * 0.1)
    assert np.all(np.isfinite(g))
    g0 = jax.grad(lambda q: cspace.distance(mixed, q, jnp.zeros(11)))(jnp.zeros(11))
    assert np.all(np.isfinite(g0))


def test_sample_is_uniform_on_each_factor(mixed):
    q = np.asarray(cspace.sample(mixed, jax.random.PRNGKey(0), (4000,), unbounded_range=1.5))
    # Haar on SO(3): the rotation angle has density (1 - cos t) / pi on [0, pi].
    angle = np.linalg.norm(q[:, :3], axis=-1)
    assert kstest(angle, lambda t: (t - np.sin(t)) / np.pi).pvalue > 1e-3
    assert kstest(q[:, 3], "uniform", args=(-np.pi, 2 * np.pi)).pvalue > 1e-3
    assert kstest(q[:, 4], "uniform", args=(-2.0, 4.5)).pvalue > 1e-3
    assert np.all(np.abs(q[:, 5:8]) <= 1.5)
    with pytest.raises(ValueError, match=r"\['float:x', 'float:y', 'float:z'\] .* no limits"):
        cspace.sample(mixed, jax.random.PRNGKey(0), (2,))


def test_cspace_and_sampling_on_a_stack(ur5s):
    narrow = ur5s[1].replace(lower=ur5s[1].lower * 0.1, upper=ur5s[1].upper * 0.1)
    stack = jaxkin.stack([ur5s[0], narrow])
    q = np.asarray(jaxkin.workspace.sample_configurations(stack, 0, 256))
    assert q.shape == (2, 256, 6)
    assert np.all(np.abs(q[1]) <= np.asarray(narrow.upper)) and np.abs(q[0]).max() > 1.0
    d = cspace.distance(stack, q[:, :4], q[:, 4:8])
    np.testing.assert_allclose(d, np.linalg.norm(q[:, :4] - q[:, 4:8], axis=-1), atol=1e-12)
