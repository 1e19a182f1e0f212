"""Gradients of IK solutions by implicit differentiation at the solution.

At a solution q* of the weighted least-squares problem min_q 0.5 |W r(q, x)|^2, with x the
targets and the robot's parameters, the optimality condition is F(q*, x) = J^T W^2 r = 0 with
J = dr/dq. Differentiating it, and dropping the terms that carry r (zero at an exact
solution),

    (J^T W^2 J) dq = -J^T W^2 (dr/dx) dx,

so dq/dx needs one linear solve with the Gauss-Newton matrix, not a backward pass through the
iterations. A small damping (1e3 eps times the mean squared entry of W J) keeps the solve
finite for redundant arms (it picks the minimum-norm tangent) and near singularities.
Coordinates resting on a joint limit are held there: their tangent is zero and their columns
leave J (the active set of the bound constraints).

Held coordinates (a joint mask, `solve_ik(active=...)`) have zero tangent likewise.

`attach(links, mask, robot, target, weights, q_star)` returns q_star unchanged with this
derivative;
it is a `jax.custom_jvp`, so both forward (jvp, jacfwd) and reverse (grad, vjp) modes work.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxkin.ik import linalg
from jaxkin.ik import problem as P

__all__ = ["attach"]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def attach(links, mask, robot, target, weights, q_star):
    """q_star (N, n), the IK solution for target (N, L, 4, 4), with implicit derivatives;
    `mask` (n,) static tuple of bools (True: solved for) or None."""
    del robot, target, weights
    return q_star


@attach.defjvp
def _attach_jvp(links, mask, primals, tangents):
    robot, target, weights, q_star = primals
    d_robot, d_target, _, _ = tangents
    N, n = q_star.shape
    dtype = q_star.dtype
    w = weights[None]  # (1, L, 6)
    m = 6 * len(links)

    def weighted_residual(robot_, target_):
        return (P.residual(P.poses(robot_, q_star, links), target_) * w).reshape(N, m)

    _, dr = jax.jvp(weighted_residual, (robot, target), (d_robot, d_target))
    _, J = P.residual_and_jacobian(robot, q_star, target, links)
    J = (J * w[..., None]).reshape(N, m, n)
    lo, hi, wrap = P.limits(robot)
    margin = 10 * jnp.finfo(dtype).eps * (1 + jnp.abs(q_star))
    active = ~wrap & ((q_star <= lo + margin) | (q_star >= hi - margin))
    if mask is not None:
        active = active | ~jnp.asarray(mask)
    J = J * (~active)[:, None, :].astype(dtype)
    scale = jnp.sum(J * J, axis=(-1, -2)) / n
    lam = (1e3 * jnp.finfo(dtype).eps * scale + jnp.finfo(dtype).tiny).astype(dtype)
    dq = linalg.damped_step(J, dr, lam)  # -(J^T J + lam I)^-1 J^T dr
    dq = dq * (~active).astype(dtype)
    return q_star, dq
