"""Modern Robotics names on top of jaxkin: a drop-in facade for the `modern_robotics` package.

Every function here has the name, argument order and return convention of its counterpart in
the `modern_robotics` Python package (Lynch & Park, *Modern Robotics*, 2017), so code written
against the book's library keeps working. Each one is a thin wrapper: the mathematics lives in
`jaxkin.lie.so3`, `jaxkin.lie.se3`, `jaxkin.lie.screws` and `jaxkin.lie._numerics`, and
nothing inside jaxkin imports this module. New code should call those modules directly
(`so3.exp(omega)` rather than `MatrixExp3(VecToso3(omega))`).

Twists, screw axes and exponential coordinates are ordered (omega, v), angular first, as in the
book and in the rest of jaxkin.

Differences from `modern_robotics`:

* Inputs may be anything `jnp.asarray` accepts; outputs are JAX arrays. Integer input is
  promoted to JAX's default float; float input keeps its dtype (float32 in, float32 out).
* Leading batch axes are accepted everywhere and broadcast NumPy-style: `MatrixExp6` of a
  `(..., 4, 4)` stack returns a `(..., 4, 4)` stack. A wrong trailing shape raises
  `ValueError` at trace time.
* Every function is pure, jittable, vmappable and differentiable; there is no Python
  branching on values, so gradients are finite at the special cases (zero angle, angle pi).
* Functions that return a Python `bool` in MR (`NearZero`, `TestIfSO3`, `TestIfSE3`) return
  a boolean array of the batch shape; functions that return a Python float (`DistanceToSO3`,
  `DistanceToSE3`) return a float array of the batch shape.
* `AxisAng3` and `AxisAng6` return a tuple `(axis, theta)` with `theta` an array of the batch
  shape, not a Python float.
* `MatrixExp3` and `MatrixExp6` take the so(3) / se(3) *matrix*, as MR does (not the vector;
  that is `so3.exp` / `se3.exp`), and `MatrixLog3` / `MatrixLog6` return matrices.
* Special cases use jaxkin's numerics rather than MR's branches:

  - Below MR's threshold (|omega| < 1e-6) MR's `MatrixExp3` / `MatrixExp6` return exactly
    the identity rotation and drop the rotation from the translation; jaxkin evaluates the
    Taylor series, which is exact there (the two agree to O(|omega|)).
  - At a rotation angle of exactly pi the axis sign of `MatrixLog3` / `MatrixLog6` is
    arbitrary (both signs are logarithms); jaxkin and MR may choose differently. Elsewhere the
    angle of `MatrixLog3` is in [0, pi] as in MR. Near pi MR's arccos loses precision, and
    where rounding leaves tr(R) just above -1 at an angle of pi MR returns a wrong logarithm;
    jaxkin uses atan2 and reads the axis from the symmetric part there.
  - `Normalize`, `AxisAng3` and `AxisAng6` of a zero vector return zeros (MR divides by zero
    and returns NaN).
  - `so3ToVec` / `se3ToVec` (and so `MatrixExp3` / `MatrixExp6`) read the antisymmetric part
    of the 3x3 block, (W - W^T) / 2; for a true so(3) / se(3) matrix that is what MR reads.
  - `ProjectToSO3` / `ProjectToSE3` return U diag(1, 1, det(U V^T)) V^T, the nearest
    rotation, for every input. For matrices with det > 0 (the case MR documents, "matrices
    near SO(3)") this is MR's result; for a reflection MR flips the last column of U V^T.

Chapters 4 and 5 (`FKinBody`, `FKinSpace`, `JacobianBody`, `JacobianSpace`):

* Screw lists are MR's ``(6, n)`` matrices with one screw axis (omega, v) per *column*
  (jaxkin's own functions take ``(n, 6)`` rows: pass ``Slist.T``). `M` and the screw list
  describe one robot and are not batched; `thetalist` may have leading batch axes
  ``(..., n)``, and the results get them: ``(..., 4, 4)`` poses, ``(..., 6, n)`` Jacobians.
* The joint values decide the dtype, as q does for `jaxkin.forward_kinematics`: a float
  `thetalist` keeps its dtype and `M` and the screws are cast to it (numpy float64 model
  data with float32 angles gives float32). An integer `thetalist` takes the float dtype of
  the screw list (JAX's default float for an integer screw list).
* They evaluate the products of exponentials directly with `se3.exp`, `se3.compose` and
  `se3.adjoint`; no `Robot` is built, and derivatives reach `thetalist`, `M` and the screws
  (calibration). As in MR, any screw columns are accepted (unit or not, any pitch, omega = 0
  for prismatic joints); only shapes are checked. To run the same chain (unit screw axes)
  through jaxkin's FK, Jacobian and IK code, build ``robot = jaxkin.from_poe(Slist.T, M)``: its
  ``jaxkin.link_pose(robot, q, "ee")`` and ``jaxkin.jacobian(robot, q, "ee", "space")`` /
  ``"body"`` equal `FKinSpace` and `JacobianSpace` / `JacobianBody` (with the body screws
  Ad_{M^-1} S_i).

References:
    Lynch & Park, Modern Robotics: Mechanics, Planning, and Control (2017), and its
    `modern_robotics` Python library (core.py), whose names and conventions are mirrored here.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from jaxkin.kinematics.fk import link_pose
from jaxkin.lie import screws, se3, so3
from jaxkin.lie._numerics import as_float, check_trailing, normalize, safe_norm
from jaxkin.model.poe import from_poe

__all__ = [
    # Basic helpers
    "NearZero",
    "Normalize",
    # Chapter 3: rigid-body motions
    "RotInv",
    "VecToso3",
    "so3ToVec",
    "AxisAng3",
    "MatrixExp3",
    "MatrixLog3",
    "RpToTrans",
    "TransToRp",
    "TransInv",
    "VecTose3",
    "se3ToVec",
    "Adjoint",
    "ScrewToAxis",
    "AxisAng6",
    "MatrixExp6",
    "MatrixLog6",
    "ProjectToSO3",
    "ProjectToSE3",
    "DistanceToSO3",
    "DistanceToSE3",
    "TestIfSO3",
    "TestIfSE3",
    # Chapter 4: forward kinematics
    "FKinBody",
    "FKinSpace",
    # Chapter 5: velocity kinematics
    "JacobianBody",
    "JacobianSpace",
    # Chapter 6: inverse kinematics
    "IKinBody",
    "IKinSpace",
]

# MR's thresholds, kept verbatim so the facade answers its yes/no questions as MR does.
_NEAR_ZERO = 1e-6  # NearZero, and AxisAng6's "no rotation" test
_TEST_IF_TOL = 1e-3  # TestIfSO3 / TestIfSE3 on DistanceToSO3 / DistanceToSE3
_IK_MAX_ITERATIONS = 20  # IKinBody / IKinSpace


# ================================================================================================
# Basic helpers
# ================================================================================================


def NearZero(z: ArrayLike) -> jax.Array:
    """Whether |z| < 1e-6, elementwise (MR's threshold).

    Args:
        z: (...) values.
    Returns:
        (...) booleans.
    """
    return jnp.abs(as_float(z)) < _NEAR_ZERO


def Normalize(V: ArrayLike) -> jax.Array:
    """Unit vector V / |V| along the last axis; a zero vector stays zero.

    Args:
        V: (..., n) vectors.
    Returns:
        (..., n) unit vectors (zeros where V = 0).
    """
    V = as_float(V)
    if V.ndim == 0:
        raise ValueError(f"V: expected shape (..., n) (a vector), got {tuple(V.shape)}")
    return normalize(V, axis=-1)


# ================================================================================================
# Chapter 3: rigid-body motions
# ================================================================================================


def RotInv(R: ArrayLike) -> jax.Array:
    """Inverse of a rotation matrix, R^T (MR eq. 3.23).

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3, 3) inverses.
    """
    return so3.inverse(R)


def VecToso3(omg: ArrayLike) -> jax.Array:
    """Skew-symmetric matrix [omg] of a 3-vector (MR eq. 3.30).

    Args:
        omg: (..., 3) vectors.
    Returns:
        (..., 3, 3) so(3) matrices.
    """
    return so3.hat(omg)


def so3ToVec(so3mat: ArrayLike) -> jax.Array:
    """3-vector of an so(3) matrix (inverse of `VecToso3`).

    Args:
        so3mat: (..., 3, 3) skew-symmetric matrices.
    Returns:
        (..., 3) vectors.
    """
    return so3.vee(so3mat)


def AxisAng3(expc3: ArrayLike) -> tuple[jax.Array, jax.Array]:
    """Axis-angle form (omega_hat, theta) of exponential coordinates omega_hat * theta.

    Args:
        expc3: (..., 3) exponential coordinates of rotations.
    Returns:
        Tuple `(omghat, theta)`: (..., 3) unit axes (zeros where expc3 = 0) and (...) angles
        theta = |expc3|.
    """
    expc3 = as_float(expc3)
    check_trailing(expc3, (3,), "expc3", "exponential coordinates omega_hat * theta")
    return normalize(expc3, axis=-1), safe_norm(expc3, axis=-1)


def MatrixExp3(so3mat: ArrayLike) -> jax.Array:
    """Matrix exponential of an so(3) matrix: Rodrigues' formula (MR eq. 3.51).

    Args:
        so3mat: (..., 3, 3) skew-symmetric matrices [omega_hat] theta.
    Returns:
        (..., 3, 3) rotation matrices.
    """
    return so3.exp(so3.vee(so3mat))


def MatrixLog3(R: ArrayLike) -> jax.Array:
    """Matrix logarithm of a rotation: [omega_hat] theta with theta in [0, pi] (MR eqs. 3.53-3.54).

    Args:
        R: (..., 3, 3) rotation matrices.
    Returns:
        (..., 3, 3) so(3) matrices; zeros at R = I, either axis sign at theta = pi.
    """
    return so3.hat(so3.log(R))


def RpToTrans(R: ArrayLike, p: ArrayLike) -> jax.Array:
    """Homogeneous transform [[R, p], [0, 1]] (MR eq. 3.62).

    Args:
        R: (..., 3, 3) rotation matrices.
        p: (..., 3) positions; batch axes broadcast against R's.
    Returns:
        (..., 4, 4) transforms.
    """
    return se3.from_rotation_translation(R, p)


def TransToRp(T: ArrayLike) -> tuple[jax.Array, jax.Array]:
    """Rotation and position of a homogeneous transform.

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        Tuple `(R, p)`: (..., 3, 3) rotations and (..., 3) positions.
    """
    return se3.rotation(T), se3.translation(T)


def TransInv(T: ArrayLike) -> jax.Array:
    """Inverse transform [[R^T, -R^T p], [0, 1]] (MR eq. 3.64).

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        (..., 4, 4) inverses.
    """
    return se3.inverse(T)


def VecTose3(V: ArrayLike) -> jax.Array:
    """se(3) matrix [[ [omega], v ], [0, 0]] of a twist V = (omega, v) (MR eq. 3.71).

    Args:
        V: (..., 6) twists, angular first.
    Returns:
        (..., 4, 4) se(3) matrices.
    """
    return se3.hat(V)


def se3ToVec(se3mat: ArrayLike) -> jax.Array:
    """Twist (omega, v) of an se(3) matrix (inverse of `VecTose3`).

    Args:
        se3mat: (..., 4, 4) se(3) matrices.
    Returns:
        (..., 6) twists, angular first.
    """
    return se3.vee(se3mat)


def Adjoint(T: ArrayLike) -> jax.Array:
    """Adjoint representation [Ad_T] = [[R, 0], [[p] R, R]] (MR eq. 3.83).

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        (..., 6, 6) adjoint matrices acting on (omega, v) twists.
    """
    return se3.adjoint(T)


def ScrewToAxis(q: ArrayLike, s: ArrayLike, h: ArrayLike) -> jax.Array:
    """Normalised screw axis S = (s, -s x q + h s) from a point, a direction and a pitch.

    Args:
        q: (..., 3) a point on the screw axis.
        s: (..., 3) unit direction of the axis.
        h: (...) pitch (linear over angular speed); a Python number broadcasts.
    Returns:
        (..., 6) screw axes, angular first; batch axes of q, s and h broadcast.
    """
    return screws.screw_axis(q, s, h)


def AxisAng6(expc6: ArrayLike) -> tuple[jax.Array, jax.Array]:
    """Screw axis-angle form (S, theta) of exponential coordinates S * theta (MR sec. 3.3.3.2).

    theta = |omega|, or |v| where |omega| < 1e-6 (MR's `NearZero`, a pure translation), and
    S = expc6 / theta.

    Args:
        expc6: (..., 6) exponential coordinates (omega, v) * theta, angular first.
    Returns:
        Tuple `(S, theta)`: (..., 6) normalised screw axes (zeros where expc6 = 0) and (...)
        distances theta.
    """
    expc6 = as_float(expc6)
    check_trailing(expc6, (6,), "expc6", "exponential coordinates (omega, v) * theta")
    theta_w = safe_norm(expc6[..., :3], axis=-1)
    theta_v = safe_norm(expc6[..., 3:], axis=-1)
    theta = jnp.where(theta_w < _NEAR_ZERO, theta_v, theta_w)
    safe_theta = jnp.where(theta == 0, jnp.ones_like(theta), theta)
    return expc6 / safe_theta[..., None], theta


def MatrixExp6(se3mat: ArrayLike) -> jax.Array:
    """Matrix exponential of an se(3) matrix [S] theta (MR Prop. 3.25, eq. 3.88).

    Args:
        se3mat: (..., 4, 4) se(3) matrices.
    Returns:
        (..., 4, 4) transforms.
    """
    return se3.exp(se3.vee(se3mat))


def MatrixLog6(T: ArrayLike) -> jax.Array:
    """Matrix logarithm [S] theta of a transform (MR Algorithm p. 104, eqs. 3.91-3.92).

    Args:
        T: (..., 4, 4) transforms.
    Returns:
        (..., 4, 4) se(3) matrices; [[0, p], [0, 0]] for a pure translation, either axis sign
        at a rotation angle of pi.
    """
    return se3.hat(se3.log(T))


def ProjectToSO3(mat: ArrayLike) -> jax.Array:
    """Nearest rotation matrix (Frobenius norm) via the SVD, U diag(1, 1, d) V^T.

    Args:
        mat: (..., 3, 3) matrices near SO(3).
    Returns:
        (..., 3, 3) rotation matrices.
    """
    return so3.project(mat)


def ProjectToSE3(mat: ArrayLike) -> jax.Array:
    """Nearest transform: the 3x3 block projected to SO(3), translation kept, last row [0 0 0 1].

    Args:
        mat: (..., 4, 4) matrices near SE(3).
    Returns:
        (..., 4, 4) transforms.
    """
    return se3.project(mat)


def DistanceToSO3(mat: ArrayLike) -> jax.Array:
    """||mat^T mat - I||_F where det(mat) > 0, else 1e9 (MR's measure of distance to SO(3)).

    Args:
        mat: (..., 3, 3) matrices.
    Returns:
        (...) distances.
    """
    return so3.distance(mat)


def DistanceToSE3(mat: ArrayLike) -> jax.Array:
    """MR's distance to SE(3): ||[[R^T R, 0], [mat[3, :]]] - I||_F where det R > 0, else 1e9.

    Args:
        mat: (..., 4, 4) matrices; R is the top-left 3x3 block.
    Returns:
        (...) distances.
    """
    return se3.distance(mat)


def TestIfSO3(mat: ArrayLike) -> jax.Array:
    """Whether `DistanceToSO3(mat) < 1e-3` (MR's tolerance).

    Args:
        mat: (..., 3, 3) matrices.
    Returns:
        (...) booleans.
    """
    return jnp.abs(so3.distance(mat)) < _TEST_IF_TOL


def TestIfSE3(mat: ArrayLike) -> jax.Array:
    """Whether `DistanceToSE3(mat) < 1e-3` (MR's tolerance).

    Args:
        mat: (..., 4, 4) matrices.
    Returns:
        (...) booleans.
    """
    return jnp.abs(se3.distance(mat)) < _TEST_IF_TOL


# ================================================================================================
# Chapter 4: forward kinematics
# ================================================================================================


def _chain(screws: ArrayLike, thetalist: ArrayLike, name: str) -> tuple[jax.Array, jax.Array]:
    """Checked chain inputs in one float dtype.

    Returns:
        The screws (6, n) and the exponentials exp([S_i] theta_i) stacked as (..., n, 4, 4).
    """
    theta = jnp.asarray(thetalist)
    S = jnp.asarray(screws)
    if S.ndim != 2 or S.shape[0] != 6:
        raise ValueError(
            f"{name}: expected shape (6, n), one screw axis (omega, v) per column as in Modern "
            f"Robotics, got {tuple(S.shape)} (jaxkin's (n, 6) screw rows are its transpose)"
        )
    n = S.shape[1]
    if theta.ndim == 0 or theta.shape[-1] != n:
        raise ValueError(
            f"thetalist: expected shape (..., {n}) for the {n} screw axes of {name}, "
            f"got {tuple(theta.shape)}"
        )
    dtype = theta.dtype if jnp.issubdtype(theta.dtype, jnp.floating) else as_float(S).dtype
    theta, S = theta.astype(dtype), S.astype(dtype)
    # exp([S_i] theta_i) of every joint at once: twists (..., n, 6) -> (..., n, 4, 4).
    return S, se3.exp(theta[..., :, None] * S.T)


def _home(M: ArrayLike, dtype) -> jax.Array:
    M = jnp.asarray(M)
    if M.shape != (4, 4):
        raise ValueError(
            "M: expected shape (4, 4), the home pose of the end effector (one robot; put the "
            f"batch axes on thetalist), got {tuple(M.shape)}"
        )
    return M.astype(dtype)


def _product(Es: jax.Array, first: jax.Array | None = None, last: jax.Array | None = None):
    """first @ Es[..., 0, :, :] @ ... @ Es[..., n - 1, :, :] @ last, as (..., 4, 4)."""
    T = first
    for i in range(Es.shape[-3]):
        T = Es[..., i, :, :] if T is None else se3.compose(T, Es[..., i, :, :])
    if last is not None:
        T = last if T is None else se3.compose(T, last)
    return jnp.broadcast_to(T, (*Es.shape[:-3], 4, 4))


@functools.lru_cache(maxsize=64)
def _poe_robot(M_bytes: bytes, S_bytes: bytes, n: int, body: bool, dtype: str):
    """The serial `Robot` of a concrete screw list (cached), or None if `from_poe` refuses it
    (screws that are not unit screw axes)."""
    M = np.frombuffer(M_bytes, np.float64).reshape(4, 4)
    S = np.frombuffer(S_bytes, np.float64).reshape(6, n)
    try:
        with jax.ensure_compile_time_eval():  # concrete leaves even if first built under a trace
            return from_poe(S.T, M, body=body, name="mr_chain", dtype=jnp.dtype(dtype))
    except ValueError:
        return None


def _kernel_fk(M, screws, thetalist, body: bool):
    """FK of a concrete chain through the kinematics kernel, for eager calls; None if it does not
    apply (traced or non-screw inputs)."""
    if any(isinstance(x, jax.core.Tracer) for x in (M, screws, thetalist)):
        return None  # inside a transformation: the explicit product traces as usual
    M_np = np.asarray(M, np.float64)
    S_np = np.asarray(screws, np.float64)
    if M_np.shape != (4, 4) or S_np.ndim != 2 or S_np.shape[0] != 6 or not S_np.shape[1]:
        return None
    default = jnp.dtype(jnp.result_type(float)).name  # float64 with x64, else float32
    robot = _poe_robot(M_np.tobytes(), S_np.tobytes(), S_np.shape[1], body, default)
    if robot is None:
        return None
    theta = jnp.asarray(thetalist)
    dtype = theta.dtype if jnp.issubdtype(theta.dtype, jnp.floating) else as_float(M_np).dtype
    if theta.ndim == 0 or theta.shape[-1] != S_np.shape[1]:
        return None  # the checked path raises the documented error
    return link_pose(robot, theta.astype(dtype))


def FKinBody(M: ArrayLike, Blist: ArrayLike, thetalist: ArrayLike) -> jax.Array:
    """Forward kinematics, body form: T = M exp([B_1] theta_1) ... exp([B_n] theta_n).

    B_i is joint i's screw axis in the end-effector frame at the home configuration,
    B_i = Ad_{M^-1} S_i (MR eq. 4.16).

    Args:
        M: (4, 4) home pose of the end effector in the space frame.
        Blist: (6, n) body screw axes (omega, v), one per column.
        thetalist: (..., n) joint values (radians; lengths for prismatic joints); leading
            axes are a batch.
    Returns:
        (..., 4, 4) end-effector poses in the space frame, in the dtype of `thetalist`.
    Raises:
        ValueError: if Blist is not (6, n), thetalist does not end in n, or M is not (4, 4).
    References:
        Lynch & Park, Modern Robotics (2017), section 4.1.3, eq. 4.16.
    """
    out = _kernel_fk(M, Blist, thetalist, body=True)
    if out is not None:
        return out
    B, Es = _chain(Blist, thetalist, "Blist")
    return _product(Es, first=_home(M, B.dtype))


def FKinSpace(M: ArrayLike, Slist: ArrayLike, thetalist: ArrayLike) -> jax.Array:
    """Forward kinematics, space form: T = exp([S_1] theta_1) ... exp([S_n] theta_n) M.

    S_i is joint i's screw axis in the space frame at the home configuration theta = 0
    (MR eq. 4.14).

    Args:
        M: (4, 4) home pose of the end effector in the space frame.
        Slist: (6, n) space screw axes (omega, v), one per column.
        thetalist: (..., n) joint values; leading axes are a batch.
    Returns:
        (..., 4, 4) end-effector poses in the space frame, in the dtype of `thetalist`.
    Raises:
        ValueError: if Slist is not (6, n), thetalist does not end in n, or M is not (4, 4).
    References:
        Lynch & Park, Modern Robotics (2017), section 4.1.1, eq. 4.14.
    """
    out = _kernel_fk(M, Slist, thetalist, body=False)
    if out is not None:
        return out
    S, Es = _chain(Slist, thetalist, "Slist")
    return _product(Es, last=_home(M, S.dtype))


# ================================================================================================
# Chapter 5: velocity kinematics
# ================================================================================================


def _adjoint_apply(T: jax.Array, screw: jax.Array) -> jax.Array:
    """Ad_T screw for T (..., 4, 4) and screw (6,): (..., 6)."""
    return jnp.sum(se3.adjoint(T) * screw, axis=-1)


def _stack_columns(cols: list, batch: tuple[int, ...], dtype) -> jax.Array:
    if not cols:
        return jnp.zeros((*batch, 6, 0), dtype)
    return jnp.stack([jnp.broadcast_to(c, (*batch, 6)) for c in cols], axis=-1)


def JacobianBody(Blist: ArrayLike, thetalist: ArrayLike) -> jax.Array:
    """Body Jacobian J_b(theta) of an open chain, from its body screw axes.

    J_bn = B_n and J_bi = Ad_{exp(-[B_n] theta_n) ... exp(-[B_{i+1}] theta_{i+1})}(B_i)
    (MR eq. 5.18): each axis carried back through the joints after it. The end effector's
    body twist is V_b = J_b(theta) thetadot; a rank below 6 is a singularity (MR 5.3).

    Args:
        Blist: (6, n) body screw axes (omega, v), one per column.
        thetalist: (..., n) joint values; leading axes are a batch.
    Returns:
        (..., 6, n) body Jacobians, rows (omega, v), in the dtype of `thetalist`.
    Raises:
        ValueError: if Blist is not (6, n) or thetalist does not end in n.
    References:
        Lynch & Park, Modern Robotics (2017), section 5.1.2, eq. 5.18.
    """
    B, Es = _chain(Blist, thetalist, "Blist")
    n = B.shape[1]
    cols: list = [None] * n
    T = None  # exp(-[B_n] theta_n) ... exp(-[B_{i+1}] theta_{i+1})
    for i in range(n - 1, -1, -1):
        cols[i] = B[:, i] if T is None else _adjoint_apply(T, B[:, i])
        E_inv = se3.inverse(Es[..., i, :, :])
        T = E_inv if T is None else se3.compose(T, E_inv)
    return _stack_columns(cols, Es.shape[:-3], B.dtype)


def JacobianSpace(Slist: ArrayLike, thetalist: ArrayLike) -> jax.Array:
    """Space Jacobian J_s(theta) of an open chain, from its space screw axes.

    J_s1 = S_1 and J_si = Ad_{exp([S_1] theta_1) ... exp([S_{i-1}] theta_{i-1})}(S_i)
    (MR eq. 5.11): each axis moved by the joints before it. The end effector's spatial
    twist is V_s = J_s(theta) thetadot; a rank below 6 is a singularity (MR 5.3).

    Args:
        Slist: (6, n) space screw axes (omega, v), one per column.
        thetalist: (..., n) joint values; leading axes are a batch.
    Returns:
        (..., 6, n) space Jacobians, rows (omega, v), in the dtype of `thetalist`.
    Raises:
        ValueError: if Slist is not (6, n) or thetalist does not end in n.
    References:
        Lynch & Park, Modern Robotics (2017), section 5.1.1, eq. 5.11.
    """
    S, Es = _chain(Slist, thetalist, "Slist")
    cols = []
    T = None  # exp([S_1] theta_1) ... exp([S_{i-1}] theta_{i-1})
    for i in range(S.shape[1]):
        cols.append(S[:, i] if T is None else _adjoint_apply(T, S[:, i]))
        T = Es[..., i, :, :] if T is None else se3.compose(T, Es[..., i, :, :])
    return _stack_columns(cols, Es.shape[:-3], S.dtype)


# ================================================================================================
# Chapter 6: inverse kinematics
# ================================================================================================


def _newton_raphson(screws, M, T, thetalist0, eomg, ev, body: bool):
    """MR Algorithm 6.1 (section 6.2.2), batched: every element runs the book's iteration
    theta <- theta + pinv(J(theta)) V, stopping on its own when |omega| <= eomg and
    |v| <= ev, or after 20 iterations (the book's cap); converged elements freeze."""
    name = "Blist" if body else "Slist"
    S, _ = _chain(screws, thetalist0, name)
    theta0 = jnp.asarray(thetalist0, S.dtype)
    T = jnp.asarray(T, S.dtype)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"T: expected shape (..., 4, 4), got {tuple(T.shape)}")
    batch = jnp.broadcast_shapes(T.shape[:-2], theta0.shape[:-1])
    theta0 = jnp.broadcast_to(theta0, (*batch, S.shape[1]))
    T = jnp.broadcast_to(T, (*batch, 4, 4))

    def twist(theta):
        if body:
            Tsb = FKinBody(M, S, theta)
            return se3.log(se3.compose(se3.inverse(Tsb), T))
        Tsb = FKinSpace(M, S, theta)
        return jnp.einsum("...ij,...j->...i", se3.adjoint(Tsb),
                          se3.log(se3.compose(se3.inverse(Tsb), T)))

    def error(V):
        return ((jnp.linalg.norm(V[..., :3], axis=-1) > eomg)
                | (jnp.linalg.norm(V[..., 3:], axis=-1) > ev))

    def cond(state):
        i, _, _, err = state
        return (i < _IK_MAX_ITERATIONS) & jnp.any(err)

    def step(state):
        i, theta, V, err = state
        J = JacobianBody(S, theta) if body else JacobianSpace(S, theta)
        theta_new = theta + jnp.einsum("...ij,...j->...i", jnp.linalg.pinv(J), V)
        theta = jnp.where(err[..., None], theta_new, theta)
        V_new = twist(theta)
        V = jnp.where(err[..., None], V_new, V)
        return i + 1, theta, V, err & error(V)

    V0 = twist(theta0)
    _, theta, _, err = jax.lax.while_loop(cond, step, (0, theta0, V0, error(V0)))
    return theta, ~err


def IKinBody(Blist: ArrayLike, M: ArrayLike, T: ArrayLike, thetalist0: ArrayLike,
             eomg: float, ev: float) -> tuple[jax.Array, jax.Array]:
    """Newton-Raphson IK with the body Jacobian (MR section 6.2.2, Algorithm 6.1).

    Iterates theta <- theta + pinv(J_b(theta)) V_b with V_b = log(T_sb(theta)^-1 T) until
    |omega_b| <= eomg and |v_b| <= ev, at most 20 times, exactly as the modern_robotics
    package; joint limits are not considered (see `jaxkin.solve_ik` for that).

    Args:
        Blist: (6, n) body screw axes, one per column.
        M: (4, 4) home pose of the end effector.
        T: (..., 4, 4) target poses; leading axes are a batch.
        thetalist0: (..., n) initial guesses (broadcast against T's batch).
        eomg, ev: angular and linear error tolerances.
    Returns:
        (thetalist (..., n), success (...) bool), as modern_robotics' (thetalist, bool) pair.
    References:
        Lynch & Park, Modern Robotics (2017), section 6.2.2, Example 6.1.
    """
    return _newton_raphson(Blist, M, T, thetalist0, eomg, ev, body=True)


def IKinSpace(Slist: ArrayLike, M: ArrayLike, T: ArrayLike, thetalist0: ArrayLike,
              eomg: float, ev: float) -> tuple[jax.Array, jax.Array]:
    """Newton-Raphson IK with the space Jacobian (MR section 6.2.2).

    As `IKinBody` with V_s = Ad_{T_sb} log(T_sb^-1 T) and J_s: the error is the same twist
    expressed in the space frame, so the iterates equal IKinBody's up to rounding.

    Args:
        Slist: (6, n) space screw axes, one per column.
        M, T, thetalist0, eomg, ev: as `IKinBody`.
    Returns:
        (thetalist (..., n), success (...) bool).
    References:
        Lynch & Park, Modern Robotics (2017), section 6.2.2.
    """
    return _newton_raphson(Slist, M, T, thetalist0, eomg, ev, body=False)
