"""SO(3): rotations as 3x3 matrices, tangent vectors as exponential coordinates.

Conventions: rotations have shape ``(..., 3, 3)``; tangent vectors (angular velocities,
exponential coordinates ``omega = theta * axis``) have shape ``(..., 3)``. Leading axes
broadcast NumPy-style. Every function keeps the dtype of its input.

The closed forms of exp, log and the Jacobians switch to Taylor series below a threshold on
theta^2 derived from the dtype (see `jaxkin.lie._numerics`), with the double-``where`` idiom so
that values *and* gradients (first and second order) are finite at theta = 0. ``log`` takes a
separate branch for theta near pi, where the axis is read from the symmetric part of R.

References:
    Lynch & Park, Modern Robotics (2017), section 3.2 (eqs. 3.30, 3.51-3.54, 3.58-3.61).
    Handbook of Robotics (2016), ch. 1, section 1.2.2 and Table 1.1.
    Barfoot, State Estimation for Robotics (2017), section 7.1 (Jacobians of SO(3)).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin.lie._numerics import as_float, check_trailing, small_angle_threshold

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "inverse",
    "compose",
    "apply",
    "adjoint",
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


def _check_vec(omega, name: str = "omega") -> jax.Array:
    omega = as_float(omega)
    check_trailing(omega, (3,), name, "so(3) vector (omega_x, omega_y, omega_z)")
    return omega


def _check_mat(R, name: str = "R") -> jax.Array:
    R = as_float(R)
    check_trailing(R, (3, 3), name, "rotation matrix")
    return R


def jacobian_series_threshold(dtype) -> float:
    """Threshold on theta^2 below which the Jacobian coefficients use their series.

    Coefficients like (theta - sin theta)/theta^3 lose ~ eps/theta^2 to cancellation in
    closed form; their series (kept to five terms) is accurate to ~1e-14 below theta^2 = 0.1
    and to ~1e-8 below 1. Float64 switches at 0.1, narrower types at 1.
    """
    return 0.1 if jnp.finfo(dtype).eps < 1e-10 else 1.0


def _series(x, coeffs):
    """Horner evaluation of sum_k coeffs[k] * x**k."""
    out = jnp.full_like(x, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        out = out * x + c
    return out


# Vectorisable sin/cos and atan2.
#
# XLA's CPU backend evaluates sin, cos and atan2 with scalar library calls (10-25 ns per
# element), which dominate exp and log on large batches; the polynomial forms below compile to
# plain arithmetic that fuses and vectorises. The coefficients are Chebyshev fits computed for
# this module with mpmath.chebyfit (50 digits), low order first; the shorter sets serve float32
# (and narrower types, which are evaluated in float32), the longer ones float64.
#
#   sin r = r + r z S(z), cos r = 1 - z/2 + z^2 C(z), z = r^2, |r| <= pi/4:
#     relative error 1.7e-11 / 1.3e-17 (S), absolute 8.9e-13 / 4.9e-19 (C).
#   atan b = b + b z A(z), z = b^2, |b| <= tan(pi/8): relative error 2.7e-9 / 5.4e-18.
_SIN_POLY = (
    (-0.1666666666385529, 0.008333331874710208, -0.00019840086735384846, 2.724992580305979e-06),
    (
        -0.16666666666666666,
        0.008333333333330948,
        -0.00019841269836758574,
        2.755731610255244e-06,
        -2.5051131845003624e-08,
        1.5918129294866608e-10,
    ),
)
_COS_POLY = (
    (0.0416666666643212, -0.001388888767201679, 2.480060037715673e-05, -2.730095920390147e-07),
    (
        0.041666666666666664,
        -0.0013888888888887398,
        2.480158729876569e-05,
        -2.7557317271729793e-07,
        2.08761462684032e-09,
        -1.1382632425521717e-11,
    ),
)
_ATAN_POLY = (
    (
        -0.3333333176116852,
        0.19999540483648964,
        -0.1426395559798464,
        0.10743731490791084,
        -0.06451928208121749,
    ),
    (
        -0.3333333333333333,
        0.1999999999999552,
        -0.14285714284666542,
        0.11111111015256361,
        -0.09090904578123903,
        0.07692183190826087,
        -0.06664511447381948,
        0.0585814891280221,
        -0.0508544973794026,
        0.03923165829558719,
        -0.01917688711906226,
    ),
)
# pi/2 = P1 + P2 + P3 with P1, P2 short enough that k * P1 and k * P2 are exact for quadrant
# counts k below 2^20 (float64, 33-bit parts) or 2^12 (float32, 12-bit parts) (Cody-Waite).
_HALF_PI_PARTS = (
    (1.5703125, 0.0004837512969970703, 7.549789954891882e-08),
    (1.5707963267341256, 6.077100506303966e-11, 2.0222662487959506e-21),
)
_PI = 3.141592653589793


def _wide(x):
    """(index into the coefficient tables, x in a dtype of at least float32 precision)."""
    if jnp.finfo(x.dtype).eps < 1e-10:
        return 1, x
    return 0, (x if jnp.finfo(x.dtype).bits >= 32 else x.astype(jnp.float32))


def _sincos(x):
    """(sin x, cos x) from elementwise arithmetic (see the note above the tables).

    Cody-Waite reduction by the nearest multiple k of pi/2 (exact for |x| below 1.6e6 in
    float64 and 6.4e3 in float32; beyond that the reduced argument is off by about
    |x| eps, the size of the uncertainty of x itself), polynomials on |r| <= pi/4 and a
    quadrant select. Within about one ulp of the library functions; the derivative is that of
    the polynomials, cos and -sin to within a few ulps. For any finite x, however large,
    sin^2 + cos^2 = 1 to within 1e-15 (float64) or 5e-6 (float32); inf and nan give nan.
    """
    dtype = x.dtype
    i, x = _wide(x)
    p1, p2, p3 = _HALF_PI_PARTS[i]
    k = jnp.round(x * (2.0 / _PI))
    # |r| <= pi/4 up to the rounding of x * 2/pi (in float32 |r| < 1.45 for |x| < 1e7, where
    # the polynomials are still within 3e-6). The clip only acts where the ulp of x exceeds
    # about 1 (so x carries no angle information) and keeps sin^2 + cos^2 close to 1 there.
    bound = 0.8 if i else 1.6
    r = jnp.clip(((x - k * p1) - k * p2) - k * p3, -bound, bound)
    z = r * r
    s = r + r * z * _series(z, _SIN_POLY[i])
    c = 1.0 - 0.5 * z + z * z * _series(z, _COS_POLY[i])
    q = k - 4.0 * jnp.floor(0.25 * k)  # k mod 4, in {0, 1, 2, 3}
    odd = (q == 1.0) | (q == 3.0)
    sin = jnp.where(odd, c, s)
    cos = jnp.where(odd, s, c)
    sin = jnp.where(q >= 2.0, -sin, sin)
    cos = jnp.where((q == 1.0) | (q == 2.0), -cos, cos)
    return sin.astype(dtype), cos.astype(dtype)


def _atan2(y, x):
    """atan2(y, x) in [-pi, pi] from elementwise arithmetic (one division, one polynomial).

    Octant reduction to a = min(|x|, |y|) / max(|x|, |y|) in [0, 1], then
    atan(a) = pi/4 + atan((a - 1)/(a + 1)) above tan(pi/8), and the polynomial above.
    Within about two ulps of the library function (atan2(0, 0) = 0); the derivative is that
    of the polynomial, equal to that of atan2 to within a few ulps.
    """
    dtype = y.dtype
    i, y = _wide(y)
    x = x.astype(y.dtype)
    ax, ay = jnp.abs(x), jnp.abs(y)
    swap = ay > ax
    num = jnp.where(swap, ax, ay)
    den = jnp.where(swap, ay, ax)
    a = num / jnp.where(den == 0, jnp.ones_like(den), den)  # in [0, 1]
    big = a > 0.41421356237309503  # tan(pi/8)
    b = jnp.where(big, (a - 1.0) / (a + 1.0), a)
    z = b * b
    r = b + b * z * _series(z, _ATAN_POLY[i])
    r = jnp.where(big, r + 0.25 * _PI, r)
    r = jnp.where(swap, 0.5 * _PI - r, r)
    r = jnp.where(x < 0, _PI - r, r)
    return jnp.where(y < 0, -r, r).astype(dtype)


def _stack_mat(rows) -> jax.Array:
    """Stack a 3x3 nested list of (...) arrays into (..., 3, 3)."""
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def _quat_wxyz_to_matrix_entries(w, x, y, z) -> jax.Array:
    """Rotation matrix of the unit quaternion w + x i + y j + z k (Handbook Table 1.1)."""
    return _stack_mat(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _entries(M):
    """The nine entries of (..., 3, 3) matrices as a nested list of (...) arrays.

    The batched Lie-group products below are written on these scalars: XLA's CPU backend
    fuses the component arithmetic into one elementwise loop, whereas a broadcast-multiply
    followed by a sum over a size-3 axis becomes a strided reduction several times slower.
    """
    return [[M[..., i, j] for j in range(3)] for i in range(3)]


def _mat_mul(A, B):
    """Product of two 3x3 nested lists of (...) arrays, as a nested list."""
    return [
        [A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3)]
        for i in range(3)
    ]


def _mat_vec(A, v):
    """A v for a 3x3 nested list A and a 3-list v of (...) arrays, as a 3-list."""
    return [A[i][0] * v[0] + A[i][1] * v[1] + A[i][2] * v[2] for i in range(3)]


def hat(omega: jax.Array) -> jax.Array:
    """Skew-symmetric matrix [omega] with [omega] v = omega x v (MR eq. 3.30).

    Args:
        omega: (..., 3) vectors.
    Returns:
        (..., 3, 3) skew-symmetric matrices.
    """
    omega = _check_vec(omega)
    x, y, z = omega[..., 0], omega[..., 1], omega[..., 2]
    o = jnp.zeros_like(x)
    return _stack_mat([[o, -z, y], [z, o, -x], [-y, x, o]])


def vee(W: jax.Array) -> jax.Array:
    """Inverse of `hat`: the vector of a skew-symmetric matrix.

    Reads the antisymmetric part, (W - W^T)/2, so a slightly non-skew input is projected.

    Args:
        W: (..., 3, 3) matrices.
    Returns:
        (..., 3) vectors.
    """
    W = _check_mat(W, "W")
    return 0.5 * jnp.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]],
        axis=-1,
    )


def _half_angle(theta_sq):
    """Unit-quaternion coefficients of exp: (w, k) = (cos(t/2), sin(t/2)/t), t^2 = theta_sq.

    Below the small-angle threshold on t^2 both use their Taylor series (double ``where``:
    the closed form sees t = 1 there, so values and gradients are finite at t = 0).

    Returns:
        (w, k, small, theta, sin_half, cos_half); `theta`, `sin_half` and `cos_half` are those
        of the safe angle (t = 1 where `small`), for callers that need more coefficients of
        the same angle (`jaxkin.lie.se3.exp`).
    """
    small = theta_sq < small_angle_threshold(theta_sq.dtype)
    theta = jnp.sqrt(jnp.where(small, jnp.ones_like(theta_sq), theta_sq))
    sin_half, cos_half = _sincos(0.5 * theta)
    w = jnp.where(small, _series(theta_sq, (1.0, -1.0 / 8.0, 1.0 / 384.0)), cos_half)
    k = jnp.where(small, _series(theta_sq, (0.5, -1.0 / 48.0, 1.0 / 3840.0)), sin_half / theta)
    return w, k, small, theta, sin_half, cos_half


def exp(omega: jax.Array) -> jax.Array:
    """Rotation matrix of exponential coordinates (Rodrigues' formula, MR eq. 3.51).

    R = I + a [omega] + b [omega]^2 with a = sin(theta)/theta, b = (1 - cos theta)/theta^2,
    theta = |omega|, evaluated through the unit quaternion (w, q) = (cos(t/2), k omega) with
    k = sin(t/2)/t (Handbook Table 1.1): a = 2 k w and b = 2 k^2, so one sin/cos(t/2) pair
    serves both and nothing cancels. Below `small_angle_threshold` on theta^2, w and k use
    their Taylor series, so values and gradients are finite and exact at omega = 0.

    Args:
        omega: (..., 3) exponential coordinates (axis times angle, radians).
    Returns:
        (..., 3, 3) rotation matrices.
    """
    omega = _check_vec(omega)
    x, y, z = omega[..., 0], omega[..., 1], omega[..., 2]
    w, k = _half_angle(x * x + y * y + z * z)[:2]
    # One fused pass that recomputes the (cheap) coefficients per entry is faster on CPU than
    # materialising them first.
    return _quat_wxyz_to_matrix_entries(w, k * x, k * y, k * z)


def _log_components(E):
    """so3.log on the nine entries E (nested 3x3 list of (...) arrays).

    Both branches are written as omega = scale * u with a per-element scalar `scale` and a
    vector `u` that is a selection of sums of entries, so that the batched computation is
    one pass for `scale` and one for the three outputs:

    * cos(theta) >= 0: u = s = vee(R - R^T)/2 = sin(theta) axis and scale = theta / |s|
      (series below the small-angle threshold on |s|^2).
    * cos(theta) < 0: from a a^T = (R + R^T - 2 cos(theta) I) / (2 (1 - cos theta)), with k
      the largest diagonal entry (ties to the first; then a_k^2 >= 1/3), u_k = 2 (R_kk - c),
      u_j = R_jk + R_kj (j != k) and scale = +-theta / (2 sqrt((1 - c)(R_kk - c))), the sign
      making omega . s >= 0 (positive at theta = pi exactly, where both signs are valid).

    Returns:
        (scale, (ux, uy, uz), theta, sin_theta, cos_theta): omega = scale * u, the angle in
        [0, pi], and sin(theta) = |s| and cos(theta) = (tr R - 1)/2 as read from R (not
        normalised), for callers that need more functions of theta (`se3.log`).
    """
    (R00, R01, R02), (R10, R11, R12), (R20, R21, R22) = E
    sx, sy, sz = 0.5 * (R21 - R12), 0.5 * (R02 - R20), 0.5 * (R10 - R01)  # sin(t) axis
    s_sq = sx * sx + sy * sy + sz * sz
    cos_t = 0.5 * (R00 + R11 + R22 - 1.0)
    one = jnp.ones_like(s_sq)

    s_zero = s_sq == 0
    s_norm = jnp.where(s_zero, jnp.zeros_like(s_sq), jnp.sqrt(jnp.where(s_zero, one, s_sq)))
    theta = _atan2(s_norm, cos_t)

    near_pi = cos_t < 0
    small = (s_sq < small_angle_threshold(s_sq.dtype)) & ~near_pi
    k0 = (R00 >= R11) & (R00 >= R22)
    k1 = ~k0 & (R11 >= R22)
    r_kk = jnp.where(k0, R00, jnp.where(k1, R11, R22))
    d_k = 2.0 * (r_kk - cos_t)
    s01, s02, s12 = R01 + R10, R02 + R20, R12 + R21
    px = jnp.where(k0, d_k, jnp.where(k1, s01, s02))
    py = jnp.where(k0, s01, jnp.where(k1, d_k, s12))
    pz = jnp.where(k0, s02, jnp.where(k1, s12, d_k))
    u = [jnp.where(near_pi, pj, sj) for pj, sj in ((px, sx), (py, sy), (pz, sz))]

    # Denominator: |s| (generic), 2 sqrt((1 - c)(R_kk - c)) (near pi), 1 (series; masked).
    den_sq = jnp.where(near_pi, 2.0 * (1.0 - cos_t) * d_k, jnp.where(small, one, s_sq))
    den = jnp.where(den_sq > 0, jnp.sqrt(jnp.where(den_sq > 0, den_sq, one)), one)
    f = jnp.where(near_pi & (px * sx + py * sy + pz * sz < 0), -theta, theta)
    # A division last (den is 1 where small): on CPU, XLA then computes `scale` once per
    # element instead of inside each of the consumers that use it.
    scale = jnp.where(small, _series(s_sq, (1.0, 1.0 / 6.0, 3.0 / 40.0)), f) / den
    return scale, u, theta, s_norm, cos_t


def log(R: jax.Array) -> jax.Array:
    """Exponential coordinates of a rotation matrix (MR Algorithm p. 87, eqs. 3.53-3.54).

    theta = atan2(|s|, (tr R - 1)/2) with s = vee(R - R^T)/2 = sin(theta) * axis, so theta is
    in [0, pi]. For cos(theta) >= 0 the result is (theta / sin theta) s, with a series for
    theta / sin(theta) when |s|^2 is below the small-angle threshold. For cos(theta) < 0 the
    axis is read from the symmetric part, a a^T = (R + R^T - 2 cos(theta) I) / (2 (1 - cos
    theta)), using the column of the largest diagonal entry and the sign of s; at theta = pi
    exactly the sign is arbitrary (both are valid) and the positive-diagonal choice is kept.
    Values and gradients are finite everywhere, including theta = 0 and theta = pi.

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3) exponential coordinates with angle in [0, pi].
    """
    R = _check_mat(R)
    scale, u = _log_components(_entries(R))[:2]
    return jnp.stack([scale * uj for uj in u], axis=-1)


def inverse(R: jax.Array) -> jax.Array:
    """Inverse rotation, R^T (MR eq. 3.23).

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3, 3) transposes.
    """
    R = _check_mat(R)
    return jnp.swapaxes(R, -1, -2)


def compose(R1: jax.Array, R2: jax.Array) -> jax.Array:
    """Product R1 R2 (rotate by R2, then by R1 in the same fixed frame); batch axes broadcast.

    Args:
        R1: (..., 3, 3) rotations.
        R2: (..., 3, 3) rotations.
    Returns:
        (..., 3, 3) products.
    """
    R1 = _check_mat(R1, "R1")
    R2 = _check_mat(R2, "R2")
    return _stack_mat(_mat_mul(_entries(R1), _entries(R2)))


def apply(R: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate vectors: R v.

    Args:
        R: (..., 3, 3) rotations.
        v: (..., 3) vectors; batch axes broadcast against R's.
    Returns:
        (..., 3) rotated vectors.
    """
    R = _check_mat(R)
    v = _check_vec(v, "v")
    return jnp.stack(_mat_vec(_entries(R), [v[..., 0], v[..., 1], v[..., 2]]), axis=-1)


