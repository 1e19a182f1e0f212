"""SE(3): rigid motions as 4x4 homogeneous matrices, twists as 6-vectors (omega, v).

Conventions: transforms have shape ``(..., 4, 4)`` with last row ``[0, 0, 0, 1]``; twists,
screw axes and se(3) tangent vectors have shape ``(..., 6)`` ordered **angular first**,
``(omega, v)``, as in Modern Robotics (jaxlie and Pinocchio order them linear first).
6x6 matrices (adjoints, Jacobians) use the same (omega, v) block order. Leading axes
broadcast NumPy-style; every function keeps the dtype of its input.

References:
    Lynch & Park, Modern Robotics (2017), section 3.3 (eqs. 3.51, 3.83-3.88, Prop. 3.25).
    Handbook of Robotics (2016), ch. 1, sections 1.2.3-1.2.5 and Table 1.4.
    Barfoot, State Estimation for Robotics (2017), section 7.1 (Jacobians of SE(3)).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin.lie import so3
from jaxkin.lie._numerics import (
    as_float,
    check_rotation,
    check_trailing,
    entries,
    jacobian_series_threshold,
    mat_mul,
    mat_vec,
    series,
    so3_half_angle,
    so3_jacobian_coefficients,
    so3_log_components,
)

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "inverse",
    "compose",
    "apply",
    "from_rotation_translation",
    "rotation",
    "translation",
    "adjoint",
    "ad",
    "identity",
    "left_jacobian",
    "right_jacobian",
    "left_jacobian_inverse",
    "right_jacobian_inverse",
    "project",
    "distance",
    "is_valid",
    "interpolate",
    "sample_uniform",
]


def _check_twist(xi, name: str = "xi") -> jax.Array:
    xi = as_float(xi)
    check_trailing(xi, (6,), name, "twist (omega, v), angular first")
    return xi


def _check_mat(T, name: str = "T") -> jax.Array:
    T = as_float(T)
    check_trailing(T, (4, 4), name, "homogeneous transform")
    return T


def _assemble(R: jax.Array, p: jax.Array) -> jax.Array:
    """[[R, p], [0, 0, 0, 1]] from (..., 3, 3) and (..., 3) with equal batch shapes."""
    top = jnp.concatenate([R, p[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(
        jnp.array([0.0, 0.0, 0.0, 1.0], dtype=R.dtype), (*top.shape[:-2], 1, 4)
    )
    return jnp.concatenate([top, bottom], axis=-2)


def _stack4(rows) -> jax.Array:
    """Stack a 4x4 nested list of (...) arrays into (..., 4, 4)."""
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def _stack_transform(R, p) -> jax.Array:
    """[[R, p], [0, 0, 0, 1]] from a nested 3x3 list R and a 3-list p of (...) arrays.

    The entries may have different (broadcastable) shapes; all are broadcast to a common one.
    One stack of sixteen scalars: XLA fuses it with the arithmetic that produced them.
    """
    shape = jnp.broadcast_shapes(*(e.shape for row in R for e in row), *(e.shape for e in p))
    dtype = R[0][0].dtype
    zero, one = jnp.zeros(shape, dtype), jnp.ones(shape, dtype)
    rows = [[*R[i], p[i]] for i in range(3)] + [[zero, zero, zero, one]]
    return _stack4([[jnp.broadcast_to(e, shape) for e in row] for row in rows])


def from_rotation_translation(R: jax.Array, p: jax.Array) -> jax.Array:
    """Homogeneous transform from a rotation and a translation (MR RpToTrans, eq. 3.62).

    Args:
        R: (..., 3, 3) rotations.
        p: (..., 3) translations; batch axes broadcast against R's.
    Returns:
        (..., 4, 4) transforms.
    """
    R = check_rotation(R)
    p = as_float(p)
    check_trailing(p, (3,), "p", "translation")
    batch = jnp.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    return _assemble(jnp.broadcast_to(R, (*batch, 3, 3)), jnp.broadcast_to(p, (*batch, 3)))


def rotation(T: jax.Array) -> jax.Array:
    """Rotation block of a transform, (..., 4, 4) -> (..., 3, 3)."""
    return _check_mat(T)[..., :3, :3]


def translation(T: jax.Array) -> jax.Array:
    """Translation of a transform, (..., 4, 4) -> (..., 3)."""
    return _check_mat(T)[..., :3, 3]


def hat(xi: jax.Array) -> jax.Array:
    """4x4 se(3) matrix [[ [omega], v ], [0, 0]] of a twist (MR eq. 3.70).

    Args:
        xi: (..., 6) twists (omega, v).
    Returns:
        (..., 4, 4) se(3) matrices.
    """
    xi = _check_twist(xi)
    top = jnp.concatenate([so3.hat(xi[..., :3]), xi[..., 3:, None]], axis=-1)
    return jnp.concatenate([top, jnp.zeros_like(top[..., :1, :])], axis=-2)


def vee(X: jax.Array) -> jax.Array:
    """Inverse of `hat`: (omega, v) of a 4x4 se(3) matrix (MR se3ToVec).

    Args:
        X: (..., 4, 4) se(3) matrices.
    Returns:
        (..., 6) twists.
    """
    X = _check_mat(X, "X")
    return jnp.concatenate([so3.vee(X[..., :3, :3]), X[..., :3, 3]], axis=-1)


def _coef(c) -> jax.Array:
    """(...) -> (..., 1, 1), to scale a stack of matrices.

    Written as a broadcast on purpose: XLA's CPU backend then computes the coefficient once
    per element (its divisions are not duplicated into a consumer that reuses them) instead of
    once per matrix entry, as it would inside a fused stack.
    """
    return c[..., None, None]


def exp(xi: jax.Array) -> jax.Array:
    """Transform of exponential coordinates (MR Prop. 3.25, eq. 3.88).

    T = [[exp([w]), G v], [0, 1]] with G = I + B [w] + C [w]^2 = J_l(w), B = (1 - cos t)/t^2,
    C = (t - sin t)/t^3, t = |w|. The rotation and G share one sin/cos(t/2) pair:
    exp([w]) = I + A [w] + B [w]^2 with A = sin(t)/t = 2 sin(t/2) cos(t/2)/t,
    B = 2 sin^2(t/2)/t^2 and C = (t - 2 sin(t/2) cos(t/2))/t^3, which cancels for small t and
    uses its series below `so3.jacobian_series_threshold`. For w = 0 this is a pure
    translation by v; values and gradients are finite there.

    Args:
        xi: (..., 6) exponential coordinates (omega, v) (a unit screw axis times theta).
    Returns:
        (..., 4, 4) transforms.
    """
    xi = _check_twist(xi)
    x, y, z = xi[..., 0], xi[..., 1], xi[..., 2]
    vx, vy, vz = xi[..., 3], xi[..., 4], xi[..., 5]
    t_sq = x * x + y * y + z * z
    qw, k, _, theta, sin_half, cos_half = so3_half_angle(t_sq)
    a, b = 2.0 * k * qw, 2.0 * k * k
    # theta is safe (1 below the small-angle threshold), so the masked closed form is finite.
    c = jnp.where(
        t_sq < jacobian_series_threshold(t_sq.dtype),
        series(t_sq, (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)),
        (theta - 2.0 * sin_half * cos_half) / (theta * theta * theta),
    )
    # T = K0 + A K1 + B K2 + C K3 with [w]^2 = w w^T - t^2 I and G v as above.
    o, l = jnp.zeros_like(x), jnp.ones_like(x)  # noqa: E741
    wdv = x * vx + y * vy + z * vz
    k0 = _stack4([[l, o, o, vx], [o, l, o, vy], [o, o, l, vz], [o, o, o, l]])
    k1 = _stack4([[o, -z, y, o], [z, o, -x, o], [-y, x, o, o], [o, o, o, o]])
    k2 = _stack4(
        [
            [x * x - t_sq, x * y, x * z, y * vz - z * vy],
            [x * y, y * y - t_sq, y * z, z * vx - x * vz],
            [x * z, y * z, z * z - t_sq, x * vy - y * vx],
            [o, o, o, o],
        ]
    )
    k3 = _stack4(
        [
            [o, o, o, wdv * x - t_sq * vx],
            [o, o, o, wdv * y - t_sq * vy],
            [o, o, o, wdv * z - t_sq * vz],
            [o, o, o, o],
        ]
    )
    return k0 + _coef(a) * k1 + _coef(b) * k2 + _coef(c) * k3


def log(T: jax.Array) -> jax.Array:
    """Exponential coordinates of a transform (MR Algorithm p. 106, eq. 3.92).

    omega = so3.log(R) (angle in [0, pi]) and v = J_l(omega)^{-1} p with
    J_l^{-1} = I - [w]/2 + D [w]^2, D = (1 - (t/2) cot(t/2))/t^2; D stays finite on [0, pi],
    so the result and its gradient are finite for every rigid motion, rotations by pi
    included. cot(t/2) reuses the sine and cosine that so3.log reads from R, as
    (1 + cos t)/sin t for cos t >= 0 and sin t/(1 - cos t) otherwise (0 at t = pi); below
    `so3.jacobian_series_threshold` D uses its series, since the closed form cancels there.

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        (..., 6) twists (omega, v).
    """
    T = _check_mat(T)
    scale, (ux, uy, uz), theta, sin_t, cos_t = so3_log_components(entries(T))
    px, py, pz = T[..., 0, 3], T[..., 1, 3], T[..., 2, 3]
    t_sq = theta * theta
    small = t_sq < jacobian_series_threshold(t_sq.dtype)
    one = jnp.ones_like(t_sq)
    # cot(t/2) = (1 + cos t) / sin t = sin t / (1 - cos t): the first for cos t >= 0 (as
    # accurate as the half-angle cot near the series threshold, where 1 - cos t would lose
    # digits), the second for cos t < 0 (finite at t = pi). Double where on both divisors.
    pos = cos_t >= 0
    cot_half = jnp.where(
        pos,
        (1.0 + cos_t) / jnp.where(small | ~pos, one, sin_t),
        sin_t / jnp.where(pos, one, 1.0 - cos_t),
    )
    d_closed = (1.0 - 0.5 * theta * cot_half) / jnp.where(small, one, t_sq)
    d = jnp.where(
        small, series(t_sq, (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)), d_closed
    )
    # With omega = scale u: v = p - (omega x p)/2 + D (omega (omega . p) - t^2 p)
    #   = (1 - D t^2) p + scale (-(u x p)/2) + D scale^2 (u . p) u.
    o = jnp.zeros_like(px)
    udp = ux * px + uy * py + uz * pz
    x0 = jnp.stack([o, o, o, px, py, pz], axis=-1)
    half_pxu = [0.5 * (uz * py - uy * pz), 0.5 * (ux * pz - uz * px), 0.5 * (uy * px - ux * py)]
    x1 = jnp.stack([ux, uy, uz, *half_pxu], axis=-1)  # (u, -(u x p)/2)
    x2 = jnp.stack([o, o, o, udp * ux, udp * uy, udp * uz], axis=-1)
    # Broadcast coefficients: computed once per element on CPU (see `_coef`).
    return (
        (1.0 - d * t_sq)[..., None] * x0
        + scale[..., None] * x1
        + (d * scale * scale)[..., None] * x2
    )


def inverse(T: jax.Array) -> jax.Array:
    """Inverse transform [[R^T, -R^T p], [0, 1]] (MR eq. 3.64, TransInv).

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        (..., 4, 4) inverses.
    """
    T = _check_mat(T)
    E = entries(T)  # the upper-left 3x3 block
    Rt = [[E[j][i] for j in range(3)] for i in range(3)]
    q = mat_vec(Rt, [T[..., 0, 3], T[..., 1, 3], T[..., 2, 3]])
    return _stack_transform(Rt, [-qi for qi in q])


def compose(T1: jax.Array, T2: jax.Array) -> jax.Array:
    """Product T1 T2; batch axes broadcast.

    Args:
        T1: (..., 4, 4) transforms.
        T2: (..., 4, 4) transforms.
    Returns:
        (..., 4, 4) products [[R1 R2, R1 p2 + p1], [0, 1]].
    """
    T1 = _check_mat(T1, "T1")
    T2 = _check_mat(T2, "T2")
    R1, R2 = entries(T1), entries(T2)
    p1 = [T1[..., i, 3] for i in range(3)]
    p2 = [T2[..., i, 3] for i in range(3)]
    p = [r + pi for r, pi in zip(mat_vec(R1, p2), p1, strict=True)]
    return _stack_transform(mat_mul(R1, R2), p)


def apply(T: jax.Array, points: jax.Array) -> jax.Array:
    """Transform points: R x + p.

    Args:
        T: (..., 4, 4) transforms.
        points: (..., 3) points; batch axes broadcast against T's.
    Returns:
        (..., 3) transformed points.
    """
    T = _check_mat(T)
    points = as_float(points)
    check_trailing(points, (3,), "points", "3-D points")
    x = [points[..., 0], points[..., 1], points[..., 2]]
    q = mat_vec(entries(T), x)
    return jnp.stack([q[i] + T[..., i, 3] for i in range(3)], axis=-1)


def _blocks(A, B, C, D):
    """[[A, B], [C, D]] from four (..., 3, 3) blocks."""
    return jnp.concatenate(
        [jnp.concatenate([A, B], axis=-1), jnp.concatenate([C, D], axis=-1)], axis=-2
    )


def adjoint(T: jax.Array) -> jax.Array:
    """Adjoint representation Ad_T = [[R, 0], [[p] R, R]] (MR Definition 3.20, eq. 3.83).

    V_a = Ad_{T_ab} V_b changes the frame of a twist; wrenches change with the transpose
    of the inverse (MR eq. 3.95).

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        (..., 6, 6) adjoint matrices, (omega, v) block order.
    """
    T = _check_mat(T)
    R = entries(T)  # the upper-left 3x3 block
    px, py, pz = T[..., 0, 3], T[..., 1, 3], T[..., 2, 3]
    # rows of [p] R: [p] = [[0, -pz, py], [pz, 0, -px], [-py, px, 0]]
    pR = [
        [py * R[2][j] - pz * R[1][j] for j in range(3)],
        [pz * R[0][j] - px * R[2][j] for j in range(3)],
        [px * R[1][j] - py * R[0][j] for j in range(3)],
    ]
    zero = jnp.zeros_like(px)
    rows = [[*R[i], zero, zero, zero] for i in range(3)] + [[*pR[i], *R[i]] for i in range(3)]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def ad(xi: jax.Array) -> jax.Array:
    """Little adjoint ad_V = [[ [w], 0 ], [ [v], [w] ]], with ad_V1 V2 = [V1, V2] (MR eq. 8.38).

    Args:
        xi: (..., 6) twists (omega, v).
    Returns:
        (..., 6, 6) matrices.
    """
    xi = _check_twist(xi)
    W = so3.hat(xi[..., :3])
    return _blocks(W, jnp.zeros_like(W), so3.hat(xi[..., 3:]), W)


def identity(shape: tuple[int, ...] = (), dtype=None) -> jax.Array:
    """Identity transforms of shape (*shape, 4, 4)."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    return jnp.broadcast_to(jnp.eye(4, dtype=dtype), (*shape, 4, 4))


