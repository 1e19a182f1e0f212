"""The kinematics kernel: one pass over a kinematic tree, shared by every module that needs poses.

FK, the closed-form Jacobians, analytic Jacobians, IK, workspace sampling and plotting all go
through the functions of this module and nothing else; it is the only code that walks the
tree, and it reads everything kind-specific from the joint table (`jaxkin.model.joints.KINDS`).

One pass in storage (topological) order computes

    T_world_child = T_world_parent @ T_parent_joint @ M_kind(q) @ T_joint_child

(MR ch. 4; Handbook section 1.6). Two traversals compute the same numbers:

* ``"unrolled"`` (`walk`): a Python loop over the links, so XLA sees one straight-line program.
  Every pose is kept as twelve arrays of shape (B,) (`jaxkin.lie.components`), so each product
  is a few fused, vectorised multiply-adds over the batch; constant factors (fixed joints,
  placements, DH post-transforms) are multiplied together unbatched and applied once; the sines
  and cosines of all joint angles are computed in one call. Program size grows with the number
  of moving joints, and so does compile time.
* ``"levels"`` (`level_walk`): a `lax.scan` over depth levels, vectorised over the links of a
  level (levels packed into lanes as wide as the widest level), so the program has one level
  body whatever the robot's size and compile time stays flat. Supports the kinds with a
  `screw` entry in the joint table (fixed, revolute, continuous, prismatic, helical; mimic
  included).

`choose_traversal` is the one place that picks: "auto" takes "levels" when the links asked for
depend on at least `LEVELS_MIN_JOINTS` moving joints and every joint on their paths is supported.

Arrays handed to and returned by this module are flat: q is (B, n) in the robot's dtype
(`prepare` makes it so), poses are (B, L, 3, 4) or (B, L, 4, 4), Jacobians (B, L, 6, n).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import components as C
from jaxkin.lie import se3
from jaxkin.model.joints import KINDS, LEVEL_KINDS, TRACED, JointParams, params
from jaxkin.model.robot import Robot

__all__ = [
    "FRAMES", "TRAVERSALS", "LEVELS_MIN_JOINTS", "prepare", "check_frame", "choose_traversal",
    "needed_links", "walk", "transforms", "transforms_and_jacobians", "joint_frames",
    "change_frame", "pad_bottom",
]

FRAMES = ("space", "body", "world_aligned")
"""Jacobian frames: MR's space and body Jacobians, and [w; v_origin] in world axes."""

TRAVERSALS = ("auto", "unrolled", "levels")
LEVELS_MIN_JOINTS = 48
"""Moving joints on the requested paths from which "auto" switches to the level scan."""


# ---- entry checks ------------------------------------------------------------------------------


def prepare(robot: Robot, q) -> tuple[Robot, jax.Array, tuple[int, ...]]:
    """(robot in q's dtype, q as (B, n), batch shape); q's shape checked at trace time.

    A per-element base (`Robot.with_base`) comes back flattened to (B, 4, 4) beside q.
    """
    q = robot.check_q(q)
    robot = robot.astype(q.dtype) if robot.dtype != q.dtype else robot
    batch = tuple(q.shape[:-1])
    B = int(np.prod(batch, dtype=np.int64))
    base = robot.T_world_base
    if base is not None and base.ndim > 2:
        try:
            fits = np.broadcast_shapes(base.shape[:-2], batch) == batch
        except ValueError:
            fits = False
        if not fits:
            raise ValueError(
                f"T_world_base: its batch shape {tuple(base.shape[:-2])} does not broadcast "
                f"against the batch shape {batch} of q")
        base = jnp.broadcast_to(base, (*batch, 4, 4)).reshape(B, 4, 4)
        robot = dataclasses.replace(robot, T_world_base=base)
    return robot, q.reshape(B, robot.num_joints), batch


def on_base(robot: Robot, T: jax.Array) -> jax.Array:
    """World poses (B, L, rows, 4) from poses relative to the root link (the robot's base)."""
    base = robot.T_world_base
    if base is None:
        return T
    R, p = base[..., :3, :3], base[..., :3, 3]
    if base.ndim == 3:  # (B, 4, 4): one base per element
        R, p = R[:, None], p[:, None]
    top = jnp.einsum("...ij,...jk->...ik", R, T[..., :3, :])
    top = top.at[..., 3].add(p)
    return jnp.concatenate([top, T[..., 3:, :]], axis=-2)


