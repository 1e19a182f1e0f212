"""Closed-form IK of 7-DOF SRS arms (KUKA LBR iiwa): all solutions for a given arm angle.

Internal to `jaxkin.ik.closed_form` (import the public names from there). An SRS arm has a
spherical shoulder (joints 1-3 meet at S), one elbow joint (4) and a spherical wrist (joints
5-7 meet at W). Its one redundant degree of freedom is the arm angle psi: the rotation of the
arm plane (S, elbow, W) about the shoulder-wrist line, measured from a reference plane. For
each psi the 7 joint values follow in closed form, with 8 solutions (shoulder, elbow and
wrist branches), as in Shimizu et al. (2008):

* the elbow angle from the triangle (S, elbow, W): |W - S|^2 = d_se^2 + d_ew^2 +
  2 d_se d_ew cos theta4;
* the reference configuration: theta3 = 0 and theta1, theta2 placing W (its plane is the
  reference plane);
* R_0_3(psi) = R_psi R_0_3(ref) = A_s sin psi + B_s cos psi + C_s with A_s = [u] R_ref,
  B_s = -[u]^2 R_ref, C_s = u u^T R_ref (u the unit shoulder-wrist direction), and likewise
  R_4_7(psi) = R_3_4^T R_0_3(psi)^T R_0_7 = A_w sin psi + B_w cos psi + C_w;
* theta1..3 and theta5..7 as ZYZ angles of those matrices (`spherical_wrist` on their
  entries), two branches each.

The geometric (canonical) model, at theta = 0 straight up along z with axes z, y, z, y, z,
y, z:

    T(theta) = Rz(t1) Tz(d_bs) Ry(t2) Rz(t3) Tz(d_se) Ry(t4) Rz(t5) Tz(d_ew) Ry(t6) Rz(t7)
               Tz(d_wf).

Singular cases (finite values, finite gradients):

* W on axis 1 (the reference plane is undefined): theta1 = 0 in the reference configuration,
  i.e. the reference plane is the canonical x-z plane;
* elbow stretched (theta4 = 0): the elbow branches coincide (both valid);
* an arm angle where axes 1 and 3 align (theta2 = 0) or 5 and 7 align (theta6 = 0): the
  `spherical_wrist` split (theta1 = 0, theta3 takes the rotation; likewise theta5 = 0);
* W = S (only for d_se = d_ew folded flat): u = z.

Joint limits: `srs_ik` marks the solutions outside them invalid at the given psi;
`srs_arm_angle_intervals` gives, per target and slot, the arm angles where they hold
(Shimizu's section IV boundaries). `srs_model` reads the parameters, base and tool frames and
joint signs from a `Robot` (`jaxkin.robots.iiwa14()`, or a URDF of the same arm), and
`jaxkin.analytic_ik(robot, target, arm_angle=psi)` solves in the robot's q.

References:
    M. Shimizu, H. Kakuya, W.-K. Yoon, K. Kitagaki, K. Kosuge, "Analytical inverse
    kinematic computation for 7-DOF redundant manipulators with joint limits and its
    application to redundancy resolution", IEEE Trans. Robotics 24(5), 1131-1142, 2008.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.ik.closed_form.chain import chain_fk, concrete
from jaxkin.ik.closed_form.solvers import (
    AnalyticIKSolutions,
    apply_limits,
    check_target,
    spherical_wrist,
)
from jaxkin.lie import host
from jaxkin.lie._numerics import PI, atan2, safe_sqrt, wrap_angle

__all__ = [
    "SRS_BRANCHES",
    "ArmAngleIntervals",
    "SRSModel",
    "SRSParameters",
    "srs_analytic_ik",
    "srs_arm_angle",
    "srs_arm_angle_intervals",
    "srs_ik",
    "srs_model",
]


class SRSParameters(NamedTuple):
    """Geometry of an SRS 7-DOF arm in its canonical frame (see the module docstring).

    Joint values follow the robot's convention through ``q_i = (theta_i + offsets_i) *
    sign_corrections_i`` (as `OPWParameters`). The bundled `jaxkin.robots.iiwa14()` is
    d_bs = 0.36, d_se = 0.42, d_ew = 0.4, d_wf = 0.126 with joint 4 reversed
    (sign_corrections = (1, 1, 1, -1, 1, 1, 1)).

    Attributes:
        d_bs: base to shoulder (height of S above the base frame, along axis 1).
        d_se: shoulder to elbow (upper arm), > 0.
        d_ew: elbow to wrist (forearm), > 0.
        d_wf: wrist centre to flange, along axis 7.
        offsets, sign_corrections: (7,) per-joint mapping to the robot's q.
    """

    d_bs: float
    d_se: float
    d_ew: float
    d_wf: float
    offsets: tuple = (0.0,) * 7
    sign_corrections: tuple = (1.0,) * 7


SRS_BRANCHES = tuple(
    f"shoulder_{s}-elbow_{e}-wrist_{w}"
    for s in ("pos", "neg") for e in ("pos", "neg") for w in ("pos", "neg")
)  # fmt: skip
"""Solution slots of `srs_ik`: slot = 4 * shoulder + 2 * elbow + wrist.

