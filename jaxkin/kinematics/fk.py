"""Forward kinematics of kinematic trees, batched over any leading axes of q.

FK is one pass over the links in storage (topological) order:

    T_world_child = T_world_parent @ T_parent_joint @ M_kind(q) @ T_joint_child

(MR ch. 4, Handbook section 1.6). Poses are carried as (batch, 3, 4) arrays. The fixed
placement T_world_parent @ T_parent_joint is one matrix product with a constant, which XLA runs
as a GEMM over the whole batch; the joint motion is then applied column-wise (an axis-aligned
revolute joint mixes two columns with cos and sin, a prismatic one adds to the last column).
The matrix products also bound XLA's fusion: an all-elementwise formulation lets XLA inline a
link's whole ancestry into every output component, which multiplies both compile time and
run time by the number of outputs. Sines and cosines of all joint angles are computed once.
Links fixed to the root cost nothing per configuration.

`link_pose` and `link_poses` trace only the ancestors of the links asked for.

That loop is unrolled into one straight-line program, fastest for arm-sized robots but with
a compile time that grows with the number of joints. Past `LEVELS_MIN_JOINTS` moving joints
FK switches to a `lax.scan` over depth levels, vectorised within a level, whose compile time
does not grow (`traversal=` forces either; `_choose_traversal` is the one place that
decides; see the comment above `TRAVERSALS`).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import so3
from jaxkin.model.robot import Robot

__all__ = ["forward_kinematics", "link_pose", "link_poses"]


def _axis_index(code: str) -> tuple[int, float]:
    return "xyz".index(code[-1]), (-1.0 if code.startswith("-") else 1.0)


def _rotate_about_axis(W: jax.Array, code: str, c: jax.Array, s: jax.Array) -> jax.Array:
    """W @ [[Rot(axis, theta), 0], [0, 1]] for a coordinate axis, from cos/sin of shape (B,)."""
    k, sign = _axis_index(code)
    s = sign * s
    c, s = c[:, None], s[:, None]
    i, j = {0: (1, 2), 1: (2, 0), 2: (0, 1)}[k]  # Rot(e_k) mixes columns i, j
    cols = [W[..., m] for m in range(4)]
    wi, wj = cols[i], cols[j]
    cols[i] = c * wi + s * wj
    cols[j] = c * wj - s * wi
    return jnp.stack(cols, axis=-1)


def _apply_motion(W: jax.Array, R: jax.Array | None, p: jax.Array | None) -> jax.Array:
    """W @ [[R, p], [0, 1]] with W (B, 3, 4), R (B, 3, 3) or None, p (B, 3) or None."""
    Wr, Wp = W[..., :3], W[..., 3]
    if R is not None:
        Wr_new = sum(Wr[..., :, j : j + 1] * R[:, None, j, :] for j in range(3))
    else:
        Wr_new = Wr
    if p is not None:
        Wp = Wp + sum(Wr[..., :, j] * p[:, j : j + 1] for j in range(3))
    return jnp.concatenate([Wr_new, Wp[..., None]], axis=-1)


def _rodrigues(a: jax.Array, c: jax.Array, s: jax.Array) -> jax.Array:
    """Rot(a, theta) = c I + s [a] + (1 - c) a a^T, a (3,), c and s (B,) -> (B, 3, 3)."""
    c, s = c[:, None, None], s[:, None, None]
    eye = jnp.eye(3, dtype=a.dtype)
    return c * eye + s * so3.hat(a) + (1.0 - c) * (a[:, None] * a[None, :])


def _joint_motion(robot: Robot, j: int, W: jax.Array, vals, cs) -> jax.Array:
    """Apply joint j's motion M(q) to the joint frame W (B, 3, 4). `cs`: (cos, sin) or None."""
    info = robot.joints[j]
    kind = info.kind
    a = robot.axis[j]
    if kind == "fixed":
        return W
    if kind in ("revolute", "continuous"):
        c, s = cs
        if info.axis_code:
            return _rotate_about_axis(W, info.axis_code, c, s)
        return _apply_motion(W, _rodrigues(a, c, s), None)
    if kind == "prismatic":
        (d,) = vals
        if info.axis_code:
            k, sign = _axis_index(info.axis_code)
            return W.at[..., 3].add((sign * d)[:, None] * W[..., k])
        return _apply_motion(W, None, d[:, None] * a)
    if kind == "helical":
        (theta,) = vals
        c, s = cs
        return _apply_motion(W, _rodrigues(a, c, s), (robot.pitch[j] * theta)[:, None] * a)
    if kind == "cylindrical":
        _, d = vals
        c, s = cs
        return _apply_motion(W, _rodrigues(a, c, s), d[:, None] * a)
    if kind == "universal":
        t1, t2 = vals
        R1 = _rodrigues(a, jnp.cos(t1), jnp.sin(t1))
        R2 = _rodrigues(robot.axis2[j], jnp.cos(t2), jnp.sin(t2))
        return _apply_motion(W, R1 @ R2, None)
    if kind == "spherical":
        return _apply_motion(W, so3.exp(jnp.stack(vals, axis=-1)), None)
    if kind == "planar":
        x, y, theta = vals
        u = robot.axis2[j]
        w = jnp.cross(a, u)
        p = x[:, None] * u + y[:, None] * w
        return _apply_motion(W, _rodrigues(a, jnp.cos(theta), jnp.sin(theta)), p)
    if kind == "free":
        x, y, z, rx, ry, rz = vals
        R = so3.exp(jnp.stack([rx, ry, rz], axis=-1))
        return _apply_motion(W, R, jnp.stack([x, y, z], axis=-1))
    if kind == "rolling":
        (theta,) = vals
        rp, rc = robot.radius[j, 0], robot.radius[j, 1]
        k = rp + rc
        phi = theta * (k / rc)
        W = _apply_motion(W, None, jnp.stack(
            [k * jnp.cos(theta), k * jnp.sin(theta), jnp.zeros_like(theta)], axis=-1))
        return _rotate_about_axis(W, "z", jnp.cos(phi), jnp.sin(phi))
    raise ValueError(f"joint {info.name!r}: unsupported kind {kind!r}")  # pragma: no cover