def space_on_base(robot: Robot, J: jax.Array) -> jax.Array:
    """Space Jacobians (B, L, 6, n) in the world frame from those in the root link's frame:
    Ad_{T_world_base} J (MR eq. 3.83)."""
    base = robot.T_world_base
    if base is None:
        return J
    R, p = base[..., :3, :3], base[..., :3, 3]
    if base.ndim == 3:
        R, p = R[:, None], p[:, None]
    w = jnp.einsum("...ij,...jn->...in", R, J[..., :3, :])
    v = jnp.einsum("...ij,...jn->...in", R, J[..., 3:, :])
    p0, p1, p2 = (p[..., i, None] for i in range(3))
    w0, w1, w2 = (w[..., i, :] for i in range(3))
    v = v + jnp.stack([p1 * w2 - p2 * w1, p2 * w0 - p0 * w2, p0 * w1 - p1 * w0], axis=-2)
    return jnp.concatenate([w, v], axis=-2)


def check_frame(frame: str) -> str:
    if frame not in FRAMES:
        raise ValueError(f"frame: expected one of {FRAMES}, got {frame!r}")
    return frame


def needed_links(robot: Robot, links: Sequence[int]) -> list[int]:
    """The links `links` depend on (ancestors included), in storage (topological) order."""
    needed: set[int] = set()
    for link in links:
        needed.update(robot.ancestors(link))
    return sorted(needed)


def choose_traversal(robot: Robot, links: Sequence[int], traversal: str) -> str:
    """"unrolled" or "levels" for computing `links` (see the module docstring)."""
    if traversal not in TRAVERSALS:
        raise ValueError(f"traversal: expected one of {TRAVERSALS}, got {traversal!r}")
    if traversal == "unrolled":
        return traversal
    joints = [robot.joints[robot.link_joint[i]] for i in needed_links(robot, links)
              if robot.link_joint[i] >= 0]
    unsupported = [j for j in joints if j.kind not in LEVEL_KINDS]
    if traversal == "levels":
        if unsupported:
            j = unsupported[0]
            raise ValueError(
                f"traversal='levels' supports {sorted(LEVEL_KINDS)} joints; joint {j.name!r} "
                f"of robot {robot.name!r} is {j.kind!r} (use traversal='unrolled' or 'auto')")
        return traversal
    moving = sum(j.kind != "fixed" for j in joints)
    return "levels" if not unsupported and moving >= LEVELS_MIN_JOINTS else "unrolled"


# ---- the unrolled walk ---------------------------------------------------------------------------


def _placement(T: jax.Array):
    """Motion (R, p) of a constant (4, 4) array, entries 0-d."""
    return C.from_matrix(T)


def _values(robot: Robot, qT: jax.Array, j: int) -> tuple:
    """Coordinate values of joint j as (B,) rows: scale * q + offset for 1-DOF kinds."""
    info = robot.joints[j]
    if KINDS[info.kind].scalar:
        if info.mimic >= 0:
            return (robot.q_scale[j] * qT[info.mimic] + robot.q_offset[j],)
        return (qT[info.q_index[0]] + robot.q_offset[j],)
    return tuple(qT[k] for k in info.q_index)


def _joint_values(robot: Robot, q: jax.Array, order: Sequence[int]):
    """Per moving joint above `order`: its coordinate values as (B,) rows, and the (cos, sin)
    of the coordinates its motion turns by (the table's `angles`), all from one batched call."""
    qT = q.T  # (n, B): every coordinate a contiguous row
    moving = [robot.link_joint[i] for i in order
              if robot.link_joint[i] >= 0 and robot.joints[robot.link_joint[i]].kind != "fixed"]
    values = {j: _values(robot, qT, j) for j in moving}
    angle_rows = [(j, k) for j in moving for k in KINDS[robot.joints[j].kind].angles]
    trig: dict[int, list] = {j: [] for j in moving}
    if angle_rows:
        s, c = TRACED.sincos(jnp.stack([values[j][k] for j, k in angle_rows]))
        for r, (j, _) in enumerate(angle_rows):
            trig[j].append((c[r], s[r]))
    return values, trig


