"""Gradients of IK solutions (implicit differentiation) against finite differences of
re-solved IK in float64, on the non-redundant UR5 away from singularities."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxkin

ROBOT = jaxkin.robots.ur5(dtype=jnp.float64)
LINK = jaxkin.robots.end_effector(ROBOT)
Q_STAR = jnp.array([0.3, -0.8, 1.2, -0.5, 0.9, 0.4])
T_STAR = jaxkin.link_pose(ROBOT, Q_STAR, LINK)
KW = dict(q0=Q_STAR, restarts=1, pos_tol=1e-12, rot_tol=1e-12, max_iters=40)


def solve(T, robot=ROBOT):
    return jaxkin.solve_ik(robot, T, LINK, **KW).q


def tangent_targets(eps):
    """Target perturbations along se(3): T exp(eps xi_k) for the 6 basis twists."""
    basis = jnp.eye(6, dtype=jnp.float64)
    return T_STAR @ jaxkin.se3.exp(eps * basis)


def test_target_gradient_matches_finite_differences():
    # Derivative along each body twist direction: d q / d eps at eps = 0.
    jac = jax.jacfwd(lambda e: solve(T_STAR @ jaxkin.se3.exp(e)))(jnp.zeros(6))
    eps = 1e-6
    # One target per call: the single-target program of the FD steps below (robot parameters,
    # the optax loss) is compiled once for all of them; a vmap over the 6 would be another.
    plus = jnp.stack([solve(T) for T in tangent_targets(eps)])
    minus = jnp.stack([solve(T) for T in tangent_targets(-eps)])
    fd = ((plus - minus) / (2 * eps)).T
    np.testing.assert_allclose(np.asarray(jac), np.asarray(fd), atol=2e-6, rtol=1e-5)
    # For a non-redundant arm this is J_b^-1 (the body twist moves the tool).
    J_b = jaxkin.jacobian(ROBOT, Q_STAR, LINK, "body")
    np.testing.assert_allclose(np.asarray(jac), np.linalg.inv(np.asarray(J_b)), atol=1e-7)


def test_forward_and_reverse_modes_agree():
    f = lambda e: solve(T_STAR @ jaxkin.se3.exp(e))  # noqa: E731
    np.testing.assert_allclose(np.asarray(jax.jacrev(f)(jnp.zeros(6))),
                               np.asarray(jax.jacfwd(f)(jnp.zeros(6))), atol=1e-10)


def test_gradient_with_respect_to_robot_parameters():
    """Perturb the placement of the last joint along x: the IK answer moves as FD says."""
    def with_offset(d):
        Tpj = ROBOT.T_parent_joint.at[-1, 0, 3].add(d)
        return solve(T_STAR, ROBOT.replace(T_parent_joint=Tpj))

    g = jax.jacfwd(with_offset)(0.0)
    eps = 1e-6
    fd = (with_offset(eps) - with_offset(-eps)) / (2 * eps)
    np.testing.assert_allclose(np.asarray(g), np.asarray(fd), atol=2e-6)
    gr = jax.grad(lambda d: jnp.sum(with_offset(d) ** 2))(0.0)
    np.testing.assert_allclose(float(gr), float(2 * jnp.dot(with_offset(0.0), g)), rtol=1e-8)


def test_learning_through_ik_with_optax():
    """Move a target so that the IK solution's elbow angle reaches a goal: the loss on q is
    minimised by optax through the implicit gradient of solve_ik."""
    goal = 1.5

    def loss(xi):
        q = solve(T_STAR @ jaxkin.se3.exp(xi))
        return (q[2] - goal) ** 2

    opt = optax.adam(2e-2)
    xi = jnp.zeros(6)
    st = opt.init(xi)
    step = jax.jit(lambda xi, st: _step(loss, opt, xi, st))
    l0 = float(loss(xi))
    with jax.numpy_dtype_promotion("standard"):  # optax mixes Python floats and int32 counts
        for _ in range(60):
            xi, st, _ = step(xi, st)
    assert np.isfinite(float(loss(xi))) and float(loss(xi)) < 0.05 * l0


def _step(loss, opt, xi, st):
    val, g = jax.value_and_grad(loss)(xi)
    upd, st = opt.update(g, st)
    return optax.apply_updates(xi, upd), st, val


def test_gradient_is_finite_at_a_singular_and_redundant_solution():
    panda = jaxkin.robots.panda(dtype=jnp.float64)
    link = jaxkin.robots.end_effector(panda)
    q = jnp.zeros(7).at[3].set(-0.1)  # nearly straight elbow, redundant arm
    T = jaxkin.link_pose(panda, q, link)
    f = lambda e: jaxkin.solve_ik(panda, T @ jaxkin.se3.exp(e), link, q0=q, restarts=1).q  # noqa: E731
    jac = jax.jacfwd(f)(jnp.zeros(6))
    assert np.isfinite(np.asarray(jac)).all()