def _q_block(xi: jax.Array) -> jax.Array:
    """Lower-left block Q(omega, v) of the SE(3) left Jacobian (Barfoot eq. 7.86)."""
    w, v = xi[..., :3], xi[..., 3:]
    theta_sq = jnp.sum(w * w, axis=-1)
    small = theta_sq < jacobian_series_threshold(theta_sq.dtype)
    one = jnp.ones_like(theta_sq)
    safe_sq = jnp.where(small, one, theta_sq)
    theta = jnp.sqrt(safe_sq)
    s, c = jnp.sin(theta), jnp.cos(theta)
    _, c1, _ = so3_jacobian_coefficients(theta_sq)  # (t - sin t) / t^3
    c2 = jnp.where(
        small,
        series(theta_sq, (1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600)),
        (0.5 * safe_sq + c - 1.0) / (safe_sq * safe_sq),
    )
    c3 = jnp.where(
        small,
        series(theta_sq, (-1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800, -1 / 6227020800)),
        (theta - s - safe_sq * theta / 6.0) / (safe_sq * safe_sq * theta),
    )
    W, V = so3.hat(w), so3.hat(v)
    WV, VW = W @ V, V @ W
    WVW = WV @ W
    WW = W @ W
    k = lambda x: x[..., None, None]  # noqa: E731
    return (
        0.5 * V
        + k(c1) * (WV + VW + WVW)
        + k(c2) * (WW @ V + VW @ W - 3.0 * WVW)
        + 0.5 * k(c2 + 3.0 * c3) * (WVW @ W + W @ WVW)
    )


