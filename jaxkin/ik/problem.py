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
from jaxkin.model import cspace
from jaxkin.model.joints import is_pure_rotation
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
    return w


def limits(robot: Robot) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(lower, upper, wrap) with wrap True for the coordinates that are circles of the
    configuration space (`jaxkin.cspace.wrapping`: angles without limits, continuous joints
    among them), kept in (-pi, pi]."""
    wrap = cspace.wrapping(robot)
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


def poses(robot: Robot, q: jax.Array, links: tuple[int, ...], layout: str = "auto"
          ) -> jax.Array:
    """World poses (N, L, 3, 4) of `links` for q (N, n); robot already in q's dtype
    (`layout` as for `tree.transforms`)."""
    return tree.transforms(robot, q, links, rows=3, layout=layout)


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


def working_dtype(robot: Robot, target, q0):
    """The dtype a solve works in: q0's if given (floating), else the targets', else the
    robot's; read from dtypes only, so the same on the host and under tracing."""
    def floating(x):
        dt = jax.dtypes.canonicalize_dtype(x.dtype if hasattr(x, "dtype") else np.asarray(x).dtype)
        return dt if jnp.issubdtype(dt, jnp.floating) else None

    dt = floating(q0) if q0 is not None else None
    if q0 is not None:
        return dt if dt is not None else robot.dtype
    return floating(target) or robot.dtype


def check_values(robot: Robot, target, link, weights, q0) -> tuple[tuple[int, ...], int]:
    """The entry checks that read values, on the host, before the solver is traced.

    `prepare` runs inside the solver's jit, where its value checks see tracers and pass:
    this makes them first on concrete inputs (targets rigid, weights non-negative and not all
    zero for a link), with no device computation. Shape errors are left to `prepare`, which
    raises them while tracing. Returns (task rows: the residual rows with non-zero weight, the
    number of target elements B).
    """
    links, single = parse_links(robot, link)
    L = len(links)
    t_shape = tuple(jnp.shape(target))
    tail = (4, 4) if single else (L, 4, 4)
    if len(t_shape) < len(tail) or t_shape[-len(tail):] != tail:
        return tuple(range(6 * L)), 0  # prepare raises the shape error
    B = int(np.prod(t_shape[:-len(tail)]))
    if not isinstance(target, jax.core.Tracer):
        T = np.asarray(target).astype(working_dtype(robot, target, q0))
        _check_concrete_poses(T[..., None, :, :] if single else T)
    rows = tuple(range(6 * L))
    if weights is not None and not isinstance(weights, jax.core.Tracer):
        w = np.asarray(weights, np.float64)
        if w.shape == (6,):
            w = np.broadcast_to(w, (L, 6))
        if w.shape == (L, 6):
            check_weight_values(w, [robot.link_names[i] for i in links])
            rows = tuple(int(i) for i in np.flatnonzero(w.reshape(-1) > 0))
    return rows, B


def prepare(robot: Robot, target, link, weights, q0):
    """Common entry checks: returns (robot in the working dtype, links, single, targets (B, L,
    4, 4), weights (L, 6), q0 (B, n) or None, batch shape)."""
    links, single = parse_links(robot, link)
    dtype = working_dtype(robot, target, q0)
    if q0 is not None:
        q0 = robot.check_q(q0)
    target = check_targets(jnp.asarray(target), len(links), single, dtype)
    batch = target.shape[:-3]
    B = int(np.prod(batch)) if batch else 1
    target = target.reshape(B, len(links), 4, 4)
    if q0 is not None:
        q0 = jnp.broadcast_to(q0.astype(dtype), (*batch, robot.num_joints)).reshape(B, -1)
    robot_c = robot.astype(dtype) if robot.dtype != dtype else robot
    w = check_weights(weights, len(links), dtype)
    check_weight_values(w, [robot.link_names[i] for i in links])
    return robot_c, links, single, target, w, q0, batch


# ---- option checks ---------------------------------------------------------------------------