def adjoint(R: jax.Array) -> jax.Array:
    """Adjoint representation of SO(3): Ad_R = R, since R [w] R^T = [R w] (MR Prop. 3.8).

    Args:
        R: (..., 3, 3) rotations.
    Returns:
        (..., 3, 3) the same matrices.
    """
    return _check_mat(R)


def identity(shape: tuple[int, ...] = (), dtype=None) -> jax.Array:
    """Identity rotations of shape (*shape, 3, 3).

    Args:
        shape: leading batch shape.
        dtype: float dtype (default: JAX's default float).
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    return jnp.broadcast_to(jnp.eye(3, dtype=dtype), (*shape, 3, 3))


def _jacobian_coefficients(theta_sq):
    """B = (1 - cos t)/t^2, C = (t - sin t)/t^3 and D = (1 - (t/2) cot(t/2))/t^2.

    D appears in the inverse Jacobian and has a pole at theta = 2 pi.
    """
    small = theta_sq < jacobian_series_threshold(theta_sq.dtype)
    one = jnp.ones_like(theta_sq)
    safe_sq = jnp.where(small, one, theta_sq)
    theta = jnp.sqrt(safe_sq)
    half = 0.5 * theta
    sinc_half = jnp.sin(half) / half
    b_closed = 0.5 * sinc_half * sinc_half
    c_closed = (theta - jnp.sin(theta)) / (safe_sq * theta)
    d_closed = (1.0 - half * jnp.cos(half) / jnp.sin(half)) / safe_sq
    b = jnp.where(
        small, _series(theta_sq, (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)), b_closed
    )
    c = jnp.where(
        small, _series(theta_sq, (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)), c_closed
    )
    d = jnp.where(
        small, _series(theta_sq, (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)), d_closed
    )
    return b, c, d


def _mat_series(omega, c0, c1, c2):
    """c0 I + c1 [w] + c2 [w]^2 with [w]^2 = w w^T - |w|^2 I, coefficients of shape (...)."""
    W = hat(omega)
    theta_sq = jnp.sum(omega * omega, axis=-1)
    outer = omega[..., :, None] * omega[..., None, :]
    eye = jnp.eye(3, dtype=omega.dtype)
    return (
        (c0 - c2 * theta_sq)[..., None, None] * eye
        + c1[..., None, None] * W
        + c2[..., None, None] * outer
    )


def left_jacobian(omega: jax.Array) -> jax.Array:
    """Left Jacobian J_l(w) = I + B [w] + C [w]^2 (MR eq. 3.87's G(theta)/theta; Barfoot 7.77).

    It maps a tangent perturbation to the left-trivialised derivative of exp:
    exp(w + dw) = exp(J_l(w) dw) exp(w) to first order. B = (1 - cos t)/t^2 and
    C = (t - sin t)/t^3 use five-term series below `jacobian_series_threshold`.

    Args:
        omega: (..., 3) exponential coordinates.
    Returns:
        (..., 3, 3) Jacobians.
    """
    omega = _check_vec(omega)
    b, c, _ = _jacobian_coefficients(jnp.sum(omega * omega, axis=-1))
    return _mat_series(omega, jnp.ones_like(b), b, c)


def right_jacobian(omega: jax.Array) -> jax.Array:
    """Right Jacobian J_r(w) = J_l(-w) = J_l(w)^T: exp(w + dw) = exp(w) exp(J_r(w) dw).

    Args:
        omega: (..., 3) exponential coordinates.
    Returns:
        (..., 3, 3) Jacobians.
    """
    return left_jacobian(-_check_vec(omega))


def left_jacobian_inverse(omega: jax.Array) -> jax.Array:
    """Inverse left Jacobian I - [w]/2 + D [w]^2, D = (1 - (t/2) cot(t/2))/t^2 (Barfoot 7.78).

    Defined for |w| < 2 pi (pole at 2 pi, where J_l is singular).

    Args:
        omega: (..., 3) exponential coordinates.
    Returns:
        (..., 3, 3) inverse Jacobians.
    """
    omega = _check_vec(omega)
    _, _, d = _jacobian_coefficients(jnp.sum(omega * omega, axis=-1))
    return _mat_series(omega, jnp.ones_like(d), jnp.full_like(d, -0.5), d)


def right_jacobian_inverse(omega: jax.Array) -> jax.Array:
    """Inverse right Jacobian, J_l^{-1}(-w).

    Args:
        omega: (..., 3) exponential coordinates.
    Returns:
        (..., 3, 3) inverse Jacobians.
    """
    return left_jacobian_inverse(-_check_vec(omega))


@jax.custom_jvp
def _polar_rotation(M):
    U, _, Vt = jnp.linalg.svd(M)
    d = jnp.sign(jnp.linalg.det(U @ Vt))
    d = jnp.where(d == 0, jnp.ones_like(d), d)
    U = U.at[..., :, 2].multiply(d[..., None])
    return U @ Vt


@_polar_rotation.defjvp
def _polar_rotation_jvp(primals, tangents):
    # With M = U' S' V^T (S' signed so that R = U' V^T), dR = U' Omega V^T where
    # Omega_ij = (X_ij - X_ji) / (s'_i + s'_j), X = U'^T dM V. The denominators are sums of
    # singular values, so the derivative is finite even when singular values repeat (as at
    # an exact rotation), unlike the generic SVD derivative.
    (M,), (dM,) = primals, tangents
    U, s, Vt = jnp.linalg.svd(M)
    d = jnp.sign(jnp.linalg.det(U @ Vt))
    d = jnp.where(d == 0, jnp.ones_like(d), d)
    U = U.at[..., :, 2].multiply(d[..., None])
    s = s.at[..., 2].multiply(d)
    R = U @ Vt
    X = jnp.swapaxes(U, -1, -2) @ dM @ jnp.swapaxes(Vt, -1, -2)
    den = s[..., :, None] + s[..., None, :]
    tiny = jnp.abs(den) < jnp.finfo(M.dtype).eps
    omega = (X - jnp.swapaxes(X, -1, -2)) / jnp.where(tiny, jnp.ones_like(den), den)
    omega = jnp.where(tiny, jnp.zeros_like(omega), omega)
    return R, U @ omega @ Vt


def project(M: jax.Array) -> jax.Array:
    """Nearest rotation in the Frobenius norm (MR ProjectToSO3): R = U diag(1, 1, d) V^T.

    From the SVD M = U S V^T, with d = det(U V^T) so that det R = +1 even for a reflection.
    Its derivative is the polar-factor derivative, finite also where singular values repeat.

    Args:
        M: (..., 3, 3) matrices near SO(3).
    Returns:
        (..., 3, 3) rotation matrices.
    """
    return _polar_rotation(_check_mat(M, "M"))


def distance(M: jax.Array) -> jax.Array:
    """Distance to SO(3) as in MR DistanceToSO3: ||M^T M - I||_F if det M > 0, else 1e9.

    Args:
        M: (..., 3, 3) matrices.
    Returns:
        (...,) distances.
    """
    M = _check_mat(M, "M")
    E = jnp.swapaxes(M, -1, -2) @ M - jnp.eye(3, dtype=M.dtype)
    d = jnp.sqrt(jnp.sum(E * E, axis=(-1, -2)))
    return jnp.where(jnp.linalg.det(M) > 0, d, jnp.full_like(d, 1e9))


def is_valid(M: jax.Array, tol: float = 1e-6) -> jax.Array:
    """True where M is a rotation: max |M^T M - I| <= tol and |det M - 1| <= tol.

    Args:
        M: (..., 3, 3) matrices.
        tol: absolute tolerance.
    Returns:
        (...,) booleans.
    """
    M = _check_mat(M, "M")
    E = jnp.swapaxes(M, -1, -2) @ M - jnp.eye(3, dtype=M.dtype)
    ortho = jnp.max(jnp.abs(E), axis=(-1, -2)) <= tol
    return ortho & (jnp.abs(jnp.linalg.det(M) - 1.0) <= tol)


def interpolate(R0: jax.Array, R1: jax.Array, t) -> jax.Array:
    """Geodesic R0 exp(t log(R0^T R1)); t = 0 gives R0, t = 1 gives R1.

    Args:
        R0: (..., 3, 3) start rotations.
        R1: (..., 3, 3) end rotations.
        t: (...) interpolation parameters, broadcast against the batch axes.
    Returns:
        (..., 3, 3) rotations.
    """
    R0 = _check_mat(R0, "R0")
    R1 = _check_mat(R1, "R1")
    t = jnp.asarray(t, dtype=R0.dtype)
    delta = log(compose(inverse(R0), R1))
    return compose(R0, exp(t[..., None] * delta))


def _quat_wxyz_to_matrix(q: jax.Array) -> jax.Array:
    """Rotation matrix of a unit quaternion (w, x, y, z) (Handbook Table 1.1)."""
    return _quat_wxyz_to_matrix_entries(q[..., 0], q[..., 1], q[..., 2], q[..., 3])


def sample_uniform(key: jax.Array, shape: tuple[int, ...] = (), dtype=None) -> jax.Array:
    """Rotations drawn from the Haar (uniform) measure on SO(3).

    A normalised standard-normal 4-vector is uniform on S^3, and the double cover maps the
    uniform measure on S^3 to the Haar measure on SO(3).

    Args:
        key: a JAX PRNG key.
        shape: leading batch shape.
        dtype: float dtype (default: JAX's default float).
    Returns:
        (*shape, 3, 3) rotations.
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    q = jax.random.normal(key, (*shape, 4), dtype=dtype)
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    return _quat_wxyz_to_matrix(q)
