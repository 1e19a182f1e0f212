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

from jaxkin.lie._numerics import (
    as_float,
    check_rotation,
    check_trailing,
    entries,
    mat_mul,
    mat_vec,
    so3_half_angle,
    so3_jacobian_coefficients,
    so3_log_components,
    stack_mat,
)
from jaxkin.lie._numerics import jacobian_series_threshold as jacobian_series_threshold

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


def _quat_wxyz_to_matrix_entries(w, x, y, z) -> jax.Array:
    """Rotation matrix of the unit quaternion w + x i + y j + z k (Handbook Table 1.1)."""
    return stack_mat(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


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
    return stack_mat([[o, -z, y], [z, o, -x], [-y, x, o]])


def vee(W: jax.Array) -> jax.Array:
    """Inverse of `hat`: the vector of a skew-symmetric matrix.

    Reads the antisymmetric part, (W - W^T)/2, so a slightly non-skew input is projected.

    Args:
        W: (..., 3, 3) matrices.
    Returns:
        (..., 3) vectors.
    """
    W = check_rotation(W, "W")
    return 0.5 * jnp.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]],
        axis=-1,
    )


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
    w, k = so3_half_angle(x * x + y * y + z * z)[:2]
    # One fused pass that recomputes the (cheap) coefficients per entry is faster on CPU than
    # materialising them first.
    return _quat_wxyz_to_matrix_entries(w, k * x, k * y, k * z)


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
    R = check_rotation(R)
    scale, u = so3_log_components(entries(R))[:2]
    return jnp.stack([scale * uj for uj in u], axis=-1)


def inverse(R: jax.Array) -> jax.Array:
    """Inverse rotation, R^T (MR eq. 3.23).

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3, 3) transposes.
    """
    R = check_rotation(R)
    return jnp.swapaxes(R, -1, -2)


def compose(R1: jax.Array, R2: jax.Array) -> jax.Array:
    """Product R1 R2 (rotate by R2, then by R1 in the same fixed frame); batch axes broadcast.

    Args:
        R1: (..., 3, 3) rotations.
        R2: (..., 3, 3) rotations.
    Returns:
        (..., 3, 3) products.
    """
    R1 = check_rotation(R1, "R1")
    R2 = check_rotation(R2, "R2")
    return stack_mat(mat_mul(entries(R1), entries(R2)))


def apply(R: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate vectors: R v.

    Args:
        R: (..., 3, 3) rotations.
        v: (..., 3) vectors; batch axes broadcast against R's.
    Returns:
        (..., 3) rotated vectors.
    """
    R = check_rotation(R)
    v = _check_vec(v, "v")
    return jnp.stack(mat_vec(entries(R), [v[..., 0], v[..., 1], v[..., 2]]), axis=-1)


def adjoint(R: jax.Array) -> jax.Array:
    """Adjoint representation of SO(3): Ad_R = R, since R [w] R^T = [R w] (MR Prop. 3.8).

    Args:
        R: (..., 3, 3) rotations.
    Returns:
        (..., 3, 3) the same matrices.
    """
    return check_rotation(R)


def identity(shape: tuple[int, ...] = (), dtype=None) -> jax.Array:
    """Identity rotations of shape (*shape, 3, 3).

    Args:
        shape: leading batch shape.
        dtype: float dtype (default: JAX's default float).
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    return jnp.broadcast_to(jnp.eye(3, dtype=dtype), (*shape, 3, 3))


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
    b, c, _ = so3_jacobian_coefficients(jnp.sum(omega * omega, axis=-1))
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
    _, _, d = so3_jacobian_coefficients(jnp.sum(omega * omega, axis=-1))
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
    return _polar_rotation(check_rotation(M, "M"))


def distance(M: jax.Array) -> jax.Array:
    """Distance to SO(3) as in MR DistanceToSO3: ||M^T M - I||_F if det M > 0, else 1e9.

    Args:
        M: (..., 3, 3) matrices.
    Returns:
        (...,) distances.
    """
    M = check_rotation(M, "M")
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
    M = check_rotation(M, "M")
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
    R0 = check_rotation(R0, "R0")
    R1 = check_rotation(R1, "R1")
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