def _place(T: jax.Array, O: jax.Array) -> jax.Array:
    """T @ O for T (B, 3, 4) (or an unbatched (3, 4)) and a constant 4x4 O.

    A plain matrix product with a constant: XLA emits it as one GEMM over the batch, which
    also keeps it from fusing (and so re-computing) a parent's chain into each child.
    """
    if T.ndim == 2:
        return T[:, :3] @ O[:3] + jnp.concatenate(
            [jnp.zeros((3, 3), O.dtype), T[:, 3:]], axis=-1)
    B = T.shape[0]
    return (T.reshape(B * 3, 4) @ O).reshape(B, 3, 4)


def _link_transforms(
    robot: Robot, q: jax.Array, links: Sequence[int], joint_frames: dict | None = None
) -> dict:
    """World poses (B, 3, 4) of `links` and their ancestors, from q (B, n).

    Links reached from the root through fixed joints only are constant (3, 4) arrays. Only
    the poses of `links` are returned.
    If `joint_frames` is a dict, it receives, per moving joint on those paths, the world pose
    (B, 3, 4) of the joint frame before its motion, T_world_parent @ T_parent_joint (its
    columns carry the joint axes used by the closed-form Jacobians), and the joint's values.
    """
    needed: set[int] = set()
    for link in links:
        needed.update(robot.ancestors(link))
    order = sorted(needed)  # storage order is topological
    B = q.shape[0]

    # Effective value of every 1-DOF joint on the path, then one sin/cos for all angles.
    values: dict[int, list] = {}
    angle_joints: list[int] = []
    for i in order:
        j = robot.link_joint[i]
        if j < 0 or robot.joints[j].kind == "fixed":
            continue
        info = robot.joints[j]
        if info.kind in ("revolute", "continuous", "helical", "prismatic", "rolling"):
            if info.mimic >= 0:
                v = robot.q_scale[j] * q[:, info.mimic] + robot.q_offset[j]
            else:
                v = q[:, info.q_index[0]] + robot.q_offset[j]
            values[j] = [v]
        else:
            values[j] = [q[:, k] for k in info.q_index]
        if info.kind in ("revolute", "continuous", "helical", "cylindrical"):
            angle_joints.append(j)
    trig: dict[int, tuple] = {}
    if angle_joints:
        angles = jnp.stack([values[j][0] for j in angle_joints], axis=-1)
        cos, sin = jnp.cos(angles), jnp.sin(angles)
        trig = {j: (cos[:, k], sin[:, k]) for k, j in enumerate(angle_joints)}

    # Each pose is kept as (W, P): a (B, 3, 4) or constant (3, 4) array W times a pending
    # constant 4x4 P (or None). Constant factors (fixed joints, DH post-transforms, the next
    # joint's placement) are multiplied together unbatched and applied to the batch once,
    # when a moving joint or a requested link needs the pose.
    requested = set(links)
    eye = jnp.eye(4, dtype=q.dtype)[:3]
    lazy: dict[int, tuple] = {}
    world: dict[int, jax.Array] = {}

    def then(P, O):
        return O if P is None else P @ O

    for i in order:
        j = robot.link_joint[i]
        if j < 0:
            lazy[i] = (eye, None)
        else:
            info = robot.joints[j]
            W, P = lazy[info.parent]
            P = then(P, robot.T_parent_joint[j])
            if info.kind != "fixed":
                W = _place(W, P)
                if W.ndim == 2:
                    W = jnp.broadcast_to(W, (B, 3, 4))
                if joint_frames is not None:
                    joint_frames[j] = (W, values[j])
                W, P = _joint_motion(robot, j, W, values[j], trig.get(j)), None
            if info.has_post:
                P = then(P, robot.T_joint_child[j])
            lazy[i] = (W, P)
        if i in requested:
            W, P = lazy[i]
            world[i] = W if P is None else _place(W, P)
    return world


