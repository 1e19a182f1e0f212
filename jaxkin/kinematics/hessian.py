"""Second-order differential kinematics in closed form: the kinematic Hessian, J-dot and link
accelerations (Haviland & Corke, "Manipulator Differential Kinematics, Part II", IEEE RAM 2023;
MR 5.1 and 8.2 for the twists and their derivatives).

Conventions. A Jacobian J (..., 6, n) has rows [angular; linear] in one of the three frames of
`jaxkin.jacobian` ("space", "body", "world_aligned"). Its Hessian is

    H[..., :, i, j] = dJ[..., :, i] / dq_j         shape (..., 6, n, n),

the derivative of column i with respect to coordinate j, so that J-dot = H q-dot (a contraction
over the last axis) and the link's acceleration is J q-ddot + H(q-dot, q-dot). This is the
layout of Pinocchio's `getJointKinematicHessian`; roboticstoolbox's `hessian0` stores the same
numbers as (n, 6, n) with the derivative coordinate first, linear rows first.

Space frame. Column i of the space Jacobian is the screw axis S_i = Ad_{T_i} s_i(v) of
coordinate i: the joint table's local twist s_i (`jaxkin.model.joints.KINDS`, which may depend
on the joint's own values v) moved to the world by the joint's frame T_i before its motion.
T_i depends on the coordinates of the joints above, and dT_i/dq_j T_i^-1 = S_j for those, so

    dS_i/dq_j = ad(S_j) S_i      (coordinate j of a joint strictly above i's)
              = Ad_{T_i} ds_i/dv dv/dq_j      (a coordinate of i's own joint)
              = 0                (a joint below i's, or off the link's path),

with ad(w, v) = [[w], 0; [v], [w]] the Lie bracket of se(3) (MR eq. 8.38). Revolute, prismatic,
helical and cylindrical joints have constant local twists, so for an arm of them this is
Haviland & Corke's dJ_i/dq_j = ad(J_j) J_i for j < i and 0 otherwise; the universal, planar,
spherical, free and rolling joints add the own-joint term, whose ds/dv is the forward-mode
derivative of the table's `twists` entry (one tangent per coordinate of that joint only). Mimic
joints scale their column by their multiplier and their own term by its square.

Other frames, with T = (R, p) the link pose and J_s, H_s the space quantities:

* body, J_b = Ad_{T^-1} J_s: d Ad_{T^-1} / dq_j = -Ad_{T^-1} ad(J_s[:, j]), so
  H_b[:, i, j] = Ad_{T^-1} (H_s[:, i, j] - ad(J_s[:, j]) J_s[:, i]); for an arm of 1-DOF
  joints this is ad(J_b[:, i]) J_b[:, j] for i < j and 0 otherwise.
* world_aligned, J = [w; v_o] with v_o = v_s - p x w the velocity of the link origin:
  dp/dq_j is the origin's velocity column v_o[:, j], so
  H[:, i, j] = [H_s^w; H_s^v - p x H_s^w][:, i, j] + [0; w_i x v_o[:, j]]; its linear block is
  the (symmetric) second derivative of the origin's position.

Cost: one FK pass, then O(n^2) brackets per link (`hessian`) or O(n) (`jacobian_dot` and
`link_acceleration`, which contract q-dot into the brackets first: J-dot_i = ad(V_i) S_i with
V_i the twist of joint i's frame). Everything is batched over leading axes, keeps the caller's
dtype and compiles itself like `jaxkin.jacobian`; the pass is the unrolled traversal of
`jaxkin.kinematics.tree` whatever the robot's size.
"""

from __future__ import annotations

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.compiled import program
from jaxkin.kinematics import manipulability, tree
from jaxkin.kinematics.fk import resolve_links
from jaxkin.lie import components as C
from jaxkin.model.joints import KINDS, TRACED, params
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots

__all__ = ["hessian", "jacobian_and_hessian", "jacobian_dot", "link_acceleration",
           "manipulability_gradient", "second_order", "bracket_pairs"]


# ---- small batched se(3) algebra on (B, 6, ...) arrays (rows [w; v] on axis 1) ---------------