def check_positive(name: str, value, unit: str) -> float:
    """A finite positive Python float (tolerances, gains); ValueError naming the option."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a positive number ({unit}), got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name}: expected a positive number ({unit}), got {value!r}")
    return v


def check_count(name: str, value, minimum: int) -> int:
    """An integer option >= minimum (iteration caps, restarts); ValueError naming it."""
    if isinstance(value, float | np.floating) and float(value).is_integer():
        value = int(value)  # max_iters=1e3
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value}")
    return int(value)


def check_weight_values(w: jax.Array, link_names: Sequence[str]) -> None:
    """Concrete weights: finite, >= 0 and not all zero for any link (which would make every
    configuration a solution)."""
    if isinstance(w, jax.core.Tracer):
        return
    a = np.asarray(w)
    if not np.all(np.isfinite(a)):
        raise ValueError("weights: must be finite")
    if np.any(a < 0):
        raise ValueError("weights: must be >= 0")
    zero = np.flatnonzero(~np.any(a > 0, axis=-1))
    if zero.size:
        raise ValueError(
            f"weights: all zero for link {link_names[int(zero[0])]!r}, so any configuration "
            "would count as reaching it; give it a non-zero weight on some axis or leave the "
            "link out")


def parse_active(robot: Robot, active) -> tuple[bool, ...] | None:
    """`active=` as a static (num_joints,) tuple of bools, or None (all joints active).

    Accepts a joint name, a sequence of joint names (coordinates of `robot.joint_names`), or a
    boolean mask of shape (num_joints,). Unknown names raise KeyError with the closest ones.
    """
    if active is None:
        return None
    n = robot.num_joints
    if isinstance(active, str):
        active = [active]
    if isinstance(active, np.ndarray | jax.Array) or (
            isinstance(active, Sequence) and len(active) > 0
            and all(isinstance(a, bool | np.bool_) for a in active)):
        if isinstance(active, jax.core.Tracer):
            raise ValueError("active: must be concrete (names or a boolean mask), not traced")
        a = np.asarray(active)
        if a.dtype != np.bool_:
            raise ValueError(f"active: expected joint names or a boolean mask of shape ({n},), "
                             f"got an array of dtype {a.dtype}")
        if a.shape != (n,):
            raise ValueError(f"active: expected a boolean mask of shape ({n},) for the {n} "
                             f"coordinates of robot {robot.name!r}, got {a.shape}")
        mask = tuple(bool(x) for x in a)
    elif isinstance(active, Sequence) and all(isinstance(a, str) for a in active):
        on = set()
        for name in active:
            if name not in robot.joint_names and name in robot.all_joint_names:
                kind = robot.joint_info(name).kind
                raise ValueError(f"active: joint {name!r} has no coordinate of its own "
                                 f"({kind}{' or mimic' if kind != 'fixed' else ''}); "
                                 f"coordinates: {list(robot.joint_names)}")
            try:
                on.add(robot.joint_index(name))
            except KeyError as e:
                raise KeyError(f"active: {e.args[0]}") from None
        mask = tuple(i in on for i in range(n))
    else:
        raise ValueError(f"active: expected joint names or a boolean mask of shape ({n},), "
                         f"got {active!r}")
    if not any(mask):
        raise ValueError("active: no joint is active, so there is nothing to solve for")
    return None if all(mask) else mask


def check_held(robot: Robot, q0: jax.Array, mask: tuple[bool, ...]) -> None:
    """Concrete q0: the held (inactive) coordinates must be finite and within their limits."""
    if isinstance(q0, jax.core.Tracer):
        return
    q = np.asarray(q0).reshape(-1, robot.num_joints)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    cont = np.asarray(robot.continuous)
    for i, on in enumerate(mask):
        if on:
            continue
        v = q[:, i]
        name = robot.joint_names[i]
        if not np.all(np.isfinite(v)):
            raise ValueError(f"q0: held joint {name!r} is not finite")
        if not cont[i] and (np.any(v < lo[i]) or np.any(v > hi[i])):
            raise ValueError(f"q0: held joint {name!r} = {v[(v < lo[i]) | (v > hi[i])][0]:.6g} "
                             f"is outside its limits [{lo[i]:.6g}, {hi[i]:.6g}]")


# ---- reach bound -----------------------------------------------------------------------------


def _travel(robot: Robot, j: int):
    """Largest distance joint j's motion moves its child frame's origin (0 for rotations about
    an axis through the joint origin), or inf where that is not bounded."""
    info = robot.joints[j]
    if info.kind == "fixed" or info.kind == "spherical" or is_pure_rotation(info.kind):
        return 0.0
    if info.kind != "prismatic":
        return jnp.inf
    i = info.q_index[0] if info.q_index else info.mimic
    s, o = robot.q_scale[j], robot.q_offset[j]
    return jnp.maximum(jnp.abs(s * robot.lower[i] + o), jnp.abs(s * robot.upper[i] + o))


ROUNDING_GUARD = 3.0
"""Rounding guard of the success test, in units of the working dtype's epsilon (see
`certified_tolerances`)."""


def certified_tolerances(robot: Robot, links: tuple[int, ...], pos_tol: float, rot_tol: float,
                         dtype) -> tuple[jax.Array, jax.Array]:
    """Tolerances (L,) each for the solver's own success test, tightened by rounding guards.

    The solver measures its error with FK in the working dtype, against a target already
    rounded to it; in float32 that measure differs from the exact error by up to about 2 eps
    times the chain's length scale (Panda and UR5, 10^5 configurations each: at most
    2.6e-7 m of FK rounding plus 6.6e-8 m of target rounding, about 2 eps x 1.42 m). A solve
    that stopped at 9.7e-7 m by its own measure could so be 1.0e-6 m away in truth. The test
    therefore asks for pos_tol - ROUNDING_GUARD eps s_l, with s_l = |anchor_l| + reach_l
    (`reach_bounds`, a bound on every position along link l's chain), and
    rot_tol - ROUNDING_GUARD eps m_l, m_l the moving joints on the chain; never below a
    quarter of the tolerance. In float64 the guards are below 1e-14 and change nothing.
    """
    eps = float(jnp.finfo(dtype).eps)
    anchors, reach = reach_bounds(robot, links)
    scale = jnp.linalg.norm(anchors, axis=-1) + reach
    moving = jnp.asarray([len(tree.moving_path(robot, link)) for link in links], dtype)
    pos = jnp.maximum(pos_tol - ROUNDING_GUARD * eps * scale, 0.25 * pos_tol)
    rot = jnp.maximum(rot_tol - ROUNDING_GUARD * eps * moving, 0.25 * rot_tol)
    return pos.astype(dtype), rot.astype(dtype)


def reach_bounds(robot: Robot, links: tuple[int, ...]):
    """(anchors (L, 3), reach (L,)): every configuration within the limits puts link l's
    origin within reach[l] of anchors[l], the origin of its chain's first moving joint (fixed
    in the world). A sum of placement lengths and prismatic travels along the chain: a bound,
    tight for a chain stretched straight."""
    dtype = robot.T_parent_joint.dtype
    anchors, reaches = [], []
    for link in links:
        chain = [robot.link_joint[i] for i in robot.ancestors(link) if robot.link_joint[i] >= 0]
        T = jnp.eye(4, dtype=dtype)
        reach = jnp.zeros((), dtype)
        moving = False
        for j in chain:
            info = robot.joints[j]
            if not moving:
                T = T @ robot.T_parent_joint[j]
                if info.kind == "fixed":
                    if info.has_post:
                        T = T @ robot.T_joint_child[j]
                    continue
                moving, anchor = True, T[:3, 3]
            else:
                reach = reach + jnp.linalg.norm(robot.T_parent_joint[j][:3, 3])
            reach = reach + _travel(robot, j)
            if info.has_post:
                reach = reach + jnp.linalg.norm(robot.T_joint_child[j][:3, 3])
        if not moving:
            anchor = T[:3, 3]
        anchors.append(anchor)
        reaches.append(jnp.asarray(reach, dtype))
    return jnp.stack(anchors), jnp.stack(reaches)
