"""solve_ik's option checks, joint masks (`active=`), failure reasons and `solve_ik_path`.

Every success is re-measured by Pinocchio's FK of the robot's exported URDF (float64), every
returned q must lie inside the limits, and held joints must come back exactly at q0. Targets
are FK of configurations sampled within the limits (with the held joints at q0 for masks), so
they are reachable by the joints that are solved for. One compiled solver per test keeps the
file quick: each call below has its own static options, used once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.ik.solve import STATUS
from tests.test_ik import pin_pose, rotation_angle, targets
from tests.test_urdf import random_q


def assert_verified(name, link, res, T, pos_tol=1e-6, rot_tol=1e-5, position_only=False):
    """Successes re-measured by Pinocchio; every q within the limits."""
    robot = jaxkin.robots.get(name, dtype=jnp.float64)
    q = np.asarray(res.q)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    cont = np.asarray(robot.continuous)
    assert np.all(cont | ((q >= lo) & (q <= hi))), "a returned q left the joint limits"
    for i in np.flatnonzero(np.asarray(res.success)):
        T_pin, T_i = pin_pose(name, link, q[i]), np.asarray(T[i])
        assert np.linalg.norm(T_pin[:3, 3] - T_i[:3, 3]) <= pos_tol + 1e-12
        if not position_only:
            assert rotation_angle(T_pin[:3, :3].T @ T_i[:3, :3]) <= rot_tol + 1e-7


# ---- options that cannot mean anything -------------------------------------------------------


def test_meaningless_options_are_refused_before_solving():
    robot, link, q, T = targets("ur5", n=2)
    bad = [
        (dict(pos_tol=-1.0), "pos_tol: expected a positive number"),
        (dict(pos_tol=0.0), "pos_tol"),
        (dict(rot_tol=float("nan")), "rot_tol"),
        (dict(rot_tol="tight"), "rot_tol"),
        (dict(weights=jnp.zeros(6)), "weights: all zero for link"),
        (dict(weights=jnp.array([1.0, 1, 1, 1, 1, np.inf])), "weights: must be finite"),
        (dict(weights=-jnp.ones(6)), "weights: must be >= 0"),
        (dict(q0=jnp.zeros(5)), r"q0: expected shape \(\.\.\., 6\)"),
        (dict(q0=jnp.zeros((3, 6))), r"q0: batch shape \(3,\) does not broadcast"),
        (dict(q0=jnp.full(6, jnp.nan)), "q0: not finite"),
        (dict(max_iters=0), "max_iters: expected an integer >= 1"),
        (dict(max_iters=2.5), "max_iters"),
        (dict(attempt_iters=0), "attempt_iters"),
        (dict(restarts=0), "restarts"),
        (dict(seed_pool=-4), "seed_pool"),
        (dict(nullspace_gain=-1.0), "nullspace_gain"),
        (dict(method="gradient", nullspace="centering"), "nullspace= applies to"),
        (dict(method="gradient", attempt_iters=5), "attempt_iters= applies to"),
        (dict(active=[]), "active"),
        (dict(active=np.ones(5, bool), q0=q[0]), r"active: expected a boolean mask of shape"),
        (dict(active=np.zeros(6, bool), q0=q[0]), "no joint is active"),
        (dict(active=["joint2"]), "q0 is required"),
    ]
    for kwargs, match in bad:
        with pytest.raises(ValueError, match=match):
            jaxkin.solve_ik(robot, T, link, **kwargs)
    # Two links, one of them without any weight: refused, naming the link.
    with pytest.raises(ValueError, match="all zero for link 'link4'"):
        jaxkin.solve_ik(robot, jnp.stack([T, T], axis=1), [link, "link4"],
                        weights=jnp.array([[1.0] * 6, [0.0] * 6]))
    with pytest.raises(KeyError, match=r"active: unknown joint 'jiont3'; closest: \['joint3'"):
        jaxkin.solve_ik(robot, T, link, q0=q[0], active=["joint1", "jiont3"])
    panda = jaxkin.robots.panda(dtype=jnp.float64)
    with pytest.raises(ValueError, match="'panda_joint8' has no coordinate"):
        jaxkin.solve_ik(panda, jnp.eye(4), q0=jnp.zeros(7), active=["panda_joint8"])
    with pytest.raises(ValueError, match="held joint 'panda_joint4' = 1 is outside its limits"):
        jaxkin.solve_ik(panda, jnp.eye(4), q0=jnp.ones(7), active=["panda_joint1"])
    with pytest.raises(ValueError, match=r"targets: expected shape \(\.\.\., T, 4, 4\)"):
        jaxkin.solve_ik_path(panda, jnp.eye(4))


# ---- reach bound: sound, checked by Pinocchio --------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "ur5", "stanford_arm", "two_arm_torso"])
def test_reach_bound_holds_for_sampled_configurations(name):
    from jaxkin.ik import problem as P

    robot = jaxkin.robots.get(name, dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot)
    anchors, reach = P.reach_bounds(robot, (robot.link_index(link),))
    q = random_q(robot, np.random.default_rng(3), 300)
    d = [np.linalg.norm(pin_pose(name, link, qi)[:3, 3] - np.asarray(anchors[0])) for qi in q]
    assert max(d) <= float(reach[0]) + 1e-12
    assert max(d) > 0.6 * float(reach[0])  # and not a vacuous bound


# ---- joint masks -------------------------------------------------------------------------------

N = 16


def test_panda_locked_wrist_holds_it_and_unreachable_targets_say_so():
    """Panda with joint 7 locked at q0: targets FK-sampled with joint 7 at q0 are reached by
    the other six; joint 7 comes back exactly at q0. In the same batch, targets moved 4 m away
    fail as "unreachable" with finite residuals and the reach in the message."""
    robot = jaxkin.robots.panda(dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot)
    rng = np.random.default_rng(21)
    q0 = random_q(robot, rng, 1)[0]
    q = random_q(robot, rng, N)
    q[:, 6] = q0[6]
    T = np.array(jaxkin.link_pose(robot, jnp.asarray(q), link))
    far = np.zeros(N, bool)
    far[::4] = True
    T[far, :3, 3] += np.array([0.0, 4.0, 0.0])
    active = [f"panda_joint{i}" for i in range(1, 7)]
    res = jaxkin.solve_ik(robot, T, link, q0=q0, active=active, key=jax.random.PRNGKey(4))
    Q = np.asarray(res.q)
    np.testing.assert_array_equal(Q[:, 6], q0[6])  # exactly held
    ok = np.asarray(res.success)
    assert ok[~far].mean() >= 10 / 12, ok[~far].mean()
    assert not ok[far].any()
    assert_verified("panda", link, res, T)
    names = res.reasons()
    assert set(names[far]) == {"unreachable"}
    assert set(names[ok]) <= {"converged", "converged_singular"}
    assert np.all(np.asarray(res.target_distance)[far] > 3.0)
    np.testing.assert_allclose(np.asarray(res.reach), 1.0896, atol=1e-3)  # sum of offsets
    assert np.isfinite(np.asarray(res.residual)).all() and res.residual.shape == (N, 6)
    # The residual is the remaining pose error, as Pinocchio measures it.
    for i in (0, 1):
        p_pin = pin_pose("panda", link, Q[i])[:3, 3]
        R_d = T[i, :3, :3]
        np.testing.assert_allclose(np.asarray(res.residual[i, 3:]), R_d.T @ (p_pin - T[i, :3, 3]),
                                   atol=1e-9)
    text = res.describe(0)
    assert text.startswith("unreachable: target 4") and "reach at most 1.09 m" in text
    assert res.describe(1).startswith("converged")


def test_humanoid_with_torso_and_right_arm_held_moves_only_the_left_arm():
    """two_arm_torso: torso yaw and the right arm held at q0, the left hand's position solved
    by the four left-arm joints (position-only weights)."""
    robot = jaxkin.robots.two_arm_torso(dtype=jnp.float64)
    link = "left_hand"
    rng = np.random.default_rng(22)
    q0 = random_q(robot, rng, 1)[0]
    mask = np.array([name.startswith("left_") for name in robot.joint_names])
    q = random_q(robot, rng, N)
    q[:, ~mask] = q0[~mask]
    T = jaxkin.link_pose(robot, jnp.asarray(q), link)
    R = jaxkin.so3.sample_uniform(jax.random.PRNGKey(6), (N,), jnp.float64)
    T = T.at[:, :3, :3].set(R)  # the orientation is free: scramble it
    w = jnp.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    res = jaxkin.solve_ik(robot, T, link, q0=q0, active=mask, weights=w)
    Q = np.asarray(res.q)
    np.testing.assert_array_equal(Q[:, ~mask], np.broadcast_to(q0[~mask], (N, 4)))
    assert float(res.success.mean()) >= 14 / 16
    assert_verified("two_arm_torso", link, res, T, position_only=True)
    # The right hand did not move (held joints only), by Pinocchio.
    for i in range(3):
        np.testing.assert_allclose(pin_pose("two_arm_torso", "right_hand", Q[i]),
                                   pin_pose("two_arm_torso", "right_hand", q0), atol=1e-12)


# ---- singular targets ---------------------------------------------------------------------------


def test_stretched_planar_arm_reports_a_singular_configuration():
    """planar_3r: the stretched arm (q = 0) is its only configuration reaching the pose at full
    reach, where the Jacobian loses rank; one step beyond reach is provably unreachable."""
    robot = jaxkin.robots.planar_3r(dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot)
    T0 = np.asarray(jaxkin.link_pose(robot, jnp.zeros(3), link))
    T = np.stack([T0, T0, T0, T0])
    T[2:, 0, 3] += np.array([0.5, 0.001])  # beyond the tip at full reach
    q0 = jnp.array([[1e-3, 0.0, 0.0], [0.0, 0.0, 0.0], [0.3, -0.5, 0.4], [0.3, -0.5, 0.4]])
    w = jnp.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0])  # rotation about z and the position
    res = jaxkin.solve_ik(robot, T, link, q0=q0, restarts=1, weights=w, seed_pool=0)
    names = res.reasons()
    assert names[1] == "converged_singular" and bool(res.success[1])
    assert names[0] in ("converged_singular", "singular")
    assert names[2] == "unreachable" and not bool(res.success[2])
    assert float(res.target_distance[2]) > float(res.reach[2])
    assert names[3] in ("singular", "unreachable") and not bool(res.success[3])
    assert "singular" in res.describe(3) or "unreachable" in res.describe(3)


# ---- paths -------------------------------------------------------------------------------------

PATHS, STEPS = 4, 16


def _smooth_joint_paths(robot, rng):
    """(PATHS, STEPS, n) smooth joint paths within limits: smoothstep between two samples
    0.4 rad apart at most per joint."""
    qa = random_q(robot, rng, PATHS)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    qb = np.clip(qa + rng.uniform(-0.4, 0.4, qa.shape), lo, hi)
    s = np.linspace(0.0, 1.0, STEPS)[None, :, None]
    return qa[:, None] + (qb - qa)[:, None] * (3 * s**2 - 2 * s**3)


def test_path_follows_a_smooth_path_without_branch_flips():
    """Panda, 4 paths x 16 steps FK-sampled from smooth joint paths, q0 the first
    configuration of each: every step converges (verified by Pinocchio) and the largest joint
    step stays within a small multiple of the true path's, where a re-solve from scratch at
    branch flips take steps of radians."""
    robot = jaxkin.robots.panda(dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot)
    Q_true = _smooth_joint_paths(robot, np.random.default_rng(23))
    T = jaxkin.link_pose(robot, jnp.asarray(Q_true), link)          # (4, 16, 4, 4)
    res = jaxkin.solve_ik_path(robot, T, link, q0=Q_true[:, 0])
    assert res.q.shape == (PATHS, STEPS, 7) and res.success.shape == (PATHS, STEPS)
    assert bool(res.success.all()), res.reasons()
    flat = jax.tree_util.tree_map(lambda x: x.reshape(PATHS * STEPS, *x.shape[2:]), res)
    assert_verified("panda", link, flat, np.asarray(T).reshape(-1, 4, 4))
    Q = np.asarray(res.q)
    np.testing.assert_allclose(Q[:, 0], Q_true[:, 0], atol=1e-12)  # starts on q0's branch
    step = np.abs(np.diff(Q, axis=1)).max(axis=-1)                 # (4, 15) rad
    true_step = np.abs(np.diff(Q_true, axis=1)).max(axis=-1)
    # Pose step: |dp| + rho |dtheta| (rho = 0.1 m), against the joint step it took.
    dp = np.linalg.norm(np.diff(np.asarray(T)[..., :3, 3], axis=1), axis=-1)
    R = np.asarray(T)[..., :3, :3]
    dth = np.array([[rotation_angle(R[k, t].T @ R[k, t + 1]) for t in range(STEPS - 1)]
                    for k in range(PATHS)])
    ratio = (step / (dp + 0.1 * dth)).max()
    ratio_true = (true_step / (dp + 0.1 * dth)).max()
    assert step.max() <= 3.0 * true_step.max(), (step.max(), true_step.max())
    assert ratio <= 3.0 * ratio_true, (ratio, ratio_true)
    assert {STATUS[int(c)] for c in np.asarray(res.status).ravel()} <= {
        "converged", "converged_singular"}


def test_inverse_trace_matches_numpy():
    from jaxkin.ik import linalg

    X = np.random.default_rng(5).normal(size=(6, 6, 7))
    A = X @ np.swapaxes(X, -1, -2)
    A[0] = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1e-14])  # nearly singular: huge but finite
    got = np.asarray(linalg.inverse_trace(jnp.asarray(A)))
    np.testing.assert_allclose(got[1:], np.trace(np.linalg.inv(A[1:]), axis1=1, axis2=2),
                               rtol=1e-9)
    assert np.isfinite(got[0]) and got[0] > 1e13


def test_solve_ik_on_a_stack_of_robots_with_bases():
    """Two UR5s (nominal and moved 2 mm), each on its own base: one vmapped solve, each
    success re-checked by the separate robot's FK in the world frame."""
    robot = jaxkin.robots.ur5().astype(jnp.float64)
    robots = [robot, robot.replace(T_parent_joint=robot.T_parent_joint.at[:, :3, 3].add(2e-3))]
    bases = jaxkin.se3.exp(jnp.asarray(np.random.default_rng(5).normal(size=(2, 6))))
    stack = jaxkin.stack(robots).with_base(bases)
    q = jax.random.uniform(jax.random.PRNGKey(0), (2, 4, 6), jnp.float64, -2.5, 2.5)
    T = jaxkin.link_pose(stack, q)
    res = jaxkin.solve_ik(stack, T, key=jax.random.PRNGKey(1))
    assert res.q.shape == (2, 4, 6) and res.success.shape == (2, 4)
    assert res.success.mean() >= 0.75
    for k in range(2):
        T_k = bases[k] @ np.asarray(jaxkin.link_pose(robots[k], res.q[k]))
        err = np.linalg.norm(T_k[..., :3, 3] - np.asarray(T[k, ..., :3, 3]), axis=-1)
        assert np.all(err[np.asarray(res.success[k])] <= 1e-6)
