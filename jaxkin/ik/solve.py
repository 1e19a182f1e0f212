"""`solve_ik`: batched numerical inverse kinematics with restarts, limits and gradients.

    result = jaxkin.solve_ik(robot, T_world_target, "ee", key=jax.random.PRNGKey(0))

Targets have any leading batch axes. Each target gets `restarts` seeds solved side by side in
the same batch (the first is `q0` when given, the rest uniform within the limits); the best
seed is kept (a converged one first, then the lowest cost). See `jaxkin.ik.numerical` for how
the batch shares one loop, how converged elements freeze and how stalled ones re-seed.

The returned `q` carries gradients with respect to the target and the robot's parameters by
implicit differentiation at the solution (`jaxkin.ik.implicit`), not through the iterations.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxkin.ik import gradient as _gradient
from jaxkin.ik import implicit as _implicit
from jaxkin.ik import numerical as _numerical
from jaxkin.ik import problem as P
from jaxkin.model.robot import Robot

__all__ = ["IKResult", "solve_ik"]

METHODS = ("lm", "newton", "gradient")


class IKResult(NamedTuple):
    """Result of `solve_ik` (a pytree).

    Attributes:
        q: (..., num_joints) solution, always within the joint limits (continuous joints
            wrapped to (-pi, pi]); the best configuration found where not successful.
        success: (...) bool, every target link within `pos_tol` and `rot_tol` (over the axes
            with non-zero weight).
        position_error: (...) metres, or (..., L) for a list of links: |p - p_target| over the
            weighted axes, measured by FK of the returned q.
        rotation_error: (...) or (..., L) radians: the angle of R_target^T R over the weighted
            axes.
        iterations: (...) int32, loop iterations the kept seed took (including re-seeds).
    """

    q: jax.Array
    success: jax.Array
    position_error: jax.Array
    rotation_error: jax.Array
    iterations: jax.Array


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
    else:  # a callable cost(robot, q): solve_ik has validated the option
        def h(q1):
            return nullspace(robot, q1)
    return jax.vmap(h), jax.vmap(jax.grad(h))


# Length (m) that weighs one radian of rotation error against position when seeds are
# matched to targets: distance^2 = |p - p_i|^2 + SEED_RHO^2 |R - R_i|_F^2.
SEED_RHO = 0.1
# Re-seed candidates kept per seed, beyond which re-seeds are uniform samples.
SEED_SPARES = 4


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
    """`pool` uniform samples within the limits and their pose features (FK of the links)."""
    lo, hi, _ = P.limits(robot)
    qs = P.sample(key, (pool,), lo, hi, robot.dtype)
    return qs, _pose_features(P.poses(robot, qs, links), weights)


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


@functools.partial(
    jax.jit,
    static_argnames=("links", "method", "restarts", "pos_tol", "rot_tol", "max_iters",
                     "attempt_iters", "nullspace", "nullspace_gain", "cost", "optimizer",
                     "has_q0"),
)
def _solve(robot, target, weights, q0, key, pool, *, links, method, restarts, pos_tol, rot_tol,
           max_iters, attempt_iters, nullspace, nullspace_gain, cost, optimizer, has_q0):
    B, L = target.shape[:2]
    n = robot.num_joints
    dtype = target.dtype
    lo, hi, wrap = P.limits(robot)
    rg = jax.lax.stop_gradient
    k_seed, k_loop = jax.random.split(key)
    candidates = None
    if pool is not None:
        seeds, candidates = _nearest_seeds(*pool, rg(target), weights, restarts)
    else:
        seeds = P.sample(k_seed, (B, restarts), lo, hi, dtype)
    if has_q0:
        seeds = seeds.at[:, 0].set(P.project(q0, lo, hi, wrap))
    q_init = seeds.reshape(B * restarts, n)
    tgt = jnp.repeat(target, restarts, axis=0)
    if method == "gradient":
        q_sol, iters = _gradient.gradient_loop(
            rg(robot), rg(tgt), links, q_init, weights, cost=cost, optimizer=optimizer,
            pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters)
        r = P.residual(P.poses(rg(robot), q_sol, links), rg(tgt))
    else:
        q_sol, iters, r = _numerical.newton_loop(
            rg(robot), rg(tgt), links, q_init, weights, k_loop, method=method,
            pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters, attempt_iters=attempt_iters,
            nullspace=_secondary(nullspace, rg(robot), links), nullspace_gain=nullspace_gain,
            candidates=candidates)
    pos, rot = P.errors(r, weights[None])
    inside = jnp.all((q_sol >= lo) & (q_sol <= hi), axis=-1)
    ok = jnp.all((pos <= pos_tol) & (rot <= rot_tol), axis=-1) & inside
    c = 0.5 * jnp.sum((r * weights) ** 2, axis=(-1, -2))
    score = (~ok).astype(dtype) + c / (1.0 + c)
    best = jnp.argmin(score.reshape(B, restarts), axis=-1)

    def pick(x):
        x = x.reshape(B, restarts, *x.shape[1:])
        return jnp.take_along_axis(x, best.reshape((B, 1) + (1,) * (x.ndim - 2)), axis=1)[:, 0]

    q_best = pick(q_sol)
    q_best = _implicit.attach(links, robot, target, weights, rg(q_best))
    return q_best, pick(ok), pick(pos), pick(rot), pick(iters)


def solve_ik(
    robot: Robot,
    target,
    link=None,
    *,
    key: jax.Array | None = None,
    q0=None,
    restarts: int = 2,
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
        q0: (..., num_joints) or (num_joints,) initial guess, used as the first seed.
        restarts: seeds per target solved side by side; the best is kept.
        method: "lm" (Levenberg-Marquardt with adaptive damping; default and fastest),
            "newton" (MR 6.2: body twist error and the Jacobian pseudo-inverse) or
            "gradient" (an optax optimiser on the weighted pose error plus `cost`).
        pos_tol, rot_tol: success thresholds in metres and radians (per link).
        max_iters: iteration cap of the batch loop (default 100 for lm/newton, 1000 for
            gradient).
        attempt_iters: iterations one seed may take before it is re-seeded in place
            (default 15; pass max_iters to disable re-seeding).
        weights: (6,) or (L, 6) non-negative weights [rot x, y, z, pos x, y, z] on the
            residual in each target's frame: [0,0,0,1,1,1] is position-only IK,
            [1,1,1,0,0,0] orientation-only, [1,1,0,1,1,1] leaves rotation about the target's
            z axis free. Zero-weight axes are ignored by the success test too.
        nullspace: secondary objective for redundant arms, minimised in the null space of the
            task Jacobian so the primary task is not disturbed: "centering" (distance from the
            middle of the limits), "manipulability" (maximises Yoshikawa's measure of the
            first link) or a callable cost(robot, q) on one configuration. Elements then
            keep iterating after they reach the tolerance until the null-space step is small.
        nullspace_gain: step size on the secondary gradient (null-space steps are capped at
            0.05 rad per coordinate and iteration).
        cost: method="gradient" only: a callable cost(robot, q) -> scalar on one
            configuration, added to the pose error.
        optimizer: method="gradient" only: an optax GradientTransformation (default
            `optax.lbfgs()`, L-BFGS with a zoom line search).
        seed_pool: size of the pool of uniform samples (drawn from `key`) whose FK poses are
            matched to each target to choose its seeds and re-seeds, nearest first; 0 seeds
            with plain uniform samples.
    Returns:
        IKResult; see its docstring. Never NaN; unreachable and singular targets return
        success False with the best residual found.
    Raises:
        ValueError: bad target shape, not a rigid transform, bad weights or options;
        KeyError: unknown link (with the closest names).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if (cost is not None or optimizer is not None) and method != "gradient":
        raise ValueError("cost= and optimizer= apply to method='gradient' only")
    if int(restarts) < 1:
        raise ValueError(f"restarts: expected >= 1, got {restarts}")
    robot_c, links, single, tgt, w, q0b, batch = P.prepare(robot, target, link, weights, q0)
    if tgt.shape[0] == 0:  # an empty batch of targets: empty results, as FK does
        empty = jnp.zeros(batch if single else (*batch, len(links)), tgt.dtype)
        return IKResult(q=jnp.zeros((*batch, robot.num_joints), tgt.dtype),
                        success=jnp.zeros(batch, bool), position_error=empty,
                        rotation_error=empty, iterations=jnp.zeros(batch, jnp.int32))
    if max_iters is None:
        max_iters = 1000 if method == "gradient" else 100
    if attempt_iters is None:
        attempt_iters = 15
    if key is None:
        key = jax.random.PRNGKey(0)
    if not (nullspace is None or nullspace in ("centering", "manipulability")
            or callable(nullspace)):
        raise ValueError(f"nullspace: expected None, 'centering', 'manipulability' or a "
                         f"callable cost(robot, q), got {nullspace!r}")
    has_q0 = q0b is not None
    q0_arg = q0b if has_q0 else jnp.zeros((tgt.shape[0], robot.num_joints), tgt.dtype)
    k_pool, key = jax.random.split(key)
    pool = None
    if seed_pool > 0:
        pool = _seed_pool(jax.lax.stop_gradient(robot_c), w, k_pool, links=links,
                          pool=int(seed_pool))
    q, ok, pos, rot, iters = _solve(
        robot_c, tgt, w, q0_arg, key, pool, links=links, method=method, restarts=int(restarts),
        pos_tol=float(pos_tol), rot_tol=float(rot_tol), max_iters=int(max_iters),
        attempt_iters=int(attempt_iters), nullspace=nullspace,
        nullspace_gain=float(nullspace_gain), cost=cost, optimizer=optimizer, has_q0=has_q0)
    shape_l = batch if single else (*batch, len(links))
    return IKResult(
        q=q.reshape(*batch, robot.num_joints),
        success=ok.reshape(batch),
        position_error=pos.reshape(shape_l),
        rotation_error=rot.reshape(shape_l),
        iterations=iters.reshape(batch),
    )