def walk(robot: Robot, q: jax.Array, links: Sequence[int]) -> dict:
    """World poses of `links` as component motions, by the unrolled traversal.

    Args:
        robot: the robot, in q's dtype.
        q: (B, n) configurations.
        links: link indices.
    Returns:
        {link: (R, p)}, entries (B,) arrays (or 0-d constants for links fixed to the root).
    """
    order = needed_links(robot, links)
    values, trig = _joint_values(robot, q, order)
    # Each pose is (W, P): W a motion (batched once a moving joint is passed) times a pending
    # constant motion P (or None), multiplied into W only when a moving joint or a requested
    # link needs it, so chains of constants cost nothing per configuration.
    requested = set(links)
    lazy: dict[int, tuple] = {}
    world: dict[int, tuple] = {}
    for i in order:
        j = robot.link_joint[i]
        if j < 0:
            lazy[i] = ((None, None), None)
        else:
            info = robot.joints[j]
            W, P = lazy[info.parent]
            O = _placement(robot.T_parent_joint[j])
            P = O if P is None else C.compose(P, O)
            if info.kind != "fixed":
                motion = KINDS[info.kind].motion(params(robot, j), values[j], trig[j], TRACED)
                W, P = C.compose(C.compose(W, P), motion), None
            if info.has_post:
                post = _placement(robot.T_joint_child[j])
                P = post if P is None else C.compose(P, post)
            lazy[i] = (W, P)
        if i in requested:
            W, P = lazy[i]
            world[i] = C.filled(W if P is None else C.compose(W, P))
    return world


# ---- the unrolled walk on (B, 3, 4) blocks, for many outputs ------------------------------------
#
# With many requested links (all-link FK) the component walk's outputs must be interleaved into
# (B, L, 4, 4), and XLA:CPU fuses each output's whole ancestry into its packing kernel, which
# multiplies compile and run time. This walk keeps each pose as one (B, 3, 4) array instead:
# a placement is one GEMM with a constant (which also bounds fusion), the joint motion (the
# same table entry, in component form) is applied column by column, and each pose is written
# into the output in place. `BLOCK_MIN_LINKS` decides between the two.

BLOCK_MIN_LINKS = 4
"""Requested links from which `transforms` walks (B, 3, 4) blocks instead of components."""
COMPONENT_MIN_BATCH = 2048
"""Batch size from which poses of a few links use the component walk: 2-2.5x the block
walk's throughput at about twice its compile time (benchmarks/bench_fk.py); below it the
work is too small for that to pay."""


def _place(T: jax.Array, O: jax.Array) -> jax.Array:
    """T @ O for T (B, 3, 4) (or an unbatched (3, 4)) and a constant 4x4 O, as one GEMM."""
    if T.ndim == 2:
        return T[:, :3] @ O[:3] + jnp.concatenate(
            [jnp.zeros((3, 3), O.dtype), T[:, 3:]], axis=-1)
    B = T.shape[0]
    return (T.reshape(B * 3, 4) @ O).reshape(B, 3, 4)


def _apply_motion(W: jax.Array, X) -> jax.Array:
    """W @ [[R, p], [0, 1]] for W (B, 3, 4) and a component motion X (structural entries skip)."""
    R, p = X
    cols = [W[..., m] for m in range(4)]  # (B, 3) each
    new = list(cols)
    if R is not None:
        for k in range(3):
            new[k] = _combine(_scaled(cols[j], R[j][k]) for j in range(3))
    if p is not None:
        new[3] = C.add(cols[3], _combine(_scaled(cols[j], p[j]) for j in range(3)))
    B = W.shape[0]
    return jnp.stack([jnp.broadcast_to(jnp.asarray(c, W.dtype), (B, 3)) for c in new], axis=-1)


