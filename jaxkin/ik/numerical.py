"""Batched Newton-type IK loops: Levenberg-Marquardt (default) and Newton-Raphson (MR 6.2).

Both run as one `lax.while_loop` over the whole flattened batch (targets x restarts), never as
a vmapped while_loop, and every element carries its own state:

* an element that meets the tolerance is frozen: its q stops changing and its cost no longer
  enters any decision, so a target's answer never depends on the others in the batch;
* the loop stops when every element is frozen or after `max_iters` iterations, so the shared
  iteration count (the slowest element) is the only coupling: a batch costs
  (iterations of its slowest element) x (batch size) evaluations of FK and the Jacobian;
* an element that stalls (no convergence within `attempt_iters` iterations of its current
  seed, or damping at its ceiling) is re-seeded in place, from its next nearest-pose candidate
  while they last and then from uniform samples within the limits; the best configuration it
  has visited is kept.

Joint limits: a coordinate resting on a bound whose descent direction points out of the box
leaves the step (the active set), so the other joints compensate instead of the clip stalling
the element, and every step is followed by the projection onto the limits (clip; continuous
joints wrap to (-pi, pi]), so all iterates, and the result, are within limits. With a
null-space objective, secondary steps are taken only from configurations that meet the task,
alternating with task steps that remove their second-order drift. Each iteration costs one
FK + Jacobian evaluation and one small SPD solve per element.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxkin.ik import linalg
from jaxkin.ik import problem as P
from jaxkin.kinematics import tree
from jaxkin.lie import se3
from jaxkin.lie._numerics import is_float64
from jaxkin.model.robot import Robot

# Damping schedule of Levenberg-Marquardt: initial value, factor on success / on failure.
LAM0, LAM_DOWN, LAM_UP, LAM_COST = 1e-2, 0.3, 4.0, 2.0
# Largest null-space step per iteration (rad): keeps the primary task's drift second order.
NULLSPACE_MAX_STEP = 0.05


class _Eval(NamedTuple):
    r: jax.Array      # (N, L, 6) target-frame residual
    J: jax.Array      # (N, L, 6, n) its Jacobian (method-specific for Newton-Raphson)
    step_r: jax.Array  # (N, L, 6) the error the method's step drives to zero


class _State(NamedTuple):
    it: jax.Array
    key: jax.Array
    q: jax.Array
    ev: _Eval
    cost: jax.Array
    lam: jax.Array
    done: jax.Array
    conv: jax.Array
    attempt: jax.Array
    reseeds: jax.Array
    iters: jax.Array
    best_q: jax.Array
    best_cost: jax.Array
    best_r: jax.Array
    best_J: jax.Array


def _cost(r, w):
    rw = r * w
    return 0.5 * jnp.sum(rw * rw, axis=(-1, -2))


def _evaluate(robot, q, target, links, method):
    if method == "lm":
        r, J = P.residual_and_jacobian(robot, q, target, links)
        return _Eval(r, J, r)
    # Newton-Raphson, MR 6.2: body twist V_b = log(T_sb^-1 T_sd) and the body Jacobian J_b.
    T4, J_b = tree.transforms_and_jacobians(robot, q, links, "body", rows=4)
    V_b = se3.log(se3.inverse(T4) @ target)
    # The step drives V_b to zero: d(-V_b)/dq ~ J_b near the target, so the error is -V_b.
    return _Eval(P.residual(T4[..., :3, :], target), J_b, -V_b)


def _converged(r, weights, pos_tol, rot_tol):
    pos, rot = P.errors(r, weights)
    return jnp.all((pos <= pos_tol) & (rot <= rot_tol), axis=-1)


def newton_loop(
    robot: Robot,
    target: jax.Array,
    links: tuple[int, ...],
    q_init: jax.Array,
    weights: jax.Array,
    key: jax.Array,
    *,
    method: str,
    pos_tol: float,
    rot_tol: float,
    max_iters: int,
    attempt_iters: int | jax.Array,
    nullspace=None,  # (value, gradient) of a secondary cost on (N, n) batches
    nullspace_gain: float = 5.0,
    candidates: jax.Array | None = None,
    mask: tuple[bool, ...] | None = None,
    reseed: bool | jax.Array = True,
):
    """Run LM or NR on a flattened batch: target (N, L, 4, 4), q_init (N, n).

    Re-seeds take `candidates` (N, S, n) in order while they last, then uniform samples.
    With a joint `mask` (n,) (True: solved for), the other coordinates keep their values in
    q_init exactly: their Jacobian columns and steps are zero and re-seeds leave them alone.
    `attempt_iters` and `reseed` (False: an element never leaves its seed's basin, as a path
    step needs) may be traced, so one compiled loop serves both.

    Returns q (N, n), iterations (N,) int32, the residual (N, L, 6) at q and the method's
    Jacobian there (N, L, 6, n): of the residual for LM, the body Jacobian for NR.
    """
    dtype = q_init.dtype
    N, n = q_init.shape
    L = len(links)
    lo, hi, wrap = P.limits(robot)
    w = weights[None]  # (1, L, 6)
    m = 6 * L
    f64 = is_float64(dtype)
    lam_min, lam_max = jnp.asarray(1e-9 if f64 else 1e-6, dtype), jnp.asarray(1e4, dtype)
    pinv_eps = jnp.asarray(1e-12 if f64 else 1e-7, dtype)
    on = None if mask is None else jnp.asarray(mask)
    reseed_on = jnp.asarray(reseed)

    def evaluate(q):
        return _evaluate(robot, q, target, links, method)

    def step(state: _State):
        ev = state.ev
        Jw = (ev.J * w[..., None]).reshape(N, m, n)
        rw = (ev.step_r * w).reshape(N, m)
        # Active set of the bounds: a coordinate on a limit whose descent direction points out
        # of the box leaves the step, so the others compensate instead of stalling the clip.
        g = linalg.rmatvec(Jw, rw)  # gradient of the cost
        active = ~wrap & (((state.q <= lo) & (g > 0)) | ((state.q >= hi) & (g < 0)))
        if on is not None:  # held joints leave the problem
            active = active | ~on
        Jw = Jw * (~active)[:, None, :].astype(dtype)
        if method == "lm":
            lam = state.lam * (1.0 + LAM_COST * state.cost)  # scale-aware: larger far from target
            dq = linalg.damped_step(Jw, rw, lam)
        else:
            dq = linalg.damped_step(Jw, rw, jnp.full((N,), pinv_eps, dtype))
        if nullspace is not None and m < n:
            # Null-space steps only from configurations that meet the task; the next step is
            # then a plain one that removes their second-order drift from the task.
            grad_h = nullspace[1](state.q)
            dq_ns = -nullspace_gain * linalg.nullspace_apply(Jw, grad_h, pinv_eps)
            big = jnp.max(jnp.abs(dq_ns), axis=-1, keepdims=True)
            dq_ns = dq_ns * jnp.minimum(1.0, NULLSPACE_MAX_STEP / jnp.maximum(big, 1e-30))
            dq = dq + jnp.where(state.conv[:, None], dq_ns, 0.0)
            if on is not None:
                dq = jnp.where(on, dq, 0.0)
            return dq, jnp.where(state.conv, jnp.max(jnp.abs(dq_ns), axis=-1), jnp.inf)
        return dq, None

    # The first iteration only evaluates the seeds (a zero step from a zero Jacobian), so the
    # FK + Jacobian program is traced once, inside the loop body.
    ev0 = jax.eval_shape(evaluate, q_init)
    ev0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), ev0)
    inf = jnp.full((N,), jnp.inf, dtype)
    state = _State(
        it=jnp.zeros((), jnp.int32),
        key=key,
        q=q_init,
        ev=ev0,
        cost=inf,
        lam=jnp.full((N,), LAM0, dtype),
        done=jnp.zeros((N,), bool),
        conv=jnp.zeros((N,), bool),
        attempt=jnp.zeros((N,), jnp.int32),
        reseeds=jnp.zeros((N,), jnp.int32),
        iters=jnp.zeros((N,), jnp.int32),
        best_q=q_init,
        best_cost=inf,
        best_r=ev0.r,
        best_J=ev0.J,
    )

    def cond(s: _State):
        return (s.it < max_iters) & ~jnp.all(s.done)

    def body(s: _State):
        key, sub = jax.random.split(s.key)
        reseed = (reseed_on & ~s.done & ~s.conv
                  & ((s.attempt >= attempt_iters) | (s.lam >= lam_max)))
        dq, ns_step = step(s)
        q_step = P.project(s.q + dq, lo, hi, wrap)
        q_rand = P.sample(sub, (N,), lo, hi, dtype)
        if candidates is not None:
            S = candidates.shape[1]
            pick = jnp.take_along_axis(
                candidates, jnp.minimum(s.reseeds, S - 1)[:, None, None], axis=1)[:, 0]
            q_rand = jnp.where((s.reseeds < S)[:, None], pick, q_rand)
        if on is not None:  # re-seeds keep the held coordinates, the steps never move them
            q_rand = jnp.where(on, q_rand, s.q)
            q_step = jnp.where(on, q_step, s.q)
        first = s.it == 0
        q_cand = jnp.where(first, s.q, jnp.where(reseed[:, None], q_rand, q_step))
        ev = evaluate(q_cand)
        cost = _cost(ev.r, w)
        conv = _converged(ev.r, weights, pos_tol, rot_tol)
        if method == "lm":
            better = (cost < s.cost) | conv
            if nullspace is not None:  # null-space steps leave the tolerance to second order;
                better = better | s.conv  # the next step's primary part corrects it
        else:
            better = jnp.ones((N,), bool)
        accept = (better | reseed | first) & ~s.done
        sel = accept[:, None]
        q = jnp.where(sel, q_cand, s.q)
        ev = jax.tree_util.tree_map(
            lambda a, b: jnp.where(accept.reshape((N,) + (1,) * (a.ndim - 1)), a, b), ev, s.ev)
        cost_now = jnp.where(accept, cost, s.cost)
        lam = jnp.where(reseed | first, LAM0,
                        jnp.where(better, s.lam * LAM_DOWN, s.lam * LAM_UP))
        lam = jnp.clip(lam, lam_min, lam_max).astype(dtype)
        conv_now = jnp.where(accept, conv, s.conv)
        if ns_step is None:  # no secondary objective, or no null space to move in
            done = s.done | conv_now
        else:  # keep moving in the null space until the secondary step is small
            done = s.done | (conv_now & (ns_step < 10 * pos_tol))
        if nullspace is None:
            score = jnp.where(conv_now, -1.0, cost_now).astype(dtype)
            improve = (score < s.best_cost) | conv_now
        else:  # among configurations that meet the task, keep the lowest secondary cost
            h = nullspace[0](q)
            score = jnp.where(conv_now, -2.0 + jax.nn.sigmoid(h), cost_now).astype(dtype)
            improve = score < s.best_cost
        best_q = jnp.where(improve[:, None], q, s.best_q)
        best_cost = jnp.where(improve, score, s.best_cost)
        best_r = jnp.where(improve[:, None, None], ev.r, s.best_r)
        best_J = jnp.where(improve[:, None, None, None], ev.J, s.best_J)
        attempt = jnp.where(reseed, 0, s.attempt + 1)
        reseeds = s.reseeds + reseed.astype(jnp.int32)
        iters = jnp.where(s.done | first, s.iters, s.iters + 1)
        return _State(s.it + 1, key, q, ev, cost_now, lam, done, conv_now, attempt, reseeds,
                      iters, best_q, best_cost, best_r, best_J)

    out = jax.lax.while_loop(cond, body, state)
    return out.best_q, out.iters, out.best_r, out.best_J