# ---- traversal choice ------------------------------------------------------------------------
#
# Two traversals compute the same poses; `_choose_traversal` is the only place that picks one.
#
# * "unrolled" (`_link_transforms`): a Python loop over the links, so XLA gets one straight-line
#   program. Fastest for arm-sized robots, but program size, and with it compile time, grows
#   with the number of moving joints: FK compiled in 0.4 s for 6 joints, 2.1 s for 30, 6.8 s
#   for a 100-joint chain and 15 s for a 200-link tree (2-core CPU at load ~2.5;
#   benchmarks/bench_scaling.py, "joints").
# * "levels" (`_level_transforms`): a `lax.scan` over depth levels, vectorised over the links
#   of a level (brax/MJX style, levels packed into lanes as wide as the widest level), so the
#   program has one level body whatever the robot's size: compile time stays about 1 s. Its
#   run time is that of D levels x W lanes plus the loop's per-level cost: about the unrolled
#   loop's for FK of large trees, 2-4x slower for FK of arms and long chains and for the
#   Jacobian of long chains. Supports fixed, revolute, continuous, prismatic and helical
#   joints (mimic included); robots with other joint kinds always use "unrolled".
#
# "auto" picks "levels" when the links asked for depend on at least LEVELS_MIN_JOINTS moving
# joints and every joint on their paths is supported.

TRAVERSALS = ("auto", "unrolled", "levels")
LEVELS_MIN_JOINTS = 48
"""Moving joints on the requested paths from which "auto" switches to the level scan."""

_LEVEL_KINDS = frozenset({"fixed", "revolute", "continuous", "prismatic", "helical"})


def _needed_links(robot: Robot, links: Sequence[int]) -> list[int]:
    needed: set[int] = set()
    for link in links:
        needed.update(robot.ancestors(link))
    return sorted(needed)  # storage order is topological


def _choose_traversal(robot: Robot, links: Sequence[int], traversal: str) -> str:
    """"unrolled" or "levels" for computing `links` (see the comment above TRAVERSALS)."""
    if traversal not in TRAVERSALS:
        raise ValueError(f"traversal: expected one of {TRAVERSALS}, got {traversal!r}")
    if traversal == "unrolled":
        return traversal
    joints = [robot.joints[robot.link_joint[i]] for i in _needed_links(robot, links)
              if robot.link_joint[i] >= 0]
    unsupported = [j for j in joints if j.kind not in _LEVEL_KINDS]
    if traversal == "levels":
        if unsupported:
            j = unsupported[0]
            raise ValueError(
                f"traversal='levels' supports {sorted(_LEVEL_KINDS)} joints; joint {j.name!r} "
                f"of robot {robot.name!r} is {j.kind!r} (use traversal='unrolled' or 'auto')")
        return traversal
    moving = sum(j.kind != "fixed" for j in joints)
    return "levels" if not unsupported and moving >= LEVELS_MIN_JOINTS else "unrolled"