def _cross1(a: jax.Array, b: jax.Array) -> jax.Array:
    """a x b along axis 1 (broadcasting over the others)."""
    return jnp.stack(C.cross(_rows(a, 3), _rows(b, 3)), axis=1)


def _bracket(A: jax.Array, X: jax.Array) -> jax.Array:
    """ad(A) X = [w_A x w_X; w_A x v_X + v_A x w_X] for twists on axis 1 (broadcasting)."""
    return jnp.stack(_bracket_rows(_rows(A, 6), _rows(X, 6)), axis=1)


def _rows(x: jax.Array, k: int) -> list:
    """The first k entries of axis 1 as a list of arrays (the component form of `C`)."""
    return [x[:, i] for i in range(k)]


def _bracket_rows(a, x) -> list:
    """ad(a) x for twists given as lists of six broadcastable arrays [w; v]."""
    return [*C.cross(a[:3], x[:3]), *C.vadd(C.cross(a[:3], x[3:]), C.cross(a[3:], x[:3]))]


def bracket_pairs(A: jax.Array, X: jax.Array) -> jax.Array:
    """P[:, :, e, f] = ad(A[:, :, f]) X[:, :, e] for A (B, 6, F), X (B, 6, E): (B, 6, E, F)."""
    return _bracket(A[:, :, None, :], X[:, :, :, None])


# ---- the kernel ---------------------------------------------------------------------------------


def _own_terms(robot: Robot, j: int, frame, tangent_of, B: int, dtype):
    """The own-joint terms of joint j: [(column coordinate, tangent key, (B, 6) term)].

    `tangent_of(coords, gains)` gives the tangents (each a tuple of (B,) rows, one per joint
    value) to push through the table's `twists`, keyed; the term for key k and local column
    l is the mimic gain times Ad_T (d s_l . tangent_k) in world coordinates.
    """
    info = robot.joints[j]
    kind = KINDS[info.kind]
    W, vals, _ = frame
    P = params(robot, j)

    def local(vs):
        cs = []
        for k in kind.angles:
            s, c = TRACED.sincos(vs[k])
            cs.append((c, s))
        tw = kind.twists(P, tuple(vs), cs, TRACED)
        return jnp.stack([jnp.stack([jnp.broadcast_to(jnp.asarray(x, dtype), (B,))
                                     for x in (*w, *v)]) for w, v in tw])  # (L, 6, B)

    if info.mimic >= 0:
        coords, dvdq, gain = [info.mimic], [robot.q_scale[j]], robot.q_scale[j]
    else:
        coords, dvdq, gain = list(info.q_index), [1.0] * kind.dof, 1.0
    primal = tuple(jnp.broadcast_to(jnp.asarray(v, dtype), (B,)) for v in vals)
    out = []
    for key, tangent in tangent_of(coords, dvdq):
        D = jax.jvp(local, (primal,), (tangent,))[1]
        for l, coord in enumerate(coords):
            d = [D[l, r] for r in range(6)]
            term = tree.frame_twist(W, d[:3], d[3:], B, dtype)
            out.append((coord, key, term if info.mimic < 0 else gain * term))
    return out


