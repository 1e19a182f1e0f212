"""`solve_ik`: batched numerical inverse kinematics with restarts, limits and gradients.

    result = jaxkin.solve_ik(robot, T_world_target, "ee", key=jax.random.PRNGKey(0))

Targets have any leading batch axes. Each target gets up to `restarts` seeds (the first is
`q0` when given, the others the samples of the seed pool nearest its pose), tried in order in
one batch loop: a seed is due when the one before it failed (slots that nothing due can use
start later seeds early), and the first seed that converges is the answer, so the seeds a
target does not need cost nothing. When none converges the lowest cost is kept; with a
`nullspace` objective every seed runs and the converged one with the lowest secondary cost
is kept. See `jaxkin.ik.numerical` for how the batch runs as a queue through one loop
(finished elements hand their slot to the next) and how stalled ones re-seed.

`active=` solves for a subset of the joints and holds the others exactly at `q0`. Every
result says why it succeeded or failed (`IKResult.status`: converged, converged at a
singular configuration, unreachable by the chain's reach bound, stuck at a singularity, out
of iterations). `solve_ik_path` solves sequences of targets, each step seeded from the step
before, in one `lax.scan`.

The returned `q` carries gradients with respect to the target and the robot's parameters by
implicit differentiation at the solution (`jaxkin.ik.implicit`), not through the iterations.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.compiled import SOLVER_OPTIONS, program
from jaxkin.ik import gradient as _gradient
from jaxkin.ik import implicit as _implicit
from jaxkin.ik import linalg
from jaxkin.ik import numerical as _numerical
from jaxkin.ik import problem as P
from jaxkin.ik.result import SINGULAR_RATIO
from jaxkin.ik.result import STATUS as STATUS
from jaxkin.ik.result import IKResult as IKResult
from jaxkin.lie import se3
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots

__all__ = ["IKResult", "STATUS", "solve_ik", "solve_ik_path"]

METHODS = ("lm", "newton", "gradient")


def _centering(robot: Robot):
    lo, hi, wrap = P.limits(robot)
    finite = jnp.isfinite(lo) & jnp.isfinite(hi) & ~wrap
    mid = jnp.where(finite, 0.5 * (lo + hi), 0.0)
    span = jnp.where(finite, hi - lo, 1.0)

    def h(q1):  # 0.5 * sum(((q - mid) / span)^2) over the bounded coordinates
        return 0.5 * jnp.sum(jnp.where(finite, ((q1 - mid) / span) ** 2, 0.0))

    return h


def _secondary(nullspace, robot: Robot, links):
    """(value, gradient) of the secondary cost on batches (N, n), or None."""
    if nullspace is None:
        return None
    if nullspace == "centering":
        h = _centering(robot)
    elif nullspace == "manipulability":
        from jaxkin.kinematics.hessian import manipulability_gradient

        def cost(qb):  # -log(w + eps) and its gradient, w Yoshikawa's measure (closed form)
            w, dw = manipulability_gradient(robot, qb, links[0], "yoshikawa")
            eps = jnp.finfo(qb.dtype).eps
            return -jnp.log(w + eps), -dw / (w + eps)[..., None]

        return (lambda qb: cost(qb)[0]), (lambda qb: cost(qb)[1])
    elif getattr(nullspace, "batched", False):  # cost(robot, (N, n)) -> (N,), batch-aware
        def value(qb):
            return nullspace(robot, qb)

        return value, jax.grad(lambda qb: jnp.sum(value(qb)))
    else:  # a callable cost(robot, q): solve_ik has validated the option
        def h(q1):
            return nullspace(robot, q1)
    return jax.vmap(h), jax.vmap(jax.grad(h))


# Length (m) that weighs one radian of rotation error against position when seeds are
# matched to targets: distance^2 = |p - p_i|^2 + SEED_RHO^2 |R - R_i|_F^2.
SEED_RHO = 0.1
# Re-seed candidates kept per seed, beyond which re-seeds are uniform samples.
SEED_SPARES = 4
# A batch of B targets draws min(seed_pool, max(SEED_POOL_MIN, SEED_POOL_PER_TARGET * B))
# pool samples: the pool's FK is paid once per call whatever B, so a small batch takes a
# smaller pool (at B = 1 the full default pool was a large part of the solve), and from
# B = 1,024 up the full pool is used.
SEED_POOL_MIN = 256
SEED_POOL_PER_TARGET = 2


def pool_size(seed_pool: int, batch: int) -> int:
    """Pool samples a batch of `batch` targets draws for `seed_pool` (see SEED_POOL_MIN)."""
    return min(seed_pool, max(SEED_POOL_MIN, SEED_POOL_PER_TARGET * batch))


def _pose_features(T: jax.Array, weights: jax.Array) -> jax.Array:
    """(..., L, 3, 4) poses -> (..., 12 L) features whose squared distance is the seed metric.

    Each link's position and rotation parts are scaled by the mean of their weights, so that
    position-only targets are matched on position only.
    """
    w_rot = jnp.mean(weights[:, :3], axis=-1)[:, None]
    w_pos = jnp.mean(weights[:, 3:], axis=-1)[:, None]
    R = T[..., :3, :3].reshape(*T.shape[:-2], 9) * (SEED_RHO * w_rot)
    feats = jnp.concatenate([T[..., :3, 3] * w_pos, R], axis=-1)
    return feats.reshape(*T.shape[:-3], -1)


@functools.partial(jax.jit, static_argnames=("links", "pool"))
def _seed_pool(robot, weights, key, *, links, pool):
    """`pool` uniform samples within the limits and their pose features (FK of the links).

    The pool's FK runs once per call, so it takes the block walk, which compiles in a
    fraction of the component walk's time (Panda, 2,048 samples: the whole 1,024-target
    program compiled 1.3 s faster)."""
    lo, hi, _ = P.limits(robot)
    qs = P.sample(key, (pool,), lo, hi, robot.dtype)
    return qs, _pose_features(P.poses(robot, qs, links, layout="blocks"), weights)


def _nearest_seeds(qs, f_pool, target, weights, restarts):
    """Seeds from a pool of uniform samples, nearest first in pose space.

    Distances come from one GEMM of feature vectors. Returns seeds (B, restarts, n) and
    re-seed candidates (B * restarts, SEED_SPARES, n).
    """
    B = target.shape[0]
    pool = qs.shape[0]
    f_t = _pose_features(target[..., :3, :], weights)           # (B, F)
    d = (jnp.sum(f_pool * f_pool, axis=-1)[None, :] - 2.0 * f_t @ f_pool.T)  # |f_t|^2 omitted
    want = restarts * (1 + SEED_SPARES)
    # The pool is cut into `want` equal parts and each target takes the nearest sample of
    # every part, nearest first: diverse seeds from one pass over d, and no top-k (whose
    # XLA lowering gathers a batch sharded over devices onto each of them).
    parts = max(1, min(want, pool))
    size = pool // parts
    d = d[:, :parts * size].reshape(B, parts, size)
    best = jnp.argmin(d, axis=-1)                                 # (B, parts)
    best_d = jnp.take_along_axis(d, best[..., None], axis=-1)[..., 0]
    order = jnp.argsort(best_d, axis=-1)
    idx = jnp.take_along_axis(best, order, axis=-1) + size * order  # (B, parts) pool indices
    cand = qs[idx]                                                # (B, parts, n)
    if parts < want:
        cand = jnp.tile(cand, (1, -(-want // parts), 1))[:, :want]
    seeds = cand[:, :restarts]
    spares = cand[:, restarts:].reshape(B, SEED_SPARES, restarts, -1)
    spares = jnp.swapaxes(spares, 1, 2).reshape(B * restarts, SEED_SPARES, -1)
    return seeds, spares


def _loop(robot, tgt, links, q_init, weights, key, candidates, o, attempt=None, reseed=True,
          group=1, skip=None):
    """One batched solve of the flattened (N, ...) problem by o["method"]: (q, iters, r, J),
    J the method's Jacobian at q (None for the gradient method)."""
    rg = jax.lax.stop_gradient
    pos_tol, rot_tol = P.certified_tolerances(rg(robot), links, o["pos_tol"], o["rot_tol"],
                                              q_init.dtype)
    if o["method"] == "gradient":
        q_sol, iters = _gradient.gradient_loop(
            rg(robot), rg(tgt), links, q_init, weights, cost=o["cost"],
            optimizer=o["optimizer"], pos_tol=pos_tol, rot_tol=rot_tol,
            max_iters=o["max_iters"], mask=o["mask"])
        return q_sol, iters, P.residual(P.poses(rg(robot), q_sol, links), rg(tgt)), None
    return _numerical.newton_loop(
        rg(robot), rg(tgt), links, q_init, weights, key, method=o["method"],
        pos_tol=pos_tol, rot_tol=rot_tol, max_iters=o["max_iters"],
        attempt_iters=o["attempt_iters"] if attempt is None else attempt,
        nullspace=_secondary(o["nullspace"], rg(robot), links),
        nullspace_gain=o["nullspace_gain"], candidates=candidates, mask=o["mask"],
        reseed=reseed, group=group, sequential=o["nullspace"] is None, skip=skip)


