"""The IK problem shared by every numerical method: residual, its Jacobian, limits and seeds.

Internal module shared by the IK solvers (`jaxkin.ik.solve`, `numerical`, `gradient`,
`implicit`): its names are public so that the solvers can import them, but it is not part of
jaxkin's API.

For each target link l with target pose T_d = (R_d, p_d) and current pose (R, p), the residual
is expressed in the target frame (so per-axis weights mean "about/along the target's axes"):

    r_rot = log(R_d^T R)               (rotation vector of the remaining error, radians)
    r_pos = R_d^T (p - p_d)            (metres)

Both vanish exactly at the target. With J = [J_w; J_v] the world-aligned Jacobian of the link
(angular velocity and origin velocity in world axes), their derivatives are

    d r_rot / dq = J_l^-1(r_rot) R_d^T J_w,      d r_pos / dq = R_d^T J_v

(left Jacobian inverse of SO(3), MR ch. 3; Handbook section 1.7.2), so Gauss-Newton steps are
exact to first order even far from the target. Rows are scaled by the per-axis weights w:
the cost is 0.5 * sum_l |w * r_l|^2.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.kinematics import tree
from jaxkin.lie import so3
from jaxkin.lie._numerics import PI, wrap_angle
from jaxkin.model.robot import Robot


def parse_links(robot: Robot, link) -> tuple[tuple[int, ...], bool]:
    """(link indices, single): None means the robot's tip link."""
    if link is None:
        link = robot.tip_link
    if isinstance(link, str | int | np.integer):
        return (robot.link_index(link),), True
    if isinstance(link, Sequence) and len(link) > 0:
        return tuple(robot.link_index(x) for x in link), False
    raise ValueError(f"link: expected a link name, an index or a non-empty list of them, "
                     f"got {link!r}")


def check_targets(target, num_links: int, single: bool, dtype) -> jax.Array:
    """Targets as (..., L, 4, 4) in `dtype`; shape errors at trace time; validity if concrete."""
    target = jnp.asarray(target).astype(dtype)
    want = "(..., 4, 4)" if single else f"(..., {num_links}, 4, 4)"
    if single:
        if target.ndim < 2 or target.shape[-2:] != (4, 4):
            raise ValueError(f"target: expected shape {want} (a pose of the link), got "
                             f"{tuple(target.shape)}")
        target = target[..., None, :, :]
    elif target.ndim < 3 or target.shape[-3:] != (num_links, 4, 4):
        raise ValueError(f"target: expected shape {want}, one pose per link in `link`, got "
                         f"{tuple(target.shape)}")
    if not isinstance(target, jax.core.Tracer):
        _check_concrete_poses(np.asarray(target))
    return target


def _check_concrete_poses(T: np.ndarray) -> None:
    """Raise ValueError naming the first target that is not a rigid transform."""
    if not np.all(np.isfinite(T)):
        bad = np.argwhere(~np.isfinite(T).all(axis=(-1, -2)))[0]
        raise ValueError(f"target{list(map(int, bad))}: not finite")
    R = T[..., :3, :3].astype(np.float64)
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    det = np.linalg.det(R)
    bottom = np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=-1)
    tol = 1e-3 if T.dtype == np.float32 else 1e-5
    bad = (err > tol) | (det < 0) | (bottom > tol)
    if np.any(bad):
        idx = list(map(int, np.argwhere(bad)[0]))
        raise ValueError(
            f"target{idx}: not a rigid transform (|R^T R - I| = {err[tuple(idx)]:.2g}, "
            f"det R = {det[tuple(idx)]:.3g}, last row {T[tuple(idx)][3].tolist()}); "
            "project it first, e.g. with jaxkin.so3.project on the rotation block"
        )


def check_weights(weights, num_links: int, dtype) -> jax.Array:
    """Per-link, per-axis weights (L, 6), [rot x y z, pos x y z] in the target frame."""
    if weights is None:
        return jnp.ones((num_links, 6), dtype)
    w = jnp.asarray(weights, dtype)
    if w.shape == (6,):
        w = jnp.broadcast_to(w, (num_links, 6))
    if w.shape != (num_links, 6):
        raise ValueError(f"weights: expected shape (6,) or ({num_links}, 6) "
                         f"[rot x, y, z, pos x, y, z per link], got {tuple(w.shape)}")
    if not isinstance(w, jax.core.Tracer) and np.any(np.asarray(w) < 0):
        raise ValueError("weights: must be >= 0")
    return w