def _level_layout(robot: Robot, links: Sequence[int]):
    """Static (numpy) layout of the level scan over the ancestors of `links`.

    The needed links split into chains: a link continues its parent's chain when it comes
    right after it in storage order (depth-first, so a serial branch is one chain). Chains
    are packed into W lanes (greedy interval colouring by depth, W = the widest level), and
    link i gets slot (depth d, lane) of level d. Flat slot numbers are lane * D + d, so each
    chain is a contiguous run of slots, and FK of all links in storage order is a few static
    slices (one per chain), not a gather.

    Returns:
        (slot_of_link {link: flat slot}, joint (D, W) joint index per slot or -1 for the
        root and padding, parent (D, W) lane of the parent in the previous level).
    """
    order = _needed_links(robot, links)
    depth: dict[int, int] = {}
    lane: dict[int, int] = {}
    lane_free_from: list[int] = []  # per lane, the first depth it is free again
    prev = None
    for i in order:
        p = robot.link_parent[i]
        depth[i] = 0 if p < 0 else depth[p] + 1
        if p >= 0 and p == prev and lane_free_from[lane[p]] == depth[i]:
            lane[i] = lane[p]  # continue the parent's chain
        else:
            free = [k for k, d in enumerate(lane_free_from) if d <= depth[i]]
            lane[i] = free[0] if free else len(lane_free_from)
            if not free:
                lane_free_from.append(0)
        lane_free_from[lane[i]] = depth[i] + 1
        prev = i
    D, W = max(depth.values()) + 1, len(lane_free_from)
    joint = np.full((D, W), -1, dtype=np.int32)
    parent = np.zeros((D, W), dtype=np.int32)
    for i in order:
        if depth[i] > 0:
            joint[depth[i], lane[i]] = robot.link_joint[i]
            parent[depth[i], lane[i]] = lane[robot.link_parent[i]]
    slot_of_link = {i: lane[i] * D + depth[i] for i in order}
    return slot_of_link, joint, parent


def _take_rows(rows: jax.Array, slots: Sequence[int]) -> jax.Array:
    """rows[:, slots] for static slots, as one static slice per run of consecutive slots."""
    runs: list[list[int]] = []
    for k in slots:
        if runs and k == runs[-1][1]:
            runs[-1][1] += 1
        else:
            runs.append([k, k + 1])
    parts = [rows[:, a:b] for a, b in runs]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=1)


def _level_joint_data(robot: Robot, joint: np.ndarray, dtype):
    """Per slot (D, W): placement, post-transform, axis, rotation gain, translation per unit of
    the joint value, and how the value comes from q (scale * q[source] + offset).

    The motion of a supported 1-DOF joint with value v is [[Rot(a, kw v), v t], [0, 1]]:
    revolute/continuous kw = 1, t = 0; helical kw = 1, t = pitch a; prismatic kw = 0, t = a;
    fixed (and padding) kw = 0, t = 0, the identity.
    """
    nj = len(robot.joints)
    idx = np.where(joint >= 0, joint, 0)
    real = joint >= 0
    kind = np.array([robot.joints[j].kind if r else "fixed" for j, r in
                     zip(idx.ravel(), real.ravel(), strict=True)]).reshape(joint.shape)
    rot = np.isin(kind, ("revolute", "continuous", "helical"))
    moving = kind != "fixed"
    mimic = np.array([robot.joints[j].mimic for j in range(nj)], dtype=np.int32)[idx]
    q_index = np.array([robot.joints[j].q_index[0] if robot.joints[j].q_index else 0
                        for j in range(nj)], dtype=np.int32)[idx]
    source = np.where(mimic >= 0, mimic, q_index)
    source = np.where(moving, source, 0)

    eye = jnp.eye(4, dtype=dtype)
    real_ = jnp.asarray(real)[..., None, None]
    T_pj = jnp.where(real_, robot.T_parent_joint[idx], eye)
    T_jc = jnp.where(real_, robot.T_joint_child[idx], eye)
    axis = robot.axis[idx]
    zero = jnp.zeros((), dtype)
    one = jnp.ones((), dtype)
    kw = jnp.where(jnp.asarray(rot), one, zero)
    t = jnp.where(jnp.asarray(kind == "helical")[..., None], robot.pitch[idx][..., None] * axis,
                  jnp.where(jnp.asarray(kind == "prismatic")[..., None], axis, zero))
    scale = jnp.where(jnp.asarray(moving & (mimic >= 0)), robot.q_scale[idx],
                      jnp.where(jnp.asarray(moving), one, zero))
    offset = jnp.where(jnp.asarray(moving), robot.q_offset[idx], zero)
    return T_pj, T_jc, axis, kw, t, source, scale, offset