def _ok(robot, q, r, weights, o, links):
    """(success, pos, rot) of flattened solutions q (N, n) with residuals r (N, L, 6), by the
    tolerances tightened for rounding (`problem.certified_tolerances`)."""
    lo, hi, wrap = P.limits(robot)
    pos, rot = P.errors(r, weights[None])
    pos_tol, rot_tol = P.certified_tolerances(robot, links, o["pos_tol"], o["rot_tol"], r.dtype)
    # Continuous coordinates are wrapped by the solver (or held at q0 as given).
    inside = jnp.all(wrap | ((q >= lo) & (q <= hi)), axis=-1)
    return jnp.all((pos <= pos_tol) & (rot <= rot_tol), axis=-1) & inside, pos, rot


def _seeded_solve(robot, target, weights, q0, key, pool, links, o):
    """Seeds (restarts per target), one loop over all of them, the best seed per target.

    Returns q (B, n), iterations (B,), the residual (B, L, 6) and the loop's Jacobian
    (B, L, 6, n) (None for the gradient method) of the kept seeds.
    """
    B, L = target.shape[:2]
    n = robot.num_joints
    dtype = target.dtype
    restarts = o["restarts"]
    lo, hi, wrap = P.limits(robot)
    rg = jax.lax.stop_gradient
    k_seed, k_loop = jax.random.split(key)
    candidates = None
    if pool is not None:
        seeds, candidates = _nearest_seeds(*pool, rg(target), weights, restarts)
    else:
        seeds = P.sample(k_seed, (B, restarts), lo, hi, dtype)
    if o["has_q0"]:
        seeds = seeds.at[:, 0].set(P.project(q0, lo, hi, wrap))
    if o["mask"] is not None:  # held coordinates: exactly q0 in every seed
        seeds = jnp.where(jnp.asarray(o["mask"]), seeds, q0[:, None])
    q_init = seeds.reshape(B * restarts, n)
    tgt = jnp.repeat(target, restarts, axis=0)
    # A target beyond the chain's reach gets one seed: the others could not do better.
    far = _beyond_reach(rg(robot), rg(target), links, weights, o)[2]
    skip = (far[:, None] & (jnp.arange(restarts) > 0)).reshape(B * restarts)
    q_sol, iters, r, J = _loop(robot, tgt, links, q_init, weights, k_loop, candidates, o,
                               group=restarts, skip=skip)
    ok, _, _ = _ok(robot, q_sol, r, weights, o, links)
    c = 0.5 * jnp.sum((r * weights) ** 2, axis=(-1, -2))
    score = (~ok).astype(dtype) + c / (1.0 + c)  # none converged: the lowest cost
    secondary = _secondary(o["nullspace"], rg(robot), links)
    if secondary is not None:  # among seeds that meet the task, the lowest secondary cost
        score = jnp.where(ok, jax.nn.sigmoid(secondary[0](q_sol)).astype(dtype), score)
    else:  # the seeds were tried in order (numerical.newton_loop): the first that converged
        k = jnp.tile(jnp.arange(restarts, dtype=dtype), B)
        score = jnp.where(ok, 0.5 * k / restarts, score)
    best = jnp.argmin(score.reshape(B, restarts), axis=-1)

    def pick(x):
        x = x.reshape(B, restarts, *x.shape[1:])
        return jnp.take_along_axis(x, best.reshape((B, 1) + (1,) * (x.ndim - 2)), axis=1)[:, 0]

    return pick(q_sol), pick(iters), pick(r), None if J is None else pick(J)