def limits(robot: Robot) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(lower, upper, wrap) with wrap True for continuous coordinates (kept in (-pi, pi])."""
    wrap = jnp.asarray(robot.continuous)
    lo = jnp.where(wrap, -PI, robot.lower)
    hi = jnp.where(wrap, PI, robot.upper)
    return lo, hi, wrap


def project(q: jax.Array, lo, hi, wrap) -> jax.Array:
    """Clip bounded coordinates to their limits; wrap continuous ones to (-pi, pi]."""
    return jnp.where(wrap, wrap_angle(q), jnp.clip(q, lo, hi))


def sample(key, shape, lo, hi, dtype) -> jax.Array:
    """Uniform configurations within limits; unbounded coordinates in [-pi, pi]."""
    lo_s = jnp.where(jnp.isfinite(lo), lo, -PI).astype(dtype)
    hi_s = jnp.where(jnp.isfinite(hi), hi, PI).astype(dtype)
    return jax.random.uniform(key, (*shape, lo.shape[-1]), dtype, lo_s, hi_s)


def _rt_mul(R_d: jax.Array, X: jax.Array) -> jax.Array:
    """R_d^T X for R_d (N, L, 3, 3) and X (N, L, 3, k), written out (no strided reduction)."""
    return sum(R_d[..., j, :, None] * X[..., j, None, :] for j in range(3))


def poses(robot: Robot, q: jax.Array, links: tuple[int, ...]) -> jax.Array:
    """World poses (N, L, 3, 4) of `links` for q (N, n); robot already in q's dtype."""
    return tree.transforms(robot, q, links, rows=3)


def residual(T: jax.Array, target: jax.Array) -> jax.Array:
    """Target-frame residual (N, L, 6) [r_rot; r_pos] from poses T (N, L, 3, 4)."""
    R_d, p_d = target[..., :3, :3], target[..., :3, 3]
    E = _rt_mul(R_d, T[..., :3, :3])
    dp = (T[..., :3, 3] - p_d)[..., None]
    r_pos = _rt_mul(R_d, dp)[..., 0]
    return jnp.concatenate([so3.log(E), r_pos], axis=-1)


def residual_and_jacobian(robot: Robot, q: jax.Array, target: jax.Array, links):
    """Residual (N, L, 6) and its Jacobian d r / d q (N, L, 6, n) at q (N, n)."""
    # (N, L, 6, n): [w; origin velocity]
    T, J = tree.transforms_and_jacobians(robot, q, links, "world_aligned")
    r = residual(T, target)
    R_d = target[..., :3, :3]
    Jw = _rt_mul(R_d, J[..., :3, :])
    Jv = _rt_mul(R_d, J[..., 3:, :])
    Jl_inv = so3.left_jacobian_inverse(r[..., :3])
    Jw = sum(Jl_inv[..., :, j, None] * Jw[..., j, None, :] for j in range(3))
    return r, jnp.concatenate([Jw, Jv], axis=-2)


def errors(r: jax.Array, weights: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Position (m) and rotation (rad) error per link (N, L), over the axes with weight > 0."""
    mask = (weights > 0).astype(r.dtype)
    rm = r * mask
    rot = jnp.sqrt(jnp.sum(rm[..., :3] ** 2, axis=-1))
    pos = jnp.sqrt(jnp.sum(rm[..., 3:] ** 2, axis=-1))
    return pos, rot


def prepare(robot: Robot, target, link, weights, q0):
    """Common entry checks: returns (robot in the working dtype, links, single, targets (B, L,
    4, 4), weights (L, 6), q0 (B, n) or None, batch shape)."""
    links, single = parse_links(robot, link)
    dtype = None
    if q0 is not None:
        q0 = robot.check_q(q0)
        dtype = q0.dtype
    t = jnp.asarray(target)
    if dtype is None:
        dtype = t.dtype if jnp.issubdtype(t.dtype, jnp.floating) else robot.dtype
    target = check_targets(t, len(links), single, dtype)
    batch = target.shape[:-3]
    B = int(np.prod(batch)) if batch else 1
    target = target.reshape(B, len(links), 4, 4)
    if q0 is not None:
        q0 = jnp.broadcast_to(q0.astype(dtype), (*batch, robot.num_joints)).reshape(B, -1)
    robot_c = robot.astype(dtype) if robot.dtype != dtype else robot
    return robot_c, links, single, target, check_weights(weights, len(links), dtype), q0, batch