def second_order(robot: Robot, q: jax.Array, link: int, frame: str, qdot: jax.Array | None):
    """Pose, Jacobian and Hessian (or J-dot) of one link in `frame`, from one pass.

    The joint columns are moved to `frame` first: Ad is a Lie-algebra automorphism,
    Ad(ad(A) X) = ad(Ad A) (Ad X), so the brackets of the module docstring can be taken in
    any frame, leaving the frame's own correction (body: -ad(J_j) J_i; world_aligned:
    [0; w_i x v_o_j]). For an arm whose columns are its coordinates in order and whose joints
    all have constant twists, the three cases collapse to one bracket per entry (below).

    Args:
        robot: the robot in q's dtype; q: (B, n) (`tree.prepare`).
        link: link index.
        frame: "space", "body" or "world_aligned".
        qdot: None for the Hessian, or (B, n) joint velocities for J-dot = H qdot.
    Returns:
        (T (B, 3, 4), J (B, 6, n), H (B, 6, n, n)) or, with qdot, (T, J, Jdot (B, 6, n)).
    """
    tree.check_frame(frame)
    B, n = q.shape
    dtype = q.dtype
    world, joint_frame = tree.block_walk(robot, q, [link], frames=True)
    T = jnp.broadcast_to(world[link], (B, 3, 4))
    columns = tree.joint_columns(robot, joint_frame, B, dtype)
    J_s = tree.block_space_jacobians(robot, joint_frame, [link], B, n, dtype, columns)[link]
    J = tree.change_frame(J_s, T, frame)
    path = tree.moving_path(robot, link)
    entries = [(pos, coord, col) for pos, j in enumerate(path) for coord, col in columns[j]]
    E = len(entries)
    coords = [c for _, c, _ in entries]
    # Static structure: M[e, f] = joint of f strictly above joint of e; S[c, e] = coordinate map.
    pos = np.asarray([p for p, _, _ in entries], np.int64)
    M = pos[None, :] < pos[:, None]
    S = np.zeros((n, E))
    S[coords, np.arange(E)] = 1.0
    own = [j for j in path if not KINDS[robot.joints[j].kind].constant_twists]
    one_to_one = coords == list(range(n))  # then the columns are J's
    simple = one_to_one and not own
    if one_to_one:
        X = J
    else:
        X = (tree.change_frame(jnp.stack([col for _, _, col in entries], axis=-1), T, frame)
             if E else jnp.zeros((B, 6, 0), dtype))
    zero = jnp.zeros((), dtype)
    if qdot is None:
        if simple:
            return T, J, _arm_hessian(X, M, frame)
        P = jnp.where(M, bracket_pairs(X, X), zero) if E else jnp.zeros((B, 6, 0, 0), dtype)
        Sd = jnp.asarray(S, dtype)
        H = jnp.einsum("ce,...aef,df->...acd", Sd, P, Sd)
        if own:
            H = H + _own_hessian(robot, own, joint_frame, T, frame, B, n, dtype)
        return T, J, H + _hessian_correction(J, frame)

    # J-dot: contract qdot into the brackets first, ad(sum_f M[e, f] X_f qdot_f) X_e.
    if E:
        V = jnp.einsum("...af,ef->...ae", X * qdot[:, coords][:, None, :], jnp.asarray(M, dtype))
        Jd = _bracket(V, X)
        if not one_to_one:
            Jd = jnp.einsum("ce,...ae->...ac", jnp.asarray(S, dtype), Jd)
    else:
        Jd = jnp.zeros((B, 6, n), dtype)
    if own:
        Jd = Jd + _own_jacobian_dot(robot, own, joint_frame, T, frame, qdot, B, n, dtype)
    if frame == "body":
        V_b = jnp.einsum("...ai,...i->...a", J, qdot)
        Jd = Jd - _bracket(V_b[:, :, None], J)
    elif frame == "world_aligned":
        p_dot = jnp.einsum("...ai,...i->...a", J[:, 3:], qdot)
        Jd = Jd + jnp.concatenate(
            [jnp.zeros_like(Jd[:, :3]), _cross1(J[:, :3], p_dot[:, :, None])], axis=1)
    return T, J, Jd