def _place_slots(A: jax.Array, T: jax.Array) -> jax.Array:
    """A @ T for poses A (W, 3, 4, B) (batch last) and per-slot constants T (W, 4, 4)."""
    out = sum(A[:, :, k : k + 1] * T[:, None, k, :, None] for k in range(3))
    # Concatenation, not .at[].add: that lowers to a scatter, slow on XLA:CPU.
    return jnp.concatenate([out[:, :, :3], out[:, :, 3:] + A[:, :, 3:]], axis=2)


def _move_slots(A: jax.Array, R: jax.Array, p: jax.Array) -> jax.Array:
    """A @ [[R, p], [0, 1]] for A (W, 3, 4, B), R (W, 3, 3, B), p (W, 3, B)."""
    R_new = sum(A[:, :, k : k + 1] * R[:, None, k] for k in range(3))
    p_new = A[:, :, 3] + sum(A[:, :, k] * p[:, None, k] for k in range(3))
    return jnp.concatenate([R_new, p_new[:, :, None]], axis=2)


def _level_transforms(
    robot: Robot, q: jax.Array, links: Sequence[int], joint_frames: bool = False
):
    """World poses (B, len(links), 3, 4) of `links` by a `lax.scan` over depth levels.

    Inside the scan the batch is the last (minor) axis, (W, 3, 4, B), so every product
    vectorises over the batch; the 3x4 blocks are explicit multiply-adds.
    With `joint_frames`, also returns the flat per-slot joint frames (S, 3, 4, B) (the pose
    T_world_parent @ T_parent_joint before the motion, batch last), the static joint index
    per slot (S,) (-1 for root and padding) and the flat slot of every needed link.
    """
    slot_of_link, joint, parent = _level_layout(robot, links)
    D, W = joint.shape
    B = q.shape[0]
    dtype = q.dtype
    T_pj, T_jc, axis, kw, t, source, scale, offset = _level_joint_data(robot, joint, dtype)
    v = scale[..., None] * jnp.moveaxis(q[:, source], 0, -1) + offset[..., None]  # (D, W, B)
    eye3 = jnp.eye(3, dtype=dtype)[None, :, :, None]

    def level(prev, xs):
        parent_slot, T_pj, T_jc, a, kw, t, v = xs  # one level: (W, ...) and v (W, B)
        W_joint = _place_slots(prev[parent_slot], T_pj)
        theta = kw[:, None] * v
        c, s = jnp.cos(theta)[:, None, None], jnp.sin(theta)[:, None, None]  # (W, 1, 1, B)
        R = (c * eye3 + s * so3.hat(a)[..., None]
             + (1.0 - c) * (a[:, :, None] * a[:, None, :])[..., None])  # Rodrigues
        p = t[:, :, None] * v[:, None, :]  # (W, 3, B)
        W_child = _place_slots(_move_slots(W_joint, R, p), T_jc)
        # Emitted batch-major, (B, W * 12): the final reordering then moves whole rows.
        pose_rows = W_child.reshape(W * 12, B).T
        return W_child, ((pose_rows, W_joint) if joint_frames else pose_rows)

    init = jnp.broadcast_to(jnp.eye(4, dtype=dtype)[:3, :, None], (W, 3, 4, B))
    xs = (jnp.asarray(parent), T_pj, T_jc, axis, kw, t, v)
    _, ys = jax.lax.scan(level, init, xs)
    rows = ys[0] if joint_frames else ys  # (D, B, W * 12)
    rows = jnp.transpose(rows.reshape(D, B, W, 12), (1, 2, 0, 3)).reshape(B, W * D, 12)
    out = _take_rows(rows, [slot_of_link[i] for i in links]).reshape(B, len(links), 3, 4)
    if not joint_frames:
        return out
    frames = jnp.swapaxes(ys[1], 0, 1).reshape(W * D, 3, 4, B)  # lane-major like the slots
    return out, frames, joint.T.reshape(-1), slot_of_link


