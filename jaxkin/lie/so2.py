"""SO(2): planar rotations as 2x2 matrices, with the scalar angle as tangent.

Conventions: a rotation is a proper orthonormal ``(..., 2, 2)`` array; its tangent (the
so(2) coordinate) is the signed angle ``theta`` of shape ``(...)`` in radians, with
``hat(theta) = [[0, -theta], [theta, 0]]``. Leading axes broadcast; every function keeps the
floating dtype of its input (integer input becomes the default float dtype).

References:
    Lynch & Park, Modern Robotics (2017), §3.1 (planar rigid-body motions) and §3.2.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin.lie._numerics import PI, as_float, atan2, check_trailing, wrap_angle

__all__ = [
    "compose",
    "distance",
    "exp",
    "from_angle",
    "hat",
    "identity",
    "interpolate",
    "inverse",
    "is_valid",
    "log",
    "project",
    "sample_uniform",
    "to_angle",
    "vee",
    "apply",
]

def _check_rotation(R: jax.Array, name: str = "R") -> jax.Array:
    R = as_float(R)
    check_trailing(R, (2, 2), name, "2x2 rotation matrix")
    return R


def hat(theta: jax.Array) -> jax.Array:
    """so(2) matrix of an angle: ``[[0, -θ], [θ, 0]]``.

    Args:
        theta: ``Float[Array, "*batch"]`` angles in radians.
    Returns:
        ``Float[Array, "*batch 2 2"]`` skew-symmetric matrices, dtype of `theta`.
    References:
        Modern Robotics §3.2.3 (skew-symmetric representation, planar case).
    """
    theta = as_float(theta)
    z = jnp.zeros_like(theta)
    return jnp.stack([jnp.stack([z, -theta], -1), jnp.stack([theta, z], -1)], -2)


def vee(W: jax.Array) -> jax.Array:
    """Angle of an so(2) matrix, the inverse of `hat`: ``θ = (W[1,0] - W[0,1]) / 2``.

    Averaging the two off-diagonal entries makes ``vee`` the orthogonal projection onto so(2)
    for matrices that are only approximately skew-symmetric.

    Args:
        W: ``Float[Array, "*batch 2 2"]``.
    Returns:
        ``Float[Array, "*batch"]``.
    Raises:
        ValueError: if `W` does not end in ``(2, 2)``.
    """
    W = as_float(W)
    check_trailing(W, (2, 2), "W", "2x2 so(2) matrix")
    return 0.5 * (W[..., 1, 0] - W[..., 0, 1])


def exp(theta: jax.Array) -> jax.Array:
    """Rotation matrix of an angle: ``R = exp([θ]) = [[cos θ, -sin θ], [sin θ, cos θ]]``.

    Args:
        theta: ``Float[Array, "*batch"]`` angles in radians.
    Returns:
        ``Float[Array, "*batch 2 2"]`` rotation matrices, dtype of `theta`.
    References:
        Modern Robotics §3.1 (planar rotation matrix, eq. 3.3 ff.).
    """
    theta = as_float(theta)
    c, s = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def log(R: jax.Array) -> jax.Array:
    """Angle of a rotation matrix in ``(-π, π]``: ``θ = atan2(R[1,0], R[0,0])``.

    ``arctan2`` is used rather than ``arccos`` so the angle and its gradient are accurate and
    finite everywhere, including θ = 0 and θ = π (rotation by π returns +π).

    Args:
        R: ``Float[Array, "*batch 2 2"]`` rotation matrices.
    Returns:
        ``Float[Array, "*batch"]`` angles, dtype of `R`.
    Raises:
        ValueError: if `R` does not end in ``(2, 2)``.
    """
    R = _check_rotation(R)
    return wrap_angle(atan2(R[..., 1, 0], R[..., 0, 0]))


def from_angle(theta: jax.Array) -> jax.Array:
    """Alias of `exp`: rotation matrix of an angle in radians."""
    return exp(theta)


def to_angle(R: jax.Array) -> jax.Array:
    """Alias of `log`: angle in ``(-π, π]`` of a rotation matrix."""
    return log(R)


def inverse(R: jax.Array) -> jax.Array:
    """Inverse rotation ``R^T``.

    Args:
        R: ``Float[Array, "*batch 2 2"]``.
    Returns:
        ``Float[Array, "*batch 2 2"]``.
    """
    R = _check_rotation(R)
    return jnp.swapaxes(R, -1, -2)


def compose(R1: jax.Array, R2: jax.Array) -> jax.Array:
    """Product ``R1 @ R2`` (``R_a_b @ R_b_c = R_a_c``); batch axes broadcast.

    Args:
        R1: ``Float[Array, "*batch1 2 2"]``.
        R2: ``Float[Array, "*batch2 2 2"]``.
    Returns:
        ``Float[Array, "*batch 2 2"]`` with the broadcast batch shape.
    """
    R1 = _check_rotation(R1, "R1")
    R2 = _check_rotation(R2, "R2")
    return jnp.einsum("...ij,...jk->...ik", R1, R2)


def apply(R: jax.Array, v: jax.Array) -> jax.Array:
    """Rotate planar vectors: ``R v``.

    Args:
        R: ``Float[Array, "*batch1 2 2"]``.
        v: ``Float[Array, "*batch2 2"]``.
    Returns:
        ``Float[Array, "*batch 2"]`` with the broadcast batch shape.
    """
    R = _check_rotation(R)
    v = as_float(v)
    check_trailing(v, (2,), "v", "planar vector")
    return jnp.einsum("...ij,...j->...i", R, v)


def project(M: jax.Array) -> jax.Array:
    """Nearest rotation (in the Frobenius norm) to an arbitrary 2x2 matrix.

    Closed form of the polar decomposition in 2-D: maximising ``tr(R^T M)`` over rotations
    gives the angle ``atan2(M[1,0] - M[0,1], M[0,0] + M[1,1])``. This equals the SVD
    projection with det fixed to +1 (MR ``ProjectToSO3`` in 2-D). If that vector is zero (e.g.
    ``M = 0`` or a pure reflection), every rotation is equally near and the identity is
    returned, with a finite gradient.

    Args:
        M: ``Float[Array, "*batch 2 2"]``.
    Returns:
        ``Float[Array, "*batch 2 2"]`` rotation matrices.
    """
    M = as_float(M)
    check_trailing(M, (2, 2), "M", "2x2 matrix")
    theta = atan2(M[..., 1, 0] - M[..., 0, 1], M[..., 0, 0] + M[..., 1, 1])
    return exp(theta)


def distance(M: jax.Array) -> jax.Array:
    """Distance of a 2x2 matrix from SO(2), as MR ``DistanceToSO3``.

    ``‖M^T M − I‖_F`` if ``det M > 0``, else ``1e9`` (a large sentinel).

    Args:
        M: ``Float[Array, "*batch 2 2"]``.
    Returns:
        ``Float[Array, "*batch"]``.
    References:
        Modern Robotics, library function ``DistanceToSO3`` (§3.2 exercises).
    """
    M = as_float(M)
    check_trailing(M, (2, 2), "M", "2x2 matrix")
    MtM = jnp.einsum("...ki,...kj->...ij", M, M)
    err = MtM - jnp.eye(2, dtype=M.dtype)
    sq = jnp.sum(err * err, axis=(-1, -2))
    zero = sq == 0
    d = jnp.where(zero, jnp.zeros_like(sq), jnp.sqrt(jnp.where(zero, jnp.ones_like(sq), sq)))
    det = M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0]
    return jnp.where(det > 0, d, jnp.full_like(d, 1e9))


def is_valid(M: jax.Array, tol: float = 1e-6) -> jax.Array:
    """Whether each matrix is a rotation: ``distance(M) < tol``.

    Args:
        M: ``Float[Array, "*batch 2 2"]``.
        tol: threshold on `distance`; 1e-6 suits float32 rotations built by `exp`.
    Returns:
        ``Bool[Array, "*batch"]``.
    """
    return distance(M) < tol


def interpolate(R0: jax.Array, R1: jax.Array, t: jax.Array) -> jax.Array:
    """Geodesic interpolation ``R0 exp(t log(R0^T R1))``; t = 0 gives R0, t = 1 gives R1.

    The relative angle is taken in ``(-π, π]``, so the shorter arc is followed.

    Args:
        R0: ``Float[Array, "*batch 2 2"]``.
        R1: ``Float[Array, "*batch 2 2"]``.
        t: ``Float[Array, "*batch"]`` (or scalar) interpolation parameters.
    Returns:
        ``Float[Array, "*batch 2 2"]`` with the broadcast batch shape.
    """
    R0 = _check_rotation(R0, "R0")
    R1 = _check_rotation(R1, "R1")
    t = jnp.asarray(t, dtype=R0.dtype)
    return compose(R0, exp(t * log(compose(inverse(R0), R1))))


def sample_uniform(key: jax.Array, shape: tuple[int, ...] = (), dtype=None) -> jax.Array:
    """Haar-uniform random rotations: angle uniform in ``[-π, π)``.

    Args:
        key: a JAX PRNG key.
        shape: batch shape of the result.
        dtype: floating dtype; None gives JAX's default float dtype.
    Returns:
        ``Float[Array, "*shape 2 2"]``.
    """
    if dtype is None:
        dtype = jnp.result_type(float)
    theta = jax.random.uniform(key, tuple(shape), dtype=dtype, minval=-PI, maxval=PI)
    return exp(theta)


def identity(shape: tuple[int, ...] = (), dtype=None) -> jax.Array:
    """Identity rotations of batch shape `shape`.

    Args:
        shape: batch shape.
        dtype: floating dtype; None gives JAX's default float dtype.
    Returns:
        ``Float[Array, "*shape 2 2"]``.
    """
    if dtype is None:
        dtype = jnp.result_type(float)
    return jnp.broadcast_to(jnp.eye(2, dtype=dtype), (*tuple(shape), 2, 2))
