"""Batched Newton-type IK loops: Levenberg-Marquardt (default) and Newton-Raphson (MR 6.2).

Both run as one `lax.while_loop` over the whole flattened batch (targets x restarts), never as
a vmapped while_loop, and every element carries its own state. The batch is a queue worked
through a fixed number of slots (all elements for batches up to `MIN_SLOTS`, a quarter of the
batch above; `default_slots`):

* an element that meets the tolerance, or has spent its `max_iters` iterations, writes its
  best configuration back and hands its slot to the next element of the queue, so converged
  elements stop costing: a batch costs about (sum of its elements' iterations) / slots loop
  iterations, not max_iters x batch size. The loop ends when the last element finishes;
* an element's answer depends only on its own target, seed and re-seed candidates (uniform
  re-seeds are drawn per element and re-seed count), never on the rest of the batch;
* an element that stalls (no convergence within `attempt_iters` iterations of its current
  seed, or damping at its ceiling) is re-seeded in place, from its next nearest-pose candidate
  while they last and then from uniform samples within the limits; the best configuration it
  has visited is kept;
* with several devices, each device's part of the batch is its own queue (`queues`), so a
  batch sharded over them is never gathered across devices; only the loop's stop test is
  reduced over the batch.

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
# Batches up to this many targets give each a slot; no queue has fewer than SMALL_SLOTS
# (see `default_slots`).
MIN_SLOTS, SMALL_SLOTS = 256, 32
# Largest null-space step per iteration (rad): keeps the primary task's drift second order.
NULLSPACE_MAX_STEP = 0.05


class _Eval(NamedTuple):
    r: jax.Array      # (N, L, 6) target-frame residual
    J: jax.Array      # (N, L, 6, n) its Jacobian (method-specific for Newton-Raphson)
    step_r: jax.Array  # (N, L, 6) the error the method's step drives to zero


class _State(NamedTuple):
    it: jax.Array        # loop iterations so far
    pending: jax.Array   # (N,) elements not yet given a slot
    failed: jax.Array    # (N,) elements finished without converging
    solved: jax.Array    # (N,) elements finished converged
    elem: jax.Array      # (C,) the element each slot works on (N: empty)
    fresh: jax.Array     # (C,) the slot's seed is not evaluated yet
    target: jax.Array    # (C, L, 4, 4) the slots' targets
    cand: jax.Array | None  # (C, S, n) their re-seed candidates
    q: jax.Array
    ev: _Eval
    cost: jax.Array
    lam: jax.Array
    done: jax.Array
    conv: jax.Array
    attempt: jax.Array
    reseeds: jax.Array
    age: jax.Array       # (C,) evaluations spent on the slot's element (its budget: max_iters)
    iters: jax.Array
    best_q: jax.Array
    best_cost: jax.Array
    best_r: jax.Array
    best_J: jax.Array
    out: tuple           # (q (N, n), iterations (N,), r (N, L, 6), J (N, L, 6, n)) written back


def default_slots(N: int, group: int = 1) -> int:
    """Slots of one queue of N elements in groups of `group` alternative seeds per target:
    one per group up to MIN_SLOTS groups, else a quarter of the groups; at least
    SMALL_SLOTS (small batches: extra slots cost next to nothing there, and run a target's
    seeds side by side) and never more than N.

    Fewer slots than elements cost a longer loop (each slot works through its share of the
    queue) but less work per iteration; a quarter balanced the two on the 7-DOF arms of the
    benchmark, where most targets converge in 5-30 iterations and a few take the whole
    budget.
    """
    G = max(1, N // group)
    C = G if G <= MIN_SLOTS else max(MIN_SLOTS, G // 4)
    return min(N, max(C, SMALL_SLOTS))


def queues(N: int, group: int = 1) -> int:
    """Independent queues for a batch of N: one per device when the batch splits evenly over
    them in whole groups."""
    D = jax.device_count()
    return D if D > 1 and N % D == 0 and (N // D) % group == 0 else 1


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
    pos_tol: float | jax.Array,
    rot_tol: float | jax.Array,
    max_iters: int,
    attempt_iters: int | jax.Array,
    nullspace=None,  # (value, gradient) of a secondary cost on (N, n) batches
    nullspace_gain: float = 5.0,
    candidates: jax.Array | None = None,
    mask: tuple[bool, ...] | None = None,
    reseed: bool | jax.Array = True,
    slots: int | None = None,
    group: int = 1,
    sequential: bool = False,
    skip: jax.Array | None = None,
):
    """Run LM or NR on a flattened batch: target (N, L, 4, 4), q_init (N, n).

    Re-seeds take `candidates` (N, S, n) in order while they last, then uniform samples.
    With a joint `mask` (n,) (True: solved for), the other coordinates keep their values in
    q_init exactly: their Jacobian columns and steps are zero and re-seeds leave them alone.
    `attempt_iters` and `reseed` (False: an element never leaves its seed's basin, as a path
    step needs) may be traced, so one compiled loop serves both. `slots` (default
    `default_slots`) sets the slots of each queue; slots = N runs every element side by side.
    Elements come in consecutive groups of `group` alternative seeds of one target; with
    `sequential`, the seeds of a group are tried in order: seed k + 1 is due once seed k
    has finished without converging, later seeds start early only on slots nothing due can
    use, and seeds after a converged one stop or never start (they come back with their
    initial q and a residual of 1e3). The group's answer is then its first converged seed,
    whatever the schedule, which is what the caller should pick. Elements marked in `skip`
    (N,) never start (the later seeds of a target known to be out of reach).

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

    def evaluate(q, tgt):
        return _evaluate(robot, q, tgt, links, method)

    def step(state: _State):
        ev = state.ev
        k = state.q.shape[0]  # the slots
        Jw = (ev.J * w[..., None]).reshape(k, m, n)
        rw = (ev.step_r * w).reshape(k, m)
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
            dq = linalg.damped_step(Jw, rw, jnp.full((k,), pinv_eps, dtype))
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

    def queue(target, q_init, candidates, skip, offset):
        """One queue of elements (N, ...) through C slots; element i is number offset + i."""
        N = target.shape[0]
        # A slot's first iteration only evaluates its seed (the step from the previous element's
        # state is discarded), so the FK + Jacobian program is traced once, inside the loop body.
        C = default_slots(N, group) if slots is None else max(1, min(int(slots), N))
        ev0 = jax.eval_shape(evaluate, q_init[:C], target[:C])
        ev0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), ev0)
        inf = jnp.full((C,), jnp.inf, dtype)
        zeros_i = jnp.zeros((C,), jnp.int32)
        big = jnp.asarray(1e3, dtype)  # residual of elements never run: finite, never a success
        out0 = (q_init, jnp.zeros((N,), jnp.int32), jnp.full((N, *ev0.r.shape[1:]), big),
                jnp.zeros((N, *ev0.J.shape[1:]), dtype))
        empty = jnp.full((C,), N, jnp.int32)
        state = _State(
            it=jnp.zeros((), jnp.int32),
            pending=jnp.ones((N,), bool) if skip is None else ~skip,
            failed=jnp.zeros((N,), bool), solved=jnp.zeros((N,), bool), elem=empty,
            fresh=jnp.zeros((C,), bool),
            target=target[:C], cand=None if candidates is None else candidates[:C],
            q=q_init[:C], ev=ev0, cost=inf, lam=jnp.full((C,), LAM0, dtype),
            done=jnp.ones((C,), bool), conv=jnp.zeros((C,), bool), attempt=zeros_i,
            reseeds=zeros_i, age=zeros_i, iters=zeros_i, best_q=q_init[:C], best_cost=inf,
            best_r=ev0.r, best_J=ev0.J, out=out0)
        first_of_group = jnp.arange(N) % group == 0
        # Every element takes at most max_iters iterations of one slot and waits at most for
        # the group before it, so this bound is never what stops the loop; it only makes the
        # trip count finite by construction.
        cap = (-(-N // C) + group) * max_iters

        def cond(s: _State):
            return (s.it < cap) & jnp.any(s.elem < N)

        def after_converged(solved):
            """(N,) bool: an earlier seed of the element's group has converged."""
            g = solved.reshape(-1, group).astype(jnp.int32)
            return ((jnp.cumsum(g, axis=1) - g) > 0).reshape(N)

        def hand_out(s: _State) -> _State:
            """Finished elements write their best back; free slots take the next ready
            elements (in index order) and start fresh on their seeds."""
            live = s.elem < N
            back = jnp.where(live & s.done, s.elem, N)  # N: dropped
            out = tuple(o.at[back].set(v, mode="drop") for o, v in
                        zip(s.out, (s.best_q, s.iters, s.best_r, s.best_J), strict=True))
            failed = s.failed.at[jnp.where(live & s.done & ~s.conv, s.elem, N)].set(
                True, mode="drop")
            solved = s.solved.at[jnp.where(live & s.done & s.conv, s.elem, N)].set(
                True, mode="drop")
            free = s.done | ~live
            rank = jnp.cumsum(free.astype(jnp.int32))    # (C,) 1-based rank among free slots
            if sequential:
                # Seed k + 1 of a group is due once seed k failed; seeds after a converged one
                # are never needed. Slots that no due seed can use start later seeds early
                # (in index order), which changes only when, not what, is computed: the
                # answer is the first converged seed, or the best of all when none converges.
                after = after_converged(solved)
                due = s.pending & ~after & (first_of_group | jnp.roll(failed, 1))
                early = s.pending & ~after & ~due
                n_due = jnp.cumsum(due.astype(jnp.int32))
                n_early = jnp.cumsum(early.astype(jnp.int32))
                rank2 = rank - n_due[-1]
                new = jnp.where(rank <= n_due[-1],
                                jnp.searchsorted(n_due, rank, side="left"),
                                jnp.searchsorted(n_early, rank2, side="left"))
                take = free & (rank <= n_due[-1] + n_early[-1])
            else:
                count = jnp.cumsum(s.pending.astype(jnp.int32))
                new = jnp.searchsorted(count, rank, side="left")
                take = free & (rank <= count[-1])
            new = jnp.minimum(new, N - 1).astype(jnp.int32)
            pending = s.pending.at[jnp.where(take, new, N)].set(False, mode="drop")

            def refill(fresh_value, kept):
                m = take.reshape((C,) + (1,) * (kept.ndim - 1))
                return jnp.where(m, fresh_value, kept)

            q_in = q_init[new]
            zero = jnp.zeros((C,), jnp.int32)
            return s._replace(
                pending=pending, failed=failed, solved=solved,
                elem=jnp.where(take, new, jnp.where(free, N, s.elem)).astype(jnp.int32),
                fresh=take, target=refill(target[new], s.target),
                cand=None if s.cand is None else refill(candidates[new], s.cand),
                q=refill(q_in, s.q), cost=refill(jnp.inf, s.cost), lam=refill(LAM0, s.lam),
                done=jnp.where(take, False, free), conv=refill(False, s.conv),
                attempt=refill(zero, s.attempt), reseeds=refill(zero, s.reseeds),
                age=refill(zero, s.age), iters=refill(zero, s.iters),
                best_q=refill(q_in, s.best_q), best_cost=refill(jnp.inf, s.best_cost), out=out)

        def uniform_reseeds(elem, reseeds):
            """(C, n) uniform samples, drawn per element and re-seed count (not per slot or
            iteration), so an element's answer does not depend on the rest of the batch."""
            def one(e, k):
                sub = jax.random.fold_in(jax.random.fold_in(key, e + offset), k)
                return P.sample(sub, (), lo, hi, dtype)
            return jax.vmap(one)(elem, reseeds)

        def work(s: _State) -> _State:
            reseed = (reseed_on & ~s.done & ~s.conv & ~s.fresh
                      & ((s.attempt >= attempt_iters) | (s.lam >= lam_max)))
            dq, ns_step = step(s)
            q_step = P.project(s.q + dq, lo, hi, wrap)
            q_rand = uniform_reseeds(s.elem, s.reseeds)
            if s.cand is not None:
                S = s.cand.shape[1]
                pick = jnp.take_along_axis(
                    s.cand, jnp.minimum(s.reseeds, S - 1)[:, None, None], axis=1)[:, 0]
                q_rand = jnp.where((s.reseeds < S)[:, None], pick, q_rand)
            if on is not None:  # re-seeds keep the held coordinates, the steps never move them
                q_rand = jnp.where(on, q_rand, s.q)
                q_step = jnp.where(on, q_step, s.q)
            first = s.fresh
            q_cand = jnp.where(first[:, None], s.q, jnp.where(reseed[:, None], q_rand, q_step))
            ev = evaluate(q_cand, s.target)
            cost = _cost(ev.r, w)
            conv = _converged(ev.r, weights, pos_tol, rot_tol)
            if method == "lm":
                better = (cost < s.cost) | conv
                if nullspace is not None:  # null-space steps leave the tolerance to second order;
                    better = better | s.conv  # the next step's primary part corrects it
            else:
                better = jnp.ones((C,), bool)
            accept = (better | reseed | first) & ~s.done
            sel = accept[:, None]
            q = jnp.where(sel, q_cand, s.q)
            ev = jax.tree_util.tree_map(
                lambda a, b: jnp.where(accept.reshape((C,) + (1,) * (a.ndim - 1)), a, b), ev, s.ev)
            cost_now = jnp.where(accept, cost, s.cost)
            lam = jnp.where(reseed | first, LAM0,
                            jnp.where(better, s.lam * LAM_DOWN, s.lam * LAM_UP))
            lam = jnp.clip(lam, lam_min, lam_max).astype(dtype)
            conv_now = jnp.where(accept, conv, s.conv)
            if ns_step is None:  # no secondary objective, or no null space to move in
                done = s.done | conv_now
            else:  # keep moving in the null space until the secondary step is small
                done = s.done | (conv_now & (ns_step < 10 * jnp.min(jnp.asarray(pos_tol))))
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
            age = s.age + 1
            done = done | (age >= max_iters)

            return s._replace(
                it=s.it + 1, q=q, ev=ev, cost=cost_now, lam=lam, done=done, conv=conv_now,
                attempt=attempt, reseeds=reseeds, age=age, iters=iters, best_q=best_q,
                best_cost=best_cost, best_r=best_r, best_J=best_J)

        def body(s: _State):
            s = work(s)
            if sequential and group > 1:  # seeds after a converged one stop: not needed
                after = after_converged(s.solved)
                live = s.elem < N
                s = s._replace(done=s.done | (live & after[jnp.minimum(s.elem, N - 1)]))
            return hand_out(s)

        return jax.lax.while_loop(cond, body, hand_out(state)).out

    D = queues(N, group)
    if D == 1:
        return queue(target, q_init, candidates, skip, 0)
    # One queue per device: slots only ever take elements of their own part of the batch, so
    # a batch sharded over devices is never gathered across them.
    def split(x):
        return None if x is None else x.reshape(D, N // D, *x.shape[1:])

    outs = jax.vmap(queue)(split(target), split(q_init), split(candidates), split(skip),
                           jnp.arange(D, dtype=jnp.int32) * (N // D))
    return tuple(o.reshape(N, *o.shape[2:]) for o in outs)