def block_walk(robot: Robot, q: jax.Array, links: Sequence[int], *, frames: bool = False):
    """World poses (B, 3, 4) (or constant (3, 4)) of `links`, by the unrolled walk on blocks.

    With `frames`, also {joint: (frame (B, 3, 4) before the motion, values, cs)} as in `walk`.
    """
    order = needed_links(robot, links)
    B = q.shape[0]
    values, trig = _joint_values(robot, q, order)
    requested = set(links)
    eye = jnp.eye(4, dtype=q.dtype)[:3]
    lazy: dict[int, tuple] = {}
    world: dict[int, jax.Array] = {}
    joint_frame: dict[int, tuple] = {}
    for i in order:
        j = robot.link_joint[i]
        if j < 0:
            lazy[i] = (eye, None)
        else:
            info = robot.joints[j]
            W, P = lazy[info.parent]
            P = robot.T_parent_joint[j] if P is None else P @ robot.T_parent_joint[j]
            if info.kind != "fixed":
                W = jnp.broadcast_to(_place(W, P), (B, 3, 4))
                if frames:
                    joint_frame[j] = (W, values[j], trig[j])
                motion = KINDS[info.kind].motion(params(robot, j), values[j], trig[j], TRACED)
                W, P = _apply_motion(W, motion), None
            if info.has_post:
                P = robot.T_joint_child[j] if P is None else P @ robot.T_joint_child[j]
            lazy[i] = (W, P)
        if i in requested:
            W, P = lazy[i]
            world[i] = W if P is None else _place(W, P)
    return (world, joint_frame) if frames else world


def block_space_jacobians(robot: Robot, joint_frame: dict, links: Sequence[int], B: int,
                          n: int, dtype) -> dict[int, jax.Array]:
    """Space Jacobians (B, 6, n) per link from `block_walk(..., frames=True)` (MR eq. 5.11).

    The twist of each coordinate in its joint frame is the joint table's; with the frame's
    rotation R and origin p it becomes the column (R w_l, R v_l + p x R w_l), times the mimic
    multiplier, added to its driving coordinate's column for every link below the joint.
    """
    columns: dict[int, list] = {}
    for j, (W, vals, cs) in joint_frame.items():
        info = robot.joints[j]
        R = [W[..., :, k] for k in range(3)]  # columns of the frame's rotation, (B, 3)
        p = W[..., 3]

        def rotate(x, R=R):
            return _combine(_scaled(R[k], x[k]) for k in range(3))

        local = KINDS[info.kind].twists(params(robot, j), vals, cs, TRACED)
        coords = [info.mimic] if info.mimic >= 0 else list(info.q_index)
        cols = []
        for coord, (w_l, v_l) in zip(coords, local, strict=True):
            w, v = rotate(w_l), rotate(v_l)
            zero = jnp.zeros((B, 3), dtype)
            w = zero if C.is_const(w, 0.0) else jnp.broadcast_to(w, (B, 3))
            v = v if not C.is_const(v, 0.0) else zero
            v = jnp.broadcast_to(v, (B, 3)) + _cross(p, w)
            col = jnp.concatenate([w, v], axis=-1)
            if info.mimic >= 0:
                col = robot.q_scale[j] * col
            cols.append((coord, col))
        columns[j] = cols
    out = {}
    zero = jnp.zeros((B, 6), dtype)
    for link in links:
        per_coord: dict[int, jax.Array] = {}
        for i in robot.ancestors(link):
            for coord, col in columns.get(robot.link_joint[i], ()):
                per_coord[coord] = per_coord[coord] + col if coord in per_coord else col
        out[link] = (jnp.stack([per_coord.get(k, zero) for k in range(n)], axis=-1) if n
                     else jnp.zeros((B, 6, 0), dtype))
    return out


def _scaled(col: jax.Array, x):
    """col * x for a (B, 3) column and an entry x (structural, 0-d or (B,))."""
    if C.is_const(x, 0.0):
        return 0.0
    if C.is_const(x, 1.0):
        return col
    if C.is_const(x, -1.0):
        return -col
    return col * (x[:, None] if jnp.ndim(x) == 1 else x)


def _combine(terms):
    out = 0.0
    for t in terms:
        out = C.add(out, t)
    return out


def _cross(a: jax.Array, b: jax.Array) -> jax.Array:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def pack_blocks(blocks: Sequence[jax.Array], B: int, dtype, rows: int = 4) -> jax.Array:
    """(B, L, rows, 4) from L poses of shape (B, 3, 4) or (3, 4).

    Each pose is written into the output with a `dynamic_update_slice` at a static offset,
    which XLA does in place, so a pose's buffer is freed once its children have used it and
    peak memory stays near the output's size.
    """
    bottom = jnp.concatenate([jnp.zeros((3, 4), dtype), jnp.eye(4, dtype=dtype)[3:]])
    out = jnp.broadcast_to(bottom[:rows], (B, len(blocks), rows, 4))
    for i, T in enumerate(blocks):
        block = jnp.broadcast_to(T, (B, 3, 4))[:, None]
        out = jax.lax.dynamic_update_slice(out, block, (0, i, 0, 0))
    return out


