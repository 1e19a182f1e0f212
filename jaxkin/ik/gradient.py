"""Gradient-based IK with any optax optimiser, for costs beyond the pose (STYLE.md section 7).

The objective of each element is 0.5 |W r(q)|^2 + cost(robot, q): the weighted pose residual of
`jaxkin.ik.problem` plus the caller's cost on one configuration (collision margins, joint
centring, a learned prior...). The optimiser state is per element (the optax `init` and
`update` are vmapped), so a target's iterates never depend on the others in the batch even for
optimisers that normalise by a global norm. After every update q is projected onto the limits
(`optax.projections.projection_box`; continuous joints wrap). Elements freeze once the pose
meets the tolerance and their step is below `pos_tol`; the loop stops when all are frozen or
after `max_iters`. An element still moving at `max_iters` (a cost whose pull the line search
keeps trading against the pose) returns the iterate of lowest objective among those that met
the tolerance, if any did, so that a feasible start is never returned worse than it was.

First-order methods need hundreds of iterations where Levenberg-Marquardt needs ten: use
method="lm" for pure pose targets and this method when the cost matters.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from jaxkin.ik import problem as P

if TYPE_CHECKING:
    import optax

__all__ = ["default_optimizer", "gradient_loop"]


def default_optimizer() -> optax.GradientTransformation:
    """L-BFGS with optax's zoom line search: curvature-aware, so it reaches pose tolerances
    on the ill-conditioned pose residual where Adam stalls at millimetres."""
    import optax  # here, not at import: only this method needs it (0.12 s of every CLI run)

    return optax.lbfgs()


def _needs_value(opt) -> bool:
    """optax optimisers with a line search take value, grad and value_fn in update."""
    import optax

    return isinstance(opt, optax.GradientTransformationExtraArgs)


def gradient_loop(robot, target, links, q_init, weights, *, cost, optimizer, pos_tol, rot_tol,
                  max_iters, mask=None):
    """Run the optax loop on a flattened batch: target (N, L, 4, 4), q_init (N, n).

    With a joint `mask` (n,) (True: solved for), the other coordinates keep their values in
    q_init exactly (their gradients are zeroed and their updates discarded).
    """
    import optax

    N, n = q_init.shape
    lo, hi, wrap = P.limits(robot)
    opt = optimizer if optimizer is not None else default_optimizer()
    extra = _needs_value(opt)

    def objective(q1, tgt1):  # one element: q1 (n,), tgt1 (L, 4, 4)
        r = P.residual(P.poses(robot, q1[None], links), tgt1[None])[0] * weights
        total = 0.5 * jnp.sum(r * r)
        if cost is not None:
            total = total + cost(robot, q1)
        return total

    value_and_grad = jax.vmap(jax.value_and_grad(objective))

    def update(g, st, q1, tgt1, v):
        if extra:
            return opt.update(g, st, q1, value=v, grad=g,
                              value_fn=lambda x: objective(x, tgt1))
        return opt.update(g, st, q1)

    update = jax.vmap(_standard_promotion(update))
    state0 = jax.vmap(_standard_promotion(opt.init))(q_init)
    box_lo = jnp.where(wrap, -jnp.inf, lo)
    box_hi = jnp.where(wrap, jnp.inf, hi)

    def converged(q):
        r = P.residual(P.poses(robot, q, links), target)
        pos, rot = P.errors(r, weights[None])
        return jnp.all((pos <= pos_tol) & (rot <= rot_tol), axis=-1)

    def cond(s):
        it, _, _, done, _, _ = s
        return (it < max_iters) & ~jnp.all(done)

    def body(s):
        it, q, st, done, iters, (q_ok, v_ok) = s
        v, g = value_and_grad(q, target)
        ok = converged(q)
        better = ok & (v < v_ok)
        q_ok, v_ok = jnp.where(better[:, None], q, q_ok), jnp.where(better, v, v_ok)
        g = jnp.nan_to_num(g)
        if mask is not None:
            g = jnp.where(jnp.asarray(mask), g, 0.0)
        updates, st_new = update(g, st, q, target, v)
        q_new = optax.projections.projection_box(optax.apply_updates(q, updates), box_lo,
                                                 box_hi)
        q_new = P.project(q_new, lo, hi, wrap)
        if mask is not None:
            q_new = jnp.where(jnp.asarray(mask), q_new, q)
        small = jnp.max(jnp.abs(q_new - q), axis=-1) < jnp.min(jnp.asarray(pos_tol))
        stop = ok & (small | (cost is None))
        frozen = done | stop
        q = jnp.where(frozen[:, None], q, q_new)
        st = jax.tree_util.tree_map(
            lambda a, b: jnp.where(frozen.reshape((N,) + (1,) * (a.ndim - 1)), a, b), st,
            st_new)
        return it + 1, q, st, frozen, jnp.where(frozen, iters, iters + 1), (q_ok, v_ok)

    q_start = P.project(q_init, lo, hi, wrap)
    if mask is not None:
        q_start = jnp.where(jnp.asarray(mask), q_start, q_init)
    best = (q_start, jnp.full((N,), jnp.inf, q_start.dtype))
    init = (jnp.zeros((), jnp.int32), q_start, state0,
            jnp.zeros((N,), bool), jnp.zeros((N,), jnp.int32), best)
    _, q, _, done, iters, (q_ok, v_ok) = jax.lax.while_loop(cond, body, init)
    # An element that ran out of iterations returns its lowest-objective iterate within the
    # tolerances if it visited one (q_init itself, say), not the last iterate.
    return jnp.where((~done & jnp.isfinite(v_ok))[:, None], q_ok, q), iters


def _standard_promotion(fn):
    """optax mixes Python floats with int32 step counts, which jax's strict dtype promotion
    rejects; run its calls under the standard rule whatever the caller's setting."""
    def wrapped(*args, **kwargs):
        with jax.numpy_dtype_promotion("standard"):
            return fn(*args, **kwargs)
    return wrapped