def _singular(robot, q, J, target, links, weights, mask, rows):
    """(N,) bool: the weighted task Jacobian over the solved-for joints is singular at q.

    `rows` (static) are the residual rows with non-zero weight; J (N, L, 6, n) the Jacobian
    (unweighted), or None to evaluate it. With A the smaller Gram matrix of J (rows x rows or
    joints x joints), sigma_min / sigma_max is estimated by 1 / sqrt(trace(A) trace(A^-1)),
    which is within a factor of A's size below it: elementwise work only (no LAPACK call, so
    a batch sharded over devices stays where it is).
    """
    if J is None:
        _, J = P.residual_and_jacobian(robot, q, target, links)
    N, L, _, n = J.shape
    J = (J * weights[None, ..., None]).reshape(N, 6 * L, n)
    cols = range(n) if mask is None else [i for i in range(n) if mask[i]]
    J = jnp.stack([J[:, i] for i in rows], axis=1)
    J = jnp.stack([J[:, :, j] for j in cols], axis=2)
    A = linalg.gram(J, rows=len(rows) <= len(cols))
    tr = sum(A[:, i, i] for i in range(A.shape[-1]))
    ratio2 = 1.0 / (tr * linalg.inverse_trace(A))
    return ratio2 < SINGULAR_RATIO**2


