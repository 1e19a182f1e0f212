"""solve_ik's other methods and options: Newton-Raphson, optax gradient IK, per-axis weights,
several links at once, null-space objectives. Successes are re-measured by Pinocchio."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from tests.test_ik import pin_pose, rotation_angle, targets

# Each bundled robot is solved by one of the two other methods (the default LM solves every
# one in test_ik.py): a solve_ik compile costs 10-25 s here, so 14 of them dominated the suite.
NEWTON_ROBOTS = ["planar_3r", "panda", "puma560", "two_arm_torso"]
GRADIENT_ROBOTS = ["ur5", "stanford_arm", "iiwa14"]


def assert_successes_verified(name, link, res, T, pos_tol, rot_tol, weights=None):
    q = np.asarray(res.q)
    for i in np.flatnonzero(np.asarray(res.success)):
        T_pin, T_i = pin_pose(name, link, q[i]), np.asarray(T[i])
        if weights is None or np.any(np.asarray(weights)[3:] > 0):
            assert np.linalg.norm(T_pin[:3, 3] - T_i[:3, 3]) <= pos_tol + 1e-12
        if weights is None:
            assert rotation_angle(T_pin[:3, :3].T @ T_i[:3, :3]) <= rot_tol + 1e-7


@pytest.mark.parametrize("name", NEWTON_ROBOTS)
def test_newton_raphson_solves_bundled_robot(name):
    robot, link, _, T = targets(name, seed=7, n=8)
    res = jaxkin.solve_ik(robot, T, link, method="newton", key=jax.random.PRNGKey(3))
    assert float(res.success.mean()) >= 7 / 8, float(res.success.mean())
    assert np.isfinite(np.asarray(res.q)).all()
    assert_successes_verified(name, link, res, T, 1e-6, 1e-5)


@pytest.mark.parametrize("name", GRADIENT_ROBOTS)
def test_gradient_method_with_lbfgs_solves_bundled_robot(name):
    robot, link, _, T = targets(name, seed=8, n=8)
    res = jaxkin.solve_ik(robot, T, link, method="gradient", pos_tol=1e-4, rot_tol=1e-3,
                          max_iters=100)
    assert float(res.success.mean()) >= 0.75, float(res.success.mean())
    assert_successes_verified(name, link, res, T, 1e-4, 1e-3)


def test_gradient_method_trades_pose_against_a_user_cost():
    """Position-only IK on the redundant Panda with a cost pulling q towards q_ref: the
    position is still reached and the cost is lower than the plain LM solution's."""
    robot, link, _, T = targets("panda", seed=9, n=8)
    q_ref = jnp.asarray(0.5 * (robot.lower + robot.upper))
    w = jnp.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])

    def cost(robot_, q):
        return 1e-4 * jnp.sum((q - q_ref) ** 2)

    plain = jaxkin.solve_ik(robot, T, link, weights=w)
    res = jaxkin.solve_ik(robot, T, link, method="gradient", weights=w, cost=cost,
                          q0=plain.q, restarts=1, pos_tol=1e-3, rot_tol=1.0, max_iters=200)
    assert bool(res.success.all())
    c_plain = jax.vmap(lambda q: cost(robot, q))(plain.q)
    c_res = jax.vmap(lambda q: cost(robot, q))(res.q)
    assert float(jnp.mean(c_res)) < float(jnp.mean(c_plain))


def test_gradient_method_out_of_iterations_returns_its_best_feasible_iterate():
    """From feasible starts, a cost that keeps the optimiser moving at max_iters: each
    element returns an iterate within the tolerances, no costlier than its start."""
    robot, link, q_true, T = targets("panda", seed=9, n=8)
    q_ref = jnp.asarray(robot.lower)

    def cost(robot_, q):
        return 1e-2 * jnp.sum((q - q_ref) ** 2)

    res = jaxkin.solve_ik(robot, T, link, method="gradient", cost=cost, q0=q_true, restarts=1,
                          pos_tol=1e-4, rot_tol=1e-3, max_iters=3)
    assert bool(res.success.all())
    assert_successes_verified("panda", link, res, T, 1e-4, 1e-3)
    c0 = jax.vmap(lambda q: cost(robot, q))(jnp.asarray(q_true))
    c1 = jax.vmap(lambda q: cost(robot, q))(res.q)
    assert bool(jnp.all(c1 <= c0 + 1e-12))