def left_jacobian(xi: jax.Array) -> jax.Array:
    """Left Jacobian of SE(3), [[J_l(w), 0], [Q(w, v), J_l(w)]] in (omega, v) order.

    exp(xi + d) = exp(J_l(xi) d) exp(xi) to first order. Series below
    `so3.jacobian_series_threshold` keep it finite and accurate at w = 0.

    Args:
        xi: (..., 6) twists (omega, v).
    Returns:
        (..., 6, 6) Jacobians.
    References:
        Barfoot, State Estimation for Robotics, eqs. 7.85-7.86 (there in (v, omega) order).
    """
    xi = _check_twist(xi)
    J = so3.left_jacobian(xi[..., :3])
    return _blocks(J, jnp.zeros_like(J), _q_block(xi), J)


def right_jacobian(xi: jax.Array) -> jax.Array:
    """Right Jacobian J_r(xi) = J_l(-xi): exp(xi + d) = exp(xi) exp(J_r(xi) d)."""
    return left_jacobian(-_check_twist(xi))


def left_jacobian_inverse(xi: jax.Array) -> jax.Array:
    """Inverse left Jacobian [[J^-1, 0], [-J^-1 Q J^-1, J^-1]] (pole at |omega| = 2 pi).

    Args:
        xi: (..., 6) twists (omega, v).
    Returns:
        (..., 6, 6) inverse Jacobians.
    """
    xi = _check_twist(xi)
    Ji = so3.left_jacobian_inverse(xi[..., :3])
    return _blocks(Ji, jnp.zeros_like(Ji), -Ji @ _q_block(xi) @ Ji, Ji)