def _beyond_reach(robot, target, links, weights, o):
    """(distance (N, L) of each target from its chain's first moving joint, the chain's reach
    (L,), far (N,): some position-weighted target lies beyond reach + pos_tol)."""
    anchors, reach = P.reach_bounds(robot, links)               # (L, 3), (L,)
    dist = jnp.linalg.norm(target[..., :3, 3] - anchors, axis=-1)  # (N, L)
    weighs_pos = jnp.all(weights[:, 3:] > 0, axis=-1)            # (L,)
    return dist, reach, jnp.any(weighs_pos & (dist > reach + o["pos_tol"]), axis=-1)


def _finish(robot, target, weights, q, iters, r, J, links, o):
    """Errors, success, status, reach and implicit gradients of flattened solutions."""
    rg = jax.lax.stop_gradient
    ok, pos, rot = _ok(rg(robot), q, r, weights, o, links)
    dist, reach, far = _beyond_reach(rg(robot), rg(target), links, weights, o)
    sing = _singular(rg(robot), q, rg(J), rg(target), links, weights, o["mask"],
                     o["task_rows"])
    status = jnp.where(ok, jnp.where(sing, 1, 0),
                       jnp.where(far, 2, jnp.where(sing, 3, 4))).astype(jnp.int32)
    # Per element and computed from the batch (not a broadcast constant), so that a batch
    # sharded over devices comes back sharded in this field too.
    reach = jnp.where(jnp.isnan(dist), dist, reach)
    q = _implicit.attach(links, o["mask"], robot, target, weights, rg(q))
    r = jnp.where(jnp.isfinite(r), r, jnp.finfo(r.dtype).max)
    return q, ok, pos, rot, iters, status, r, dist, reach


_STATIC = ("links", "o")


@functools.partial(jax.jit, static_argnames=_STATIC)
def _solve(robot, target, weights, q0, key, pool, *, links, o):
    q, iters, r, J = _seeded_solve(robot, target, weights, q0, key, pool, links, o)
    return _finish(robot, target, weights, q, iters, r, J, links, o)


@functools.partial(jax.jit, static_argnames=_STATIC)
def _solve_path(robot, target, weights, q0, key, pool, *, links, o):
    """target (B, T, L, 4, 4): one `lax.scan` over the steps, each one loop from the step
    before's solution; the first starts from q0 (or the nearest pool sample) and may re-seed
    when it stalls, the later ones may not (they stay in their seed's basin). One compiled
    loop body serves every step."""
    B, T = target.shape[:2]
    lo, hi, wrap = P.limits(robot)
    k_seed, k_path = jax.random.split(key)
    candidates = None
    if pool is not None:
        seeds, candidates = _nearest_seeds(*pool, jax.lax.stop_gradient(target[:, 0]),
                                           weights, 1)
        q_start = seeds[:, 0]
    else:
        q_start = P.sample(k_seed, (B,), lo, hi, target.dtype)
    if o["has_q0"]:
        q_start = P.project(q0, lo, hi, wrap)
    if o["mask"] is not None:
        q_start = jnp.where(jnp.asarray(o["mask"]), q_start, q0)

    def step(q_prev, xs):
        tgt_t, k_t, first = xs
        attempt = jnp.where(first, o["attempt_iters"], o["max_iters"])
        q_t, it_t, r_t, J_t = _loop(robot, tgt_t, links, q_prev, weights, k_t, candidates, o,
                                    attempt=attempt, reseed=first)
        return q_t, (q_t, it_t, r_t, J_t)

    xs = (jnp.swapaxes(target, 0, 1), jax.random.split(k_path, T), jnp.arange(T) == 0)
    _, out = jax.lax.scan(step, q_start, xs)
    qs, its, rs, Js = (None if x is None else
                       jnp.swapaxes(x, 0, 1).reshape(B * T, *x.shape[2:]) for x in out)
    return _finish(robot, target.reshape(B * T, *target.shape[2:]), weights, qs, its, rs, Js,
                   links, o)