# ---- packing component results into arrays ----------------------------------------------------


def _rows_to_array(rows: Sequence, B: int, dtype) -> jax.Array:
    """(B, len(rows)) from entries that are (B,) arrays, 0-d arrays or Python floats.

    The batched entries are first computed into buffers of their own (the barrier), then
    stacked as rows and transposed once: fused into one packing kernel instead, XLA:CPU
    recomputes the shared ancestry of every entry once per output column.
    """
    batched = [k for k, r in enumerate(rows) if jnp.ndim(r) > 0]
    done = dict(zip(batched, jax.lax.optimization_barrier([rows[k] for k in batched]),
                    strict=True))
    full = [done[k] if k in done else jnp.broadcast_to(jnp.asarray(r, dtype), (B,))
            for k, r in enumerate(rows)]
    return jnp.stack(full, axis=0).T


def _pose_rows(X, rows: int) -> list:
    R, p = X
    out = []
    for a in range(3):
        out += [R[a][0], R[a][1], R[a][2], p[a]]
    if rows == 4:
        out += [0.0, 0.0, 0.0, 1.0]
    return out


def pack_poses(motions: Sequence, B: int, dtype, rows: int = 4) -> jax.Array:
    """(B, L, rows, 4) from L component motions."""
    blocks = [_rows_to_array(_pose_rows(X, rows), B, dtype) for X in motions]
    return jnp.stack(blocks, axis=1).reshape(B, len(motions), rows, 4)


def pad_bottom(T: jax.Array) -> jax.Array:
    """(..., 4, 4) from (..., 3, 4) poses, appending the row [0, 0, 0, 1]."""
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], T.dtype), (*T.shape[:-2], 1, 4))
    return jnp.concatenate([T, bottom], axis=-2)


# ---- the public kernel entry points -------------------------------------------------------------


def transforms(robot: Robot, q: jax.Array, links: Sequence[int], *, traversal: str = "auto",
               rows: int = 4, layout: str = "auto") -> jax.Array:
    """World poses (B, L, rows, 4) of `links` (rows 3: without the bottom row).

    Args:
        robot: the robot in q's dtype; q: (B, n) (see `prepare`).
        links: link indices.
        traversal: see `choose_traversal`.
        rows: 4 for homogeneous matrices, 3 for the top (3, 4) block.
        layout: for the unrolled traversal, "components" (`walk`) or "blocks" (`block_walk`);
            "auto" takes components for fewer than `BLOCK_MIN_LINKS` links at a batch of at
            least `COMPONENT_MIN_BATCH`. Both give the same numbers.
    """
    links = list(links)
    B = q.shape[0]
    if choose_traversal(robot, links, traversal) == "levels":
        T = on_base(robot, level_walk(robot, q, links))
        return pad_bottom(T) if rows == 4 else T
    if layout not in ("auto", "components", "blocks"):
        raise ValueError(f"layout: expected 'auto', 'components' or 'blocks', got {layout!r}")
    if layout == "auto":
        few = len(links) < BLOCK_MIN_LINKS and B >= COMPONENT_MIN_BATCH
        layout = "components" if few else "blocks"
    if layout == "components":
        world = walk(robot, q, links)
        return on_base(robot, pack_poses([world[i] for i in links], B, q.dtype, rows))
    world = block_walk(robot, q, links)
    return on_base(robot, pack_blocks([world[i] for i in links], B, q.dtype, rows))