def right_jacobian_inverse(xi: jax.Array) -> jax.Array:
    """Inverse right Jacobian, J_l^{-1}(-xi)."""
    return left_jacobian_inverse(-_check_twist(xi))


def project(M: jax.Array) -> jax.Array:
    """Nearest SE(3) element (MR ProjectToSE3): rotation block projected, last row reset.

    Args:
        M: (..., 4, 4) matrices near SE(3).
    Returns:
        (..., 4, 4) transforms.
    """
    M = _check_mat(M, "M")
    return _assemble(so3.project(M[..., :3, :3]), M[..., :3, 3])


def distance(M: jax.Array) -> jax.Array:
    """Distance to SE(3) as MR DistanceToSE3: ||[[R^T R, 0], [m_4]] - I||_F if det R > 0.

    m_4 is M's last row; the result is 1e9 where det R <= 0.

    Args:
        M: (..., 4, 4) matrices.
    Returns:
        (...,) distances.
    """
    M = _check_mat(M, "M")
    R = M[..., :3, :3]
    RtR = jnp.swapaxes(R, -1, -2) @ R
    top = jnp.concatenate([RtR, jnp.zeros_like(RtR[..., :1])], axis=-1)
    E = jnp.concatenate([top, M[..., 3:, :]], axis=-2) - jnp.eye(4, dtype=M.dtype)
    d = jnp.sqrt(jnp.sum(E * E, axis=(-1, -2)))
    return jnp.where(jnp.linalg.det(R) > 0, d, jnp.full_like(d, 1e9))