def test_position_only_and_free_tool_rotation_weights():
    robot, link, q_true, T = targets("panda", seed=10, n=8)
    # Position only: keep the positions, scramble the orientations.
    R = jaxkin.so3.sample_uniform(jax.random.PRNGKey(5), (8,), jnp.float64)
    T_pos = jnp.asarray(T).at[:, :3, :3].set(R)
    w_pos = jnp.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    res = jaxkin.solve_ik(robot, T_pos, link, weights=w_pos)
    assert float(res.success.mean()) >= 7 / 8
    assert_successes_verified("panda", link, res, T_pos, 1e-6, None, weights=w_pos)
    # Free rotation about the tool z axis: spin the targets about their own z.
    spin = jaxkin.so3.exp(jnp.array([0.0, 0.0, 1.3]))
    T_spin = jnp.asarray(T).at[:, :3, :3].set(T[:, :3, :3] @ spin)
    w_z = jnp.array([1.0, 1.0, 0.0, 1.0, 1.0, 1.0])
    res = jaxkin.solve_ik(robot, T_spin, link, weights=w_z)
    assert float(res.success.mean()) >= 7 / 8
    for i in np.flatnonzero(np.asarray(res.success)):
        T_pin = pin_pose("panda", link, np.asarray(res.q[i]))
        assert np.linalg.norm(T_pin[:3, 3] - np.asarray(T[i])[:3, 3]) < 1e-6
        # The tool z axes agree; the rotation about them is free.
        assert np.linalg.norm(T_pin[:3, 2] - np.asarray(T_spin[i])[:3, 2]) < 2e-5


def test_two_links_with_their_own_targets():
    robot = jaxkin.robots.two_arm_torso(dtype=jnp.float64)
    from tests.test_urdf import random_q

    q = random_q(robot, np.random.default_rng(11), 8)
    links = ["left_hand", "right_hand"]
    T = jaxkin.link_poses(robot, jnp.asarray(q), links)
    w = jnp.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    res = jaxkin.solve_ik(robot, T, links, weights=w)
    assert res.position_error.shape == (8, 2)
    assert float(res.success.mean()) >= 7 / 8
    for i in np.flatnonzero(np.asarray(res.success)):
        for k, link in enumerate(links):
            T_pin = pin_pose("two_arm_torso", link, np.asarray(res.q[i]))
            assert np.linalg.norm(T_pin[:3, 3] - np.asarray(T[i, k])[:3, 3]) < 1e-6


def test_q0_at_the_solution_returns_it():
    """q0 on the solutions: zero iterations, q0 back. The targets and options are those of the
    null-space test's plain solve below, so both run one compiled program."""
    robot, link, q_true, T = targets("panda", seed=12, n=8)
    res = jaxkin.solve_ik(robot, T, link, q0=q_true, restarts=1)
    assert bool(res.success.all())
    np.testing.assert_array_equal(np.asarray(res.iterations), 0)
    np.testing.assert_allclose(np.asarray(res.q), q_true, atol=1e-12)


def test_nullspace_centering_keeps_the_task_and_improves_the_secondary():
    robot, link, q_true, T = targets("panda", seed=12, n=8)
    base = jaxkin.solve_ik(robot, T, link, q0=q_true, restarts=1)
    res = jaxkin.solve_ik(robot, T, link, q0=q_true, restarts=1, nullspace="centering")
    assert bool(res.success.all()) and bool(base.success.all())
    assert_successes_verified("panda", link, res, T, 1e-6, 1e-5)
    mid, span = 0.5 * (robot.lower + robot.upper), robot.upper - robot.lower

    def h(q):
        return jnp.sum(((q - mid) / span) ** 2, axis=-1)

    assert np.all(np.asarray(h(res.q)) <= np.asarray(h(base.q)) + 1e-12)
    assert float(jnp.mean(h(res.q))) < 0.95 * float(jnp.mean(h(base.q)))