def transforms_and_jacobians(robot: Robot, q: jax.Array, links: Sequence[int],
                             frame: str = "space", *, traversal: str = "auto", rows: int = 3):
    """World poses (B, L, rows, 4) and Jacobians (B, L, 6, n) in `frame`, from one pass.

    Args:
        robot: the robot in q's dtype; q: (B, n) (see `prepare`).
        frame: "space", "body" or "world_aligned" (`FRAMES`).
    """
    links = list(links)
    check_frame(frame)
    B, n = q.shape
    if choose_traversal(robot, links, traversal) == "levels":
        T, J = level_walk(robot, q, links, jacobians=True)
        T, J = on_base(robot, T), space_on_base(robot, J)
        J = change_frame(J, T, frame)
        return (pad_bottom(T) if rows == 4 else T), J
    world, joint_frame = block_walk(robot, q, links, frames=True)
    J_s = block_space_jacobians(robot, joint_frame, links, B, n, q.dtype)
    T = on_base(robot, pack_blocks([world[i] for i in links], B, q.dtype, rows))
    J = space_on_base(robot, jnp.stack([J_s[i] for i in links], axis=1))
    return T, change_frame(J, T, frame)


def joint_frames(robot: Robot, q: jax.Array) -> tuple[jax.Array, dict[int, jax.Array]]:
    """World poses of all links (B, num_links, 3, 4) and, per moving joint, its frame before
    its motion (B, 3, 4) (origin on the joint axis; for plots and axis queries)."""
    B = q.shape[0]
    links = list(range(robot.num_links))
    world, joint_frame = block_walk(robot, q, links, frames=True)
    frames = {j: on_base(robot, W[:, None])[:, 0] for j, (W, _, _) in joint_frame.items()}
    return on_base(robot, pack_blocks([world[i] for i in links], B, q.dtype, 3)), frames


def change_frame(J: jax.Array, T: jax.Array, frame: str, point=None) -> jax.Array:
    """A space Jacobian (..., 6, n) in `frame`, given the link pose T (..., 3 or 4, 4).

    With `point` (..., 3) in the link frame, "world_aligned" gives [w; velocity of that point].
    """
    check_frame(frame)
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

    def rt(x):  # R^T x for x (..., 3, n)
        return sum(R[..., j, :, None] * x[..., j, None, :] for j in range(3))

    return jnp.concatenate([rt(w), rt(v_p)], axis=-2)


# ---- the level scan -----------------------------------------------------------------------------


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
    order = needed_links(robot, links)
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
    """Per slot (D, W): placement, post-transform, axis, rotation gain kw, translation t per
    unit of the joint value (the joint table's `screw`: M(v) = [[Rot(a, kw v), v t], [0, 1]];
    fixed joints and padding give the identity), and how the value comes from q
    (scale * q[source] + offset)."""
    shape = joint.shape
    slots = joint.ravel()
    eye = jnp.eye(4, dtype=dtype)
    zero, one = jnp.zeros((), dtype), jnp.ones((), dtype)
    T_pj, T_jc, axis, kw, t, source, scale, offset = [], [], [], [], [], [], [], []
    for j in slots:
        j = int(j)
        if j < 0:
            T_pj.append(eye), T_jc.append(eye)
            axis.append(jnp.array([0.0, 0.0, 1.0], dtype)), kw.append(zero)
            t.append(jnp.zeros(3, dtype)), source.append(0), scale.append(zero)
            offset.append(zero)
            continue
        info = robot.joints[j]
        a = robot.axis[j]
        jp = JointParams(axis=tuple(a[k] for k in range(3)), axis2=C.ZERO3,
                         pitch=robot.pitch[j], radius=(0.0, 0.0))
        g, tv = KINDS[info.kind].screw(jp)
        moving = info.kind != "fixed"
        T_pj.append(robot.T_parent_joint[j])
        T_jc.append(robot.T_joint_child[j])
        axis.append(a)
        kw.append(jnp.asarray(g, dtype))
        t.append(jnp.stack([jnp.asarray(x, dtype) for x in tv]))
        source.append(info.mimic if info.mimic >= 0 else (info.q_index[0] if moving else 0))
        scale.append(robot.q_scale[j] if moving and info.mimic >= 0 else (one if moving else zero))
        offset.append(robot.q_offset[j] if moving else zero)

    def arr(xs, tail=()):
        return jnp.stack(xs).reshape(*shape, *tail)

    return (arr(T_pj, (4, 4)), arr(T_jc, (4, 4)), arr(axis, (3,)), arr(kw), arr(t, (3,)),
            np.asarray(source, np.int32).reshape(shape), arr(scale), arr(offset))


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