def is_valid(M: jax.Array, tol: float = 1e-6) -> jax.Array:
    """True where M is a rigid transform within `tol` (rotation block and last row).

    Args:
        M: (..., 4, 4) matrices.
        tol: absolute tolerance.
    Returns:
        (...,) booleans.
    """
    M = _check_mat(M, "M")
    last = jnp.array([0.0, 0.0, 0.0, 1.0], dtype=M.dtype)
    row_ok = jnp.max(jnp.abs(M[..., 3, :] - last), axis=-1) <= tol
    return so3.is_valid(M[..., :3, :3], tol) & row_ok


def interpolate(T0: jax.Array, T1: jax.Array, t) -> jax.Array:
    """Screw-motion geodesic T0 exp(t log(T0^-1 T1)); t = 0 gives T0, t = 1 gives T1.

    Args:
        T0: (..., 4, 4) start transforms.
        T1: (..., 4, 4) end transforms.
        t: (...) interpolation parameters.
    Returns:
        (..., 4, 4) transforms.
    """
    T0 = _check_mat(T0, "T0")
    T1 = _check_mat(T1, "T1")
    t = jnp.asarray(t, dtype=T0.dtype)
    delta = log(compose(inverse(T0), T1))
    return compose(T0, exp(t[..., None] * delta))


def sample_uniform(
    key: jax.Array, shape: tuple[int, ...] = (), dtype=None, translation_bound: float = 1.0
) -> jax.Array:
    """Random transforms: Haar-uniform rotation, translation uniform in [-b, b]^3.

    Args:
        key: a JAX PRNG key.
        shape: leading batch shape.
        dtype: float dtype (default: JAX's default float).
        translation_bound: half-width b of the translation box (metres).
    Returns:
        (*shape, 4, 4) transforms.
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    k_rot, k_pos = jax.random.split(key)
    R = so3.sample_uniform(k_rot, shape, dtype)
    p = jax.random.uniform(
        k_pos, (*shape, 3), dtype=dtype, minval=-translation_bound, maxval=translation_bound
    )
    return _assemble(R, p)