Signs of the geometric angles theta2 (shoulder), theta4 (elbow) and theta6 (wrist): "pos"
is >= 0, "neg" <= 0; the "neg" shoulder and wrist are the ZYZ twins (t + pi, -t, t' + pi).
The arm angle rotates each elbow branch's own reference configuration (theta3 = 0), so at
the same psi the two elbow branches put the elbow on opposite sides of the shoulder-wrist
line. `sign_corrections` may flip the robot's q (the iiwa's q4 is -theta4).
"""


def _eps(dtype) -> float:
    return float(jnp.finfo(dtype).eps)


def _leaf(v, dtype):
    return jnp.asarray(v, dtype=dtype)


def _mat(rows):
    """(..., 3, 3) from nested rows of broadcastable (...) arrays."""
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for r in rows for x in r))
    return jnp.stack([jnp.stack([jnp.broadcast_to(x, shape) for x in r], -1) for r in rows], -2)


def _mm(A, B):
    return jnp.einsum("...ij,...jk->...ik", A, B)


def _mtm(A, B):
    return jnp.einsum("...ji,...jk->...ik", A, B)


def _reference(x, s4, c4, P: SRSParameters, dtype):
    """Reference shoulder R_0_3 (theta3 = 0) placing the wrist at S + x, and u = x / |x|.

    x: 3 arrays (...); s4, c4: sine and cosine of theta4, broadcastable with x. With theta3
    = 0, W - S = Rz(t1) Ry(t2) v, v = (d_ew s4, 0, d_se + d_ew c4): t1 = atan2(x_y, x_x)
    (0 where W is on axis 1) and t2 = atan2(h, x_z) - atan2(v_x, v_z), h = x . (c1, s1, 0).
    Returns (R_ref (..., 3, 3), u (..., 3)).
    """
    tiny = _eps(dtype) ** 2
    d_se, d_ew = _leaf(P.d_se, dtype), _leaf(P.d_ew, dtype)
    x0, x1, x2 = x
    rho2 = x0 * x0 + x1 * x1
    on_axis = rho2 < tiny
    rho = jnp.sqrt(jnp.where(on_axis, jnp.ones_like(rho2), rho2))
    c1 = jnp.where(on_axis, jnp.ones_like(rho), x0 / rho)
    s1 = jnp.where(on_axis, jnp.zeros_like(rho), x1 / rho)
    h = x0 * c1 + x1 * s1
    vx, vz = d_ew * s4, d_se + d_ew * c4
    t2 = _safe_atan2(h, x2, tiny) - _safe_atan2(vx, vz, tiny)
    c2, s2 = jnp.cos(t2), jnp.sin(t2)
    zero = jnp.zeros_like(c2)
    R_ref = _mat([[c1 * c2, -s1 + zero, c1 * s2], [s1 * c2, c1 + zero, s1 * s2], [-s2, zero, c2]])
    L2 = rho2 + x2 * x2
    at_s = L2 < tiny
    inv_L = 1.0 / jnp.sqrt(jnp.where(at_s, jnp.ones_like(L2), L2))
    u = jnp.stack([jnp.where(at_s, 0.0, x0 * inv_L), jnp.where(at_s, 0.0, x1 * inv_L),
                   jnp.where(at_s, 1.0, x2 * inv_L)], -1)  # fmt: skip
    return R_ref, u


def _safe_atan2(y, x, tiny: float):
    """atan2(y, x), 0 with zero gradient where x^2 + y^2 < tiny (double where)."""
    small = x * x + y * y < tiny
    ys = jnp.where(small, jnp.zeros_like(y), y)
    xs = jnp.where(small, jnp.ones_like(x), x)
    return jnp.where(small, jnp.zeros_like(y), atan2(ys, xs))


def _hat(u):
    z = jnp.zeros_like(u[..., 0])
    return _mat([[z, -u[..., 2], u[..., 1]], [u[..., 2], z, -u[..., 0]],
                 [-u[..., 1], u[..., 0], z]])  # fmt: skip


def _ry(c, s):
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return _mat([[c, z, s], [z, o, z], [-s, z, c]])


def _theta(params: SRSParameters, q, dtype):
    sgn = jnp.asarray(params.sign_corrections, dtype)
    off = jnp.asarray(params.offsets, dtype)
    return q * sgn - off


def srs_ik(
    params: SRSParameters, target: jax.Array, arm_angle, *, lower=None, upper=None
) -> AnalyticIKSolutions:
    """All 8 IK solutions of an SRS 7-DOF arm at the given arm angle(s) (Shimizu 2008).

    See the module docstring for the method and the singular cases. The arm angle is the
    one of `srs_arm_angle`: ``srs_ik(P, fk(q), srs_arm_angle(P, q))`` contains q.

    Batching: `arm_angle` broadcasts NumPy-style against the target's leading axes. To sweep
    K arm angles per target, pass ``target[..., None, :, :]`` (..., 1, 4, 4) with
    `arm_angle` (..., K): q comes back (..., K, 8, 7). The part that depends on the target
    alone (elbow, reference plane, A, B, C) is computed once per target.

    Args:
        params: `SRSParameters` (floats or arrays; differentiable leaves).
        target: (..., 4, 4) flange poses in the canonical base frame.
        arm_angle: (...) arm angles psi in radians (cast to the target's dtype).
        lower, upper: optional (7,) joint limits in the q convention; solutions outside
            become invalid after moving angles by +-2 pi into them where possible
            (keyword-only).
    Returns:
        `AnalyticIKSolutions`: q (*batch, 8, 7) in `SRS_BRANCHES` order, wrapped to
        (-pi, pi] (then into the limits), valid (*batch, 8): the target is within reach
        (|cos theta4| <= 1) and, with limits, the solution respects them.
    Raises:
        ValueError: on a target that is not (..., 4, 4) floats.
    """
    target = check_target(target, "srs_ik")
    dtype = target.dtype
    psi = jnp.asarray(arm_angle)
    if not (jnp.issubdtype(psi.dtype, jnp.floating) or jnp.issubdtype(psi.dtype, jnp.integer)):
        raise ValueError(f"srs_ik: arm_angle must be real, got dtype {psi.dtype}")
    psi = psi.astype(dtype)
    limits = None
    if lower is not None or upper is not None:
        lo = np.full(7, -np.inf) if lower is None else lower
        hi = np.full(7, np.inf) if upper is None else upper
        limits = (jnp.asarray(lo, dtype), jnp.asarray(hi, dtype))
    return _srs_ik(params, target, psi, limits)


@jax.jit
def _srs_ik(params: SRSParameters, target, psi, limits) -> AnalyticIKSolutions:
    """The body of `srs_ik`, compiled once per shape and dtype (so an eager call is one
    compilation, not one per operation); limits None or (lower, upper)."""
    dtype = target.dtype
    t4, (A_s, B_s, C_s), (A_w, B_w, C_w), ok = _srs_coefficients(params, target)
    sp, cp = jnp.sin(psi)[..., None, None, None], jnp.cos(psi)[..., None, None, None]
    R03 = A_s * sp + B_s * cp + C_s  # (*batch, 2, 3, 3)
    R47 = A_w * sp + B_w * cp + C_w
    eye = jnp.eye(3, dtype=dtype)
    shoulder = spherical_wrist(eye, R03)  # (*batch, elbow 2, shoulder 2, 3)
    wrist = spherical_wrist(eye, R47)  # (*batch, elbow 2, wrist 2, 3)
    batch = shoulder.shape[:-3]
    full = (*batch, 2, 2, 2)  # (elbow, shoulder, wrist)
    sh = jnp.broadcast_to(shoulder[..., :, :, None, :], (*full, 3))
    wr = jnp.broadcast_to(wrist[..., :, None, :, :], (*full, 3))
    el = jnp.broadcast_to(t4[..., :, None, None, None], (*full, 1))
    theta = jnp.concatenate([sh, el, wr], -1)
    theta = jnp.swapaxes(theta, -4, -3).reshape(*batch, 8, 7)  # slot = 4 s + 2 e + w
    off = jnp.asarray(params.offsets, dtype)
    sgn = jnp.asarray(params.sign_corrections, dtype)
    q = wrap_angle((theta + off) * sgn)
    valid = jnp.broadcast_to(ok[..., None], (*batch, 8))
    if limits is not None:
        q, valid = apply_limits(q, valid, *limits, (True,) * 7)
    return AnalyticIKSolutions(q, valid)


def _srs_coefficients(params: SRSParameters, target):
    """What depends on the target alone, per elbow branch (a trailing axis of 2).

    Returns theta4 (..., 2), the shoulder and wrist coefficient matrices (A, B, C), each
    (..., 2, 3, 3), with R_0_3(psi) = A_s sin psi + B_s cos psi + C_s and likewise R_4_7, and
    the reachability mask (...).
    """
    dtype = target.dtype
    eps = _eps(dtype)
    d_bs, d_se, d_ew, d_wf = (_leaf(v, dtype) for v in params[:4])
    R7 = target[..., :3, :3]
    p = target[..., :3, 3]
    x = (p[..., 0] - d_wf * R7[..., 0, 2], p[..., 1] - d_wf * R7[..., 1, 2],
         p[..., 2] - d_wf * R7[..., 2, 2] - d_bs)  # fmt: skip
    L2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    c4 = (L2 - d_se * d_se - d_ew * d_ew) / (2.0 * d_se * d_ew)
    ok = jnp.abs(c4) <= 1.0 + 1e3 * eps
    c4 = jnp.clip(c4, -1.0, 1.0)
    s4 = safe_sqrt(1.0 - c4 * c4)
    # Elbow branches along a trailing axis: (...) -> (..., 2).
    s4 = jnp.stack([s4, -s4], -1)
    c4 = c4[..., None]
    t4 = atan2(s4, c4)
    R_ref, u = _reference(tuple(xi[..., None] for xi in x), s4, c4, params, dtype)
    K = _hat(u)
    A_s = _mm(K, R_ref)
    B_s = -_mm(K, A_s)
    C_s = R_ref - B_s  # u u^T R_ref = (I + K^2) R_ref
    R34 = _ry(c4, s4)
    R7e = R7[..., None, :, :]
    # R_4_7 = R_3_4^T R_0_3^T R_0_7, linear in (sin psi, cos psi) like R_0_3.
    A_w, B_w, C_w = (_mtm(R34, _mtm(M, R7e)) for M in (A_s, B_s, C_s))
    return t4, (A_s, B_s, C_s), (A_w, B_w, C_w), ok


def srs_arm_angle(params, q: jax.Array) -> jax.Array:
    """The arm angle psi of configurations q (the inverse of `srs_ik`'s parameterisation).

    With W - S and theta4 from q, R_ref is the reference shoulder (theta3 = 0) of the same
    elbow branch; R_psi = R_0_3(q) R_ref^T is a rotation about u = (W - S) / |W - S| and
    psi = atan2(u . vee(R_psi - R_psi^T) / 2, (tr R_psi - 1) / 2), defined also with the
    elbow stretched (the whole shoulder frame turns about u).

    Args:
        params: `SRSParameters` or an `SRSModel` (its params are used; base and tool do not
            change psi).
        q: (..., 7) joint values in the q convention.
    Returns:
        (...) arm angles in (-pi, pi], q's dtype.
    Raises:
        ValueError: if q is not (..., 7).
    """
    if isinstance(params, SRSModel):
        params = params.params
    q = jnp.asarray(q)
    if q.ndim < 1 or q.shape[-1] != 7:
        raise ValueError(f"srs_arm_angle: q: expected (..., 7) for 7 joints, got {q.shape}")
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.result_type(float))
    return _srs_arm_angle(params, q)


@jax.jit
def _srs_arm_angle(params: SRSParameters, q):
    dtype = q.dtype
    t = _theta(params, q, dtype)
    d_se, d_ew = _leaf(params.d_se, dtype), _leaf(params.d_ew, dtype)
    c1, s1, c2, s2, c3, s3 = (f(t[..., i]) for i in range(3) for f in (jnp.cos, jnp.sin))
    c4, s4 = jnp.cos(t[..., 3]), jnp.sin(t[..., 3])
    R03 = _mat([
        [c1 * c2 * c3 - s1 * s3, -c1 * c2 * s3 - s1 * c3, c1 * s2],
        [s1 * c2 * c3 + c1 * s3, -s1 * c2 * s3 + c1 * c3, s1 * s2],
        [-s2 * c3, s2 * s3, c2],
    ])  # fmt: skip
    v = jnp.stack([d_ew * s4, jnp.zeros_like(s4), d_se + d_ew * c4], -1)
    x = jnp.einsum("...ij,...j->...i", R03, v)
    R_ref, u = _reference((x[..., 0], x[..., 1], x[..., 2]), s4, c4, params, dtype)
    Rp = jnp.einsum("...ij,...kj->...ik", R03, R_ref)
    w = jnp.stack([Rp[..., 2, 1] - Rp[..., 1, 2], Rp[..., 0, 2] - Rp[..., 2, 0],
                   Rp[..., 1, 0] - Rp[..., 0, 1]], -1)  # fmt: skip
    sin_psi = 0.5 * jnp.sum(u * w, -1)
    cos_psi = 0.5 * (Rp[..., 0, 0] + Rp[..., 1, 1] + Rp[..., 2, 2] - 1.0)
    return atan2(sin_psi, cos_psi)


# ---- feasible arm angles under joint limits (Shimizu et al. 2008, section IV) -----------------


class ArmAngleIntervals(NamedTuple):
    """The arm angles at which each solution slot respects the joint limits.

    Sub-interval i is [edges[..., i], edges[..., i + 1]]; ``feasible[..., i, k]`` says whether
    slot k (`SRS_BRANCHES`) is valid (reachable and within limits) on all of it. Edges that
    are not boundaries of anything leave empty or redundant sub-intervals; adjacent feasible
    sub-intervals join into one interval.

    Attributes:
        edges: (..., N + 1) sorted arm angles from -pi to pi (N = 57).
        feasible: (..., N, 8) bool.
    """

    edges: jax.Array
    feasible: jax.Array


# (matrix, numerator entry, denominator entry, denominator sign) of the "tan type" joints
# theta = atan2(num, den) of the shoulder (0) and wrist (1) ZYZ angles, and the entry of the
# "cos type" joints cos theta = entry.
_TAN_JOINTS = ((0, 0, (1, 2), (0, 2), 1.0), (2, 0, (2, 1), (2, 0), -1.0),
               (4, 1, (1, 2), (0, 2), 1.0), (6, 1, (2, 1), (2, 0), -1.0))  # fmt: skip
_COS_JOINTS = ((1, 0, (2, 2)), (5, 1, (2, 2)))


def _sincos_roots(a, b, c, tiny: float):
    """Both psi in (-pi, pi] with a sin psi + b cos psi + c = 0, and whether they exist."""
    r2 = a * a + b * b
    exists = (c * c <= r2) & (r2 > tiny)
    r = jnp.sqrt(jnp.where(r2 > tiny, r2, jnp.ones_like(r2)))
    delta = atan2(a, b)  # a = r sin delta, b = r cos delta: r cos(psi - delta) = -c
    cosv = jnp.clip(-c / r, -1.0, 1.0)
    d = atan2(safe_sqrt(1.0 - cosv * cosv), cosv)
    return exists, wrap_angle(delta + d), wrap_angle(delta - d)


def srs_arm_angle_intervals(params, target: jax.Array, lower=None, upper=None):
    """The feasible arm angles of each solution slot under joint limits, for each target.

    Shimizu et al. (2008, section IV): along psi every joint is of one of two kinds, theta =
    atan2(a_n sin psi + b_n cos psi + c_n, a_d sin psi + b_d cos psi + c_d) (joints 1, 3, 5,
    7) or cos theta = a sin psi + b cos psi + c (joints 2, 6), with a, b, c entries of the
    A, B, C matrices of `srs_ik`; theta4 does not depend on psi. A joint reaches its limit
    phi where tan phi (den) = (num), respectively cos phi = a sin psi + b cos psi + c: each
    an equation alpha sin psi + beta cos psi + gamma = 0 with up to two roots, solved here
    in closed form for every joint, limit and elbow branch. With the stationary points of the
    cos-type joints (where theta2 or theta6 can touch 0 and the ZYZ split jumps) they cut
    [-pi, pi] into sub-intervals on which no slot's validity changes; each sub-interval is
    then classified by `srs_ik` at its midpoint.

    Args:
        params: `SRSParameters` (target in the canonical base frame), or an `SRSModel` (target
            in the robot's root frame; its limits are the default).
        target: (..., 4, 4) flange (or link) poses.
        lower, upper: (7,) joint limits in the q convention (required with `SRSParameters`;
            infinite entries put no bound).
    Returns:
        `ArmAngleIntervals` with edges (..., 58) and feasible (..., 57, 8).
    Raises:
        ValueError: on a bad target, or missing limits.
    """
    target = check_target(target, "srs_arm_angle_intervals")
    dtype = target.dtype
    if isinstance(params, SRSModel):
        model = params
        lower = model.lower if lower is None else lower
        upper = model.upper if upper is None else upper
        if not np.array_equal(model.base, np.eye(4)):
            target = jnp.asarray(host.inverse(model.base), dtype) @ target
        if not np.array_equal(model.tool, np.eye(4)):
            target = target @ jnp.asarray(host.inverse(model.tool), dtype)
        params = model.params
    if lower is None or upper is None:
        raise ValueError("srs_arm_angle_intervals: lower and upper joint limits are required")
    lo, hi = (jnp.asarray(np.broadcast_to(np.asarray(v, np.float64), (7,)), dtype)
              for v in (lower, upper))  # fmt: skip
    return _intervals(params, target, lo, hi)


@jax.jit
def _intervals(params: SRSParameters, target, lower, upper) -> ArmAngleIntervals:
    dtype = target.dtype
    tiny = _eps(dtype) ** 2
    _, shoulder, wrist, _ = _srs_coefficients(params, target)
    sgn = jnp.asarray(params.sign_corrections, dtype)
    off = jnp.asarray(params.offsets, dtype)
    lim = jnp.stack([lower, upper])  # (2, 7)
    finite = jnp.isfinite(lim)
    phi = jnp.where(finite, lim, 0.0) * sgn - off  # the limits as geometric angles
    mats = (shoulder, wrist)
    minus_pi = jnp.asarray(-PI, dtype)
    cuts = []

    def entry(m, ij):  # (a, b, c) of one entry, (..., elbow 2, 1) against limits (2,)
        return tuple(M[..., ij[0], ij[1]][..., None] for M in mats[m])

    def add(ok, r1, r2):
        cuts.extend([jnp.where(ok, r1, minus_pi), jnp.where(ok, r2, minus_pi)])

    for j, m, num, den, ds in _TAN_JOINTS:
        sp, cp = jnp.sin(phi[:, j]), jnp.cos(phi[:, j])
        (an, bn, cn), (ad, bd, cd) = entry(m, num), entry(m, den)
        ex, r1, r2 = _sincos_roots(sp * ds * ad - cp * an, sp * ds * bd - cp * bn,
                                   sp * ds * cd - cp * cn, tiny)  # fmt: skip
        add(ex & finite[:, j], r1, r2)
    for j, m, ij in _COS_JOINTS:
        a, b, c = entry(m, ij)
        ex, r1, r2 = _sincos_roots(a, b, c - jnp.cos(phi[:, j]), tiny)
        add(ex & finite[:, j], r1, r2)
        delta = atan2(a[..., 0], b[..., 0])  # stationary points of a sin + b cos
        cuts.extend([delta, wrap_angle(delta + PI)])
    batch = target.shape[:-2]
    flat = [jnp.broadcast_to(c, (*batch, *c.shape[len(batch):])).reshape(*batch, -1)
            for c in cuts]  # fmt: skip
    ends = jnp.full((*batch, 1), PI, dtype)
    edges = jnp.sort(jnp.concatenate([-ends, *flat, ends], -1), axis=-1)
    mids = 0.5 * (edges[..., :-1] + edges[..., 1:])
    sol = _srs_ik(params, target[..., None, :, :], mids, (lower, upper))
    return ArmAngleIntervals(edges, sol.valid)


# ---- reading the parameters from a Robot -----------------------------------------------------


class SRSModel(NamedTuple):
    """How a `Robot`'s chain maps onto `srs_ik` (host-side constants).

    ``T_root_link(q) = base @ T_srs(theta(q)) @ tool``, theta from q by `params`' signs and
    offsets.

    Attributes:
        params: `SRSParameters` (floats).
        base: (4, 4) pose of the canonical base frame in the robot's root frame.
        tool: (4, 4) pose of the robot's link in the canonical flange frame.
        lower, upper: (7,) robot joint limits.
        link: the robot link the solutions place at the target.
    """

    params: SRSParameters
    base: np.ndarray
    tool: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    link: str


def _np(x) -> np.ndarray:
    return concrete(x, "srs_model")


def _host_chain(robot, link: str, motion) -> tuple[np.ndarray, list[np.ndarray], list[int]]:
    """Host float64 FK to `link` with joint motions `motion` (7,), root first
    (`chain.chain_fk`, revolute joints only)."""
    return chain_fk(robot, link, motion, who="srs_model", prismatic=False)


def _srs_fk_np(P: SRSParameters, theta) -> np.ndarray:
    """Canonical SRS FK (host, float64) at geometric angles theta (7,)."""
    t = theta
    rz, ry, tz = host.rot_z, host.rot_y, lambda d: host.trans(0.0, 0.0, d)
    return (rz(t[0]) @ tz(P.d_bs) @ ry(t[1]) @ rz(t[2]) @ tz(P.d_se) @ ry(t[3]) @ rz(t[4])
            @ tz(P.d_ew) @ ry(t[5]) @ rz(t[6]) @ tz(P.d_wf))  # fmt: skip


def _line_point(p, w, o, z, tol, what):
    """Point of line (p, w) on the line (o, z); ValueError if they do not meet."""
    n = np.cross(w, z)
    nn = n @ n
    if nn < 1e-18:
        raise ValueError(f"srs: {what} is parallel to axis 1 at the zero pose")
    d = o - p
    s = np.cross(d, z) @ n / nn
    t = np.cross(d, w) @ n / nn
    a, b = p + s * w, o + t * z
    if np.linalg.norm(a - b) > tol:
        raise ValueError(f"srs: {what} does not meet axis 1 at the zero pose")
    return b


_CACHE: dict = {}


def srs_model(robot, link: str | None = None) -> SRSModel:
    """Map `robot`'s 7-joint chain to `link` onto `srs_ik`, checked by FK.

    At zero joint motion the arm must stand stretched: axes 1, 3, 5, 7 on one line, axes 2,
    4, 6 parallel and perpendicular to it, meeting it at the shoulder, elbow and wrist
    (the KUKA iiwa's zero pose, in the bundled modified-DH `jaxkin.robots.iiwa14()` as in
    KUKA's URDFs). From the world axes at that pose come the canonical base frame (origin
    on axis 1 level with the root, z along the arm, y along axis 2), the lengths, the joint
    signs (axis . canonical axis = +-1) and the tool transform; the mapping is then checked
    on 8 random configurations (host-side, float64, to 1e-9 for float64 robots and 64 eps
    for float32 ones). Cached per robot object and link.

    Args:
        robot: a `Robot` with concrete leaves and 7 revolute joints above `link`.
        link: the end-effector link (default `Robot.tip_link`), after the last joint by
            fixed joints only.
    Returns:
        `SRSModel`.
    Raises:
        ValueError: if the chain is not an SRS arm (saying which condition failed).
        KeyError: for an unknown link.
    """
    link = robot.tip_link if link is None else robot.link_names[robot.link_index(link)]
    key = (id(robot), link)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is robot:
        return hit[1]
    model = _build(robot, link)
    _CACHE[key] = (weakref.ref(robot), model)
    return model


def _build(robot, link: str) -> SRSModel:
    _np(robot.T_parent_joint)
    name = f"srs_model: robot {robot.name!r} at link {link!r}"
    off_all = _np(robot.q_offset)
    _, _, joints = _host_chain(robot, link, np.zeros(0))
    if len(joints) != 7 or robot.num_joints != 7:
        raise ValueError(f"{name}: has {len(joints)} moving joints and {robot.num_joints} "
                         "coordinates; an SRS arm needs 7")  # fmt: skip
    if [robot.joints[j].q_index[0] for j in joints] != list(range(7)):
        raise ValueError(f"{name}: q must be ordered along the chain")
    T0, frames, _ = _host_chain(robot, link, np.zeros(7))
    ax = _np(robot.axis)
    w = np.stack([F[:3, :3] @ ax[j] for F, j in zip(frames, joints, strict=True)])
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    pts = np.stack([F[:3, 3] for F in frames])
    # 1e-9 for float64 geometry; a float32 robot (a URDF loaded without x64) carries its
    # rpy rotations to ~1e-7 only.
    tol = max(1e-9, 64 * float(jnp.finfo(robot.T_parent_joint.dtype).eps))
    o, z = pts[0], w[0]
    for i in (2, 4, 6):
        dist = np.linalg.norm(np.cross(pts[i] - o, z))
        if np.linalg.norm(np.cross(w[i], z)) > tol or dist > tol:
            raise ValueError(f"{name}: axis {i + 1} is not on axis 1's line at the zero pose")
    try:
        S, E, W = (_line_point(pts[i], w[i], o, z, tol, f"axis {i + 1}") for i in (1, 3, 5))
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None
    if np.linalg.norm(W - S) < 1e-9:
        raise ValueError(f"{name}: the wrist centre is on the shoulder at the zero pose")
    z = (W - S) / np.linalg.norm(W - S)  # the arm points along +z at theta = 0
    y = w[1] - (w[1] @ z) * z
    if np.linalg.norm(y) < 1 - tol or any(np.linalg.norm(np.cross(w[i], w[1])) > tol
                                           for i in (3, 5)):  # fmt: skip
        raise ValueError(f"{name}: axes 2, 4, 6 must be parallel and perpendicular to axis 1")
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    origin = o + (-o @ z) * z  # on axis 1, level with the root frame's origin
    base = np.eye(4)
    base[:3, :3] = np.stack([x, y, z], axis=1)
    base[:3, 3] = origin
    d_bs, d_se, d_ew = float((S - origin) @ z), float((E - S) @ z), float((W - E) @ z)
    d_wf = float((T0[:3, 3] - W) @ z)
    if min(d_se, d_ew) < 1e-9:
        raise ValueError(f"{name}: needs the elbow between shoulder and wrist at the zero pose")
    dirs = [z, y, z, y, z, y, z]
    dots = np.array([w[i] @ dirs[i] for i in range(7)])
    sign = np.sign(dots)
    off = off_all[joints]
    # The robot's motion is q + q_offset = sign * theta, so q = (theta - sign * off) * sign.
    params = SRSParameters(d_bs=d_bs, d_se=d_se, d_ew=d_ew, d_wf=d_wf,
                           offsets=tuple(float(v) + 0.0 for v in -sign * off),
                           sign_corrections=tuple(float(s) for s in sign))  # fmt: skip
    tool = host.inverse(base @ _srs_fk_np(params, np.zeros(7))) @ T0
    lower, upper = _np(robot.lower), _np(robot.upper)
    model = SRSModel(params, base, tool, lower, upper, link)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(lower), lower, -np.pi)
    hi = np.where(np.isfinite(upper), upper, np.pi)
    err = 0.0
    for q in rng.uniform(lo, hi, size=(8, 7)):
        T, _, _ = _host_chain(robot, link, q + off)
        theta = q * sign - np.asarray(params.offsets)
        err = max(err, float(np.max(np.abs(base @ _srs_fk_np(params, theta) @ tool - T))))
    if err > tol:
        raise ValueError(f"{name}: FK check of the SRS mapping failed (error {err:.2e})")
    return model


def srs_analytic_ik(
    robot, target: jax.Array, arm_angle, link: str | None = None, *, within_limits: bool = True
) -> AnalyticIKSolutions:
    """`srs_ik` on a `Robot` (what `jaxkin.analytic_ik(robot, target, arm_angle=psi)` runs).

    Args:
        robot: a 7-DOF SRS robot (`srs_model` must accept it).
        target: (..., 4, 4) poses of `link` in the robot's root frame.
        arm_angle: (...) arm angles (`srs_arm_angle`), broadcasting against the target's
            leading axes (see `srs_ik` for sweeps).
        link: end-effector link (default `Robot.tip_link`).
        within_limits: mark solutions outside the robot's limits invalid (keyword-only).
    Returns:
        `AnalyticIKSolutions`: q (*batch, 8, 7) in the robot's q, `SRS_BRANCHES` order.
    Raises:
        ValueError: arm_angle missing, bad target, or not an SRS robot.
    """
    target = check_target(target, "analytic_ik")
    if arm_angle is None:
        raise ValueError(
            f"analytic_ik: robot {robot.name!r} has 7 joints and the 6-DOF closed-form solvers "
            "need 6; for a 7-DOF SRS arm (KUKA iiwa) pass arm_angle= (see "
            "jaxkin.analytic.srs_arm_angle)"
        )
    model = srs_model(robot, link)
    dtype = target.dtype
    T = target
    if not np.array_equal(model.base, np.eye(4)):
        T = jnp.asarray(host.inverse(model.base), dtype) @ T
    if not np.array_equal(model.tool, np.eye(4)):
        T = T @ jnp.asarray(host.inverse(model.tool), dtype)
    lo, hi = (model.lower, model.upper) if within_limits else (None, None)
    return srs_ik(model.params, T, arm_angle, lower=lo, upper=hi)
