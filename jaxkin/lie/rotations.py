"""Rotation representations: unit quaternions, angle-axis, exponential coordinates, Euler angles.

Every function works on plain arrays with fixed trailing shapes; leading axes broadcast
NumPy-style and the dtype of the input is kept (constants are made in the input dtype).
Rotation matrices are ``(..., 3, 3)`` and act on column vectors, ``v' = R v``.

Conventions
-----------
Quaternions
    ``(..., 4)`` arrays in **wxyz** order (scalar first), Hamilton product. The unit
    quaternion ``q = [cos(θ/2), sin(θ/2) k]`` is the rotation by θ about the unit axis k, and
    ``quat_multiply(q1, q2)`` corresponds to ``R(q1) @ R(q2)``. Functions that take or return
    xyzw (scipy, ROS, MuJoCo's ``mjv`` side) say so in their names: ``quat_xyzw_to_wxyz``.

Double cover
    q and -q are the same rotation. Functions that *recover* a quaternion from rotation data
    (`matrix_to_quat`, `random_quat`, `quat_canonical`) return the canonical one: w > 0, and
    at w == 0 the first nonzero of (x, y, z) positive (scipy's ``canonical=True`` rule).
    Smooth maps from parameters (`axis_angle_to_quat`, `rotvec_to_quat`, `euler_to_quat`,
    `quat_multiply`, `quat_slerp`) do not canonicalise, so they stay differentiable;
    apply `quat_canonical` if you need a unique representative.

Angle-axis and exponential coordinates
    ``axis_angle_*`` use a unit axis ``(..., 3)`` and an angle ``(...)``; the inverse maps
    return the angle in [0, π], the axis [0, 0, 1] for the identity and, at θ = π (where k and
    -k give the same rotation), the axis whose first nonzero component is positive.
    ``rotvec`` is the exponential coordinate ω = θ k ``(..., 3)``, the tangent vector of
    `jaxkin.lie.so3` (``rotvec_to_matrix = so3.exp``, ``matrix_to_rotvec = so3.log``).

Euler angles (24 conventions)
    ``seq`` is three axis letters, any of the 12 sequences ``XYZ XZY YXZ YZX ZXY ZYX`` (Tait-
    Bryan / Cardan) and ``XYX XZX YXY YZY ZXZ ZYZ`` (proper Euler), each either *intrinsic*
    (rotations about the axes of the moving frame, R = R_1(a) R_2(b) R_3(c)) or *extrinsic*
    (about the fixed axes, R = R_3(c) R_2(b) R_1(a)). The angles ``(..., 3)`` are listed in
    the order of the rotations as written in ``seq``.

    Intrinsic or extrinsic follows scipy's ``Rotation.from_euler`` naming when ``extrinsic``
    is left out: upper case (``"ZYX"``) is intrinsic, lower case (``"xyz"``) is extrinsic, so
    the same strings give the same rotations as scipy. Passing ``extrinsic=True`` or
    ``extrinsic=False`` decides explicitly, whatever the case of ``seq``. Mixed case is an
    error.

    Common names: intrinsic ``"ZYX"`` with angles (yaw, pitch, roll) is the Z-Y-X Euler
    convention; extrinsic ``"xyz"`` with angles (roll, pitch, yaw) is the X-Y-Z fixed-angle
    (roll-pitch-yaw) convention, and both give the same matrix Rz(yaw) Ry(pitch) Rx(roll)
    (Handbook of Robotics §1.2.2). In general extrinsic ``seq`` with angles (a, b, c) equals
    intrinsic ``seq[::-1]`` with angles (c, b, a).

    `matrix_to_euler` / `quat_to_euler` return the first and third angles in (-π, π] and the
    middle angle in [-π/2, π/2] (Tait-Bryan) or [0, π] (proper Euler). At gimbal lock (middle
    angle within a few ulps of ±π/2, respectively 0 or π) only the sum or difference of the
    outer angles is defined; as in scipy, the *third* angle of ``seq`` is set to zero and the
    first one carries the whole rotation, so the returned angles still reproduce the
    rotation. No NaN is produced, and gradients are finite everywhere (they grow like
    1/distance-to-lock near it, as the map itself does).

References:
    Siciliano & Khatib (eds.), Springer Handbook of Robotics, 2nd ed. (2016), ch. 1 (Waldron &
    Schmiedeler), §1.2.2, Tables 1.1-1.3.
    Lynch & Park, Modern Robotics (2017), §3.2 and Appendix B.
    Shepperd, "Quaternion from rotation matrix", J. Guidance and Control 1(3), 1978.
    Bernardes & Viollet, "Quaternion to Euler angles conversion: A direct, general and
    computationally efficient method", PLoS ONE 17(11), 2022.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin.lie import so3
from jaxkin.lie._numerics import (
    PI,
    as_float,
    check_trailing,
    normalize,
    safe_norm,
    safe_sqrt,
    small_angle_threshold,
    stack_mat,
    wrap_angle,
)

__all__ = [
    "quat_multiply",
    "quat_conjugate",
    "quat_inverse",
    "quat_normalize",
    "quat_canonical",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_slerp",
    "quat_apply",
    "quat_exp",
    "quat_log",
    "quat_xyzw_to_wxyz",
    "quat_wxyz_to_xyzw",
    "random_quat",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "axis_angle_to_quat",
    "quat_to_axis_angle",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "rotvec_to_quat",
    "quat_to_rotvec",
    "euler_to_matrix",
    "matrix_to_euler",
    "euler_to_quat",
    "quat_to_euler",
    "EULER_SEQUENCES",
    "parse_sequence",
    "axis_matrix",
]

#: The 12 axis sequences accepted by the Euler functions (either case, see module docstring).
EULER_SEQUENCES: tuple[str, ...] = (
    "XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX",  # Tait-Bryan (Cardan)
    "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ",  # proper Euler
)  # fmt: skip


# --------------------------------------------------------------------------------------------
# Argument checks and small helpers
# --------------------------------------------------------------------------------------------


def _arg(x, shape: tuple[int, ...], name: str, what: str) -> jax.Array:
    x = as_float(x)
    check_trailing(x, shape, name, what)
    return x


def _quat(q, name: str = "q") -> jax.Array:
    return _arg(q, (4,), name, "quaternion, wxyz")


def _mat(R, name: str = "R") -> jax.Array:
    return _arg(R, (3, 3), name, "rotation matrix")


def _vec(v, name: str) -> jax.Array:
    return _arg(v, (3,), name, "3-vector")


def _scalar_like(x, ref: jax.Array) -> jax.Array:
    """`x` as a float array in the dtype of `ref` (Python scalars and ints included)."""
    return jnp.asarray(x).astype(ref.dtype)


# --------------------------------------------------------------------------------------------
# Quaternions
# --------------------------------------------------------------------------------------------


def quat_multiply(q1: jax.Array, q2: jax.Array) -> jax.Array:
    """Hamilton product ``q1 ⊗ q2`` of wxyz quaternions; ``R(q1 ⊗ q2) = R(q1) R(q2)``.

    ``(w1, v1)(w2, v2) = (w1 w2 - v1·v2, w1 v2 + w2 v1 + v1 × v2)``.

    Args:
        q1: (..., 4) quaternions, wxyz.
        q2: (..., 4) quaternions, wxyz; leading axes broadcast against `q1`.
    Returns:
        (..., 4) product, not canonicalised.
    References:
        Modern Robotics, Appendix B.3 (product of unit quaternions).
    """
    q1 = _quat(q1, "q1")
    q2 = _quat(q2, "q2")
    w1, v1 = q1[..., :1], q1[..., 1:]
    w2, v2 = q2[..., :1], q2[..., 1:]
    w = w1 * w2 - jnp.sum(v1 * v2, axis=-1, keepdims=True)
    v = w1 * v2 + w2 * v1 + jnp.cross(v1, v2)
    return jnp.concatenate([w, v], axis=-1)


def quat_conjugate(q: jax.Array) -> jax.Array:
    """Conjugate ``(w, -v)``; for a unit quaternion this is the inverse rotation.

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        (..., 4) conjugates.
    """
    q = _quat(q)
    return jnp.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def quat_inverse(q: jax.Array) -> jax.Array:
    """Multiplicative inverse ``conj(q) / |q|²`` (equal to the conjugate for unit q).

    Args:
        q: (..., 4) nonzero quaternions, wxyz. A zero quaternion has no inverse (inf/NaN).
    Returns:
        (..., 4) inverses.
    """
    q = _quat(q)
    return quat_conjugate(q) / jnp.sum(q * q, axis=-1, keepdims=True)


def quat_normalize(q: jax.Array) -> jax.Array:
    """Scale to unit norm; a zero quaternion stays zero (with a finite gradient).

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        (..., 4) unit quaternions.
    """
    return normalize(_quat(q), axis=-1)


def _canonical_sign(q: jax.Array) -> jax.Array:
    """+-1 per quaternion: the sign of w, or at w == 0 of the first nonzero of x, y, z."""
    s = jnp.ones_like(q[..., 0])
    for i in (3, 2, 1, 0):  # later assignments win: w first, then x, y, z
        c = q[..., i]
        s = jnp.where(c != 0, jnp.sign(c), s)
    return s


def quat_canonical(q: jax.Array) -> jax.Array:
    """Representative of ``{q, -q}`` with w > 0; at w == 0, first nonzero of (x, y, z) > 0.

    This is scipy's ``as_quat(canonical=True)`` rule. The map is discontinuous where w
    changes sign (the double cover has no continuous section); its gradient is ±identity.

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        (..., 4) canonical quaternions (same norm).
    """
    q = _quat(q)
    return q * _canonical_sign(q)[..., None]


def quat_xyzw_to_wxyz(q_xyzw: jax.Array) -> jax.Array:
    """Reorder scalar-last (scipy, ROS, Eigen's storage) quaternions to wxyz.

    Args:
        q_xyzw: (..., 4) quaternions, xyzw.
    Returns:
        (..., 4) quaternions, wxyz.
    """
    q = _arg(q_xyzw, (4,), "q_xyzw", "quaternion, xyzw")
    return jnp.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quat_wxyz_to_xyzw(q: jax.Array) -> jax.Array:
    """Reorder wxyz quaternions to scalar-last xyzw (scipy's order).

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        (..., 4) quaternions, xyzw.
    """
    q = _quat(q)
    return jnp.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def quat_to_matrix(q: jax.Array) -> jax.Array:
    """Rotation matrix of a unit quaternion.

    R = I + 2w[v] + 2[v]², written out entrywise, e.g. R_00 = 1 - 2(y² + z²),
    R_01 = 2(xy - wz). For a non-unit q the result is not a rotation; normalise first
    (`quat_normalize`) if q may drift off the unit sphere.

    Args:
        q: (..., 4) unit quaternions, wxyz.
    Returns:
        (..., 3, 3) rotation matrices.
    References:
        Handbook of Robotics §1.2.2, Table 1.1 (unit quaternion row); Modern Robotics eq. (B.10).
    """
    q = _quat(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return stack_mat(
        [
            [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
            [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
            [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
        ]
    )


def matrix_to_quat(R: jax.Array) -> jax.Array:
    """Canonical unit quaternion of a rotation matrix (Shepperd's method).

    The four quantities 4w² = 1 + tr R, 4x² = 1 + R_00 - R_11 - R_22, 4y², 4z² are formed;
    per matrix the largest (always >= 1, since they sum to 4) is the divisor, and the other
    three components come from the off-diagonal sums and differences (e.g. 4wx = R_21 - R_12,
    4xy = R_01 + R_10). No square root or division ever sees a small argument, so the result
    is accurate and the gradient finite for every rotation, including θ = 0 and θ = π about
    any axis. The result is normalised (so slightly non-orthonormal input still gives a unit
    quaternion) and canonicalised (w >= 0, see `quat_canonical`).

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 4) canonical unit quaternions, wxyz.
    References:
        Handbook of Robotics §1.2.2, Table 1.2 (rotation matrix -> unit quaternion);
        Shepperd (1978).
    """
    R = _mat(R)
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    d = jnp.stack(
        [1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22],
        axis=-1,
    )
    # Row k is 4 q_k q (in wxyz order); dividing by 2 sqrt(4 q_k²) gives ±q.
    cand = stack_mat(
        [
            [d[..., 0], r21 - r12, r02 - r20, r10 - r01],
            [r21 - r12, d[..., 1], r01 + r10, r02 + r20],
            [r02 - r20, r01 + r10, d[..., 2], r12 + r21],
            [r10 - r01, r02 + r20, r12 + r21, d[..., 3]],
        ]
    )
    # Per-matrix one-hot selection of the largest d_k (first one on ties); every candidate is
    # finite, so masking by multiplication keeps the gradient finite.
    onehot = jax.nn.one_hot(jnp.argmax(d, axis=-1), 4, dtype=R.dtype)
    row = jnp.sum(onehot[..., :, None] * cand, axis=-2)
    dk = jnp.sum(onehot * d, axis=-1, keepdims=True)  # >= 1: the square root is safe
    q = row * (0.5 * jax.lax.rsqrt(dk))
    return quat_canonical(normalize(q, axis=-1))


def quat_apply(q: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate vectors by unit quaternions: ``q ⊗ (0, v) ⊗ q*``, i.e. ``R(q) v``.

    Computed as t = 2 u × v, v' = v + w t + u × t (u = vector part).

    Args:
        q: (..., 4) unit quaternions, wxyz.
        v: (..., 3) vectors; leading axes broadcast against `q`.
    Returns:
        (..., 3) rotated vectors.
    """
    q = _quat(q)
    v = _vec(v, "v")
    w, u = q[..., :1], q[..., 1:]
    t = 2 * jnp.cross(u, v)
    return v + w * t + jnp.cross(u, t)


def quat_exp(q: jax.Array) -> jax.Array:
    """Quaternion exponential ``exp(w, u) = e^w (cos|u|, sin|u| u/|u|)``.

    For a pure quaternion (0, θk/2) this is the unit quaternion of the rotation θk, so
    ``quat_exp([0, ω/2]) == rotvec_to_quat(ω)``. sin|u|/|u| switches to its Taylor series
    below `small_angle_threshold` on |u|², so values and gradients are finite at u = 0.

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        (..., 4) quaternions, wxyz.
    """
    q = _quat(q)
    w, u = q[..., 0], q[..., 1:]
    n2 = jnp.sum(u * u, axis=-1)
    small = n2 < small_angle_threshold(q.dtype)
    n = jnp.sqrt(jnp.where(small, jnp.ones_like(n2), n2))
    c = jnp.where(small, 1 - n2 / 2 + n2 * n2 / 24, jnp.cos(n))
    f = jnp.where(small, 1 - n2 / 6 + n2 * n2 / 120, jnp.sin(n) / n)
    ew = jnp.exp(w)
    return jnp.concatenate([(ew * c)[..., None], (ew * f)[..., None] * u], axis=-1)


def quat_log(q: jax.Array) -> jax.Array:
    """Principal quaternion logarithm ``log q = (log|q|, atan2(|v|, w) v/|v|)``.

    For a unit quaternion of the rotation θk (θ in [0, 2π)) this is (0, θk/2). The factor
    atan2(|v|, w)/|v| switches to its series (1 - x²/3 + x⁴/5)/w, x = |v|/w, when x² is below
    `small_angle_threshold` and w > 0, so values and gradients are finite at the identity.
    At q = -|q| exactly (half-angle π, axis undefined) the vector part is (0, 0, π),
    consistent with the [0, 0, 1] axis used for undefined axes elsewhere.

    Args:
        q: (..., 4) nonzero quaternions, wxyz.
    Returns:
        (..., 4) quaternions, wxyz.
    """
    q = _quat(q)
    w, v = q[..., 0], q[..., 1:]
    n2 = jnp.sum(v * v, axis=-1)
    small = (n2 <= small_angle_threshold(q.dtype) * (w * w)) & (w > 0)
    undefined = (n2 == 0) & ~small  # w <= 0 and v == 0
    safe = small | undefined
    n = jnp.sqrt(jnp.where(safe, jnp.ones_like(n2), n2))
    w_s = jnp.where(small, w, jnp.ones_like(w))
    x2 = n2 / (w_s * w_s)
    f = jnp.where(small, (1 - x2 / 3 + x2 * x2 / 5) / w_s, jnp.arctan2(n, w) / n)
    vec = f[..., None] * v
    zeros = jnp.zeros_like(w)
    vec = jnp.where(undefined[..., None], jnp.stack([zeros, zeros, zeros + PI], -1), vec)
    qn2 = n2 + w * w
    return jnp.concatenate([(0.5 * jnp.log(qn2))[..., None], vec], axis=-1)


def quat_slerp(q0: jax.Array, q1: jax.Array, t) -> jax.Array:
    """Spherical linear interpolation along the shorter arc.

    ``slerp(q0, q1, t) = q0 ⊗ (q0* ⊗ q1)^t`` with the relative quaternion flipped to w >= 0,
    so the path is the geodesic between the two rotations (q1 and -q1 give the same result).
    The power is taken through `quat_log`/`quat_exp`, whose series branches make it accurate
    and differentiable when q0 ≈ q1. Equivalent to ``R0 exp(t log(R0ᵀ R1))`` on matrices.

    Args:
        q0: (..., 4) unit quaternions at t = 0, wxyz.
        q1: (..., 4) unit quaternions at t = 1, wxyz.
        t: (...) interpolation parameter (usually in [0, 1]); cast to the dtype of `q0`.
    Returns:
        (..., 4) unit quaternions; q0 at t = 0 and ±q1 at t = 1. Not canonicalised.
    References:
        Shoemake, "Animating rotation with quaternion curves", SIGGRAPH 1985.
    """
    q0 = _quat(q0, "q0")
    q1 = _quat(q1, "q1")
    t = _scalar_like(t, q0)
    d = quat_multiply(quat_conjugate(q0), q1)
    d = jnp.where(d[..., :1] < 0, -d, d)
    return quat_multiply(q0, quat_exp(t[..., None] * quat_log(d)))


def random_quat(key: jax.Array, shape: tuple[int, ...] | int = (), dtype=None) -> jax.Array:
    """Unit quaternions uniform on S³ (hence Haar-uniform rotations), canonicalised.

    A standard-normal 4-vector is rotation invariant, so its direction is uniform on S³.

    Args:
        key: a JAX PRNG key.
        shape: leading batch shape.
        dtype: float dtype (default: JAX's default float).
    Returns:
        (*shape, 4) canonical unit quaternions, wxyz.
    """
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    dtype = jnp.result_type(float) if dtype is None else dtype
    x = jax.random.normal(key, (*shape, 4), dtype=dtype)
    return quat_canonical(normalize(x, axis=-1))


# --------------------------------------------------------------------------------------------
# Angle-axis
# --------------------------------------------------------------------------------------------


def axis_angle_to_matrix(axis: jax.Array, angle) -> jax.Array:
    """Rotation by `angle` about `axis` (Rodrigues' formula).

    R = I + sin θ [k] + (1 - cos θ) [k]², with 1 - cos θ computed as 2 sin²(θ/2).

    Args:
        axis: (..., 3) rotation axes; normalised here (a zero axis gives the identity).
        angle: (...) angles in radians (any sign or size), cast to the dtype of `axis`;
            broadcasts against `axis`.
    Returns:
        (..., 3, 3) rotation matrices.
    References:
        Handbook of Robotics §1.2.2, Table 1.1 (angle-axis row); Modern Robotics eq. (3.51).
    """
    axis = normalize(_vec(axis, "axis"), axis=-1)
    angle = _scalar_like(angle, axis)
    K = so3.hat(axis)
    s = jnp.sin(angle)[..., None, None]
    h = jnp.sin(0.5 * angle)[..., None, None]
    eye = jnp.eye(3, dtype=axis.dtype)
    return eye + s * K + (2 * h * h) * (K @ K)


def axis_angle_to_quat(axis: jax.Array, angle) -> jax.Array:
    """Unit quaternion ``(cos(θ/2), sin(θ/2) k)`` of the rotation by `angle` about `axis`.

    Args:
        axis: (..., 3) rotation axes; normalised here (a zero axis gives the identity).
        angle: (...) angles in radians, cast to the dtype of `axis`; broadcasts against it.
    Returns:
        (..., 4) unit quaternions, wxyz; not canonicalised (w < 0 for |θ| > π).
    References:
        Handbook of Robotics §1.2.2, Table 1.3 (angle-axis -> unit quaternion).
    """
    axis = _vec(axis, "axis")
    angle = _scalar_like(angle, axis)
    zero = jnp.all(axis == 0, axis=-1)
    half = jnp.where(zero, jnp.zeros_like(angle), 0.5 * angle)  # zero axis: the identity
    axis = normalize(axis, axis=-1)
    v = jnp.sin(half)[..., None] * axis
    w = jnp.broadcast_to(jnp.cos(half)[..., None], (*v.shape[:-1], 1))
    return jnp.concatenate([w, v], axis=-1)


def quat_to_axis_angle(q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Axis and angle in [0, π] of a (not necessarily unit) quaternion.

    θ = 2 atan2(|v|, |w|), k = sign(w) v / |v| (after `quat_canonical`). The identity
    (v = 0) gets the axis [0, 0, 1]; at θ = π the axis has its first nonzero component
    positive (k and -k are the same rotation there). The angle's gradient at the identity is
    zero (|θ| is not differentiable there); the axis' gradient is finite but grows like 1/θ.

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        axis (..., 3) unit vectors and angle (...) in [0, π].
    References:
        Handbook of Robotics §1.2.2, Table 1.3 (unit quaternion -> angle-axis).
    """
    q = quat_canonical(_quat(q))
    w, v = q[..., 0], q[..., 1:]
    n2 = jnp.sum(v * v, axis=-1)
    zero = n2 == 0
    n = jnp.sqrt(jnp.where(zero, jnp.ones_like(n2), n2))
    zeros = jnp.zeros_like(w)
    default = jnp.stack([zeros, zeros, zeros + 1], axis=-1)
    axis = jnp.where(zero[..., None], default, v / n[..., None])
    angle = 2 * jnp.arctan2(safe_norm(v, axis=-1), w)
    return axis, angle


def matrix_to_axis_angle(R: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Axis and angle in [0, π] of a rotation matrix.

    Goes through `matrix_to_quat` (Shepperd), which is accurate at θ = π for every axis
    direction, then `quat_to_axis_angle`: identity -> axis [0, 0, 1]; θ = π -> the axis with
    its first nonzero component positive.

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        axis (..., 3) unit vectors and angle (...) in [0, π].
    References:
        Handbook of Robotics §1.2.2, Table 1.2 (rotation matrix -> angle-axis).
    """
    return quat_to_axis_angle(matrix_to_quat(_mat(R)))


# --------------------------------------------------------------------------------------------
# Exponential coordinates (rotation vectors)
# --------------------------------------------------------------------------------------------


def rotvec_to_matrix(omega: jax.Array) -> jax.Array:
    """Rotation matrix ``exp([ω])`` of exponential coordinates ω = θk; same as `so3.exp`.

    Args:
        omega: (..., 3) rotation vectors (radians).
    Returns:
        (..., 3, 3) rotation matrices.
    References:
        Modern Robotics §3.2.3, eq. (3.51).
    """
    return so3.exp(_vec(omega, "omega"))


def matrix_to_rotvec(R: jax.Array) -> jax.Array:
    """Exponential coordinates ω = θk, θ in [0, π], of a rotation; same as `so3.log`.

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3) rotation vectors.
    References:
        Modern Robotics §3.2.3.3 (matrix logarithm of rotations).
    """
    return so3.log(_mat(R))


def rotvec_to_quat(omega: jax.Array) -> jax.Array:
    """Unit quaternion ``(cos(θ/2), sin(θ/2)/θ ω)`` of the rotation vector ω, θ = |ω|.

    Below `small_angle_threshold` on θ² both coefficients use their Taylor series
    (1 - θ²/8 + θ⁴/384 and 1/2 - θ²/48 + θ⁴/3840), so values and gradients are finite at ω = 0.

    Args:
        omega: (..., 3) rotation vectors (radians).
    Returns:
        (..., 4) unit quaternions, wxyz; not canonicalised (w < 0 for θ > π).
    References:
        Handbook of Robotics §1.2.2, Table 1.3.
    """
    omega = _vec(omega, "omega")
    th2 = jnp.sum(omega * omega, axis=-1)
    small = th2 < small_angle_threshold(omega.dtype)
    th = jnp.sqrt(jnp.where(small, jnp.ones_like(th2), th2))
    c = jnp.where(small, 1 - th2 / 8 + th2 * th2 / 384, jnp.cos(0.5 * th))
    f = jnp.where(small, 0.5 - th2 / 48 + th2 * th2 / 3840, jnp.sin(0.5 * th) / th)
    return jnp.concatenate([c[..., None], f[..., None] * omega], axis=-1)


def quat_to_rotvec(q: jax.Array) -> jax.Array:
    """Rotation vector ω = θk, θ in [0, π], of a nonzero (not necessarily unit) quaternion.

    After `quat_canonical` (w >= 0), ω = 2 atan2(|v|, w) v/|v|. The factor switches to its
    series (2/w)(1 - x²/3 + x⁴/5), x = |v|/w, below `small_angle_threshold` on x², so values and
    gradients are finite at the identity; near θ = π (w -> 0) the closed form has no
    singularity. At exactly θ = π the sign follows the `quat_canonical` tie rule.

    Args:
        q: (..., 4) quaternions, wxyz.
    Returns:
        (..., 3) rotation vectors.
    References:
        Handbook of Robotics §1.2.2, Table 1.3; Modern Robotics §3.2.3.
    """
    q = quat_canonical(_quat(q))
    w, v = q[..., 0], q[..., 1:]
    n2 = jnp.sum(v * v, axis=-1)
    small = n2 <= small_angle_threshold(q.dtype) * (w * w)
    n = jnp.sqrt(jnp.where(small, jnp.ones_like(n2), n2))
    w_s = jnp.where(small, w, jnp.ones_like(w))
    x2 = n2 / (w_s * w_s)
    f = jnp.where(small, (2 - 2 * x2 / 3 + 2 * x2 * x2 / 5) / w_s, 2 * jnp.arctan2(n, w) / n)
    return f[..., None] * v


# --------------------------------------------------------------------------------------------
# Euler angles
# --------------------------------------------------------------------------------------------


def parse_sequence(seq, extrinsic: bool | None) -> tuple[tuple[int, int, int], bool]:
    """Validate an Euler axis sequence; return its axis indices and whether it is extrinsic.

    Args:
        seq: one of `EULER_SEQUENCES`; upper case intrinsic, lower case extrinsic (scipy).
        extrinsic: if not None, overrides the case of `seq`.
    Returns:
        ((i, j, k), extrinsic): axis indices 0 = x, 1 = y, 2 = z in the order written.
    Raises:
        ValueError: for anything that is not one of the 12 sequences in one case.
    """
    ok = isinstance(seq, str) and len(seq) == 3 and (seq.isupper() or seq.islower())
    if ok and seq.upper() in EULER_SEQUENCES:
        ext = seq.islower() if extrinsic is None else bool(extrinsic)
        return tuple("XYZ".index(c) for c in seq.upper()), ext  # type: ignore[return-value]
    raise ValueError(
        f"seq: expected one of {', '.join(EULER_SEQUENCES)} (upper case = intrinsic, lower case"
        f" = extrinsic as in scipy, unless `extrinsic` is given; no mixed case), got {seq!r}"
    )


def axis_matrix(axis: int, theta: jax.Array) -> jax.Array:
    """Rotation about coordinate axis `axis` (0 = x, 1 = y, 2 = z) by theta (radians).

    Args:
        axis: 0, 1 or 2 (a Python int).
        theta: (...) angles.
    Returns:
        (..., 3, 3) rotation matrices in the dtype of `theta`.
    """
    c, s = jnp.cos(theta), jnp.sin(theta)
    o, z = jnp.ones_like(theta), jnp.zeros_like(theta)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return stack_mat(rows)


def _axis_quat(axis: int, theta: jax.Array) -> jax.Array:
    c, s = jnp.cos(0.5 * theta), jnp.sin(0.5 * theta)
    z = jnp.zeros_like(theta)
    parts = [c, z, z, z]
    parts[axis + 1] = s
    return jnp.stack(parts, axis=-1)


def euler_to_matrix(angles: jax.Array, seq: str, *, extrinsic: bool | None = None) -> jax.Array:
    """Rotation matrix of Euler / fixed angles, any of the 24 conventions.

    Intrinsic ``seq = "IJK"``: R = R_I(a) R_J(b) R_K(c) (rotate about the moving axes).
    Extrinsic: R = R_K(c) R_J(b) R_I(a) (rotate about the fixed axes). E.g. intrinsic
    ``"ZYX"`` (yaw, pitch, roll) and extrinsic ``"xyz"`` (roll, pitch, yaw) both give
    Rz(yaw) Ry(pitch) Rx(roll).

    Args:
        angles: (..., 3) angles in radians, in the order of the rotations in `seq`.
        seq: one of `EULER_SEQUENCES`; upper case intrinsic, lower case extrinsic (scipy).
        extrinsic: if given, overrides the case of `seq` (True = fixed axes).
    Returns:
        (..., 3, 3) rotation matrices.
    Raises:
        ValueError: for an invalid `seq` or a wrong trailing shape of `angles`.
    References:
        Handbook of Robotics §1.2.2, Table 1.1 (Z-Y-X Euler and X-Y-Z fixed angles);
        Modern Robotics Appendix B.1-B.2.
    """
    axes, ext = parse_sequence(seq, extrinsic)
    angles = _arg(angles, (3,), "angles", "three Euler angles in the order of seq")
    m = [axis_matrix(axes[n], angles[..., n]) for n in range(3)]
    return m[2] @ m[1] @ m[0] if ext else m[0] @ m[1] @ m[2]


def euler_to_quat(angles: jax.Array, seq: str, *, extrinsic: bool | None = None) -> jax.Array:
    """Unit quaternion of Euler / fixed angles (product of the three axis quaternions).

    Intrinsic ``"IJK"``: q = q_I(a) ⊗ q_J(b) ⊗ q_K(c); extrinsic: q = q_K(c) ⊗ q_J(b) ⊗ q_I(a).

    Args:
        angles: (..., 3) angles in radians, in the order of the rotations in `seq`.
        seq: one of `EULER_SEQUENCES`; upper case intrinsic, lower case extrinsic (scipy).
        extrinsic: if given, overrides the case of `seq`.
    Returns:
        (..., 4) unit quaternions, wxyz; not canonicalised.
    Raises:
        ValueError: for an invalid `seq` or a wrong trailing shape of `angles`.
    """
    axes, ext = parse_sequence(seq, extrinsic)
    angles = _arg(angles, (3,), "angles", "three Euler angles in the order of seq")
    q = [_axis_quat(axes[n], angles[..., n]) for n in range(3)]
    if ext:
        return quat_multiply(q[2], quat_multiply(q[1], q[0]))
    return quat_multiply(quat_multiply(q[0], q[1]), q[2])


def quat_to_euler(q: jax.Array, seq: str, *, extrinsic: bool | None = None) -> jax.Array:
    """Euler / fixed angles of a (not necessarily unit) quaternion, any of the 24 conventions.

    Direct method of Bernardes & Viollet (2022), written for the extrinsic order
    R = R_k(θ3) R_j(θ2) R_i(θ1) (an intrinsic sequence is the reversed extrinsic one):

    * proper (i, j, i): with k the remaining axis and ε the sign of the permutation (i, j, k),
      q = (cos β cos Σ, cos β sin Σ e_i + sin β cos Δ e_j - ε sin β sin Δ e_k), β = θ2/2,
      Σ = (θ1 + θ3)/2, Δ = (θ1 - θ3)/2, so every angle is an ``arctan2``;
    * Tait-Bryan (i, j, k): R_j(π/2) turns e_k into ε e_i, which maps the problem to the proper
      sequence (i, j, i) with angles (θ1, θ2 + π/2, ε θ3).

    At gimbal lock (β or π/2 - β within ~4 ulps of 0) the third angle of `seq` is set to
    zero, as in scipy; the angles still reproduce the rotation. Unused ``arctan2`` inputs get
    safe substitutes, so there is no NaN in values or gradients.

    Args:
        q: (..., 4) quaternions, wxyz (q and -q give the same angles).
        seq: one of `EULER_SEQUENCES`; upper case intrinsic, lower case extrinsic (scipy).
        extrinsic: if given, overrides the case of `seq`.
    Returns:
        (..., 3) angles in the order of `seq`: first and third in (-π, π], middle in
        [-π/2, π/2] (Tait-Bryan) or [0, π] (proper Euler).
    Raises:
        ValueError: for an invalid `seq` or a wrong trailing shape of `q`.
    References:
        Bernardes & Viollet, PLoS ONE 17(11) e0276302 (2022); Handbook of Robotics §1.2.2,
        Table 1.2 (rotation matrix -> Z-Y-X Euler / X-Y-Z fixed angles).
    """
    axes, ext = parse_sequence(seq, extrinsic)
    q = _quat(q)
    i, j, k = axes if ext else axes[::-1]
    proper = i == k
    if proper:
        k = 3 - i - j
    eps = (i - j) * (j - k) * (k - i) // 2  # Levi-Civita sign of (i, j, k): +-1
    w, vi, vj, vk = q[..., 0], q[..., 1 + i], q[..., 1 + j], q[..., 1 + k]
    if proper:
        a, b, c, d = w, vi, vj, eps * vk
    else:  # q_j(π/2) ⊗ q, up to the factor 1/√2 that arctan2 ignores
        a, b, c, d = w - vj, vi + eps * vk, vj + w, eps * vk - vi
    r2 = a * a + b * b  # ∝ cos² β
    s2 = c * c + d * d  # ∝ sin² β
    lock_thr = (4 * float(jnp.finfo(q.dtype).eps)) ** 2
    lock0 = s2 <= lock_thr * r2  # β ≈ 0: only Σ is defined
    lock_pi = (r2 <= lock_thr * s2) & ~lock0  # β ≈ π/2: only Δ is defined
    theta2 = 2 * jnp.arctan2(safe_sqrt(s2), safe_sqrt(r2))
    one, zero = jnp.ones_like(a), jnp.zeros_like(a)
    half_sum = jnp.arctan2(jnp.where(lock_pi, zero, b), jnp.where(lock_pi, one, a))
    half_diff = jnp.arctan2(jnp.where(lock0, zero, -d), jnp.where(lock0, one, c))
    theta1 = half_sum + half_diff
    theta3 = half_sum - half_diff
    if ext:  # the user's third angle is θ3
        theta1 = jnp.where(lock0, 2 * half_sum, jnp.where(lock_pi, 2 * half_diff, theta1))
        theta3 = jnp.where(lock0 | lock_pi, zero, theta3)
    else:  # the user's third angle is θ1
        theta3 = jnp.where(lock0, 2 * half_sum, jnp.where(lock_pi, -2 * half_diff, theta3))
        theta1 = jnp.where(lock0 | lock_pi, zero, theta1)
    if not proper:
        theta2 = theta2 - PI / 2
        theta3 = eps * theta3
    theta1, theta3 = wrap_angle(theta1), wrap_angle(theta3)
    out = (theta1, theta2, theta3) if ext else (theta3, theta2, theta1)
    return jnp.stack(out, axis=-1)


def matrix_to_euler(R: jax.Array, seq: str, *, extrinsic: bool | None = None) -> jax.Array:
    """Euler / fixed angles of a rotation matrix, any of the 24 conventions.

    `matrix_to_quat` (Shepperd) followed by `quat_to_euler`; see there for the method, the
    ranges and the gimbal-lock rule (third angle of `seq` set to zero, as in scipy).

    Args:
        R: (..., 3, 3) rotation matrices.
        seq: one of `EULER_SEQUENCES`; upper case intrinsic, lower case extrinsic (scipy).
        extrinsic: if given, overrides the case of `seq`.
    Returns:
        (..., 3) angles in the order of `seq`.
    Raises:
        ValueError: for an invalid `seq` or a wrong trailing shape of `R`.
    References:
        Handbook of Robotics §1.2.2, Table 1.2.
    """
    parse_sequence(seq, extrinsic)
    return quat_to_euler(matrix_to_quat(_mat(R)), seq, extrinsic=extrinsic)