def _arm_hessian(X: jax.Array, M: np.ndarray, frame: str) -> jax.Array:
    """The Hessian of an arm whose columns X (B, 6, n) (in `frame`) are its coordinates.

    With i the column and j the coordinate differentiated (M[i, j]: j above i):
    space ad(J_j) J_i if j < i else 0; body 0 if j < i else ad(J_i) J_j; world-aligned
    [w_j x w_i if j < i else 0; w_min(i,j) x v_max(i,j)] (Haviland & Corke's form).

    Written per twist component, each a (B, n, n) block, stacked once at the end: XLA:CPU
    runs that form markedly faster than the same products on (B, 3, n, n) slices, whose
    strided component reads it did not vectorise as well (`benchmarks/bench_hessian.py`).
    """
    zero = jnp.zeros((), X.dtype)
    col = [X[:, k, :, None] for k in range(6)]  # column i, (B, n, 1) per component
    crd = [X[:, k, None, :] for k in range(6)]  # coordinate j, (B, 1, n)
    if frame == "space":
        rows = [jnp.where(M, r, zero) for r in _bracket_rows(crd, col)]
    elif frame == "body":
        rows = [jnp.where(M, zero, r) for r in _bracket_rows(col, crd)]
    else:
        rows = ([jnp.where(M, r, zero) for r in C.cross(crd[:3], col[:3])]
                + [jnp.where(M, a, b) for a, b in zip(C.cross(crd[:3], col[3:]),
                                                      C.cross(col[:3], crd[3:]), strict=True)])
    return jnp.stack(rows, axis=1)


def _hessian_correction(J: jax.Array, frame: str):
    """The frame's own term of the Hessian (module docstring), from J (B, 6, n) in `frame`."""
    if frame == "space":
        return jnp.zeros((), J.dtype)
    if frame == "body":
        return -bracket_pairs(J, J)
    w, v_o = J[:, :3, :, None], J[:, 3:, None, :]  # w_i, v_o_j
    lin = _cross1(w, v_o)
    return jnp.concatenate([jnp.zeros_like(lin), lin], axis=1)


def _own_hessian(robot, own, joint_frame, T, frame, B, n, dtype):
    """Own-joint terms (B, 6, n, n) of the kinds whose twists vary, in `frame`."""

    def unit_tangents(cs, dvdq):
        for m, (c, g) in enumerate(zip(cs, dvdq, strict=True)):
            t = tuple(jnp.full((B,), 1.0 if k == m else 0.0, dtype) for k in range(len(cs)))
            yield c, (t if isinstance(g, float) else tuple(g * x for x in t))

    extra: dict[tuple[int, int], jax.Array] = {}
    for j in own:
        for c, d, term in _own_terms(robot, j, joint_frame[j], unit_tangents, B, dtype):
            extra[c, d] = extra[c, d] + term if (c, d) in extra else term
    keys = list(extra)
    terms = tree.change_frame(jnp.stack([extra[k] for k in keys], -1), T, frame)  # (B, 6, K)
    place = np.zeros((len(keys), n * n))  # static 0/1 map of the K terms into the n x n block
    place[np.arange(len(keys)), [c * n + d for c, d in keys]] = 1.0
    return (terms @ jnp.asarray(place, dtype)).reshape(B, 6, n, n)


def _own_jacobian_dot(robot, own, joint_frame, T, frame, qdot, B, n, dtype):
    """Own-joint terms (B, 6, n) of J-dot, in `frame`."""

    def rate_tangent(cs, dvdq):
        yield None, tuple(qdot[:, c] if isinstance(g, float) else g * qdot[:, c]
                          for c, g in zip(cs, dvdq, strict=True))

    extra: dict[int, jax.Array] = {}
    for j in own:
        for c, _, term in _own_terms(robot, j, joint_frame[j], rate_tangent, B, dtype):
            extra[c] = extra[c] + term if c in extra else term
    zero = jnp.zeros((B, 6), dtype)
    cols = jnp.stack([extra.get(c, zero) for c in range(n)], -1)
    return tree.change_frame(cols, T, frame)


# ---- public entry points ------------------------------------------------------------------------


@program(static_argnames=("link", "frame"))
def _hessian(robot: Robot, q: jax.Array, link: int, frame: str):
    robot_c, qb, batch = tree.prepare(robot, q)
    L = tree.base_frame_map(robot_c, frame)  # computed on the root, then moved by the base
    n = robot.num_joints
    _, J, H = second_order(dataclasses.replace(robot_c, T_world_base=None), qb, link, frame, None)
    J, H = tree.map_twists(L, J), tree.map_twists(L, H)
    return J.reshape(*batch, 6, n), H.reshape(*batch, 6, n, n)


