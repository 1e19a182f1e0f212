"""Singularity analysis and manipulability of Jacobians (MR 5.3-5.4), batched and differentiable.

All functions take a Jacobian of shape (..., 6, n) (rows [angular; linear]) or any (..., m, n)
block of one, e.g. ``J[..., 3:, :]`` for the linear part. MR 5.4 studies the angular and
linear parts separately because they have different units; `ellipsoids` and `measures` take a
``part`` argument for that.

Singular configurations return finite values everywhere: condition numbers are capped at
1/eps of the dtype (the smallest eigenvalue is floored at eps times the largest), and
mu3 = sqrt(det(A)) uses a square root with a finite derivative at 0.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxkin.lie._numerics import safe_sqrt

__all__ = [
    "singular_values",
    "rank",
    "is_singular",
    "singular_directions",
    "Ellipsoid",
    "ellipsoid",
    "Measures",
    "measures",
    "yoshikawa",
]

_PARTS = {"angular": slice(0, 3), "linear": slice(3, 6), "full": slice(0, 6)}


def _part(J: jax.Array, part: str) -> jax.Array:
    if part not in _PARTS:
        raise ValueError(f"part: expected one of {tuple(_PARTS)}, got {part!r}")
    if J.ndim < 2:
        raise ValueError(f"J: expected shape (..., m, n), got {tuple(J.shape)}")
    if part != "full" and J.shape[-2] != 6:
        raise ValueError(f"J: part={part!r} needs a (..., 6, n) Jacobian, got {J.shape}")
    return J[..., _PARTS[part], :]


def singular_values(J: jax.Array) -> jax.Array:
    """Singular values of J, descending: (..., min(m, n))."""
    return jnp.linalg.svd(J, compute_uv=False)


def rank(J: jax.Array, tol: float | None = None) -> jax.Array:
    """Numerical rank: singular values above tol (default max(m, n) * eps * sigma_max)."""
    s = singular_values(J)
    if tol is None:
        tol_arr = max(J.shape[-2:]) * jnp.finfo(J.dtype).eps * s[..., :1]
    else:
        tol_arr = jnp.asarray(tol, J.dtype)
    return jnp.sum(s > tol_arr, axis=-1)


def is_singular(J: jax.Array, tol: float = 1e-6) -> jax.Array:
    """True where J has rank below min(m, n): sigma_min <= tol (absolute)."""
    return singular_values(J)[..., -1] <= tol


def singular_directions(J: jax.Array, tol: float = 1e-6):
    """Task-space and joint-space directions that lose (or stay in) the range of J.

    Returns:
        (U, s, Vt, mask): the SVD J = U diag(s) Vt and a boolean mask (..., min(m, n)) that
        is True for singular values <= tol. Columns of U with a True mask are twist directions
        the end effector cannot move in; rows of Vt with a True mask (or beyond min(m, n)) are
        joint motions that do not move it (MR 5.3).
    """
    U, s, Vt = jnp.linalg.svd(J, full_matrices=True)
    return U, s, Vt, s <= tol


class Ellipsoid(NamedTuple):
    """Principal axes (columns, (..., k, k)) and semi-axis lengths (..., k), descending."""

    axes: jax.Array
    lengths: jax.Array


def _eig_desc(A):
    w, V = jnp.linalg.eigh(A)
    return w[..., ::-1], V[..., :, ::-1]


def ellipsoid(J: jax.Array, part: str = "linear", kind: str = "velocity") -> Ellipsoid:
    """Manipulability ellipsoid of a Jacobian part (MR 5.4, eqs. 5.31-5.34).

    Velocity ellipsoid {J qdot : |qdot| = 1}: axes are the eigenvectors of A = J J^T and the
    semi-axis lengths sqrt(lambda_i). Force ellipsoid {F : |J^T F| = 1}: the same axes with
    lengths 1/sqrt(lambda_i) (infinite along singular directions; capped at 1/sqrt(eps
    lambda_max) so the result stays finite).

    Args:
        J: (..., 6, n) Jacobian (or (..., m, n) with part="full").
        part: "linear", "angular" or "full".
        kind: "velocity" or "force".
    Returns:
        `Ellipsoid` with axes (..., k, k) and lengths (..., k).
    """
    Jp = _part(J, part)
    A = Jp @ jnp.swapaxes(Jp, -1, -2)
    w, V = _eig_desc(A)
    floor = jnp.finfo(A.dtype).eps * jnp.maximum(w[..., :1], jnp.finfo(A.dtype).tiny)
    w = jnp.maximum(w, floor)
    if kind == "velocity":
        return Ellipsoid(V, jnp.sqrt(w))
    if kind == "force":
        return Ellipsoid(V, 1.0 / jnp.sqrt(w))
    raise ValueError(f"kind: expected 'velocity' or 'force', got {kind!r}")


class Measures(NamedTuple):
    """MR 5.4 manipulability measures of A = J J^T.

    mu1: isotropy sqrt(lambda_max / lambda_min) >= 1 (1 at an isotropic configuration).
    mu2: condition number lambda_max / lambda_min = mu1^2.
    mu3: volume sqrt(det A), proportional to the ellipsoid volume (Yoshikawa).
    """

    mu1: jax.Array
    mu2: jax.Array
    mu3: jax.Array


def measures(J: jax.Array, part: str = "linear") -> Measures:
    """The three manipulability measures of MR 5.4 for a Jacobian part, batched.

    Differentiable: gradients of all three are finite away from exact singularity (and
    mu3's is finite there too), so they can be maximised by gradient ascent on q.

    Args:
        J: (..., 6, n) Jacobian (or (..., m, n) with part="full").
        part: "linear", "angular" or "full".
    Returns:
        `Measures` of arrays of shape (...).
    """
    Jp = _part(J, part)
    A = Jp @ jnp.swapaxes(Jp, -1, -2)
    w = jnp.linalg.eigvalsh(A)
    lmax = w[..., -1]
    tiny = jnp.finfo(A.dtype).tiny
    floor = jnp.finfo(A.dtype).eps * jnp.maximum(lmax, tiny)
    lmin = jnp.maximum(w[..., 0], floor)
    mu2 = jnp.maximum(lmax, tiny) / jnp.maximum(lmin, tiny)
    return Measures(mu1=jnp.sqrt(mu2), mu2=mu2, mu3=safe_sqrt(jnp.linalg.det(A)))


def yoshikawa(J: jax.Array) -> jax.Array:
    """Yoshikawa's manipulability sqrt(det(J J^T)) of the whole (..., m, n) Jacobian."""
    A = J @ jnp.swapaxes(J, -1, -2)
    return safe_sqrt(jnp.linalg.det(A))