class _Options(tuple):
    """Hashable static options of one solve (a jit static argument), read like a dict."""

    def __new__(cls, base=(), **changes):
        d = dict(base.items() if isinstance(base, _Options) else base)
        d.update(changes)
        return super().__new__(cls, tuple(sorted(d.items(), key=lambda kv: kv[0])))

    def items(self):
        return iter(self)

    def __getitem__(self, name):
        for k, v in tuple.__iter__(self):
            if k == name:
                return v
        raise KeyError(name)


def _prepare(robot, target, link, *, q0, active, restarts, method, pos_tol, rot_tol,
             max_iters, attempt_iters, weights, nullspace, nullspace_gain, cost, optimizer,
             seed_pool):
    """Every check of the options and of the concrete inputs, on the host before tracing:
    (the link(s) as the solver's static argument, q0 as an array or None, the seed pool
    size, the static options, the number of target elements)."""
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if (cost is not None or optimizer is not None) and method != "gradient":
        raise ValueError("cost= and optimizer= apply to method='gradient' only")
    if method == "gradient" and nullspace is not None:
        raise ValueError("nullspace= applies to method='lm' or 'newton'; with "
                         "method='gradient' put the secondary objective in cost=")
    if method == "gradient" and attempt_iters is not None:
        raise ValueError("attempt_iters= applies to method='lm' or 'newton' (the gradient "
                         "method does not re-seed)")
    if cost is not None and not callable(cost):
        raise ValueError(f"cost: expected a callable cost(robot, q), got {cost!r}")
    if not (nullspace is None or nullspace in ("centering", "manipulability")
            or callable(nullspace)):
        raise ValueError(f"nullspace: expected None, 'centering', 'manipulability' or a "
                         f"callable cost(robot, q), got {nullspace!r}")
    restarts = P.check_count("restarts", restarts, 1)
    pos_tol = P.check_positive("pos_tol", pos_tol, "metres")
    rot_tol = P.check_positive("rot_tol", rot_tol, "radians")
    nullspace_gain = float(nullspace_gain)
    if not (np.isfinite(nullspace_gain) and nullspace_gain >= 0):
        raise ValueError(f"nullspace_gain: expected a number >= 0, got {nullspace_gain!r}")
    if max_iters is None:
        max_iters = 1000 if method == "gradient" else 100
    max_iters = P.check_count("max_iters", max_iters, 1)
    attempt_iters = P.check_count("attempt_iters", 15 if attempt_iters is None
                                  else attempt_iters, 1)
    seed_pool = P.check_count("seed_pool", seed_pool, 0)
    mask = P.parse_active(robot, active)
    if mask is not None and q0 is None:
        raise ValueError("active: the joints left out are held at q0, so q0 is required")
    if q0 is not None:
        q0 = jnp.asarray(q0)
        if q0.ndim == 0 or q0.shape[-1] != robot.num_joints:
            raise ValueError(
                f"q0: expected shape (..., {robot.num_joints}) or ({robot.num_joints},) for the "
                f"{robot.num_joints} coordinates of robot {robot.name!r}, got {tuple(q0.shape)}")
        if not isinstance(q0, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(q0))):
            raise ValueError("q0: not finite")
    links, single = P.parse_links(robot, link)
    t_batch = jnp.shape(target)[:-2] if single else jnp.shape(target)[:-3]
    if q0 is not None and len(jnp.shape(target)) >= (2 if single else 3):
        try:
            ok = np.broadcast_shapes(q0.shape[:-1], t_batch) == tuple(t_batch)
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"q0: batch shape {tuple(q0.shape[:-1])} does not broadcast to "
                             f"the targets' batch shape {tuple(t_batch)}")
    rows, B = P.check_values(robot, target, link, weights, q0)
    if mask is not None:
        P.check_held(robot, q0, mask)
    o = _Options(method=method, restarts=restarts, task_rows=rows, pos_tol=pos_tol, rot_tol=rot_tol,
                 max_iters=max_iters, attempt_iters=attempt_iters, nullspace=nullspace,
                 nullspace_gain=nullspace_gain, cost=cost, optimizer=optimizer,
                 has_q0=q0 is not None, mask=mask)
    return links[0] if single else links, q0, pool_size(seed_pool, B), o, B


