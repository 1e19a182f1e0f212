"""Singularity analysis and manipulability of Jacobians (MR 5.3-5.4), batched and differentiable.

All functions take a Jacobian of shape (..., 6, n) (rows [angular; linear]) or any (..., m, n)
block of one, e.g. ``J[..., 3:, :]`` for the linear part. MR 5.4 studies the angular and
linear parts separately because they have different units; `ellipsoids` and `measures` take a
``part`` argument for that.

`measure_gradient` gives the gradient of each measure with respect to q in closed form from the
kinematic Hessian (`jaxkin.hessian`), without differentiating an eigen- or LU decomposition.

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
    "MEASURES",
    "measure_gradient",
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


MEASURES = ("yoshikawa", "mu1", "mu2", "mu3")
"""Measures `measure_gradient` differentiates ("yoshikawa" is mu3 of the chosen part)."""


def measure_gradient(J: jax.Array, H: jax.Array, measure: str = "yoshikawa",
                     part: str = "full") -> tuple[jax.Array, jax.Array]:
    """A manipulability measure and its gradient with respect to q, in closed form.

    With A = J J^T and H[..., :, i, j] = dJ[..., :, i] / dq_j (`jaxkin.hessian`, the same
    frame as J), dA/dq_j = H_j J^T + J H_j^T, so (Haviland & Corke, Part II, 2023; Yoshikawa
    1985 for the measure):

    * yoshikawa / mu3 = sqrt(det A): d mu3 / dq_j = mu3 tr(J^+ H_j) = mu3 <A^-1 J, H_j>
      (a linear solve with A, regularised by eps tr(A) so that it stays finite at exact
      singularity, where mu3 and its gradient are ~0);
    * mu2 = lambda_max / lambda_min, mu1 = sqrt(mu2): d lambda_k / dq_j = 2 u_k^T H_j J^T u_k
      for the unit eigenvectors u_k of A, so d mu2 = mu2 (d lambda_max / lambda_max -
      d lambda_min / lambda_min) and d mu1 = mu1 / 2 (...). Where `measures` floors
      lambda_min at eps lambda_max the floor's derivative is used (a repeated extreme
      eigenvalue has no derivative; the formula then gives one of its one-sided values).

    Args:
        J: (..., 6, n) Jacobian (or (..., m, n) with part="full").
        H: (..., 6, n, n) its Hessian in the same frame (or (..., m, n, n)).
        measure: one of `MEASURES`.
        part: "full" (default), "linear" or "angular" rows of J.
    Returns:
        (value (...), gradient (..., n)); the value is the one `measures` / `yoshikawa` gives.
    References:
        J. Haviland and P. Corke, "Manipulator Differential Kinematics, Part II", IEEE RAM 2023
        (the manipulability Jacobian); T. Yoshikawa, "Manipulability of Robotic Mechanisms",
        IJRR 4(2), 1985; MR 5.4 for mu1-mu3.
    """
    if measure not in MEASURES:
        raise ValueError(f"measure: expected one of {MEASURES}, got {measure!r}")
    Jp = _part(J, part)
    H = jnp.asarray(H, J.dtype)
    if H.shape[-3:] != (J.shape[-2], J.shape[-1], J.shape[-1]):
        raise ValueError(f"H: expected (..., {J.shape[-2]}, {J.shape[-1]}, {J.shape[-1]}) for "
                         f"J of shape {tuple(J.shape)}, got {tuple(H.shape)}")
    Hp = H[..., _PARTS[part], :, :]
    A = Jp @ jnp.swapaxes(Jp, -1, -2)
    m = A.shape[-1]
    eye = jnp.eye(m, dtype=A.dtype)
    if measure in ("yoshikawa", "mu3"):
        w = safe_sqrt(jnp.linalg.det(A))
        reg = jnp.finfo(A.dtype).eps * jnp.trace(A, axis1=-2, axis2=-1)[..., None, None]
        G = jnp.linalg.solve(A + reg * eye, Jp)  # A^-1 J, (..., m, n)
        return w, w[..., None] * jnp.einsum("...ai,...aij->...j", G, Hp)
    lam, U = jnp.linalg.eigh(A)

    def dlam(k):  # d lambda_k / dq (..., n)
        u = U[..., :, k]
        y = jnp.einsum("...ai,...a->...i", Jp, u)
        return 2.0 * jnp.einsum("...a,...aij,...i->...j", u, Hp, y)

    lmax, dmax = lam[..., -1], dlam(-1)
    tiny = jnp.finfo(A.dtype).tiny
    eps = jnp.finfo(A.dtype).eps
    floor = eps * jnp.maximum(lmax, tiny)
    floored = lam[..., 0] < floor
    lmin = jnp.where(floored, floor, lam[..., 0])
    dmin = jnp.where(floored[..., None], eps * dmax, dlam(0))
    mu2 = jnp.maximum(lmax, tiny) / jnp.maximum(lmin, tiny)
    rel = dmax / jnp.maximum(lmax, tiny)[..., None] - dmin / jnp.maximum(lmin, tiny)[..., None]
    if measure == "mu2":
        return mu2, mu2[..., None] * rel
    mu1 = jnp.sqrt(mu2)
    return mu1, 0.5 * mu1[..., None] * rel
