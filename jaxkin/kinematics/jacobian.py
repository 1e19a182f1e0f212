"""Manipulator Jacobians in closed form from one FK pass, and by autodiff (MR 5.1; Handbook 1.8).

Every Jacobian has shape (..., 6, num_joints), rows [angular; linear]. Frames:

* ``"space"``: MR's space Jacobian J_s; column k is the screw axis S_k(q) of coordinate k in
  the world frame, so the link's spatial twist is V_s = J_s qdot (MR eq. 5.11).
* ``"body"``: MR's body Jacobian J_b = Ad_{T_world_link^-1} J_s (MR eqs. 5.18, 5.22).
* ``"world_aligned"``: angular velocity and the velocity of the link origin, both in world
  coordinates (the Handbook's geometric Jacobian, Table 1.11; Pinocchio's
  LOCAL_WORLD_ALIGNED with its rows swapped): [w; v_o] = [[I, 0], [-[p], I]] J_s.

Closed form: the screw axes come from the joint frames that FK passes through, as in the
Handbook's Table 1.11 (a revolute joint contributes (z, -z x p), a prismatic one (0, z), and
multi-DOF joints one column per free mode). Columns of coordinates that do not move the link
are zero; a mimic joint adds its column, times its multiplier, to its driver's column.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.kinematics.fk import (
    _axis_index,
    _choose_traversal,
    _level_joint_data,
    _level_transforms,
    _link_transforms,
    _prepare,
    link_poses,
)
from jaxkin.lie import se3, so3
from jaxkin.model.robot import Robot

__all__ = ["FRAMES", "jacobian", "jacobians", "jacobian_autodiff", "point_jacobian",
           "jacobian_dot"]

FRAMES = ("space", "body", "world_aligned")


def _check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise ValueError(f"frame: expected one of {FRAMES}, got {frame!r}")
    return frame


def _local_columns(robot: Robot, j: int, vals) -> list[tuple[jax.Array, jax.Array]]:
    """Spatial twists (omega, v) in the joint frame of d/dq_k M(q), one per coordinate.

    Each entry is an array of shape (3,) (constant) or (B, 3).
    """
    info = robot.joints[j]
    kind = info.kind
    a = robot.axis[j]
    zero = jnp.zeros_like(a)
    if kind in ("revolute", "continuous"):
        return [(a, zero)]
    if kind == "prismatic":
        return [(zero, a)]
    if kind == "helical":
        return [(a, robot.pitch[j] * a)]
    if kind == "cylindrical":
        return [(a, zero), (zero, a)]
    if kind == "universal":
        R1 = so3.exp(vals[0][:, None] * a)
        return [(a, zero), (R1 @ robot.axis2[j], zero)]
    if kind in ("spherical", "free"):
        Jl = so3.left_jacobian(jnp.stack(vals[-3:], axis=-1))  # (B, 3, 3)
        cols = [Jl[..., :, k] for k in range(3)]
        if kind == "spherical":
            return [(c, zero) for c in cols]
        p = jnp.stack(vals[:3], axis=-1)
        eye = jnp.eye(3, dtype=a.dtype)
        return [(zero, eye[k]) for k in range(3)] + [(c, jnp.cross(p, c)) for c in cols]
    if kind == "planar":
        x, y, _ = vals
        u = robot.axis2[j]
        w = jnp.cross(a, u)
        p = x[:, None] * u + y[:, None] * w
        return [(zero, u), (zero, w), (jnp.broadcast_to(a, p.shape), jnp.cross(p, a))]
    if kind == "rolling":
        (theta,) = vals
        rp, rc = robot.radius[j, 0], robot.radius[j, 1]
        lin = (rp + rc) * rp / rc
        v = jnp.stack([lin * jnp.sin(theta), -lin * jnp.cos(theta), jnp.zeros_like(theta)], -1)
        w = jnp.zeros_like(a).at[2].set((rp + rc) / rc)
        return [(w, v)]
    raise ValueError(f"joint {info.name!r}: no Jacobian for kind {kind!r}")  # pragma: no cover


def _rotate(R: jax.Array, x: jax.Array) -> jax.Array:
    """R x for R (B, 3, 3) and x (3,) or (B, 3), as explicit multiply-adds.

    (XLA:CPU turns the equivalent broadcast-multiply-and-sum into a much slower strided
    reduction.)
    """
    return R[..., :, 0] * x[..., None, 0] + R[..., :, 1] * x[..., None, 1] + \
        R[..., :, 2] * x[..., None, 2]


def _cross(a: jax.Array, b: jax.Array) -> jax.Array:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _space_columns(robot: Robot, q: jax.Array, links: Sequence[int], traversal: str = "auto"):
    """Per link: its world pose (B, 3, 4) and its space Jacobian (B, 6, n) (MR eq. 5.11).

    q is (B, n) in the robot's dtype. The traversal is chosen by `fk._choose_traversal`
    (the IK solvers call this, so long chains get the level scan there too).
    """
    if _choose_traversal(robot, links, traversal) == "levels":
        T, J = _space_jacobians_levels(robot, q, links)
        return [(T[:, k], J[:, k]) for k in range(len(links))]
    return _space_columns_unrolled(robot, q, links)


def _space_columns_unrolled(robot: Robot, q: jax.Array, links: Sequence[int]):
    """`_space_columns` by the unrolled loop of `fk._link_transforms`."""
    frames: dict = {}
    world = _link_transforms(robot, q, links, joint_frames=frames)
    B, n = q.shape
    columns: dict[int, list] = {}
    for j, (W, vals) in frames.items():
        info = robot.joints[j]
        R, p = W[..., :3], W[..., 3]
        coords = [info.mimic] if info.mimic >= 0 else list(info.q_index)
        cols = []
        if info.axis_code:  # revolute / prismatic about a coordinate axis: a column of R
            k, sign = _axis_index(info.axis_code)
            axis = sign * R[..., :, k]
            if info.kind == "prismatic":
                local = [(None, axis)]
            else:
                local = [(axis, None)]
        else:
            local = [(_rotate(R, w_l), _rotate(R, v_l))
                     for w_l, v_l in _local_columns(robot, j, vals)]
        for coord, (w, v) in zip(coords, local, strict=True):
            if w is None:
                col = jnp.concatenate([jnp.zeros_like(v), v], axis=-1)
            else:
                v_col = _cross(p, w) if v is None else v + _cross(p, w)
                col = jnp.concatenate([w, v_col], axis=-1)
            if info.mimic >= 0:
                col = robot.q_scale[j] * col
            cols.append((coord, col))
        columns[j] = cols
    out = []
    for link in links:
        per_coord: dict[int, jax.Array] = {}
        for i in robot.ancestors(link):
            j = robot.link_joint[i]
            for coord, col in columns.get(j, []) if j >= 0 else []:
                per_coord[coord] = per_coord[coord] + col if coord in per_coord else col
        zero = jnp.zeros((B, 6), q.dtype)
        J = jnp.stack([per_coord.get(k, zero) for k in range(n)], axis=-1)
        out.append((world[link], J))
    return out


def _space_jacobians_levels(robot: Robot, q: jax.Array, links: Sequence[int]):
    """World poses (B, L, 3, 4) and space Jacobians (B, L, 6, n) via the level scan of FK.

    The same columns as `_space_columns`, vectorised over the joint frames the scan returns:
    a supported 1-DOF joint with frame (R, p), axis a, rotation gain kw and translation t
    per unit value (`_level_joint_data`) has the column [kw R a; R t + p x (kw R a)], times
    its mimic multiplier, added to its driving coordinate's column.
    """
    T, frames, joint, slot_of_link = _level_transforms(robot, q, links, joint_frames=True)
    _, _, axis, kw, t, _, scale, _ = _level_joint_data(robot, joint[None], q.dtype)
    axis, kw, t, scale = axis[0], kw[0], t[0], scale[0]
    R, p = frames[:, :, :3], frames[:, :, 3]  # (S, 3, 3, B), (S, 3, B)

    def rotate(x):  # R x for per-slot constant vectors x (S, 3)
        return sum(R[:, :, k] * x[:, None, k, None] for k in range(3))

    w = kw[:, None, None] * rotate(axis)
    v = rotate(t) + _cross(p.swapaxes(1, 2), w.swapaxes(1, 2)).swapaxes(1, 2)
    cols = scale[:, None, None] * jnp.concatenate([w, v], axis=1)  # (S, 6, B)
    zero_slot = cols.shape[0]
    cols = jnp.concatenate([cols, jnp.zeros_like(cols[:1])], axis=0)

    # Static gather plan: entry [k, l, c] is the k-th slot feeding coordinate c of link l.
    B, n = q.shape
    feeds: list[list[list[int]]] = [[[] for _ in range(n)] for _ in links]
    for li, link in enumerate(links):
        for i in robot.ancestors(link):
            j = robot.link_joint[i]
            if j < 0 or robot.joints[j].kind == "fixed":
                continue
            info = robot.joints[j]
            coord = info.mimic if info.mimic >= 0 else info.q_index[0]
            feeds[li][coord].append(slot_of_link[i])
    K = max([1] + [len(f) for per_link in feeds for f in per_link])
    plan = np.full((K, len(links), n), zero_slot, dtype=np.int32)
    for li, per_link in enumerate(feeds):
        for c, slots in enumerate(per_link):
            plan[: len(slots), li, c] = slots
    J = sum(cols[plan[k]] for k in range(K))  # (L, n, 6, B)
    return T, jnp.transpose(J, (3, 0, 2, 1))


def _change_frame(J: jax.Array, T: jax.Array, frame: str, point=None) -> jax.Array:
    """Convert a space Jacobian (..., 6, n) to `frame` given the link pose T (..., 3 or 4, 4)."""
    if frame == "space":
        return J
    w, v = J[..., :3, :], J[..., 3:, :]
    R, p = T[..., :3, :3], T[..., :3, 3]
    if point is not None:
        p = se3.apply(T, point)
    # Velocity of the point p: v + w x p = v - p x w (explicit; p broadcasts over columns).
    px, py, pz = p[..., 0, None], p[..., 1, None], p[..., 2, None]
    wx, wy, wz = w[..., 0, :], w[..., 1, :], w[..., 2, :]
    p_cross_w = jnp.stack([py * wz - pz * wy, pz * wx - px * wz, px * wy - py * wx], axis=-2)
    v_p = v - p_cross_w
    if frame == "world_aligned":
        return jnp.concatenate([w, v_p], axis=-2)

    def rt(x):  # R^T x for x (B, 3, n)
        return sum(R[..., j, :, None] * x[..., j, None, :] for j in range(3))

    return jnp.concatenate([rt(w), rt(v_p)], axis=-2)


def jacobians(
    robot: Robot, q: jax.Array, links: Sequence[str | int], frame: str = "space", *,
    traversal: str = "auto",
) -> jax.Array:
    """Closed-form Jacobians of several links from one FK pass.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        links: link names or indices.
        frame: "space", "body" or "world_aligned" (see the module docstring).
        traversal: "auto", "unrolled" or "levels": how FK walks the tree (same results;
            `jaxkin.kinematics.fk.TRAVERSALS`).
    Returns:
        (..., len(links), 6, num_joints) Jacobians, rows [angular; linear], dtype of q.
    """
    _check_frame(frame)
    idx = [robot.link_index(link) for link in links]
    path = _choose_traversal(robot, idx, traversal)
    robot_c, qb, batch = _prepare(robot, q)
    B = qb.shape[0]
    if path == "levels":
        T, Js = _space_jacobians_levels(robot_c, qb, idx)
    else:
        per_link = _space_columns_unrolled(robot_c, qb, idx)
        Js = jnp.stack([J for _, J in per_link], axis=1)
        T = None
        if frame != "space":
            T = jnp.stack([jnp.broadcast_to(world, (B, 3, 4)) for world, _ in per_link], axis=1)
    if frame != "space":
        Js = _change_frame(Js, T, frame)
    return Js.reshape(*batch, len(idx), 6, robot.num_joints)


def jacobian(
    robot: Robot, q: jax.Array, link: str | int, frame: str = "space", *,
    traversal: str = "auto",
) -> jax.Array:
    """Closed-form Jacobian of one link (MR 5.1.1-5.1.2; Handbook Table 1.11).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index.
        frame: "space" (MR J_s), "body" (MR J_b) or "world_aligned" (link-origin velocity
            and angular velocity in world coordinates).
        traversal: "auto", "unrolled" or "levels" (see `jacobians`).
    Returns:
        (..., 6, num_joints) Jacobian, rows [angular; linear].
    Raises:
        ValueError: unknown frame or wrong q shape; KeyError: unknown link.
    """
    return jacobians(robot, q, [link], frame, traversal=traversal)[..., 0, :, :]


def point_jacobian(robot: Robot, q: jax.Array, link: str | int, point) -> jax.Array:
    """Jacobian of a point fixed on a link: rows [w; v_point], both in world coordinates.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index.
        point: (..., 3) the point in the link frame.
    Returns:
        (..., 6, num_joints); the last three rows map qdot to the point's world velocity.
    """
    Js = jacobian(robot, q, link, "space")
    T = link_poses(robot, q, [link])[..., 0, :, :]
    point = jnp.asarray(point, Js.dtype)
    return _change_frame(Js, T, "world_aligned", point=point)


def jacobian_autodiff(
    robot: Robot, q: jax.Array, link: str | int, frame: str = "space"
) -> jax.Array:
    """Jacobian by forward-mode autodiff through FK: [dT/dq_k T^-1]^vee, then `frame`.

    Independent of the closed form above (it only uses FK), so the two check each other.
    Costs num_joints forward-mode tangents through FK.

    Returns:
        (..., 6, num_joints), same conventions as `jacobian`.
    """
    _check_frame(frame)
    idx = robot.link_index(link)
    q = robot.check_q(q)

    def pose(qq):
        return link_poses(robot, qq, [idx])[..., 0, :, :]

    T = pose(q)
    eye = jnp.eye(robot.num_joints, dtype=q.dtype)
    tangents = jnp.broadcast_to(eye, (*q.shape[:-1], *eye.shape))
    # One forward-mode tangent per coordinate, vectorised: dT has shape (..., n, 4, 4).
    dT = jax.vmap(lambda t: jax.jvp(pose, (q,), (t,))[1], in_axes=-2, out_axes=-3)(tangents)
    twists = se3.vee(dT @ se3.inverse(T)[..., None, :, :])  # (..., n, 6) spatial twists
    Js = jnp.swapaxes(twists, -1, -2)
    return _change_frame(Js, T, frame)


def jacobian_dot(
    robot: Robot, q: jax.Array, qdot: jax.Array, link: str | int, frame: str = "space"
) -> jax.Array:
    """Time derivative dJ/dt = sum_k dJ/dq_k qdot_k, by forward-mode autodiff of `jacobian`.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        qdot: (..., num_joints) joint velocities.
        link: link name or index.
        frame: as for `jacobian`.
    Returns:
        (..., 6, num_joints).
    """
    q = robot.check_q(q)
    qdot = jnp.asarray(qdot, q.dtype)
    return jax.jvp(lambda qq: jacobian(robot, qq, link, frame), (q,), (qdot,))[1]