@program(static_argnames=("link", "o", "seed_pool"), options=SOLVER_OPTIONS)
def _solve_ik(robot, target, weights, q0, key, *, link, o, seed_pool):
    """`solve_ik` after its host-side checks, as one program: the targets' reshape, the seed
    pool, the loop and the result's shapes (one trace and one cached executable per call
    signature, instead of a dozen small eager programs around the loop)."""
    robot_c, links, single, tgt, w, q0b, batch = P.prepare(robot, target, link, weights, q0)
    n, L = robot.num_joints, len(links)
    q0_arg = q0b if q0b is not None else jnp.zeros((tgt.shape[0], n), tgt.dtype)
    key = jax.random.PRNGKey(0) if key is None else key
    pool, key = _pool(robot_c, w, key, q0_arg, links, seed_pool, o["mask"])
    out = _solve(robot_c, tgt, w, q0_arg, key, pool, links=links, o=o)
    return _result(out, batch, single, L, n)


@program(static_argnames=("link", "o", "seed_pool"), options=SOLVER_OPTIONS)
def _solve_ik_path(robot, targets, weights, q0, key, *, link, o, seed_pool):
    """`solve_ik_path` after its host-side checks, as one program (see `_solve_ik`)."""
    robot_c, links, single, tgt, w, q0b, batch = P.prepare(robot, targets, link, weights, q0)
    n, L = robot.num_joints, len(links)
    T = batch[-1]
    B = tgt.shape[0] // T
    tgt = tgt.reshape(B, T, L, 4, 4)
    q0_first = (q0b.reshape(B, T, n)[:, 0] if q0b is not None
                else jnp.zeros((B, n), tgt.dtype))
    key = jax.random.PRNGKey(0) if key is None else key
    pool, key = _pool(robot_c, w, key, q0_first, links, seed_pool, o["mask"])
    out = _solve_path(robot_c, tgt, w, q0_first, key, pool, links=links, o=o)
    return _result(out, batch, single, L, n)


def _pool(robot_c, w, key, q0, links, seed_pool, mask):
    """The seed pool for `_nearest_seeds`, or None; held coordinates at the first q0."""
    if seed_pool == 0:
        return None, key
    k_pool, key = jax.random.split(key)
    rg = jax.lax.stop_gradient
    if mask is None:
        return _seed_pool(rg(robot_c), w, k_pool, links=links, pool=seed_pool), key
    return _seed_pool_held(rg(robot_c), w, k_pool, rg(q0[0]), links=links, pool=seed_pool,
                           mask=mask), key


@functools.partial(jax.jit, static_argnames=("links", "pool", "mask"))
def _seed_pool_held(robot, weights, key, q_held, *, links, pool, mask):
    """`_seed_pool` with the coordinates outside `mask` at q_held."""
    lo, hi, _ = P.limits(robot)
    qs = jnp.where(jnp.asarray(mask), P.sample(key, (pool,), lo, hi, robot.dtype), q_held)
    return qs, _pose_features(P.poses(robot, qs, links, layout="blocks"), weights)


def _result(out, batch, single, L, n, dtype=None) -> IKResult:
    q, ok, pos, rot, iters, status, r, dist, reach = out
    shape_l = batch if single else (*batch, L)
    return IKResult(
        q=q.reshape(*batch, n), success=ok.reshape(batch), position_error=pos.reshape(shape_l),
        rotation_error=rot.reshape(shape_l), iterations=iters.reshape(batch),
        status=status.reshape(batch), residual=r.reshape(*shape_l, 6),
        target_distance=dist.reshape(shape_l), reach=reach.reshape(shape_l))


def _empty_like(robot, target, link, q0) -> IKResult:
    """The empty result for an empty batch of targets (shapes checked as a solve would)."""
    _, links, single, tgt, _, _, batch = P.prepare(robot, target, link, None, q0)
    return _empty(batch, single, len(links), robot.num_joints, tgt.dtype)


def _empty(batch, single, L, n, dtype) -> IKResult:
    shape_l = batch if single else (*batch, L)
    z = jnp.zeros(shape_l, dtype)
    return IKResult(q=jnp.zeros((*batch, n), dtype), success=jnp.zeros(batch, bool),
                    position_error=z, rotation_error=z,
                    iterations=jnp.zeros(batch, jnp.int32),
                    status=jnp.zeros(batch, jnp.int32), residual=jnp.zeros((*shape_l, 6), dtype),
                    target_distance=z, reach=z)


