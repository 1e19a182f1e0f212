"""Parallel mechanisms: the Stewart-Gough 6-6 platform and Clavel's Delta robot.

Closed chains whose loops close through a moving platform (MR 2.4 and 7.1; Handbook 1.3.6
and ch. 18). Both are plain pytrees of arrays (NamedTuples), so their geometry is
differentiable and vmappable like a `Robot`'s leaves.

Stewart-Gough platform (`StewartPlatform`): six legs of controlled length l_i join base
anchors b_i (base frame) to platform anchors p_i (platform frame). With the platform pose
T = (R, t) in the base frame, leg i is the vector

    d_i(T) = R p_i + t - b_i,      l_i = |d_i|,

so the inverse kinematics (`stewart_inverse_kinematics`) is closed form. The forward
kinematics (`stewart_forward_kinematics`) solves the six loop equations

    g_i(T) = (|d_i(T)|^2 - l_i^2) / 2 = 0

by damped Newton (Levenberg-Marquardt with step acceptance) on SE(3): the pose is updated on
the right, T <- T exp(delta), with the body-twist Jacobian of g

    dg_i / d xi = [p_i x (R^T d_i), R^T d_i]          ((omega, v) order),

batched over seeds and leg lengths. A general 6-6 platform has up to 40 assembly modes
(Raghavan 1993; Husty 1996), all of which can be real (Dietmaier 1998);
`stewart_assembly_modes` runs the solver from many random seeds and keeps the distinct
converged poses. The solution T*(l, b, p) is differentiated implicitly (custom JVP): from
g(T*, l, b, p) = 0, the body twist of T* is xi_dot = -(dg/dxi)^-1 g_dot, with g_dot the
derivative of g at fixed T (implicit function theorem), so gradients with respect to the leg
lengths and the anchor points cost one 6x6 solve and no unrolling; they are infinite at
forward (type II) singularities, where dg/dxi is singular (damped there to stay finite).

Delta robot (`DeltaRobot`, Clavel 1988): three upper arms of length L hinge on the base
circle of radius R at angles phi_i = 0, 120, 240 degrees about the z axis (the base plane is
z = 0, the platform hangs below); each carries a parallelogram of forearm length l to the
effector circle of radius r, so the effector stays parallel to the base and only its position
P moves. With the actuator angle theta_i (0: arm horizontal and radial, positive downwards)
the elbow is

    J_i = (R + L cos theta_i) u_i - L sin theta_i e_z,     u_i = (cos phi_i, sin phi_i, 0),

and the loop closes when |P + r u_i - J_i| = l. Both directions are closed form:

* forward (`delta_forward_kinematics`): P lies on three spheres of radius l about
  C_i = J_i - r u_i; with equal radii it is the circumcentre O of C_1 C_2 C_3 plus
  +-sqrt(l^2 - rho^2) along the triangle's normal (rho the circumradius); the solution below
  the triangle (smaller z) is the working mode.
* inverse (`delta_inverse_kinematics`): per arm, in the arm's frame (x radial), the loop
  equation is a cos theta + b sin theta = c with a = 2 L (R - x), b = 2 L z,
  c = l^2 - L^2 - y^2 - z^2 - (R - x)^2. In the arm plane the elbow direction
  e = (cos theta, -sin theta) makes the angle gamma = atan2(sqrt(a^2 + b^2 - c^2), -c) with
  the hinge-to-attachment direction (x - R, z); the "elbow out" root (e turned by +gamma,
  away from the axis) is theta = -atan2(z, x - R) - gamma.

Outside the workspace (no real intersection, or no real angle) both return finite values
(the square root's argument is clipped at zero: the nearest point on the circle of candidate
solutions) and a `valid` mask that is False there; gradients are finite too (double where).

Mobility (MR 2.2.2, `jaxkin.grubler`): `stewart_topology` and `delta_topology` list the
links and joints of the two mechanisms; Grübler's formula gives 6 (UPS legs) and 3 (each
parallelogram rod with a universal and a spherical end).

References:
    Lynch & Park, Modern Robotics (2017), sections 2.2.2, 2.4 and 7.1 (Stewart-Gough).
    Siciliano & Khatib (eds.), Springer Handbook of Robotics (2016), ch. 18 (parallel
    mechanisms), section 1.3.6 (closed chains).
    M. Raghavan, "The Stewart platform of general geometry has 40 configurations", ASME J.
    Mech. Design 115(2):277-282, 1993.
    M. L. Husty, "An algorithm for solving the direct kinematics of general Stewart-Gough
    platforms", Mech. Mach. Theory 31(4):365-379, 1996.
    P. Dietmaier, "The Stewart-Gough platform of general geometry can have 40 real postures",
    in Advances in Robot Kinematics: Analysis and Control, Kluwer, 1998, pp. 7-16.
    R. Clavel, "DELTA, a fast robot with parallel geometry", Int. Symp. on Industrial Robots,
    1988.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import se3
from jaxkin.lie._numerics import as_float, check_trailing

__all__ = [
    "StewartPlatform",
    "StewartFK",
    "AssemblyModes",
    "stewart_platform",
    "dietmaier_platform",
    "stewart_leg_vectors",
    "stewart_inverse_kinematics",
    "stewart_constraints",
    "stewart_constraint_jacobian",
    "stewart_forward_kinematics",
    "stewart_assembly_modes",
    "stewart_topology",
    "DeltaRobot",
    "DeltaFK",
    "DeltaIK",
    "delta_robot",
    "delta_forward_kinematics",
    "delta_inverse_kinematics",
    "delta_elbows",
    "delta_workspace",
    "delta_topology",
]


# --------------------------------------------------------------------------------------------
# Stewart-Gough platform
# --------------------------------------------------------------------------------------------


class StewartPlatform(NamedTuple):
    """Geometry of a 6-6 Stewart-Gough platform (a pytree: differentiable, vmappable).

    Attributes:
        base_points: (6, 3) leg anchors b_i on the base, base frame.
        platform_points: (6, 3) leg anchors p_i on the moving platform, platform frame.
    """

    base_points: jax.Array
    platform_points: jax.Array


class StewartFK(NamedTuple):
    """Result of `stewart_forward_kinematics`.

    Attributes:
        T: (..., 4, 4) platform poses T_base_platform.
        residual: (...,) largest leg-length error max_i | |d_i(T)| - l_i |.
        converged: (...,) residual <= tol.
    """

    T: jax.Array
    residual: jax.Array
    converged: jax.Array


class AssemblyModes(NamedTuple):
    """Distinct real assembly modes found by `stewart_assembly_modes` (host numpy).

    Attributes:
        T: (k, 4, 4) poses, sorted by residual.
        residual: (k,) largest leg-length error of each.
        hits: (k,) how many seeds converged to each (a basin-size estimate).
        seeds: number of seeds run; converged: how many of them converged.
    """

    T: np.ndarray
    residual: np.ndarray
    hits: np.ndarray
    seeds: int
    converged: int


def stewart_platform(base_points, platform_points, dtype=None) -> StewartPlatform:
    """A checked `StewartPlatform` from (6, 3) base and platform anchor points.

    Args:
        base_points: (6, 3) anchors in the base frame.
        platform_points: (6, 3) anchors in the platform frame.
        dtype: float dtype (default: that of the inputs, promoted to float).
    Raises:
        ValueError: wrong shapes or non-finite entries.
    """
    b = np.asarray(base_points, np.float64)
    p = np.asarray(platform_points, np.float64)
    for x, name in ((b, "base_points"), (p, "platform_points")):
        if x.shape != (6, 3):
            raise ValueError(f"{name}: expected (6, 3) anchor points, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: non-finite entries")
    dtype = jnp.result_type(float) if dtype is None else dtype
    return StewartPlatform(jnp.asarray(b, dtype), jnp.asarray(p, dtype))


# Dietmaier (1998), as reproduced in Drake's Stewart-Gough test and in the genSGP platform
# generator (type 100) of the Cayley-based SGP solvers: base anchors, platform anchors, leg
# lengths (leg 1 has length 1, fixing the scale).
_DIETMAIER_BASE = (
    (0.0, 0.0, 0.0),
    (1.107915, 0.0, 0.0),
    (0.549094, 0.756063, 0.0),
    (0.735077, -0.223935, 0.525991),
    (0.514188, -0.526063, -0.368418),
    (0.590473, 0.094733, -0.205018),
)
_DIETMAIER_PLATFORM = (
    (0.0, 0.0, 0.0),
    (0.542805, 0.0, 0.0),
    (0.956919, -0.528915, 0.0),
    (0.665885, -0.353482, 1.402538),
    (0.478359, 1.158742, 0.107672),
    (-0.137087, -0.235121, 0.353913),
)
_DIETMAIER_LENGTHS = (1.0, 0.645275, 1.086284, 1.503439, 1.281933, 0.771071)


def dietmaier_platform(dtype=None) -> tuple[StewartPlatform, jax.Array]:
    """Dietmaier's 6-6 platform and leg lengths with 40 real assembly modes.

    Returns:
        (platform, lengths (6,)).
    References:
        P. Dietmaier, "The Stewart-Gough platform of general geometry can have 40 real
        postures", Advances in Robot Kinematics: Analysis and Control (1998), pp. 7-16;
        the six-digit values are those reproduced in Drake (multibody/inverse_kinematics
        Stewart-platform MIP example) and in genSGP (type 100) of the SGP solvers.
    """
    plat = stewart_platform(_DIETMAIER_BASE, _DIETMAIER_PLATFORM, dtype)
    return plat, jnp.asarray(_DIETMAIER_LENGTHS, plat.base_points.dtype)


def _check_platform(platform: StewartPlatform) -> StewartPlatform:
    if not isinstance(platform, StewartPlatform):
        raise ValueError(f"platform: expected a StewartPlatform, got {type(platform).__name__}")
    b, p = as_float(platform.base_points), as_float(platform.platform_points)
    check_trailing(b, (6, 3), "platform.base_points", "six base anchors")
    check_trailing(p, (6, 3), "platform.platform_points", "six platform anchors")
    return StewartPlatform(b, p.astype(b.dtype))


def _platform_and_pose(platform, T) -> tuple[StewartPlatform, jax.Array]:
    platform = _check_platform(platform)
    T = jnp.asarray(T, platform.base_points.dtype)
    check_trailing(T, (4, 4), "T", "platform pose T_base_platform")
    return platform, T


def _legs(platform: StewartPlatform, T: jax.Array) -> jax.Array:
    """d_i = R p_i + t - b_i, (..., 6, 3)."""
    R, t = T[..., None, :3, :3], T[..., None, :3, 3]
    return jnp.sum(R * platform.platform_points[..., None, :], axis=-1) + t - platform.base_points


def stewart_leg_vectors(platform: StewartPlatform, T: jax.Array) -> jax.Array:
    """Leg vectors d_i = R p_i + t - b_i in the base frame.

    Args:
        platform: the geometry (its arrays may carry leading batch axes).
        T: (..., 4, 4) platform poses T_base_platform.
    Returns:
        (..., 6, 3).
    """
    platform, T = _platform_and_pose(platform, T)
    return _legs(platform, T)


def stewart_inverse_kinematics(platform: StewartPlatform, T: jax.Array) -> jax.Array:
    """Leg lengths l_i = |R p_i + t - b_i| of platform poses (closed form, batched).

    Args:
        platform: the geometry.
        T: (..., 4, 4) platform poses T_base_platform.
    Returns:
        (..., 6) leg lengths (gradients finite where a leg has zero length).
    """
    d = stewart_leg_vectors(platform, T)
    sq = jnp.sum(d * d, axis=-1)
    zero = sq == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, sq)))


def _residual(platform, T, lengths):
    d = _legs(platform, T)
    return 0.5 * (jnp.sum(d * d, axis=-1) - lengths * lengths)


def _jacobian(platform, T):
    d = _legs(platform, T)
    Rt_d = jnp.einsum("...ji,...kj->...ki", T[..., :3, :3], d)  # R^T d_i, (..., 6, 3)
    p = jnp.broadcast_to(platform.platform_points, Rt_d.shape)
    return jnp.concatenate([jnp.cross(p, Rt_d), Rt_d], axis=-1)


def _lengths_arg(lengths, dtype) -> jax.Array:
    lengths = jnp.asarray(lengths, dtype)
    check_trailing(lengths, (6,), "lengths", "six leg lengths")
    return lengths


def stewart_constraints(platform: StewartPlatform, T: jax.Array, lengths: jax.Array
                        ) -> jax.Array:
    """Loop-closure residuals g_i(T) = (|d_i(T)|^2 - l_i^2) / 2.

    Args:
        platform: the geometry.
        T: (..., 4, 4) platform poses.
        lengths: (..., 6) leg lengths (broadcast against T).
    Returns:
        (..., 6) residuals, zero where the platform can sit at T with these legs.
    """
    platform, T = _platform_and_pose(platform, T)
    return _residual(platform, T, _lengths_arg(lengths, T.dtype))


def stewart_constraint_jacobian(platform: StewartPlatform, T: jax.Array) -> jax.Array:
    """dg/dxi (..., 6, 6) of `stewart_constraints` for T <- T exp(xi), xi = (omega, v).

    Row i is [p_i x (R^T d_i), R^T d_i]: the leg direction as a body-frame line (its
    Plücker coordinates) scaled by |d_i|. It is the transpose of the platform's wrench map and
    singular at the forward (type II) singularities (MR 7.1; Handbook 18.7).

    Args:
        platform: the geometry.
        T: (..., 4, 4) platform poses.
    Returns:
        (..., 6, 6).
    """
    platform, T = _platform_and_pose(platform, T)
    return _jacobian(platform, T)


def _damped_solve(A: jax.Array, b: jax.Array, mu: jax.Array) -> jax.Array:
    """(A^T A + mu s I)^-1 A^T b, s the mean diagonal of A^T A (scale-free damping)."""
    At = jnp.swapaxes(A, -1, -2)
    AtA = At @ A
    n = A.shape[-1]
    eps = jnp.finfo(A.dtype).eps
    s = jnp.trace(AtA, axis1=-2, axis2=-1) / n + eps
    H = AtA + ((mu + eps) * s)[..., None, None] * jnp.eye(n, dtype=A.dtype)
    return jnp.linalg.solve(H, (At @ b[..., None]))[..., 0]


def _lm_loop(platform, lengths, T0, iterations, damping):
    """LM on SE(3): T <- T exp(delta), a step kept only if it lowers |g| (mu /3 or *4)."""

    def body(_, carry):
        T, g, mu = carry
        delta = -_damped_solve(_jacobian(platform, T), g, mu)
        T_new = T @ se3.exp(delta)
        g_new = _residual(platform, T_new, lengths)
        ok = jnp.sum(g_new * g_new, axis=-1) < jnp.sum(g * g, axis=-1)
        ok = ok & jnp.all(jnp.isfinite(g_new), axis=-1)
        T = jnp.where(ok[..., None, None], T_new, T)
        g = jnp.where(ok[..., None], g_new, g)
        mu = jnp.where(ok, jnp.maximum(mu / 3.0, 1e-12), jnp.minimum(mu * 4.0, 1e12))
        return T, g, mu

    g0 = _residual(platform, T0, lengths)
    mu0 = jnp.full(g0.shape[:-1], damping, g0.dtype)
    T, _, _ = jax.lax.fori_loop(0, iterations, body, (T0, g0, mu0))
    return T


@functools.partial(jax.custom_jvp, nondiff_argnums=(3, 4))
def _solve(platform, lengths, T0, iterations, damping):
    return _lm_loop(platform, lengths, T0, iterations, damping)


@_solve.defjvp
def _solve_jvp(iterations, damping, primals, tangents):
    platform, lengths, T0 = primals
    d_platform, d_lengths, _ = tangents
    T = _solve(platform, lengths, T0, iterations, damping)
    T_fixed = jax.lax.stop_gradient(T)
    _, g_dot = jax.jvp(lambda P, L: _residual(P, T_fixed, L), (platform, lengths),
                       (d_platform, d_lengths))
    A = _jacobian(platform, T_fixed)
    # Tiny damping: exact (to rounding) away from singularities, finite at them.
    tiny = jnp.zeros(A.shape[:-2], A.dtype)
    xi_dot = -_damped_solve(A, jnp.broadcast_to(g_dot, A.shape[:-1]), tiny)
    return T, T_fixed @ se3.hat(xi_dot)


def stewart_forward_kinematics(
    platform: StewartPlatform, lengths: jax.Array, T0: jax.Array, *, iterations: int = 40,
    damping: float = 1e-3, tol: float | None = None,
) -> StewartFK:
    """Platform pose from leg lengths: damped Newton on the loop equations, on SE(3).

    Each element of the batch runs `iterations` Levenberg-Marquardt steps (static count,
    jit/vmap friendly) from its seed T0 with the update T <- T exp(delta) (module
    docstring). The assembly mode found is the one whose basin holds T0: warm-start from the
    previous pose when tracking a trajectory, or use `stewart_assembly_modes` for all of them.

    Differentiable in `lengths` and in the platform geometry through the implicit function
    theorem (custom JVP, so forward and reverse mode): dT = T hat(xi_dot) with
    xi_dot = -(dg/dxi)^-1 (dg/dl l_dot + dg/dgeometry geometry_dot), evaluated at the
    solution; T0 has zero derivative. Valid where the solution is converged and regular.

    Args:
        platform: the geometry.
        lengths: (..., 6) leg lengths.
        T0: (..., 4, 4) initial guesses (broadcast against lengths).
        iterations: number of LM steps (static).
        damping: initial LM parameter (relative to the scale of A^T A).
        tol: `converged` threshold on the largest leg-length error; default
            sqrt(eps) times the longest leg.
    Returns:
        `StewartFK` (T (..., 4, 4), residual (...,), converged (...,)).
    """
    platform = _check_platform(platform)
    dtype = platform.base_points.dtype
    lengths = _lengths_arg(lengths, dtype)
    T0 = jnp.asarray(T0, dtype)
    check_trailing(T0, (4, 4), "T0", "initial platform pose T_base_platform")
    batch = jnp.broadcast_shapes(lengths.shape[:-1], T0.shape[:-2])
    lengths = jnp.broadcast_to(lengths, (*batch, 6))
    T0 = jnp.broadcast_to(T0, (*batch, 4, 4))
    T = _solve(platform, lengths, T0, int(iterations), float(damping))
    residual = jnp.max(jnp.abs(stewart_inverse_kinematics(platform, T) - lengths), axis=-1)
    scale = jnp.max(jnp.abs(lengths), axis=-1)
    tol_ = (float(jnp.finfo(dtype).eps) ** 0.5) * scale if tol is None else tol
    return StewartFK(T, residual, residual <= tol_)


def _pose_distance(Ta: np.ndarray, Tb: np.ndarray, scale: float) -> np.ndarray:
    """Pairwise |R_a - R_b|_F + |t_a - t_b| / scale, (ka, kb)."""
    dR = np.linalg.norm(Ta[:, None, :3, :3] - Tb[None, :, :3, :3], axis=(-1, -2))
    dt = np.linalg.norm(Ta[:, None, :3, 3] - Tb[None, :, :3, 3], axis=-1)
    return dR + dt / scale


@functools.partial(jax.jit, static_argnums=(3, 4))
def _multi_seed(platform, lengths, T0, iterations, damping):
    return stewart_forward_kinematics(platform, lengths, T0, iterations=iterations,
                                      damping=damping)


def stewart_assembly_modes(
    platform: StewartPlatform, lengths, *, num_seeds: int = 4096, key=0, iterations: int = 40,
    damping: float = 1e-3, tol: float | None = None, min_distance: float | None = None,
    chunk: int = 4096,
) -> AssemblyModes:
    """The distinct real assembly modes of a platform for one set of leg lengths.

    Runs `stewart_forward_kinematics` from `num_seeds` random seeds (Haar-uniform rotations,
    translations uniform in a box about the base anchors whose half-width is the longest leg
    plus the platform's radius) in jitted chunks, keeps the converged ones and merges poses
    closer than `min_distance` (|R_a - R_b|_F + |t_a - t_b| / scale, scale the longest leg).
    Seeding cannot prove that no mode was missed: `hits` shows how often each was found, and
    modes found by one or two seeds suggest running more.

    Args:
        platform: the geometry (no batch axes).
        lengths: (6,) leg lengths.
        num_seeds: number of random seeds.
        key: int seed or PRNG key.
        iterations, damping: as for `stewart_forward_kinematics`.
        tol: a seed counts as converged when its largest leg-length error is below this;
            default eps**0.75 times the longest leg, stricter than the solver's default so
            that seeds still creeping towards an ill-conditioned mode (two modes close
            together) are not taken for a mode of their own.
        min_distance: merge threshold; default eps**0.25 of the dtype.
        chunk: seeds per jitted call.
    Returns:
        `AssemblyModes` (host numpy, float64).
    """
    platform = _check_platform(platform)
    dtype = platform.base_points.dtype
    lengths = _lengths_arg(lengths, dtype)
    if platform.base_points.ndim != 2 or lengths.ndim != 1:
        raise ValueError("stewart_assembly_modes: one platform and one (6,) set of lengths "
                         "(vmap stewart_forward_kinematics for batches)")
    key = jax.random.PRNGKey(key) if isinstance(key, int) else key
    b = np.asarray(platform.base_points, np.float64)
    p = np.asarray(platform.platform_points, np.float64)
    L = np.asarray(lengths, np.float64)
    scale = float(L.max())
    half = scale + float(np.linalg.norm(p - p.mean(0), axis=-1).max())
    centre = jnp.asarray(b.mean(0), dtype)
    min_distance = float(jnp.finfo(dtype).eps) ** 0.25 if min_distance is None else min_distance
    eps = float(jnp.finfo(dtype).eps)
    tol = eps**0.75 * scale if tol is None else float(tol)
    chunk = int(min(chunk, num_seeds))
    poses, residuals = [], []
    for start in range(0, int(num_seeds), chunk):
        k = jax.random.fold_in(key, start)
        T0 = se3.sample_uniform(k, (chunk,), dtype, translation_bound=half)
        T0 = T0.at[..., :3, 3].add(centre)
        sol = _multi_seed(platform, lengths, T0, int(iterations), float(damping))
        ok = np.asarray(sol.residual) <= tol
        poses.append(np.asarray(sol.T, np.float64)[ok])
        residuals.append(np.asarray(sol.residual, np.float64)[ok])
    T_all = np.concatenate(poses) if poses else np.zeros((0, 4, 4))
    r_all = np.concatenate(residuals) if residuals else np.zeros((0,))
    order = np.argsort(r_all, kind="stable")
    T_all, r_all = T_all[order], r_all[order]
    kept: list[int] = []
    hits: list[int] = []
    for i in range(len(T_all)):
        if kept:
            dist = _pose_distance(T_all[i : i + 1], T_all[kept], scale)[0]
            j = int(np.argmin(dist))
            if dist[j] < min_distance:
                hits[j] += 1
                continue
        kept.append(i)
        hits.append(1)
    return AssemblyModes(T_all[kept], r_all[kept], np.asarray(hits, np.int64), int(num_seeds),
                         len(T_all))


def stewart_topology() -> tuple[int, tuple[str, ...]]:
    """(links, joints) of a 6-UPS Stewart-Gough platform for `jaxkin.grubler` (mobility 6).

    Links: ground, platform and two per leg (cylinder, piston) = 14; joints per leg: a
    universal joint at the base, the actuated prismatic joint, a spherical joint at the
    platform (MR Example 2.7). grubler(14, 6 x (U, P, S)) = 6 (14 - 1 - 18) + 36 = 6.
    """
    return 14, ("U", "P", "S") * 6


# --------------------------------------------------------------------------------------------
# Delta robot
# --------------------------------------------------------------------------------------------


class DeltaRobot(NamedTuple):
    """Clavel's Delta geometry (a pytree of scalars; lengths in metres).

    Attributes:
        base_radius: R, distance from the base centre to each upper-arm hinge.
        effector_radius: r, distance from the effector centre to each forearm attachment.
        upper_arm: L, hinge-to-elbow length.
        forearm: l, parallelogram (forearm) length.
    """

    base_radius: jax.Array
    effector_radius: jax.Array
    upper_arm: jax.Array
    forearm: jax.Array


class DeltaFK(NamedTuple):
    """Result of `delta_forward_kinematics`.

    Attributes:
        position: (..., 3) effector centre P in the base frame.
        valid: (...,) whether the three spheres meet (the legs can be assembled).
    """

    position: jax.Array
    valid: jax.Array


class DeltaIK(NamedTuple):
    """Result of `delta_inverse_kinematics`.

    Attributes:
        theta: (..., 3) actuator angles (rad; 0 horizontal, positive downwards).
        valid: (..., 3) per arm, whether the position is reachable by that arm.
    """

    theta: jax.Array
    valid: jax.Array


def delta_robot(base_radius: float, effector_radius: float, upper_arm: float, forearm: float,
                dtype=None) -> DeltaRobot:
    """A checked `DeltaRobot` (all lengths positive and finite)."""
    vals = (base_radius, effector_radius, upper_arm, forearm)
    names = ("base_radius", "effector_radius", "upper_arm", "forearm")
    for v, n in zip(vals, names, strict=True):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{n}: expected a positive finite length, got {v}")
    dtype = jnp.result_type(float) if dtype is None else dtype
    return DeltaRobot(*(jnp.asarray(v, dtype) for v in vals))


def _arm_dirs(dtype) -> jax.Array:
    phi = np.deg2rad([0.0, 120.0, 240.0])
    return jnp.asarray(np.stack([np.cos(phi), np.sin(phi), np.zeros(3)], -1), dtype)


def _delta_dtype(delta: DeltaRobot):
    if not isinstance(delta, DeltaRobot):
        raise ValueError(f"delta: expected a DeltaRobot, got {type(delta).__name__}")
    return as_float(delta.base_radius).dtype


def delta_elbows(delta: DeltaRobot, theta: jax.Array) -> jax.Array:
    """Elbow points J_i = (R + L cos theta_i) u_i - L sin theta_i e_z, (..., 3, 3)."""
    dtype = _delta_dtype(delta)
    theta = jnp.asarray(theta, dtype)
    check_trailing(theta, (3,), "theta", "three actuator angles")
    u = _arm_dirs(dtype)
    radial = delta.base_radius + delta.upper_arm * jnp.cos(theta)
    down = -delta.upper_arm * jnp.sin(theta)
    ez = jnp.asarray([0.0, 0.0, 1.0], dtype)
    return radial[..., None] * u + down[..., None] * ez


def _safe_sqrt(x):
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def delta_forward_kinematics(delta: DeltaRobot, theta: jax.Array) -> DeltaFK:
    """Effector position from the three actuator angles (closed form, batched).

    P = O + h n with O the circumcentre of the sphere centres C_i = J_i - r u_i, n the unit
    normal of their triangle pointing down (n_z < 0), h = sqrt(l^2 - rho^2) and rho the
    circumradius (module docstring). Where l < rho (the legs cannot be assembled) h is 0 and
    `valid` is False; where the centres are collinear (a degenerate triangle, not reachable
    for positive lengths and three distinct arm directions) `valid` is False as well.

    Args:
        delta: the geometry.
        theta: (..., 3) actuator angles.
    Returns:
        `DeltaFK` (position (..., 3), valid (...,)).
    """
    dtype = _delta_dtype(delta)
    C = delta_elbows(delta, theta) - delta.effector_radius * _arm_dirs(dtype)
    a = C[..., 1, :] - C[..., 0, :]
    b = C[..., 2, :] - C[..., 0, :]
    axb = jnp.cross(a, b)
    n_sq = jnp.sum(axb * axb, axis=-1)
    degenerate = n_sq <= jnp.finfo(dtype).eps * (jnp.sum(a * a, -1) * jnp.sum(b * b, -1))
    n_sq_safe = jnp.where(degenerate, 1.0, n_sq)
    w = jnp.sum(a * a, -1)[..., None] * b - jnp.sum(b * b, -1)[..., None] * a
    offset = jnp.cross(w, axb) / (2.0 * n_sq_safe[..., None])  # O - C_1
    O = C[..., 0, :] + offset
    rho_sq = jnp.sum(offset * offset, axis=-1)
    h_sq = delta.forearm * delta.forearm - rho_sq
    n = axb / jnp.sqrt(n_sq_safe)[..., None]
    n = jnp.where((n[..., 2] > 0)[..., None], -n, n)
    P = O + _safe_sqrt(h_sq)[..., None] * n
    valid = (h_sq >= 0) & ~degenerate
    return DeltaFK(P, valid)


def delta_inverse_kinematics(delta: DeltaRobot, position: jax.Array) -> DeltaIK:
    """Actuator angles for an effector position (closed form per arm, batched).

    In arm i's frame (x along u_i, z up) the effector attachment is at (x, y, z) =
    (u_i . P + r, w_i . P, P_z) (w_i = e_z x u_i) and the loop equation reads
    a cos theta + b sin theta = c (module docstring); the elbow-out root is
    theta = -atan2(z, x - R) - atan2(sqrt(a^2 + b^2 - c^2), -c). Where a^2 + b^2 < c^2 the arm
    cannot reach: the square root is clipped to 0 (the angle that comes closest) and `valid`
    is False for that arm.

    Args:
        delta: the geometry.
        position: (..., 3) effector centre P in the base frame.
    Returns:
        `DeltaIK` (theta (..., 3) wrapped to (-pi, pi], valid (..., 3)).
    """
    dtype = _delta_dtype(delta)
    P = jnp.asarray(position, dtype)
    check_trailing(P, (3,), "position", "effector centre in the base frame")
    u = _arm_dirs(dtype)
    w = jnp.cross(jnp.asarray([0.0, 0.0, 1.0], dtype), u)
    x = jnp.einsum("...k,ik->...i", P, u) + delta.effector_radius
    y = jnp.einsum("...k,ik->...i", P, w)
    z = jnp.broadcast_to(P[..., 2:3], x.shape)
    L, ell, R = delta.upper_arm, delta.forearm, delta.base_radius
    a = 2.0 * L * (R - x)
    b = 2.0 * L * z
    c = ell * ell - L * L - y * y - z * z - (R - x) ** 2
    disc = a * a + b * b - c * c
    # Elbow direction e = (cos theta, -sin theta) makes the angle gamma with E - B (in the arm
    # plane), cos gamma = -c / sqrt(a^2 + b^2); elbow out is e turned by +gamma from E - B.
    theta = -jnp.arctan2(z, x - R) - jnp.arctan2(_safe_sqrt(disc), -c)
    theta = jnp.arctan2(jnp.sin(theta), jnp.cos(theta))
    return DeltaIK(theta, disc >= 0)


_delta_fk_jit = jax.jit(delta_forward_kinematics)


def delta_workspace(
    delta: DeltaRobot, *, lower: float = -math.pi / 2, upper: float = math.pi / 2,
    samples: int = 200_000, voxel_size: float | None = None, key=0,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Voxel map of the Delta's reachable effector positions from sampled actuator angles.

    Angles are drawn uniformly in [lower, upper]^3, mapped by `delta_forward_kinematics`, and
    the valid positions are binned (the same sampling estimate as
    `jaxkin.workspace.reachability_map`, whose API takes a serial `Robot`).

    Args:
        delta: the geometry.
        lower, upper: actuator-angle limits (rad).
        samples: number of angle triples.
        voxel_size: voxel edge (default: (L + l) / 20).
        key: int seed or PRNG key.
    Returns:
        (counts (nx, ny, nz) int64, origin (3,) lower grid corner, voxel_size).
    """
    dtype = _delta_dtype(delta)
    key = jax.random.PRNGKey(key) if isinstance(key, int) else key
    theta = jax.random.uniform(key, (int(samples), 3), dtype, lower, upper)
    fk = _delta_fk_jit(delta, theta)
    pts = np.asarray(fk.position, np.float64)[np.asarray(fk.valid)]
    if voxel_size is None:
        voxel_size = float(delta.upper_arm + delta.forearm) / 20.0
    if len(pts) == 0:
        return np.zeros((1, 1, 1), np.int64), np.zeros(3), float(voxel_size)
    origin = pts.min(0) - 0.5 * voxel_size
    idx = np.floor((pts - origin) / voxel_size).astype(np.int64)
    shape = tuple(int(s) for s in idx.max(0) + 1)
    counts = np.zeros(shape, np.int64)
    np.add.at(counts, tuple(idx.T), 1)
    return counts, origin, float(voxel_size)


def delta_topology() -> tuple[int, tuple[str, ...]]:
    """(links, joints) of Clavel's Delta for `jaxkin.grubler` (mobility 3).

    Links: ground, effector, three upper arms and six parallelogram rods = 11; joints: three
    actuated revolutes, and per rod a universal joint at the elbow and a spherical joint at
    the effector (the universal joint removes the rod's idle spin about its own axis, which
    two spherical ends would add: MR Example 2.8 counts those and gets 15).
    grubler(11, 3 R + 6 U + 6 S) = 6 (11 - 1 - 15) + 3 + 12 + 18 = 3.
    """
    return 11, ("R",) * 3 + ("U",) * 6 + ("S",) * 6