@program(static_argnames=("link", "frame"))
def _rates(robot: Robot, q: jax.Array, qdot: jax.Array, qddot, link: int, frame: str):
    """(J, J-dot) or, with qddot, the acceleration J qddot + J-dot qdot; broadcast batch."""
    shape = jnp.broadcast_shapes(q.shape, qdot.shape, () if qddot is None else qddot.shape)
    robot_c, qb, batch = tree.prepare(robot, jnp.broadcast_to(q, shape))
    qd = jnp.broadcast_to(qdot, shape).reshape(qb.shape)
    n = robot.num_joints
    L = tree.base_frame_map(robot_c, frame)
    _, J, Jd = second_order(dataclasses.replace(robot_c, T_world_base=None), qb, link, frame, qd)
    J, Jd = tree.map_twists(L, J), tree.map_twists(L, Jd)
    if qddot is None:
        return J.reshape(*batch, 6, n), Jd.reshape(*batch, 6, n)
    qdd = jnp.broadcast_to(qddot, shape).reshape(qb.shape)
    a = jnp.einsum("...ai,...i->...a", J, qdd) + jnp.einsum("...ai,...i->...a", Jd, qd)
    return a.reshape(*batch, 6)


def _rate(robot: Robot, x, name: str, dtype) -> jax.Array:
    x = jnp.asarray(x, dtype)
    if x.ndim == 0 or x.shape[-1] != robot.num_joints:
        raise ValueError(f"{name}: expected shape (..., {robot.num_joints}) like q, got "
                         f"{tuple(x.shape)}")
    return x


def _link(robot: Robot, link) -> int:
    return resolve_links(robot, [robot.tip_link if link is None else link], "unrolled")[0]


@over_robots("q")
def jacobian_and_hessian(robot: Robot, q: jax.Array, link: str | int | None = None,
                         frame: str = "space") -> tuple[jax.Array, jax.Array]:
    """The Jacobian (..., 6, n) and its Hessian (..., 6, n, n) from one pass (see `hessian`)."""
    tree.check_frame(frame)
    return _hessian(robot, robot.check_q(q), _link(robot, link), frame)


@over_robots("q")
def hessian(robot: Robot, q: jax.Array, link: str | int | None = None,
            frame: str = "space") -> jax.Array:
    """Kinematic Hessian H[..., :, i, j] = dJ[..., :, i] / dq_j in closed form.

    Space frame: dJ_i/dq_j = ad(J_j) J_i for joints j above i, a joint's own term for kinds
    whose twist moves with their coordinates, and 0 otherwise (Haviland & Corke, Part II,
    IEEE RAM 2023; the frames are derived in the module docstring). Coordinates that do not
    move the link (other branches of a tree) give zero rows and columns.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations; any leading axes.
        link: link name or index; default the robot's tip link.
        frame: "space" (default), "body" or "world_aligned", as for `jaxkin.jacobian`.
    Returns:
        (..., 6, num_joints, num_joints), rows [angular; linear], dtype of q; J-dot = H qdot.
    Raises:
        ValueError: unknown frame or wrong q shape; KeyError: unknown link.
    References:
        J. Haviland and P. Corke, "Manipulator Differential Kinematics, Part II: Acceleration
        and Advanced Applications", IEEE Robotics & Automation Magazine, 2023; Lynch & Park,
        Modern Robotics, 5.1 and 8.2.2 (the Lie bracket).
    """
    return jacobian_and_hessian(robot, q, link, frame)[1]