def _off_base(robot: Robot, target, single: bool, steps: int):
    """A robot on a base (`Robot.with_base`) solves in its root frame: the targets move by
    T_world_base^-1 (one base per target element, or per path for `solve_ik_path`)."""
    base = robot.T_world_base
    if base is None:
        return robot, target
    target = jnp.asarray(target)
    dtype = target.dtype if jnp.issubdtype(target.dtype, jnp.floating) else base.dtype
    inv = se3.inverse(base.astype(dtype))
    inv = inv.reshape(*inv.shape[:-2], *([1] * (steps + (not single))), 4, 4)
    return robot.with_base(None), inv @ target.astype(dtype)


@over_robots("target", "q0")
def solve_ik(
    robot: Robot,
    target,
    link=None,
    *,
    key: jax.Array | None = None,
    q0=None,
    active=None,
    restarts: int = 8,
    method: str = "lm",
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-5,
    max_iters: int | None = None,
    attempt_iters: int | None = None,
    weights=None,
    nullspace: str | Callable | None = None,
    nullspace_gain: float = 5.0,
    cost: Callable | None = None,
    optimizer=None,
    seed_pool: int = 2048,
) -> IKResult:
    """Inverse kinematics for one or several links, batched over any leading axes of target.

    Args:
        robot: the robot.
        target: (..., 4, 4) target pose T_world_link for a single `link`, or (..., L, 4, 4)
            for a list of L links. Must be rigid transforms (checked when concrete; a
            ValueError names the first bad one).
        link: a link name/index, or a list of them (several links with their own targets,
            e.g. both hands of a humanoid); default the robot's tip link (`Robot.tip_link`).
        key: PRNG key for the random seeds and re-seeds (default PRNGKey(0)).
        q0: (..., num_joints) or (num_joints,) initial guess, used as the first seed; its
            batch shape must broadcast to the targets'.
        active: the joints to solve for, as joint names (of `robot.joint_names`) or a boolean
            mask of shape (num_joints,); the others are held exactly at `q0` (required then,
            and its held values must lie within their limits): a fixed torso, a locked wrist,
            a gripper's fingers. Default: all joints. Unknown names raise KeyError with the
            closest names. With a batched q0, seeds are matched to targets with the held
            joints at the first q0.
        restarts: seeds per target (>= 1), tried in order until one converges (module
            docstring); more cost only the targets that need them.
        method: "lm" (Levenberg-Marquardt with adaptive damping; default and fastest),
            "newton" (MR 6.2: body twist error and the Jacobian pseudo-inverse) or
            "gradient" (an optax optimiser on the weighted pose error plus `cost`).
        pos_tol, rot_tol: success thresholds in metres and radians (per link), > 0.
        max_iters: iterations each seed may take, >= 1 (default 100 for lm/newton, 1000 for
            gradient).
        attempt_iters: iterations one seed may take before it is re-seeded in place
            (default 15; pass max_iters to disable re-seeding). lm/newton only.
        weights: (6,) or (L, 6) non-negative weights [rot x, y, z, pos x, y, z] on the
            residual in each target's frame: [0,0,0,1,1,1] is position-only IK,
            [1,1,1,0,0,0] orientation-only, [1,1,0,1,1,1] leaves rotation about the target's
            z axis free. Zero-weight axes are ignored by the success test too, so a link
            whose weights are all zero is refused (any configuration would reach it).
        nullspace: secondary objective for redundant arms (lm/newton), minimised in the null
            space of the task Jacobian so the primary task is not disturbed: "centering"
            (distance from the middle of the limits), "manipulability" (maximises Yoshikawa's
            measure of the first link) or a callable cost(robot, q) on one configuration
            (one with a true attribute ``batched`` is called on (N, n) batches and returns
            (N,), and its gradient is that of the sum: `jaxkin.collision.ik_cost` is one).
            Elements then keep iterating after they reach the tolerance until the null-space
            step is small.
        nullspace_gain: step size (>= 0) on the secondary gradient (null-space steps are capped
            at 0.05 rad per coordinate and iteration).
        cost: method="gradient" only: a callable cost(robot, q) -> scalar on one
            configuration, added to the pose error.
        optimizer: method="gradient" only: an optax GradientTransformation (default
            `optax.lbfgs()`, L-BFGS with a zoom line search).
        seed_pool: size (>= 0) of the pool of uniform samples (drawn from `key`) whose FK
            poses are matched to each target to choose its seeds and re-seeds, nearest first;
            0 seeds with plain uniform samples. A batch of B targets draws
            min(seed_pool, max(256, 2 B)) of them (the pool's FK is paid once per call).
    Returns:
        IKResult; see its docstring. Never NaN; unreachable and singular targets return
        success False with the best residual found, and `status` says why
        (`IKResult.describe()` in words).
    Raises:
        ValueError: bad target shape, not a rigid transform, bad weights or options (every
        option is checked before anything is traced);
        KeyError: unknown link or joint name (with the closest names).
    """
    robot, target = _off_base(robot, target, P.parse_links(robot, link)[1], 0)
    link_s, q0, seed_pool, o, B = _prepare(
        robot, target, link, q0=q0, active=active, restarts=restarts, method=method,
        pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters, attempt_iters=attempt_iters,
        weights=weights, nullspace=nullspace, nullspace_gain=nullspace_gain, cost=cost,
        optimizer=optimizer, seed_pool=seed_pool)
    if B == 0:  # an empty batch of targets: empty results, as FK does
        return _empty_like(robot, target, link_s, q0)
    return _solve_ik(robot, target, weights, q0, key, link=link_s, o=o, seed_pool=seed_pool)


