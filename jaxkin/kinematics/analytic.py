"""Analytic Jacobians: derivatives of [orientation parameters; position] (MR 5.1.5; Handbook 1.8).

The geometric Jacobian maps joint rates to the angular velocity omega and the velocity of the
link origin, both in world coordinates (``jacobian(robot, q, link, "world_aligned")``). An
*analytic* Jacobian instead differentiates a coordinate description x = [phi; p] of the link
pose, where phi parameterises the orientation:

    x_dot = J_a(q) q_dot,   J_a = [[E(phi)^-1, 0], [0, I]] J_world_aligned.

Row order: the k orientation parameters first, then the 3 position rows (angular first, as
everywhere in jaxkin); J_a has shape (..., k + 3, n_dof) with k = 3 for Euler angles and
rotation vectors and k = 4 for quaternions.

The *rate map* E(phi) turns parameter rates into the angular velocity, omega = E(phi) phi_dot
(in the body frame, MR 5.1.5's A(r) for exponential coordinates). Closed forms, world frame:

* Euler, intrinsic ``"IJK"`` with angles (a, b, c), R = R_I(a) R_J(b) R_K(c):
  E = [e_I, R_I(a) e_J, R_I(a) R_J(b) e_K];
  extrinsic (fixed axes), R = R_K(c) R_J(b) R_I(a): E = [R_K(c) R_J(b) e_I, R_K(c) e_J, e_K].
  (Each column is the world direction of the axis that the angle turns about.)
* ``"rotvec"`` (exponential coordinates r, R = exp([r])): E = J_l(r), the left Jacobian of
  SO(3); in the body frame J_r(r) = A(r) of MR 5.1.5.
* ``"quat"`` (wxyz, q = (w, v)): omega = 2 [-v, w I + [v]] q_dot, a (3, 4) matrix; the inverse
  direction is the quaternion rate q_dot = 1/2 (0, omega) * q = 1/2 [-v^T; w I - [v]] omega.

The body-frame maps are E_body = R^T E (``frame="body"``); the quaternion's are
2 [-v, w I - [v]] and 1/2 [-v^T; w I + [v]].

Singularities (where E loses rank and no analytic Jacobian exists):

* Euler angles: gimbal lock, cos(b) = 0 for Tait-Bryan sequences (middle angle +-pi/2) and
  sin(b) = 0 for proper Euler sequences (middle angle 0 or pi): det E = +-cos b, resp.
  +-sin b. `rate_map_inverse` is a damped least-squares inverse
  (E^T E + delta^2 I)^-1 E^T = V diag(s / (s^2 + delta^2)) U^T, delta = sqrt(eps) of the dtype
  by default: it equals E^-1 up to a relative error delta^2 / sigma_min(E)^2 away from the
  singularity and never exceeds 1 / (2 delta) (about 3e7 in float64, 1.4e3 in float32). Where
  sigma_min is below about delta the result is set by the damping rather than by the angles'
  (non-existent) derivative; at the lock itself sigma_min is at rounding level (cos(pi/2) is
  6e-17 in float64), so the component along the singular direction is rounding noise of size
  up to ~1/2 with the default delta. Pass a larger `damping` (e.g. 1e-3) for a map that is
  smooth through the lock and close to the pseudo-inverse there. Values and gradients stay
  finite; there is no NaN.
* Rotation vectors: E = J_l(r) is singular at |r| = 2 pi k, k >= 1 (singular values 1 and
  |sinc(|r| / 2)|); the same damped inverse applies. `so3.log` returns |r| <= pi, so
  `analytic_jacobian` never meets this singularity, but at |r| = pi the parameters themselves
  jump (r and -r are the same rotation), and there the returned rows are those of the branch
  `so3.log` picked.
* Quaternions: non-minimal (4 parameters, 1 constraint |q| = 1), so the rate maps have no
  singularity; E E^-1 = |q|^2 I, and E^-1 E is the projector onto the tangent space of the
  unit sphere. `analytic_jacobian` differentiates the canonical quaternion (w >= 0) of
  `rotations.matrix_to_quat`, which jumps where w changes sign (rotation angle pi).

References:
    Lynch & Park, Modern Robotics (2017), section 5.1.5 (analytic versus geometric Jacobian).
    Siciliano & Khatib (eds.), Springer Handbook of Robotics (2016), section 1.2.2
    (representations) and section 1.8 (Jacobians).
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
from jax.scipy.linalg import solve_triangular

from jaxkin.kinematics import tree
from jaxkin.kinematics.fk import link_pose
from jaxkin.lie import rotations, so3
from jaxkin.lie._numerics import as_float, check_trailing
from jaxkin.lie.rotations import axis_matrix as _axis_matrix
from jaxkin.lie.rotations import parse_sequence as _parse_seq
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots

__all__ = [
    "REPRESENTATIONS",
    "num_params",
    "orientation_params",
    "params_to_matrix",
    "rate_map",
    "rate_map_inverse",
    "analytic_pose",
    "analytic_jacobian",
]

#: Accepted values of `representation`.
REPRESENTATIONS = ("euler", "rotvec", "quat")

_FRAMES = ("space", "body", "world_aligned")
"""Frames of omega in the rate maps: "space" and "world_aligned" are the same here (world
coordinates), "body" the link frame; "world" is the deprecated spelling of "space"."""


def _check_representation(representation: str) -> str:
    if representation not in REPRESENTATIONS:
        raise ValueError(
            f"representation: expected one of {REPRESENTATIONS} (an Euler sequence goes in "
            f"`seq`), got {representation!r}"
        )
    return representation


def _check_frame(frame: str) -> str:
    """"space" (omega in world coordinates) or "body"."""
    if frame == "world":
        warnings.warn('frame="world" is deprecated; use "space" (or "world_aligned")',
                      DeprecationWarning, stacklevel=3)
        return "space"
    if frame not in _FRAMES:
        raise ValueError(f"frame: expected one of {_FRAMES}, got {frame!r}")
    return "body" if frame == "body" else "space"


def num_params(representation: str) -> int:
    """Number k of orientation parameters: 4 for "quat", 3 for "euler" and "rotvec"."""
    return 4 if _check_representation(representation) == "quat" else 3


def _check_params(params, representation: str) -> jax.Array:
    params = as_float(params)
    k = num_params(representation)
    what = {"euler": "three Euler angles in the order of seq", "rotvec": "rotation vector",
            "quat": "quaternion, wxyz"}[representation]
    check_trailing(params, (k,), "params", what)
    return params


def orientation_params(
    R: jax.Array, representation: str = "euler", seq: str = "ZYX", *,
    extrinsic: bool | None = None,
) -> jax.Array:
    """Orientation parameters phi of rotation matrices (the inverse of `params_to_matrix`).

    "euler": `rotations.matrix_to_euler` (ranges and gimbal-lock rule there); "rotvec":
    `so3.log` (|r| <= pi); "quat": `rotations.matrix_to_quat` (canonical, w >= 0).

    Args:
        R: (..., 3, 3) rotation matrices.
        representation: "euler", "rotvec" or "quat".
        seq: Euler sequence (only for "euler"); upper case intrinsic, lower case extrinsic.
        extrinsic: overrides the case rule of `seq` (see `jaxkin.lie.rotations`).
    Returns:
        (..., k) parameters, k = `num_params(representation)`.
    """
    _check_representation(representation)
    if representation == "euler":
        return rotations.matrix_to_euler(R, seq, extrinsic=extrinsic)
    if representation == "rotvec":
        return so3.log(R)
    return rotations.matrix_to_quat(R)


def params_to_matrix(
    params: jax.Array, representation: str = "euler", seq: str = "ZYX", *,
    extrinsic: bool | None = None,
) -> jax.Array:
    """Rotation matrices of orientation parameters (..., k) -> (..., 3, 3)."""
    params = _check_params(params, _check_representation(representation))
    if representation == "euler":
        return rotations.euler_to_matrix(params, seq, extrinsic=extrinsic)
    if representation == "rotvec":
        return so3.exp(params)
    return rotations.quat_to_matrix(params)


def _euler_rate_map(angles: jax.Array, seq: str, extrinsic: bool | None) -> jax.Array:
    """World-frame E (..., 3, 3): its columns are the world axes that the three angles turn."""
    axes, ext = _parse_seq(seq, extrinsic)
    eye = jnp.eye(3, dtype=angles.dtype)
    e = [eye[a] for a in axes]
    m = [_axis_matrix(axes[n], angles[..., n]) for n in range(3)]
    if ext:  # R = R_K(c) R_J(b) R_I(a)
        M21 = m[2] @ m[1]
        cols = [M21 @ e[0], m[2] @ e[1], jnp.broadcast_to(e[2], M21.shape[:-1])]
    else:  # R = R_I(a) R_J(b) R_K(c)
        M01 = m[0] @ m[1]
        cols = [jnp.broadcast_to(e[0], M01.shape[:-1]), m[0] @ e[1], M01 @ e[2]]
    return jnp.stack(cols, axis=-1)


def _quat_blocks(qt: jax.Array):
    w, v = qt[..., 0], qt[..., 1:]
    wI = w[..., None, None] * jnp.eye(3, dtype=qt.dtype)
    return w, v, wI, so3.hat(v)


def rate_map(
    params: jax.Array, representation: str = "euler", seq: str = "ZYX", *,
    extrinsic: bool | None = None, frame: str = "space",
) -> jax.Array:
    """Rate map E(phi) with omega = E(phi) phi_dot (MR 5.1.5; Handbook 1.8).

    The closed forms are listed in the module docstring. It is the map between the analytic
    and the geometric Jacobian: J_omega = E(phi) J_phi.

    Args:
        params: (..., k) orientation parameters (Euler angles in the order of `seq`, a
            rotation vector, or a wxyz quaternion, assumed unit).
        representation: "euler", "rotvec" or "quat".
        seq: Euler sequence, one of `rotations.EULER_SEQUENCES` (only for "euler").
        extrinsic: overrides the case rule of `seq`.
        frame: "space" (omega in world coordinates, the geometric Jacobian's; also
            "world_aligned") or "body"
            (omega in the rotated frame: E_body = R^T E_world).
    Returns:
        (..., 3, k) rate maps, dtype of `params`. Singular at gimbal lock (Euler) and at
        |r| = 2 pi k (rotvec); never singular for quaternions (see the module docstring).
    Raises:
        ValueError: unknown representation, sequence or frame; wrong trailing shape.
    """
    frame = _check_frame(frame)
    params = _check_params(params, _check_representation(representation))
    if representation == "quat":
        _, v, wI, V = _quat_blocks(params)
        sign = 1.0 if frame == "space" else -1.0
        return 2.0 * jnp.concatenate([-v[..., :, None], wI + sign * V], axis=-1)
    if representation == "rotvec":
        return so3.left_jacobian(params) if frame == "space" else so3.right_jacobian(params)
    E = _euler_rate_map(params, seq, extrinsic)
    if frame == "body":
        R = rotations.euler_to_matrix(params, seq, extrinsic=extrinsic)
        E = jnp.swapaxes(R, -1, -2) @ E
    return E


def rate_map_inverse(
    params: jax.Array, representation: str = "euler", seq: str = "ZYX", *,
    extrinsic: bool | None = None, frame: str = "space", damping: float | None = None,
) -> jax.Array:
    """Inverse rate map with phi_dot = E^-1(phi) omega; finite at every singularity.

    For "euler" and "rotvec" this is the damped least-squares inverse
    (E^T E + delta^2 I)^-1 E^T of `rate_map`, computed stably by QR of [E; delta I]: E^-1 to a
    relative error delta^2 / sigma_min^2 away from singularities, never larger than
    1 / (2 delta), and close to the pseudo-inverse at a singularity when delta is well above
    rounding level (see the module docstring).
    For "quat" it is the closed-form quaternion rate 1/2 [-v^T; w I - [v]] (world frame),
    i.e. q_dot = 1/2 (0, omega) * q, which has no singularity (damping is ignored).

    Args:
        params: (..., k) orientation parameters.
        representation: "euler", "rotvec" or "quat".
        seq: Euler sequence (only for "euler").
        extrinsic: overrides the case rule of `seq`.
        frame: "space" (or "world_aligned": world coordinates) or "body", the frame of omega.
        damping: delta; default sqrt(eps) of the dtype (1.5e-8 in float64, 3.5e-4 in
            float32). 0 gives the plain inverse (inf/NaN at an exact singularity).
    Returns:
        (..., k, 3) inverse rate maps, dtype of `params`.
    """
    frame = _check_frame(frame)
    params = _check_params(params, _check_representation(representation))
    if representation == "quat":
        _, v, wI, V = _quat_blocks(params)
        sign = -1.0 if frame == "space" else 1.0
        return 0.5 * jnp.concatenate([-v[..., None, :], wI + sign * V], axis=-2)
    E = rate_map(params, representation, seq, extrinsic=extrinsic, frame=frame)
    delta = jnp.asarray(float(jnp.finfo(E.dtype).eps) ** 0.5 if damping is None else damping,
                        E.dtype)
    # Damped least squares as the least-squares problem [E; delta I] x = [omega; 0], solved
    # by QR: its condition number is at most 1/delta, where the normal equations
    # (E^T E + delta^2 I) x = E^T omega would square it (and lose all digits at the lock).
    eye = jnp.broadcast_to(jnp.eye(3, dtype=E.dtype), E.shape)
    Q, R = jnp.linalg.qr(jnp.concatenate([E, delta * eye], axis=-2))
    return solve_triangular(R, jnp.swapaxes(Q[..., :3, :], -1, -2), lower=False)


@over_robots("q")
def analytic_pose(
    robot: Robot, q: jax.Array, link: str | int, representation: str = "euler",
    seq: str = "ZYX", *, extrinsic: bool | None = None,
) -> jax.Array:
    """Coordinates x = [phi; p] of a link pose, the quantity `analytic_jacobian` differentiates.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index.
        representation, seq, extrinsic: as for `orientation_params`.
    Returns:
        (..., k + 3): the k orientation parameters of R_world_link, then p_world_link.
    """
    T = link_pose(robot, q, link)
    phi = orientation_params(T[..., :3, :3], representation, seq, extrinsic=extrinsic)
    return jnp.concatenate([phi, T[..., :3, 3]], axis=-1)


def _pose_and_jacobian(robot: Robot, q: jax.Array, link: str | int):
    """T_world_link (..., 4, 4) and its world-aligned Jacobian (..., 6, n) from one FK pass."""
    idx = robot.link_index(link)
    robot_c, qb, batch = tree.prepare(robot, q)
    T, J = tree.transforms_and_jacobians(robot_c, qb, [idx], "world_aligned", rows=4)
    return T.reshape(*batch, 4, 4), J.reshape(*batch, 6, robot.num_joints)


@over_robots("q")
def analytic_jacobian(
    robot: Robot, q: jax.Array, link: str | int, representation: str = "euler",
    seq: str = "ZYX", *, extrinsic: bool | None = None, damping: float | None = None,
) -> jax.Array:
    """Analytic Jacobian d[phi; p]/dq in closed form (MR 5.1.5; Handbook 1.8).

    J_a = [[E^-1(phi) J_omega]; [J_v]], with J = [J_omega; J_v] the world-aligned geometric
    Jacobian (angular velocity and link-origin velocity in world coordinates), phi =
    `orientation_params` of the link rotation and E^-1 = `rate_map_inverse` (world frame).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index.
        representation: "euler" (default, with `seq`), "rotvec" or "quat" (wxyz).
        seq: Euler sequence, default intrinsic "ZYX" (yaw, pitch, roll); lower case is
            extrinsic (fixed angles), e.g. "xyz" = roll-pitch-yaw.
        extrinsic: overrides the case rule of `seq`.
        damping: delta of the damped inverse rate map (see `rate_map_inverse`).
    Returns:
        (..., k + 3, num_joints), rows [orientation parameters (k); position (3)], k = 3
        (Euler, rotvec) or 4 (quat), dtype of q. At gimbal lock the orientation rows are
        finite (damped pseudo-inverse) but do not describe the angles' derivative, which does
        not exist there; see the module docstring for each representation's singularities.
    """
    _check_representation(representation)
    if representation == "euler":
        _parse_seq(seq, extrinsic)
    T, J = _pose_and_jacobian(robot, q, link)
    phi = orientation_params(T[..., :3, :3], representation, seq, extrinsic=extrinsic)
    Einv = rate_map_inverse(phi, representation, seq, extrinsic=extrinsic, damping=damping)
    return jnp.concatenate([Einv @ J[..., :3, :], J[..., 3:, :]], axis=-2)
