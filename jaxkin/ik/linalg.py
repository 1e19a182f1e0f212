"""Small batched linear algebra for the IK loops, written out component by component.

Internal module shared by the IK solvers (`jaxkin.ik.numerical`, `jaxkin.ik.implicit`): its
names are public so that the solvers can import them, but it is not part of jaxkin's API.

XLA:CPU runs batched LAPACK calls on (N, 7, 7) systems one matrix at a time; for the small
systems of IK (k <= 12) an unrolled Cholesky over (N,) component arrays vectorises instead and
is several times faster. Larger systems use jnp.linalg.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_UNROLL_MAX = 12


def _unrolled_cholesky(A: jax.Array, k: int):
    """Entries L[i][j] (i > j) of the Cholesky factor of (B, k, k) SPD A, written out, and
    the reciprocals inv[j] of its diagonal (pivots floored at the dtype's tiny)."""
    tiny = jnp.finfo(A.dtype).tiny
    L = [[None] * k for _ in range(k)]
    inv = [None] * k
    for j in range(k):
        s = A[:, j, j] - sum(L[j][p] * L[j][p] for p in range(j))
        d = jnp.sqrt(jnp.maximum(s, tiny))
        inv[j] = 1.0 / d
        for i in range(j + 1, k):
            L[i][j] = (A[:, i, j] - sum(L[i][p] * L[j][p] for p in range(j))) * inv[j]
    return L, inv


def gram(X: jax.Array, rows: bool) -> jax.Array:
    """X X^T (rows=True) or X^T X for X (N, m, n), as (N, k, k).

    Written as a broadcast product reduced over the shared axis: on XLA:CPU this beats both
    component-wise sums and a batched dot (benchmarks/bench_ik.py times the IK loop).
    """
    if rows:
        return jnp.sum(X[:, :, None, :] * X[:, None, :, :], axis=-1)
    return jnp.sum(X[:, :, :, None] * X[:, :, None, :], axis=1)


def matvec(X: jax.Array, v: jax.Array) -> jax.Array:
    """X v for X (N, m, n), v (N, n)."""
    return jnp.sum(X * v[:, None, :], axis=-1)


def rmatvec(X: jax.Array, v: jax.Array) -> jax.Array:
    """X^T v for X (N, m, n), v (N, m)."""
    return jnp.sum(X * v[:, :, None], axis=1)


def spd_solve(A: jax.Array, b: jax.Array) -> jax.Array:
    """Solve A x = b for symmetric positive definite A (N, k, k), b (N, k).

    The callers add a positive damping to the diagonal, so A is positive definite; pivots are
    floored at the dtype's tiny value to stay finite if rounding makes one vanish.
    """
    k = A.shape[-1]
    if k > _UNROLL_MAX:
        c = jnp.linalg.cholesky(A)
        return jax.scipy.linalg.cho_solve((c, True), b[..., None])[..., 0]
    L, inv = _unrolled_cholesky(A, k)
    y = [None] * k
    for i in range(k):
        y[i] = (b[:, i] - sum(L[i][p] * y[p] for p in range(i))) * inv[i]
    x = [None] * k
    for i in reversed(range(k)):
        x[i] = (y[i] - sum(L[p][i] * x[p] for p in range(i + 1, k))) * inv[i]
    return jnp.stack(x, axis=-1)


def damped_step(J: jax.Array, r: jax.Array, lam: jax.Array) -> jax.Array:
    """Damped least squares dq = -(J^T J + lam I)^-1 J^T r for J (N, m, n), r (N, m).

    Solved in the smaller of the two spaces: when m <= n through the identity
    (J^T J + lam I)^-1 J^T = J^T (J J^T + lam I)^-1, an m x m system.
    """
    m, n = J.shape[-2:]
    if m <= n:
        A = gram(J, rows=True) + lam[:, None, None] * jnp.eye(m, dtype=J.dtype)
        return -rmatvec(J, spd_solve(A, r))
    A = gram(J, rows=False) + lam[:, None, None] * jnp.eye(n, dtype=J.dtype)
    return -spd_solve(A, rmatvec(J, r))


def nullspace_apply(J: jax.Array, v: jax.Array, eps) -> jax.Array:
    """(I - J^+ J) v for J (N, m, n) with m < n, J^+ = J^T (J J^T + eps I)^-1."""
    m = J.shape[-2]
    A = gram(J, rows=True) + eps * jnp.eye(m, dtype=J.dtype)
    return v - rmatvec(J, spd_solve(A, matvec(J, v)))


def inverse_trace(A: jax.Array) -> jax.Array:
    """trace(A^-1) for symmetric positive semi-definite A (N, k, k), k <= 12 unrolled.

    By the Cholesky factor: trace(A^-1) = |L^-1|_F^2. Pivots are floored at the dtype's tiny
    value, so a singular A gives a huge finite value. 1 / trace(A^-1) is within a factor k of
    A's smallest eigenvalue (from below).
    """
    k = A.shape[-1]
    if k > _UNROLL_MAX:
        eye = jnp.broadcast_to(jnp.eye(k, dtype=A.dtype), A.shape)
        tiny = jnp.finfo(A.dtype).tiny
        c = jnp.linalg.cholesky(A + tiny * eye)
        X = jax.scipy.linalg.solve_triangular(c, eye, lower=True)
        return jnp.sum(jnp.where(jnp.isfinite(X), X, jnp.finfo(A.dtype).max) ** 2, (-1, -2))
    L, inv = _unrolled_cholesky(A, k)
    total = 0.0
    for j in range(k):  # column j of L^-1, by forward substitution
        x = {j: inv[j]}
        for i in range(j + 1, k):
            x[i] = -sum(L[i][p] * x[p] for p in range(j, i)) * inv[i]
        total = total + sum(v * v for v in x.values())
    return total