@over_robots("targets", "q0")
def solve_ik_path(
    robot: Robot,
    targets,
    link=None,
    *,
    key: jax.Array | None = None,
    q0=None,
    active=None,
    method: str = "lm",
    pos_tol: float = 1e-6,
    rot_tol: float = 1e-5,
    max_iters: int | None = None,
    attempt_iters: int | None = None,
    weights=None,
    nullspace: str | Callable | None = None,
    nullspace_gain: float = 5.0,
    cost: Callable | None = None,
    optimizer=None,
    seed_pool: int = 2048,
) -> IKResult:
    """IK along paths of targets: each step seeded from the previous step's solution.

        res = jaxkin.solve_ik_path(robot, T_path, "ee", q0=q_now)   # T_path (T, 4, 4)
        res.q                                                       # (T, num_joints)

    The first step starts from `q0` (the configuration the robot is in, so the path starts
    on its branch), or without q0 from the uniform sample whose pose is nearest the first
    target; it is re-seeded in place if it stalls, as in `solve_ik`. Every later step starts
    from the step before's solution alone, with re-seeding off, so the path follows one
    continuous branch: for targets sampled finely along a smooth path, consecutive solutions
    differ by about J^+ (the pose step). A step that does not converge keeps its best
    configuration and the next step starts from it. The steps run in one `lax.scan` over one
    compiled loop, batched over any leading axes (independent paths).

    Args:
        robot: the robot.
        targets: (..., T, 4, 4) for a single link, or (..., T, L, 4, 4) for a list of L
            links: T >= 1 poses per path; leading axes are independent paths.
        link, key, active, method, pos_tol, rot_tol, max_iters, weights, nullspace,
            nullspace_gain, cost, optimizer: as for `solve_ik` (max_iters per step).
        attempt_iters, seed_pool: as for `solve_ik`, for the first step (its seed when q0 is
            not given, and its re-seeds).
        q0: (..., num_joints) or (num_joints,), one configuration per path: the first seed of
            the first step, and the values held by `active=`.
    Returns:
        IKResult with batch shape (..., T); `iterations` per step.
    """
    single = P.parse_links(robot, link)[1]
    t_shape = jnp.shape(targets)
    lead = 3 if single else 4
    if len(t_shape) < lead or t_shape[-lead] < 1:
        want = "(..., T, 4, 4)" if single else "(..., T, L, 4, 4)"
        raise ValueError(f"targets: expected shape {want} with T >= 1 poses along each path, "
                         f"got {tuple(t_shape)}")
    robot, targets = _off_base(robot, targets, single, 1)
    if q0 is not None:
        q0 = jnp.asarray(q0)
        if q0.ndim >= 1 and q0.shape[-1] == robot.num_joints:
            q0 = q0[..., None, :]  # one per path, broadcast along the steps
    link_s, q0, seed_pool, o, B = _prepare(
        robot, targets, link, q0=q0, active=active, restarts=1, method=method,
        pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters, attempt_iters=attempt_iters,
        weights=weights, nullspace=nullspace, nullspace_gain=nullspace_gain, cost=cost,
        optimizer=optimizer, seed_pool=seed_pool)
    if B == 0:
        return _empty_like(robot, targets, link_s, q0)
    return _solve_ik_path(robot, targets, weights, q0, key, link=link_s, o=o,
                          seed_pool=seed_pool)
