"""Inverse velocity kinematics and statics (Handbook 1.9-1.10; MR 5.1.6, 5.2, 6.3).

Given a Jacobian J (..., m, n) and a desired twist V (..., m), the joint velocities:

* `exact`: J^-1 V for square non-singular J (a linear solve);
* `pinv`: the Moore-Penrose pseudo-inverse, J^+ V, minimum-norm least squares (MR eq. 6.7);
* `damped`: damped least squares J^T (J J^T + lambda^2 I)^-1 V with a fixed damping, or the
  adaptive damping of Nakamura & Hanafusa / Chiaverini that is zero away from singularity
  and grows to lambda_max as the smallest singular value falls below a threshold;
* `weighted`: the weighted pseudo-inverse W^-1 J^T (J W^-1 J^T)^-1 that minimises
  qdot^T W qdot (MR eq. 6.8's weighted norm);
* `nullspace_projector`: N = I - J^+ J, so that qdot = J^+ V + N z tracks V and moves the
  secondary joint velocity z only within the null space.

Statics: tau = J^T F (MR eq. 5.26, Handbook eq. 1.61), in whichever frame J and F share; the
wrench that balances a given tau is the least-squares (J^T)^+ tau, exact when J has full row
rank (MR 5.2: otherwise some wrenches are resisted by the structure and tau does not
determine them).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "exact",
    "pinv",
    "pseudo_inverse",
    "damped",
    "adaptive_damping",
    "weighted",
    "nullspace_projector",
    "joint_torques",
    "wrench_from_torques",
]


def _check(J, V=None, name="V"):
    J = jnp.asarray(J)
    if J.ndim < 2:
        raise ValueError(f"J: expected shape (..., m, n), got {tuple(J.shape)}")
    if V is not None:
        V = jnp.asarray(V, J.dtype)
        if V.ndim < 1 or V.shape[-1] != J.shape[-2]:
            raise ValueError(f"{name}: expected shape (..., {J.shape[-2]}), got {tuple(V.shape)}")
    return J, V


def _mv(A, x):
    return jnp.sum(A * x[..., None, :], axis=-1)


def pseudo_inverse(J: jax.Array, rcond: float | None = None) -> jax.Array:
    """Moore-Penrose pseudo-inverse (..., n, m), singular values below rcond*sigma_max dropped.

    rcond defaults to 10 * max(m, n) * eps of the dtype.
    """
    J, _ = _check(J)
    rcond = 10 * max(J.shape[-2:]) * float(jnp.finfo(J.dtype).eps) if rcond is None else rcond
    U, s, Vt = jnp.linalg.svd(J, full_matrices=False)
    cutoff = rcond * s[..., :1]
    keep = s > cutoff
    s_inv = jnp.where(keep, 1.0 / jnp.where(keep, s, jnp.ones_like(s)), jnp.zeros_like(s))
    return jnp.swapaxes(Vt, -1, -2) @ (s_inv[..., :, None] * jnp.swapaxes(U, -1, -2))


def exact(J: jax.Array, V: jax.Array) -> jax.Array:
    """qdot = J^-1 V for square J (MR eq. 6.6). Singular J gives inf/NaN: check first."""
    J, V = _check(J, V)
    if J.shape[-1] != J.shape[-2]:
        raise ValueError(f"exact: J must be square, got {J.shape[-2:]}; use pinv or damped")
    return jnp.linalg.solve(J, V[..., None])[..., 0]


def pinv(J: jax.Array, V: jax.Array, rcond: float | None = None) -> jax.Array:
    """qdot = J^+ V (minimum-norm least squares; MR eq. 6.7)."""
    J, V = _check(J, V)
    return _mv(pseudo_inverse(J, rcond), V)


def adaptive_damping(J: jax.Array, threshold: float = 0.05, max_damping: float = 0.1):
    """lambda^2 = (1 - (sigma_min / threshold)^2) lambda_max^2 below threshold, else 0.

    (Nakamura & Hanafusa 1986; Chiaverini 1997.) Returns (...,) squared damping values.
    """
    s_min = jnp.linalg.svd(J, compute_uv=False)[..., -1]
    ratio = s_min / threshold
    return jnp.where(s_min < threshold, (1.0 - ratio * ratio) * max_damping**2,
                     jnp.zeros_like(s_min))


def damped(J: jax.Array, V: jax.Array, damping=None, *, threshold: float = 0.05,
           max_damping: float = 0.1) -> jax.Array:
    """Damped least squares qdot = J^T (J J^T + lambda^2 I)^-1 V.

    Args:
        J: (..., m, n) Jacobian.
        V: (..., m) desired twist.
        damping: lambda (scalar or (...,)); None selects `adaptive_damping`.
        threshold, max_damping: parameters of the adaptive damping.
    Returns:
        (..., n) joint velocities; finite at singular J for lambda > 0.
    """
    J, V = _check(J, V)
    if damping is None:
        lam_sq = adaptive_damping(J, threshold, max_damping)
    else:
        lam = jnp.asarray(damping, J.dtype)
        lam_sq = lam * lam
    m = J.shape[-2]
    A = J @ jnp.swapaxes(J, -1, -2) + lam_sq[..., None, None] * jnp.eye(m, dtype=J.dtype)
    # Tiny floor so that exactly singular J with zero damping still solves (least squares).
    A = A + (jnp.finfo(J.dtype).eps * jnp.trace(A, axis1=-2, axis2=-1))[..., None, None] * \
        jnp.eye(m, dtype=J.dtype)
    y = jnp.linalg.solve(A, V[..., None])[..., 0]
    return _mv(jnp.swapaxes(J, -1, -2), y)


def _fits(shape: tuple[int, ...], batch: tuple[int, ...]) -> bool:
    try:
        jnp.broadcast_shapes(shape, batch)
    except ValueError:
        return False
    return True


def _is_diagonal(W: jax.Array, J: jax.Array, diagonal: bool | None) -> bool:
    """Which reading of the weight `W` applies to J (..., m, n): True = diagonal (..., n).

    With `diagonal` None: W with one axis fewer than J whose leading axes broadcast with J's
    batch is diagonal (one weight vector per Jacobian, like V); otherwise W ending in (n, n)
    is a full matrix, and any other W ending in n is diagonal. Raises ValueError naming the
    shapes when no reading fits.
    """
    n, batch = J.shape[-1], J.shape[:-2]
    as_diag = W.ndim >= 1 and W.shape[-1] == n and _fits(W.shape[:-1], batch)
    as_full = W.ndim >= 2 and W.shape[-2:] == (n, n) and _fits(W.shape[:-2], batch)
    given = diagonal
    if diagonal is None:
        diagonal = (as_diag and W.ndim == J.ndim - 1) or not as_full
    if as_diag if diagonal else as_full:
        return diagonal
    want = f"(..., {n})" if diagonal else f"(..., {n}, {n})"
    if given is None:
        want = f"(..., {n}) or (..., {n}, {n})"
    raise ValueError(
        f"W: expected {want} joint-space weights whose batch axes broadcast with J's "
        f"{tuple(batch)}, got {tuple(W.shape)}"
    )


def weighted(J: jax.Array, V: jax.Array, W: jax.Array, *, diagonal: bool | None = None
             ) -> jax.Array:
    """Weighted pseudo-inverse qdot = W^-1 J^T (J W^-1 J^T)^-1 V, minimising qdot^T W qdot.

    The weight may be shared by the whole batch or given per element: its leading axes
    broadcast against J's and V's, e.g. J (3, 6, 7) with W (7,), (7, 7), (3, 7) or
    (3, 7, 7).

    Args:
        J: (..., m, n) Jacobian of full row rank.
        V: (..., m) twist.
        W: joint-space weight: (..., n, n) symmetric positive-definite matrices or (..., n)
            positive diagonal weights.
        diagonal: how to read a W that fits both shapes (e.g. W (7, 7) for J (7, 6, 7)):
            True for a batch of diagonal weights, False for one full matrix. None (default)
            reads W with one axis fewer than J as diagonal weights (one row per element,
            shaped like V), otherwise a W ending in (n, n) as a matrix.
    Returns:
        (..., n) joint velocities, batch axes broadcast over J, V and W.
    Raises:
        ValueError: if W fits neither shape (the message names both shapes).
    """
    J, V = _check(J, V)
    W = jnp.asarray(W, J.dtype)
    Jt = jnp.swapaxes(J, -1, -2)
    if _is_diagonal(W, J, diagonal):
        JWinv = J * (1.0 / W)[..., None, :]
    else:
        batch = jnp.broadcast_shapes(W.shape[:-2], J.shape[:-2])
        n, m = J.shape[-1], J.shape[-2]
        Wb = jnp.broadcast_to(W, (*batch, n, n))
        JWinv = jnp.swapaxes(jnp.linalg.solve(Wb, jnp.broadcast_to(Jt, (*batch, n, m))), -1, -2)
    A = JWinv @ Jt
    Vb = jnp.broadcast_to(V, (*jnp.broadcast_shapes(A.shape[:-2], V.shape[:-1]), V.shape[-1]))
    Ab = jnp.broadcast_to(A, (*Vb.shape[:-1], *A.shape[-2:]))
    y = jnp.linalg.solve(Ab, Vb[..., None])[..., 0]
    return _mv(jnp.swapaxes(JWinv, -1, -2), y)


def nullspace_projector(J: jax.Array, rcond: float | None = None) -> jax.Array:
    """N = I - J^+ J (..., n, n): J N = 0, so J^+ V + N z tracks V for any z."""
    J, _ = _check(J)
    n = J.shape[-1]
    return jnp.eye(n, dtype=J.dtype) - pseudo_inverse(J, rcond) @ J


def joint_torques(J: jax.Array, F: jax.Array) -> jax.Array:
    """tau = J^T F: joint torques that balance the wrench F (MR eq. 5.26).

    J and F must be in the same frame: a space Jacobian with a space wrench, a body
    Jacobian with a body wrench (each [moment; force]).
    """
    J, F = _check(J, F, "F")
    return jnp.sum(J * F[..., :, None], axis=-2)


def wrench_from_torques(J: jax.Array, tau: jax.Array, rcond: float | None = None) -> jax.Array:
    """Least-squares wrench F = (J^T)^+ tau with J^T F = tau where solvable (MR 5.2).

    Exact for J of full row rank (n >= 6 and non-singular); for n < 6 or at singularities the
    component of F that J^T annihilates is undetermined and the minimum-norm F is returned.
    """
    J = jnp.asarray(J)
    tau = jnp.asarray(tau, J.dtype)
    if tau.shape[-1] != J.shape[-1]:
        raise ValueError(f"tau: expected shape (..., {J.shape[-1]}), got {tuple(tau.shape)}")
    return _mv(pseudo_inverse(jnp.swapaxes(J, -1, -2), rcond), tau)


