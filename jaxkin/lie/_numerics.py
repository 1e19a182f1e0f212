"""Numerics shared across jaxkin: dtype-aware thresholds, fused sin/cos/atan2, safe roots.

Internal module: the names are public (no leading underscore) because the Lie-group modules,
the kinematics and the IK solvers all use them, but they are not part of jaxkin's API.

Every threshold is derived from the dtype of the input so that float32, float64 and bfloat16
each switch to their series expansions where the closed form stops being accurate. Each
helper says which NaN (value or gradient) it avoids.

The so3_* helpers are the building blocks of `jaxkin.lie.so3` that `jaxkin.lie.se3` reuses
(one sin/cos pair or one log for both the rotation and the translation part).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: pi as a Python float (weakly typed, so it takes the dtype of the array it meets).
PI = 3.141592653589793
#: 2 pi as a Python float (exactly 2 * PI).
TWO_PI = 2.0 * PI


def is_float64(dtype) -> bool:
    """True for double precision (and wider) dtypes, which take the longer series and tables."""
    return float(jnp.finfo(dtype).eps) < 1e-10


def small_angle_threshold(dtype) -> float:
    """Threshold on the *squared* angle below which Taylor series replace closed forms.

    sqrt(eps) on theta^2 keeps the truncated series (error ~theta^4 relative) below eps and
    the closed forms (error ~eps/theta^2) accurate above it.
    """
    return float(jnp.finfo(dtype).eps) ** 0.5


def as_float(x) -> jax.Array:
    """`jnp.asarray`, promoting integer/bool input to the default float dtype."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    return x


def check_trailing(x: jax.Array, shape: tuple[int, ...], name: str, what: str) -> None:
    """Raise a ValueError at trace time if `x` does not end in `shape`."""
    n = len(shape)
    if x.ndim < n or tuple(x.shape[x.ndim - n :]) != tuple(shape):
        want = "(..., " + ", ".join(str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want} ({what}), got {tuple(x.shape)}")


def safe_norm(x: jax.Array, axis: int = -1, keepdims: bool = False) -> jax.Array:
    """Euclidean norm along `axis` whose gradient at 0 is 0 instead of NaN."""
    sq = jnp.sum(x * x, axis=axis, keepdims=keepdims)
    zero = sq == 0
    safe = jnp.where(zero, jnp.ones_like(sq), sq)
    return jnp.where(zero, jnp.zeros_like(sq), jnp.sqrt(safe))


def normalize(x: jax.Array, axis: int = -1) -> jax.Array:
    """x / |x| along `axis`; a zero vector stays zero (and has a finite gradient)."""
    n = safe_norm(x, axis=axis, keepdims=True)
    return x / jnp.where(n == 0, jnp.ones_like(n), n)


def eye_like(x: jax.Array, n: int) -> jax.Array:
    """Identity matrix of size n in the dtype of `x` (no batch axes)."""
    return jnp.eye(n, dtype=x.dtype)


def jacobian_series_threshold(dtype) -> float:
    """Threshold on theta^2 below which the Jacobian coefficients use their series.

    Coefficients like (theta - sin theta)/theta^3 lose ~ eps/theta^2 to cancellation in
    closed form; their series (kept to five terms) is accurate to ~1e-14 below theta^2 = 0.1
    and to ~1e-8 below 1. Float64 switches at 0.1, narrower types at 1.
    """
    return 0.1 if is_float64(dtype) else 1.0