def _cross_rows(a: jax.Array, b: jax.Array) -> jax.Array:
    """a x b along axis 1 for (W, 3, B) arrays."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def level_walk(robot: Robot, q: jax.Array, links: Sequence[int], *, jacobians: bool = False):
    """World poses (B, L, 3, 4) of `links` by a `lax.scan` over depth levels.

    Inside the scan the batch is the last (minor) axis, (W, 3, 4, B), so every product
    vectorises over the batch; the 3x4 blocks are explicit multiply-adds. With `jacobians`,
    each level also emits the space-Jacobian column of each of its joints (a 1-DOF screw joint
    with frame (R, p) before its motion has the column [kw R a; R t + p x (kw R a)], times its
    mimic multiplier), and the space Jacobians (B, L, 6, n) are returned too: every column is
    added to its driving coordinate for every link below the joint, by a static gather plan.
    """
    links = list(links)
    slot_of_link, joint, parent = _level_layout(robot, links)
    D, W = joint.shape
    B, n = q.shape
    dtype = q.dtype
    T_pj, T_jc, axis, kw, t, source, scale, offset = _level_joint_data(robot, joint, dtype)
    v = scale[..., None] * jnp.moveaxis(q[:, source], 0, -1) + offset[..., None]  # (D, W, B)
    eye3 = jnp.eye(3, dtype=dtype)[None, :, :, None]
    s_all, c_all = TRACED.sincos(kw[..., None] * v)  # (D, W, B), outside the loop body

    def level(prev, xs):
        parent_slot, T_pj, T_jc, a, kw, t, v, c, s = xs  # one level: (W, ...), v/c/s (W, B)
        W_joint = _place_slots(prev[parent_slot], T_pj)
        c, s = c[:, None, None], s[:, None, None]  # (W, 1, 1, B)
        R = (c * eye3 + s * _hat_rows(a)[..., None]
             + (1.0 - c) * (a[:, :, None] * a[:, None, :])[..., None])  # Rodrigues
        p = t[:, :, None] * v[:, None, :]  # (W, 3, B)
        W_child = _place_slots(_move_slots(W_joint, R, p), T_jc)
        # Emitted batch-major, (B, W * 12): the final reordering then moves whole rows.
        pose_rows = W_child.reshape(W * 12, B).T
        if not jacobians:
            return W_child, pose_rows
        Rj, pj = W_joint[:, :, :3], W_joint[:, :, 3]
        w = kw[:, None, None] * sum(Rj[:, :, k] * a[:, None, k, None] for k in range(3))
        lin = sum(Rj[:, :, k] * t[:, None, k, None] for k in range(3)) + _cross_rows(pj, w)
        return W_child, (pose_rows, jnp.concatenate([w, lin], axis=1))  # (W, 6, B)

    init = jnp.broadcast_to(jnp.eye(4, dtype=dtype)[:3, :, None], (W, 3, 4, B))
    xs = (jnp.asarray(parent), T_pj, T_jc, axis, kw, t, v, c_all, s_all)
    _, ys = jax.lax.scan(level, init, xs)
    rows = ys[0] if jacobians else ys  # (D, B, W * 12)
    rows = jnp.transpose(rows.reshape(D, B, W, 12), (1, 2, 0, 3)).reshape(B, W * D, 12)
    T = _take_rows(rows, [slot_of_link[i] for i in links]).reshape(B, len(links), 3, 4)
    if not jacobians:
        return T
    cols = jnp.swapaxes(ys[1], 0, 1).reshape(W * D, 6, B)  # lane-major like the slots
    cols = scale.T.reshape(-1)[:, None, None] * cols
    zero_slot = cols.shape[0]
    cols = jnp.concatenate([cols, jnp.zeros_like(cols[:1])], axis=0)
    # Static gather plan: entry [k, l, c] is the k-th slot feeding coordinate c of link l.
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


def _hat_rows(a: jax.Array) -> jax.Array:
    """[a] for a (W, 3): (W, 3, 3)."""
    z = jnp.zeros_like(a[:, 0])
    return jnp.stack([
        jnp.stack([z, -a[:, 2], a[:, 1]], -1),
        jnp.stack([a[:, 2], z, -a[:, 0]], -1),
        jnp.stack([-a[:, 1], a[:, 0], z], -1),
    ], axis=1)
