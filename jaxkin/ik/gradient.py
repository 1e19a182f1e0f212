"""Gradient-based IK with any optax optimiser, for costs beyond the pose (STYLE.md section 7).

The objective of each element is 0.5 |W r(q)|^2 + cost(robot, q): the weighted pose residual of
`jaxkin.ik._problem` plus the caller's cost on one configuration (collision margins, joint
centring, a learned prior...). The optimiser state is per element (the optax `init` and
`update` are vmapped), so a target's iterates never depend on the others in the batch even for
optimisers that normalise by a global norm. After every update q is projected onto the limits
(`optax.projections.projection_box`; continuous joints wrap). Elements freeze once the pose
meets the tolerance and their step is below `pos_tol`; the loop stops when all are frozen or
after `max_iters`.

First-order methods need hundreds of iterations where Levenberg-Marquardt needs ten: use
method="lm" for pure pose targets and this method when the cost matters.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from jaxkin.ik import _problem as P

__all__ = ["default_optimizer", "gradient_loop"]


def default_optimizer(max_iters: int) -> optax.GradientTransformation:
    """Adam with a step decaying from 0.05 to 5e-5 rad over `max_iters` iterations."""
    return optax.adam(optax.exponential_decay(5e-2, max_iters, 1e-3, end_value=5e-5))


def gradient_loop(robot, target, links, q_init, weights, *, cost, optimizer, pos_tol, rot_tol,
                  max_iters):
    """Run the optax loop on a flattened batch: target (N, L, 4, 4), q_init (N, n)."""
    N, n = q_init.shape
    dtype = q_init.dtype
    lo, hi, wrap = P.limits(robot)
    opt = optimizer if optimizer is not None else default_optimizer(max_iters)
    w = weights[None]
    user = None if cost is None else jax.vmap(lambda q1: cost(robot, q1))

    def objective(q):  # sum over the batch of independent per-element objectives
        r = P.residual(P.poses(robot, q, links), target) * w
        total = 0.5 * jnp.sum(r * r)
        if user is not None:
            total = total + jnp.sum(user(q))
        return total, r

    grad = jax.grad(objective, has_aux=True)
    state0 = jax.vmap(opt.init)(q_init)
    box_lo = jnp.where(wrap, -jnp.inf, lo)
    box_hi = jnp.where(wrap, jnp.inf, hi)

    def converged(r):
        pos, rot = P.errors(r / jnp.where(w > 0, w, 1), weights[None])
        return jnp.all((pos <= pos_tol) & (rot <= rot_tol), axis=-1)

    def cond(s):
        it, _, _, done, _ = s
        return (it < max_iters) & ~jnp.all(done)

    def body(s):
        it, q, st, done, iters = s
        g, r = grad(q)
        g = jnp.nan_to_num(g)
        updates, st_new = jax.vmap(opt.update)(g, st, q)
        q_new = optax.projections.projection_box(optax.apply_updates(q, updates), box_lo,
                                                 box_hi)
        q_new = P.project(q_new, lo, hi, wrap)
        small = jnp.max(jnp.abs(q_new - q), axis=-1) < pos_tol
        stop = converged(r) & (small | (user is None))
        frozen = done | stop
        q = jnp.where(frozen[:, None], q, q_new)
        st = jax.tree_util.tree_map(
            lambda a, b: jnp.where(frozen.reshape((N,) + (1,) * (a.ndim - 1)), a, b), st,
            st_new)
        return it + 1, q, st, frozen, jnp.where(frozen, iters, iters + 1)

    init = (jnp.zeros((), jnp.int32), P.project(q_init, lo, hi, wrap), state0,
            jnp.zeros((N,), bool), jnp.zeros((N,), jnp.int32))
    _, q, _, _, iters = jax.lax.while_loop(cond, body, init)
    return q, iters