@over_robots("q", "qdot")
def jacobian_dot(robot: Robot, q: jax.Array, link, qdot=None, frame: str = "space") -> jax.Array:
    """Time derivative of the Jacobian, J-dot = H q-dot = sum_j dJ/dq_j qdot_j, in closed form.

    Computed in O(n) without forming the Hessian: column i is ad(V_i) S_i (plus own-joint
    terms), V_i the twist of joint i's frame, then moved to `frame` (module docstring).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index (None: the tip link).
        qdot: (..., num_joints) joint velocities (batch axes broadcast with q's).
        frame: as for `jaxkin.jacobian`.
    Returns:
        (..., 6, num_joints).

    The argument order (robot, q, link, qdot) matches the rest of the API; the old order
    (robot, q, qdot, link) is still accepted, with a DeprecationWarning, for one release.
    """
    if isinstance(qdot, str | int) and not isinstance(link, str | int | None):
        warnings.warn("jacobian_dot(robot, q, qdot, link) is deprecated; pass "
                      "jacobian_dot(robot, q, link, qdot)", DeprecationWarning, stacklevel=2)
        link, qdot = qdot, link
    if qdot is None:
        raise TypeError("jacobian_dot: qdot is required")
    tree.check_frame(frame)
    q = robot.check_q(q)
    qdot = _rate(robot, qdot, "qdot", q.dtype)
    return _rates(robot, q, qdot, None, _link(robot, link), frame)[1]


@over_robots("q", "qdot", "qddot")
def link_acceleration(robot: Robot, q: jax.Array, qdot: jax.Array, qddot: jax.Array,
                      link: str | int | None = None, frame: str = "space") -> jax.Array:
    """Acceleration of a link, d/dt (J qdot) = J qddot + J-dot qdot, rows [angular; linear].

    In every frame this is the time derivative of that frame's velocity J qdot:

    * "space": the spatial acceleration in world coordinates, d/dt V_s (Featherstone's;
      Pinocchio's `getFrameAcceleration(..., WORLD)`);
    * "body": d/dt V_b, the derivative of the body twist; it equals Ad_{T^-1} d/dt V_s, the
      same spatial acceleration in link coordinates (Pinocchio's LOCAL);
    * "world_aligned": [w-dot; p-ddot], the angular acceleration and the classical
      (second-derivative) acceleration of the link origin in world axes (Pinocchio's
      `getFrameClassicalAcceleration(..., LOCAL_WORLD_ALIGNED)`); it differs from the
      spatial acceleration's linear part by w x p-dot.

    Args:
        robot: the robot.
        q, qdot, qddot: (..., num_joints) configurations, velocities and accelerations; their
            batch axes broadcast.
        link: link name or index (None: the tip link).
        frame: "space" (default), "body" or "world_aligned".
    Returns:
        (..., 6) accelerations in the dtype of q.
    References:
        Haviland & Corke, Part II (2023), eq. for the acceleration; Featherstone, Rigid Body
        Dynamics Algorithms (2008), 2.11 (spatial vs classical acceleration).
    """
    tree.check_frame(frame)
    q = robot.check_q(q)
    qdot = _rate(robot, qdot, "qdot", q.dtype)
    qddot = _rate(robot, qddot, "qddot", q.dtype)
    return _rates(robot, q, qdot, qddot, _link(robot, link), frame)


@over_robots("q")
def manipulability_gradient(robot: Robot, q: jax.Array, link: str | int | None = None,
                            measure: str = "yoshikawa", part: str = "full",
                            frame: str = "world_aligned") -> tuple[jax.Array, jax.Array]:
    """A manipulability measure of a link's Jacobian and its gradient with respect to q.

    Closed form from one pass: the Jacobian and Hessian (`jacobian_and_hessian`) go into
    `jaxkin.manipulability.measure_gradient` (d mu3 / dq_j = mu3 tr(J^+ dJ/dq_j), Haviland &
    Corke, Part II, 2023; eigenvalue derivatives for mu1 and mu2).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index (None: the tip link).
        measure: "yoshikawa" (sqrt(det(J J^T)), default), "mu1", "mu2" or "mu3" (MR 5.4).
        part: "full" (default), "linear" or "angular" rows.
        frame: the Jacobian's frame; default "world_aligned" (the velocity of the link
            origin), the usual one for Yoshikawa's measure. The measures are invariant to
            the frame's rotation ("body" gives the same values), not to its reference point.
    Returns:
        (value (...), gradient (..., num_joints)) in the dtype of q.
    """
    if measure not in manipulability.MEASURES:
        raise ValueError(f"measure: expected one of {manipulability.MEASURES}, got {measure!r}")
    J, H = jacobian_and_hessian(robot, q, link, frame)
    return manipulability.measure_gradient(J, H, measure, part)