def _pack(transforms: Sequence[jax.Array], B: int, dtype) -> jax.Array:
    """(B, n, 4, 4) from n poses of shape (B, 3, 4) or (3, 4).

    Each pose is written into the output with a `dynamic_update_slice` at a static offset,
    which XLA does in place, so a pose's buffer is freed once its children have used it:
    peak memory is the output plus about a quarter of it (B = 1e6, Panda), where one
    concatenation of all poses at the end (same speed on XLA:CPU) keeps every pose alive
    until then (1.75x the output; benchmarks/bench_scaling.py, memory section). Stacking
    (B, 3, 4) blocks on a new axis and padding the bottom rows afterwards is several times
    slower (benchmarks/bench_fk.py).
    """
    bottom = jnp.concatenate([jnp.zeros((3, 4), dtype), jnp.eye(4, dtype=dtype)[3:]])
    out = jnp.broadcast_to(bottom, (B, len(transforms), 4, 4))
    for i, T in enumerate(transforms):
        block = jnp.broadcast_to(T, (B, 3, 4))[:, None]
        out = jax.lax.dynamic_update_slice(out, block, (0, i, 0, 0))
    return out


def _prepare(robot: Robot, q) -> tuple[Robot, jax.Array, tuple[int, ...]]:
    q = robot.check_q(q)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    batch = q.shape[:-1]
    B = 1
    for b in batch:
        B *= b
    return robot, q.reshape(B, robot.num_joints), batch


def _pack_stacked(T: jax.Array) -> jax.Array:
    """(B, L, 4, 4) from stacked (B, L, 3, 4) poses."""
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], T.dtype), (*T.shape[:-2], 1, 4))
    return jnp.concatenate([T, bottom], axis=-2)


def link_poses(
    robot: Robot, q: jax.Array, links: Sequence[str | int], *, traversal: str = "auto"
) -> jax.Array:
    """World poses of several links, computing only what they need.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        links: link names or indices.
        traversal: "auto" (default), "unrolled" or "levels": how the tree is walked (same
            results; see TRAVERSALS in this module). "auto" keeps arm-sized robots on the
            straight-line program and bounds compile time for large ones.
    Returns:
        (..., len(links), 4, 4) poses T_world_link, in the order of `links`, dtype of q.
    """
    idx = [robot.link_index(link) for link in links]
    path = _choose_traversal(robot, idx, traversal)
    robot, qb, batch = _prepare(robot, q)
    if path == "levels":
        out = _pack_stacked(_level_transforms(robot, qb, idx))
    else:
        world = _link_transforms(robot, qb, idx)
        out = _pack([world[i] for i in idx], qb.shape[0], qb.dtype)
    return out.reshape(*batch, len(idx), 4, 4)


def forward_kinematics(robot: Robot, q: jax.Array, *, traversal: str = "auto") -> jax.Array:
    """World poses of all links (MR ch. 4; Handbook section 1.6).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations in ``robot.joint_names`` order; any leading axes.
        traversal: "auto", "unrolled" or "levels" (see `link_poses`).
    Returns:
        (..., num_links, 4, 4) poses T_world_link in ``robot.link_names`` order, dtype of q.
    Raises:
        ValueError: at trace time, if q does not end in (num_joints,), or for an unknown
            traversal (or "levels" on a robot with joint kinds it does not support).
    """
    return link_poses(robot, q, range(robot.num_links), traversal=traversal)


def link_pose(
    robot: Robot, q: jax.Array, link: str | int, *, traversal: str = "auto"
) -> jax.Array:
    """World pose of one link; only its ancestors are computed.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name (KeyError with the closest names on a typo) or index.
        traversal: "auto", "unrolled" or "levels" (see `link_poses`).
    Returns:
        (..., 4, 4) pose T_world_link, dtype of q.
    """
    return link_poses(robot, q, [link], traversal=traversal)[..., 0, :, :]