def series(x, coeffs):
    """Horner evaluation of sum_k coeffs[k] * x**k."""
    out = jnp.full_like(x, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        out = out * x + c
    return out


# Vectorisable sin/cos and atan2.
#
# XLA's CPU backend evaluates sin, cos and atan2 with scalar library calls, which dominate exp
# and log on large batches (benchmarks/bench_lie.py times exp and log); the polynomial forms
# below compile to plain arithmetic that fuses and vectorises. The coefficients are Chebyshev
# fits computed for jaxkin with mpmath.chebyfit (50 digits), low order first; the shorter sets
# serve float32 (and narrower types, which are evaluated in float32), the longer ones float64.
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


def _wide(x):
    """(index into the coefficient tables, x in a dtype of at least float32 precision)."""
    if is_float64(x.dtype):
        return 1, x
    return 0, (x if jnp.finfo(x.dtype).bits >= 32 else x.astype(jnp.float32))


def sincos(x):
    """(sin x, cos x) from elementwise arithmetic (see the note above the tables).

    Cody-Waite reduction by the nearest multiple k of pi/2 (exact for |x| below 1.6e6 in
    float64 and 6.4e3 in float32; beyond that the reduced argument is off by about
    |x| eps, the size of the uncertainty of x itself), polynomials on |r| <= pi/4 and a
    quadrant select. Within about one ulp of the library functions; the derivative is that of
    the polynomials, cos and -sin to within a few ulps. For any finite x, however large,
    sin^2 + cos^2 = 1 to within 1e-15 (float64) or 5e-6 (float32); inf and nan give nan.
    """
    x = jnp.asarray(x)
    dtype = x.dtype
    i, x = _wide(x)
    p1, p2, p3 = _HALF_PI_PARTS[i]
    k = jnp.round(x * (2.0 / PI))
    # |r| <= pi/4 up to the rounding of x * 2/pi (in float32 |r| < 1.45 for |x| < 1e7, where
    # the polynomials are still within 3e-6). The clip only acts where the ulp of x exceeds
    # about 1 (so x carries no angle information) and keeps sin^2 + cos^2 close to 1 there.
    bound = 0.8 if i else 1.6
    r = jnp.clip(((x - k * p1) - k * p2) - k * p3, -bound, bound)
    z = r * r
    s = r + r * z * series(z, _SIN_POLY[i])
    c = 1.0 - 0.5 * z + z * z * series(z, _COS_POLY[i])
    q = k - 4.0 * jnp.floor(0.25 * k)  # k mod 4, in {0, 1, 2, 3}
    odd = (q == 1.0) | (q == 3.0)
    sin = jnp.where(odd, c, s)
    cos = jnp.where(odd, s, c)
    sin = jnp.where(q >= 2.0, -sin, sin)
    cos = jnp.where((q == 1.0) | (q == 2.0), -cos, cos)
    return sin.astype(dtype), cos.astype(dtype)


@jax.custom_jvp
def atan2(y, x):
    """atan2(y, x) in [-pi, pi] from elementwise arithmetic (one division, one polynomial).

    Octant reduction to a = min(|x|, |y|) / max(|x|, |y|) in [0, 1], then
    atan(a) = pi/4 + atan((a - 1)/(a + 1)) above tan(pi/8), and the polynomial above.
    Within about two ulps of the library function (atan2(0, 0) = 0). The derivative is the
    exact one, (x dy - y dx) / (x^2 + y^2), and 0 at the origin (a custom JVP: finite where
    both arguments vanish, and cheaper to compile than the polynomial's derivative).
    """
    y, x = jnp.asarray(y), jnp.asarray(x)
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
    r = b + b * z * series(z, _ATAN_POLY[i])
    r = jnp.where(big, r + 0.25 * PI, r)
    r = jnp.where(swap, 0.5 * PI - r, r)
    r = jnp.where(x < 0, PI - r, r)
    return jnp.where(y < 0, -r, r).astype(dtype)


@atan2.defjvp
def _atan2_jvp(primals, tangents):
    y, x = primals
    dy, dx = tangents
    r2 = x * x + y * y
    zero = r2 == 0
    inv = 1.0 / jnp.where(zero, jnp.ones_like(r2), r2)
    return atan2(y, x), jnp.where(zero, jnp.zeros_like(r2), (x * dy - y * dx) * inv)


def stack_mat(rows) -> jax.Array:
    """Stack a 3x3 nested list of (...) arrays into (..., 3, 3)."""
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def entries(M):
    """The nine entries of (..., 3, 3) matrices as a nested list of (...) arrays.

    The batched Lie-group products below are written on these scalars: XLA's CPU backend
    fuses the component arithmetic into one elementwise loop, whereas a broadcast-multiply
    followed by a sum over a size-3 axis becomes a strided reduction several times slower.
    """
    return [[M[..., i, j] for j in range(3)] for i in range(3)]


def mat_mul(A, B):
    """Product of two 3x3 nested lists of (...) arrays, as a nested list."""
    return [
        [A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3)]
        for i in range(3)
    ]


def mat_vec(A, v):
    """A v for a 3x3 nested list A and a 3-list v of (...) arrays, as a 3-list."""
    return [A[i][0] * v[0] + A[i][1] * v[1] + A[i][2] * v[2] for i in range(3)]


def check_rotation(R, name: str = "R") -> jax.Array:
    """`R` as a float array ending in (3, 3) (a ValueError naming `name` otherwise)."""
    R = as_float(R)
    check_trailing(R, (3, 3), name, "rotation matrix")
    return R


def so3_half_angle(theta_sq):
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
    sin_half, cos_half = sincos(0.5 * theta)
    w = jnp.where(small, series(theta_sq, (1.0, -1.0 / 8.0, 1.0 / 384.0)), cos_half)
    k = jnp.where(small, series(theta_sq, (0.5, -1.0 / 48.0, 1.0 / 3840.0)), sin_half / theta)
    return w, k, small, theta, sin_half, cos_half


def so3_log_components(E):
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
    theta = atan2(s_norm, cos_t)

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
    scale = jnp.where(small, series(s_sq, (1.0, 1.0 / 6.0, 3.0 / 40.0)), f) / den
    return scale, u, theta, s_norm, cos_t


def so3_jacobian_coefficients(theta_sq):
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
        small, series(theta_sq, (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)), b_closed
    )
    c = jnp.where(
        small, series(theta_sq, (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)), c_closed
    )
    d = jnp.where(
        small, series(theta_sq, (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160)), d_closed
    )
    return b, c, d


def safe_sqrt(x: jax.Array) -> jax.Array:
    """sqrt(max(x, 0)) with value and gradient 0 (not inf or NaN) where x <= 0 (double where)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, jnp.ones_like(x))), jnp.zeros_like(x))


def wrap_angle(x: jax.Array) -> jax.Array:
    """Angles wrapped to (-pi, pi], for any finite x; gradient 1.

    Angles already in (-pi, pi] are returned unchanged, bit for bit; the others become
    x - 2 pi ceil((x - pi) / 2 pi), with two selects that catch the rounding of the quotient
    within an ulp of -pi or pi, so the result is always in (-pi, pi] (-pi maps to pi).
    """
    y = x - TWO_PI * jnp.ceil((x - PI) / TWO_PI)
    y = jnp.where(y > PI, y - TWO_PI, y)
    y = jnp.where(y <= -PI, y + TWO_PI, y)
    return jnp.where((x > -PI) & (x <= PI), x, y)
