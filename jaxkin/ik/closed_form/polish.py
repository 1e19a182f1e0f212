"""Closed-form branches polished on the actual robot: a fixed number of batched LM steps.

Internal to `jaxkin.ik.closed_form` (`analytic_ik` uses it for robots that are near, not
exactly on, a closed-form family, e.g. a calibrated UR5). The nominal family's solutions are
within millimetres of the actual ones, so Levenberg-Marquardt on the robot's own FK converges
quadratically from them: every branch of every target is one row of one (N, n) batch and all
rows take the same fixed number of steps (no per-element loop, no data-dependent exit).

Step (damping proportional to |r|^2 after Yamashita & Fukushima, which keeps the quadratic
rate near the solution without an accept/reject test):

    dq = -(J^T J + lambda I)^-1 J^T r,    lambda = 1e-2 |r|^2 + eps (mean(diag(J^T J)) + 1),

with r = -(w, p_t - p) the error twist at the link origin in world axes, w = vee(E - E^T)/2
= sin(angle) axis of E = R_t R^T, and J the world-aligned Jacobian: d r / d q = J to first
order in the angle, which is ~1e-3 rad at the start here and shrinks quadratically (this
skips the logarithm and the left Jacobian of `jaxkin.ik.problem`: a smaller program to
compile; w = 0 only at angle 0 or pi, and pi is unreachable from mrad starts). The eps term
keeps the system regular at singular configurations, and steps are capped at 0.5 (2-norm,
rad), so q stays finite on unreachable branches too. Both constants come from calibrated
UR5 / PUMA runs of 10 steps: the factor 1e-2 (against 1) recovers ~1% more of the generating
configurations in float64; the floor eps (against 1e2 eps) leaves 2-4x fewer float32
branches near singularities short of 1e-5, while 1e-2 eps gave non-finite float32 steps.

References:
    N. Yamashita, M. Fukushima, "On the rate of convergence of the Levenberg-Marquardt
    method", Computing Suppl. 15 (2001). Lynch & Park, Modern Robotics, section 6.2.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin.kinematics import tree
from jaxkin.lie._numerics import safe_sqrt

__all__ = ["pose_residual", "polish"]

MAX_STEP = 0.5  # rad (or m) per LM step, on the step's 2-norm
LAMBDA_SCALE = 1e-2  # lambda = LAMBDA_SCALE |r|^2 + FLOOR eps (mean diag + 1)
FLOOR = 1.0


def _rows(q: jax.Array, target: jax.Array):
    """q (..., k, n), target (..., 4, 4) -> rows (N, n) and targets (N, 1, 4, 4)."""
    n = q.shape[-1]
    T = jnp.broadcast_to(target[..., None, :, :], (*q.shape[:-1], 4, 4))
    return q.reshape(-1, n), T.reshape(-1, 1, 4, 4)


def polish(robot, q: jax.Array, target: jax.Array, link: int, iterations: int) -> jax.Array:
    """`iterations` damped Gauss-Newton (LM) steps from every q towards its target.

    Args:
        robot: the robot, leaves in q's dtype.
        q: (..., k, n) starting configurations (k branches per target).
        target: (..., 4, 4) poses of `link` in the robot's root frame.
        link: link index.
        iterations: number of steps (static).
    Returns:
        (..., k, n) polished configurations (not wrapped, not clipped to limits).
    """
    shape = q.shape
    x, T = _rows(q, target)
    n = shape[-1]
    eye = jnp.eye(n, dtype=q.dtype)
    floor = FLOOR * float(jnp.finfo(q.dtype).eps)

    R_t, p_t = T[:, 0, :3, :3], T[:, 0, :3, 3]

    def step(_, x):
        P, J = tree.transforms_and_jacobians(robot, x, (link,), "world_aligned")
        P, J = P[:, 0], J[:, 0]
        # Error twist at the link origin in world axes, negated: r = -(w, p_t - p) with
        # w = vee(E - E^T) / 2 = sin(angle) axis of E = R_t R^T (the angle is ~1e-3 here).
        E = jnp.einsum("bij,bkj->bik", R_t, P[:, :, :3])
        w = 0.5 * jnp.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0],
                             E[:, 1, 0] - E[:, 0, 1]], -1)  # fmt: skip
        r = -jnp.concatenate([w, p_t - P[:, :, 3]], -1)
        JtJ = jnp.einsum("bki,bkj->bij", J, J)
        g = jnp.einsum("bki,bk->bi", J, r)
        diag = jnp.trace(JtJ, axis1=-2, axis2=-1) / n
        lam = LAMBDA_SCALE * jnp.sum(r * r, axis=-1) + floor * (diag + 1.0)
        dx = jnp.linalg.solve(JtJ + lam[:, None, None] * eye, g[..., None])[..., 0]
        size_sq = jnp.sum(dx * dx, axis=-1, keepdims=True)
        big = size_sq > MAX_STEP * MAX_STEP
        scale = jnp.where(big, MAX_STEP / jnp.sqrt(jnp.where(big, size_sq, 1.0)), 1.0)
        return x - scale * dx

    x = jax.lax.fori_loop(0, iterations, step, x)
    return x.reshape(shape)


def pose_residual(robot, q: jax.Array, target: jax.Array, link: int) -> jax.Array:
    """Position (m) and rotation (rad) error of each q's FK pose against its target.

    The rotation error is the angle of R_target^T R(q), from |R(q) - R_target|_F =
    2 sqrt(2) sin(angle / 2) (no matrix logarithm: a few elementwise operations).

    Args:
        robot: the robot, leaves in q's dtype.
        q: (..., k, n) configurations; target: (..., 4, 4).
        link: link index.
    Returns:
        (..., k, 2): [|p(q) - p_target|, angle(R_target^T R(q))].
    """
    x, T = _rows(q, target)
    P = tree.transforms(robot, x, (link,), rows=3)[:, 0]
    T = T[:, 0]
    pos = safe_sqrt(jnp.sum((P[:, :, 3] - T[:, :3, 3]) ** 2, axis=-1))
    chord_sq = jnp.sum((P[:, :, :3] - T[:, :3, :3]) ** 2, axis=(-1, -2)) / 8.0
    rot = 2.0 * jnp.arcsin(safe_sqrt(jnp.clip(chord_sq, 0.0, 1.0)))
    return jnp.stack([pos, rot], -1).reshape(*q.shape[:-1], 2)
