"""Closed-form inverse kinematics: every solution of 6-DOF arms with a known structure.

Each solver maps targets T_base_tool (..., 4, 4) to all its closed-form solutions at once:

* `q`: (..., n_solutions, 6) joint values, revolute angles wrapped to (-pi, pi] (then moved
  by +-2 pi into the joint limits where only that representative satisfies them);
* `valid`: (..., n_solutions) bool: the branch exists (the target is reachable on it) and,
  when limits are given, lies within them.

Invalid branches still hold finite numbers (clipped square roots and arccosines, double
`where` guards), so a batch never carries NaN and gradients through the valid branches stay
finite. Solution slots are fixed: slot k is always the branch named ``*_BRANCHES[k]``.

============================  =====  ==========================================================
solver                        sols   structure
============================  =====  ==========================================================
`opw_ik` (`OPWParameters`)    8      ortho-parallel basis + spherical wrist (Brandstötter 2014)
`puma_ik` (`PumaParameters`)  8      PUMA-type standard DH, a special case of OPW
`stanford_ik`                 4      RRP + spherical wrist (Stanford arm), d3 >= 0
`ur_ik` (`URParameters`)      8      three parallel axes, non-spherical wrist (UR family)
`spherical_wrist`             2      the ZYZ wrist of frames 3 -> 6, reused by the first three
`analytic_ik(robot, ...)`     -      the bundled ur5 / puma560 / stanford_arm (or any robot
                                     with one of these structures): frames, offsets and signs
                                     mapped from the model itself and checked by FK
============================  =====  ==========================================================

Decoupling (Handbook of Robotics, 2nd ed., section 1.7.1; MR section 6.1): for a spherical
wrist the wrist centre p_c = p - c4 * z_tool depends on the first three joints only, so they
follow from p_c (position IK, up to 4 solutions) and the last three from
R_3_6 = R_0_3^T R_0_6 (orientation IK, 2 solutions each).

Singular cases (documented splits, never NaN):

* wrist singular (theta5 = 0 or pi; axes 4 and 6 aligned): theta4 = 0 on the "noflip" branch
  (theta4 = pi on "flip") and theta6 takes the whole rotation about the aligned axis;
* UR wrist singular (sin theta5 = 0; axes 2, 3, 4, 6 parallel): theta6 = 0, and theta2..4
  solve the remaining planar problem;
* wrist centre on axis 1 (shoulder singular, b = 0): theta1 = 0 for the first shoulder branch;
* arm fully stretched or folded: the two elbow branches coincide (both valid).

References:
    Lynch & Park, Modern Robotics (2017), section 6.1. Siciliano & Khatib (eds.), Springer
    Handbook of Robotics, 2nd ed. (2016), ch. 1 section 1.7.1 and Tables 1.9-1.10.
    M. Brandstötter, A. Angerer, M. Hofbaur, "An analytical solution of the inverse
    kinematics problem of industrial serial manipulators with an ortho-parallel basis and a
    spherical wrist", Austrian Robotics Workshop 2014. K. P. Hawkins, "Analytic inverse
    kinematics for the Universal Robots UR-5/UR-10 arms", Georgia Tech tech. report, 2013.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import host
from jaxkin.lie._numerics import PI, TWO_PI, atan2, safe_sqrt, wrap_angle

__all__ = [
    "ABB_IRB2400_10",
    "KUKA_KR6_R700_SIXX",
    "OPW_BRANCHES",
    "PUMA_BRANCHES",
    "STANFORD_BRANCHES",
    "UR_BRANCHES",
    "UR5_PARAMETERS",
    "AnalyticIKSolutions",
    "AnalyticModel",
    "OPWParameters",
    "PumaParameters",
    "StanfordParameters",
    "URParameters",
    "analytic_ik",
    "analytic_model",
    "opw_ik",
    "puma_ik",
    "spherical_wrist",
    "stanford_ik",
    "ur_ik",
]

# ---- result and parameter containers -------------------------------------------------------


class AnalyticIKSolutions(NamedTuple):
    """All closed-form solutions of a batch of targets.

    Attributes:
        q: (..., n_solutions, num_joints) joint values in the solver's (or robot's) q
            convention; finite everywhere, also in invalid slots.
        valid: (..., n_solutions) bool: the branch reaches the target (and respects the
            joint limits where they were applied).
    """

    q: jax.Array
    valid: jax.Array


class OPWParameters(NamedTuple):
    """Geometry of an ortho-parallel 6R arm with a spherical wrist (Brandstötter et al. 2014).

    In the paper's zero pose every link points straight up (z): joint 1 turns about z;
    joint 2 (about y) sits at (a1, b, c1); the upper arm c2 runs along z to joint 3 (about
    y); the forearm reaches the wrist centre by a2 along x and c3 along z; joints 4 (z),
    5 (y), 6 (z) meet at the wrist centre and the flange lies c4 further along z:

        T(theta) = Rz(t1) T(a1, b, c1) Ry(t2) T(0, 0, c2) Ry(t3) T(a2, 0, c3)
                   Rz(t4) Ry(t5) Rz(t6) T(0, 0, c4).

    Joint values follow the robot's convention through ``q_i = (theta_i + offsets_i) *
    sign_corrections_i`` (so ``theta_i = q_i * sign_corrections_i - offsets_i``), as in
    the opw_kinematics library. Every field is a float leaf, so the parameters are
    differentiable (`jax.grad` with respect to an `OPWParameters` works).
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    offsets: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    sign_corrections: tuple = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)


# Published OPW sets: the opw_kinematics library's parameter examples
# (github.com/Jmeyer1292/opw_kinematics, include/opw_kinematics/opw_parameters_examples.h),
# taken from the manufacturers' data sheets; the KR 6 R700 sixx set is also the one in
# kuka_experimental's opw_kinematics_kr6r700sixx.yaml.
KUKA_KR6_R700_SIXX = OPWParameters(
    a1=0.025, a2=-0.035, b=0.0, c1=0.400, c2=0.315, c3=0.365, c4=0.080,
    offsets=(0.0, -PI / 2, 0.0, 0.0, 0.0, 0.0),
    sign_corrections=(-1.0, 1.0, 1.0, -1.0, 1.0, -1.0),
)  # fmt: skip
"""KUKA KR 6 R700 sixx (opw_kinematics parameter examples)."""

ABB_IRB2400_10 = OPWParameters(
    a1=0.100, a2=-0.135, b=0.0, c1=0.615, c2=0.705, c3=0.755, c4=0.085,
    offsets=(0.0, 0.0, -PI / 2, 0.0, 0.0, 0.0),
)  # fmt: skip
"""ABB IRB 2400/10 (opw_kinematics parameter examples; checked there against IKFast)."""


class PumaParameters(NamedTuple):
    """A PUMA-type arm in standard DH: alpha = (pi/2, 0, -pi/2, pi/2, -pi/2, 0).

    Table rows (a, alpha, d, theta): (a1, pi/2, d1, q1), (a2, 0, 0, q2), (a3, -pi/2, d3, q3),
    (0, pi/2, d4, q4), (0, -pi/2, 0, q5), (0, 0, d6, q6). The PUMA 560 of `jaxkin.robots`
    (Corke's parameters) is a1 = d1 = d6 = 0, a2 = 0.4318, a3 = 0.0203, d3 = 0.15005,
    d4 = 0.4318. ``theta_offset`` holds DH theta offsets (theta_i = q_i + theta_offset_i).
    """

    d1: float
    a1: float
    a2: float
    a3: float
    d3: float
    d4: float
    d6: float
    theta_offset: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class StanfordParameters(NamedTuple):
    """A Stanford-type RRP arm with a spherical wrist, standard DH.

    Rows (a, alpha, d, theta): (0, -pi/2, d1, q1), (0, pi/2, d2, q2), (0, 0, q3 + d3_offset,
    theta3), (0, -pi/2, 0, q4), (0, pi/2, 0, q5), (0, 0, d6, q6). `jaxkin.robots.stanford_arm`
    is d1 = 0.412, d2 = 0.154, d6 = 0.263, theta3 = -pi/2, d3_offset = 0.
    """

    d1: float
    d2: float
    d6: float
    theta3: float = -PI / 2
    d3_offset: float = 0.0


class URParameters(NamedTuple):
    """A Universal-Robots-type arm in standard DH (Hawkins 2013; UR's published DH tables).

    Rows (a, alpha, d, theta): (0, pi/2, d1, q1), (a2, 0, 0, q2), (a3, 0, 0, q3),
    (0, pi/2, d4, q4), (0, -pi/2, d5, q5), (0, 0, d6, q6): axes 2, 3 and 4 are parallel and
    the wrist is not spherical. Signs are free: UR's own tables use a2, a3 < 0.
    """

    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float


UR5_PARAMETERS = URParameters(
    d1=0.089159, a2=-0.425, a3=-0.39225, d4=0.10915, d5=0.09465, d6=0.0823
)
"""UR5 (CB-series) DH parameters as published by Universal Robots ("DH parameters for
calculations of kinematics and dynamics", universal-robots.com), also in Hawkins (2013)."""


def _branch_names(*levels: tuple[str, ...]) -> tuple[str, ...]:
    names = [""]
    for level in levels:
        names = [f"{n}-{x}" if n else x for n in names for x in level]
    return tuple(names)


OPW_BRANCHES = _branch_names(("front", "back"), ("up", "down"), ("noflip", "flip"))
"""Solution slots of `opw_ik` / `puma_ik`: slot = 4 * shoulder + 2 * elbow + wrist.

* shoulder "front": theta1 = psi - atan2(b, n) turns the arm plane towards the wrist centre
  (it lies on the +x side of joint 2, reaching forward); "back": theta1 = psi + atan2(b, n)
  - pi (reaching backwards over axis 1).
* elbow "up": the elbow lies above the shoulder-wrist line (forearm angle
  u = theta3 + atan2(a2, c3) in [0, pi] on the front shoulder, in [-pi, 0] on the back one);
  "down": the other root of the law of cosines.
* wrist "noflip": geometric theta5 >= 0; "flip": (theta4 + pi, -theta5, theta6 + pi).

Names refer to the geometric (paper) angles; `sign_corrections` may flip the robot's q.
The PUMA's DH q5 is -theta5, so its "noflip" slots have q5 <= 0.
"""

PUMA_BRANCHES = OPW_BRANCHES
"""Solution slots of `puma_ik` (the same as `OPW_BRANCHES`)."""

STANFORD_BRANCHES = _branch_names(("front", "back"), ("noflip", "flip"))
"""Solution slots of `stanford_ik`: slot = 2 * shoulder + wrist, d3 >= 0 on all of them.
"front": the wrist centre lies on the +x1 side (theta2 in [0, pi]), "back": theta1 turned so
that it lies on the -x1 side; wrist "noflip": theta5 >= 0."""

UR_BRANCHES = _branch_names(
    ("shoulder_i", "shoulder_ii"), ("elbow_pos", "elbow_neg"), ("wrist_pos", "wrist_neg")
)
"""Solution slots of `ur_ik`: slot = 4 * shoulder + 2 * elbow + wrist (DH angles).
shoulder_i: theta1 = psi + asin(d4 / r), shoulder_ii: psi + pi - asin(d4 / r) (psi, r: polar
angle and radius of the frame-5 origin); elbow_pos / elbow_neg: sin theta3 >= 0 / <= 0;
wrist_pos / wrist_neg: sin theta5 >= 0 / <= 0."""


# ---- elementwise numerics -------------------------------------------------------------------


def _eps(dtype) -> float:
    return float(jnp.finfo(dtype).eps)


def _safe_atan2(y, x, tiny: float):
    """atan2(y, x), returning 0 with zero gradient where x^2 + y^2 < tiny (double where)."""
    small = x * x + y * y < tiny
    ys = jnp.where(small, jnp.zeros_like(y), y)
    xs = jnp.where(small, jnp.ones_like(x), x)
    return jnp.where(small, jnp.zeros_like(y), atan2(ys, xs))


def _cos_root(x, slack: float):
    """(sqrt(1 - x^2), clip(x)) for a cosine x from the law of cosines, and x's validity.

    Valid where |x| <= 1 + slack; the sine is 0 (and its gradient finite) at and beyond |x| = 1.
    """
    ok = jnp.abs(x) <= 1.0 + slack
    xc = jnp.clip(x, -1.0, 1.0)
    return safe_sqrt(1.0 - xc * xc), xc, ok


def _check_target(target, where: str) -> jax.Array:
    target = jnp.asarray(target)
    if not jnp.issubdtype(target.dtype, jnp.floating):
        raise ValueError(f"{where}: target must be a float array, got dtype {target.dtype}")
    if target.ndim < 2 or target.shape[-2:] != (4, 4):
        raise ValueError(
            f"{where}: target: expected homogeneous transforms of shape (..., 4, 4), got "
            f"{tuple(target.shape)}"
        )
    return target


def _split(T):
    """Rotation entries R[i][j] and position p[i] of (..., 4, 4) poses, as (...) arrays.

    The poses are first moved to component-major layout (16, ...), so every component is a
    contiguous array: XLA:CPU then vectorises the elementwise solver over the batch.
    """
    Tt = jnp.moveaxis(T.reshape(*T.shape[:-2], 16), -1, 0)
    R = [[Tt[4 * i + j] for j in range(3)] for i in range(3)]
    p = [Tt[4 * i + 3] for i in range(3)]
    return R, p


def _col(R, j):
    return (R[0][j], R[1][j], R[2][j])


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _leaf(v, dtype):
    return jnp.asarray(v, dtype=dtype)


def _branch_consts(dtype, values, position: int, n_axes: int, batch_ndim: int):
    """Constant array `values` along branch axis `position` of n_axes, broadcastable."""
    shape = [1] * n_axes + [1] * batch_ndim
    shape[position] = len(values)
    return jnp.asarray(values, dtype=dtype).reshape(shape)


def _apply_limits(q, valid, lower, upper, revolute):
    """Shift revolute angles by +-2 pi into [lower, upper] where that helps; mark the rest.

    q is wrapped to (-pi, pi]; for joints whose limits span more than that window (the
    PUMA's joint 2 in [-45, 225] deg) q + 2 pi or q - 2 pi may be the only representative
    inside, and is returned instead. Solutions outside the limits become invalid.
    """
    dtype = q.dtype
    lo = jnp.asarray(lower, dtype=dtype)
    hi = jnp.asarray(upper, dtype=dtype)
    tol = 64 * _eps(dtype)
    inside = lambda x: (x >= lo - tol) & (x <= hi + tol)  # noqa: E731
    rev = jnp.asarray(revolute)
    up, down = q + TWO_PI, q - TWO_PI
    q = jnp.where(~inside(q) & rev & inside(up), up, q)
    q = jnp.where(~inside(q) & rev & inside(down), down, q)
    return q, valid & jnp.all(inside(q), axis=-1)


def _finish(joints, valid, n_axes: int, lower, upper, revolute):
    """Branch-grid arrays -> `AnalyticIKSolutions` with q (..., n_sol, 6), valid (..., n_sol).

    Every joint value (and `valid`) broadcasts to (2,) * n_axes + batch: the solvers compute
    all branches at once along leading branch axes (slot = row-major index over them). The
    solutions are stacked component-major, (6, n_sol, ...), and transposed once; this
    compiles several times faster on XLA:CPU than concatenating along the last axis.
    """
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in (*joints, valid)))
    batch = shape[n_axes:]
    n_sol = int(np.prod(shape[:n_axes]))
    cols = [jnp.broadcast_to(x, shape).reshape(n_sol, *batch) for x in joints]
    q = jnp.moveaxis(jnp.stack(cols, 0), (0, 1), (-1, -2))
    rev = np.asarray(revolute, dtype=bool)
    q = jnp.where(jnp.asarray(rev), wrap_angle(q), q)
    valid = jnp.moveaxis(jnp.broadcast_to(valid, shape).reshape(n_sol, *batch), 0, -1)
    if lower is not None or upper is not None:
        n = q.shape[-1]
        lo = np.full(n, -np.inf) if lower is None else lower
        hi = np.full(n, np.inf) if upper is None else upper
        q, valid = _apply_limits(q, valid, lo, hi, rev)
    return AnalyticIKSolutions(q, valid)


# ---- spherical wrist ------------------------------------------------------------------------


def _zyz(W, tiny: float):
    """The ZYZ solution (a, b, c) with b >= 0 of W = Rz(a) Ry(b) Rz(c), from 7 entries of W.

    a = atan2(W12, W02); b and c then come from Rz(-a) W = Ry(b) Rz(c) (its row 1 is
    (sin c, cos c, 0), its (0, 2) entry sin b), which stays accurate to rounding error however
    small sin b is; cos a and sin a are W02 / s, W12 / s with s = |(W02, W12)| = sin b. Where
    s^2 < tiny the wrist is singular and a = 0 (the documented split: theta6 takes the whole
    rotation). The other solution is (a + pi, -b, c + pi).
    """
    W00, W01, W02, W10, W11, W12, W22 = W
    s_sq = W02 * W02 + W12 * W12
    sing = s_sq < tiny
    s = jnp.sqrt(jnp.where(sing, jnp.ones_like(s_sq), s_sq))
    ca = jnp.where(sing, jnp.ones_like(s), W02 / s)
    sa = jnp.where(sing, jnp.zeros_like(s), W12 / s)
    a = atan2(sa, ca)
    b = atan2(jnp.where(sing, 0.0, s), W22)
    c = atan2(ca * W10 - sa * W00, ca * W11 - sa * W01)
    return a, b, c


def _wrist_entries(F, R):
    """The 7 entries of W = F^T R used by `_zyz`; F, R as columns / nested rows."""
    x3, y3, z3 = F
    xt, yt, zt = _col(R, 0), _col(R, 1), _col(R, 2)
    return (_dot(x3, xt), _dot(x3, yt), _dot(x3, zt), _dot(y3, xt), _dot(y3, yt),
            _dot(y3, zt), _dot(z3, zt))  # fmt: skip


def _wrist_tiny(dtype) -> float:
    return (32 * _eps(dtype)) ** 2


def spherical_wrist(R_0_3: jax.Array, R_0_6: jax.Array) -> jax.Array:
    """Both solutions of a ZYZ spherical wrist: R_0_3 Rz(t4) Ry(t5) Rz(t6) = R_0_6.

    The orientation half of the decoupled IK (Handbook section 1.7.1): given the frame-3
    orientation of each position solution (from joints 1-3) and the target orientation,
    W = R_0_3^T R_0_6 is split into ZYZ Euler angles. Any standard-DH wrist with
    alpha4 = -alpha5 = -+pi/2 is of this form up to joint signs: alpha4 = -pi/2 (Stanford)
    gives exactly Rz Ry Rz, alpha4 = +pi/2 (PUMA) gives Rz(t4) Ry(-t5) Rz(t6).

    t4 = atan2(W12, W02), then t5, t6 from Rz(-t4) W (accurate for any t5); branch 0 has
    t5 >= 0 ("noflip"), branch 1 is (t4 + pi, -t5, t6 + pi) ("flip").
    Singular (t5 = 0 or pi, W02^2 + W12^2 < (32 eps)^2): t4 = 0 on branch 0 (pi on branch 1)
    and t6 takes the whole rotation about the aligned axes.

    Args:
        R_0_3: (..., 3, 3) frame-3 orientations (or (..., 4, 4) poses); leading axes broadcast
            with R_0_6's, e.g. (..., k, 3, 3) against (..., 1, 3, 3) for k arm solutions.
        R_0_6: (..., 3, 3) target orientations (or (..., 4, 4) poses).
    Returns:
        (..., 2, 3) angles (t4, t5, t6) wrapped to (-pi, pi], branch 0 then branch 1.
    Raises:
        ValueError: if the trailing shapes are not (3, 3) or (4, 4).
    """
    R_0_3, R_0_6 = jnp.asarray(R_0_3), jnp.asarray(R_0_6)
    for name, R in (("R_0_3", R_0_3), ("R_0_6", R_0_6)):
        if R.ndim < 2 or R.shape[-2:] not in ((3, 3), (4, 4)):
            raise ValueError(
                f"spherical_wrist: {name}: expected (..., 3, 3) rotations or (..., 4, 4) "
                f"poses, got {tuple(R.shape)}"
            )
    F = [_col([[R_0_3[..., i, j] for j in range(3)] for i in range(3)], j) for j in range(3)]
    R = [[R_0_6[..., i, j] for j in range(3)] for i in range(3)]
    a, b, c = _zyz(_wrist_entries(F, R), _wrist_tiny(R_0_6.dtype))
    shape = jnp.broadcast_shapes(jnp.shape(a), jnp.shape(b), jnp.shape(c))
    a, b, c = (jnp.broadcast_to(x, shape) for x in (a, b, c))
    out = jnp.stack([jnp.stack([a, b, c], -1), jnp.stack([a + PI, -b, c + PI], -1)], -2)
    return wrap_angle(out)


# ---- OPW: ortho-parallel basis + spherical wrist -------------------------------------------


def _opw_geometric(P: OPWParameters, target):
    """Geometric OPW angles on the (shoulder, elbow, wrist) branch grid, and validity.

    All 8 branches are computed at once along three leading axes of size 2. Cosines and
    sines of theta1 and theta2 + theta3 are formed algebraically from the geometry (no sin/cos
    of computed angles).
    """
    dtype = target.dtype
    eps = _eps(dtype)
    slack = 1e3 * eps
    tiny = eps * eps
    k = target.ndim - 2
    a1, a2, b, c1, c2, c3, c4 = (_leaf(v, dtype) for v in P[:7])
    R, p = _split(target)
    # Wrist centre: c = p - c4 z_tool.
    cx, cy, cz = (p[i] - c4 * R[i][2] for i in range(3))
    rho2 = cx * cx + cy * cy
    n2 = rho2 - b * b
    ok_b = n2 >= -slack * (b * b + 1.0)
    n = safe_sqrt(n2)  # distance of c from axis 1 along the arm plane
    # theta1 = psi - atan2(b, n) (front) or psi + atan2(b, n) - pi (back): cos/sin from
    # (cx, cy) / rho and (n, b) / rho.
    on_axis = rho2 < tiny
    inv = 1.0 / jnp.where(on_axis, jnp.ones_like(rho2), rho2)
    one = jnp.ones_like(rho2)
    co1 = jnp.where(on_axis, jnp.stack([one, -one]),
                    jnp.stack([cx * n + cy * b, -(cx * n - cy * b)]) * inv)  # fmt: skip
    s1 = jnp.where(on_axis, 0.0,
                   jnp.stack([cy * n - cx * b, -(cy * n + cx * b)]) * inv)  # fmt: skip
    t1 = atan2(s1, co1)
    dz = cz - c1
    # Signed distance from joint 2's axis along the arm plane, front and back shoulder.
    nx = jnp.stack([n - a1, -(n + a1)])
    kappa2 = a2 * a2 + c3 * c3
    kappa = jnp.sqrt(kappa2)
    psi3 = atan2(a2, c3)
    cp3, sp3 = c3 / kappa, a2 / kappa
    s_sq = nx * nx + dz * dz
    # Law of cosines for the forearm angle u = theta3 + psi3 between c2 and kappa.
    su, cu, ok_u = _cos_root((s_sq - c2 * c2 - kappa2) / (2.0 * c2 * kappa), slack)
    ok = ok_b & ok_u
    phi = _safe_atan2(nx, dz, tiny)  # direction of the wrist centre from vertical
    u = atan2(su, cu)
    A, B = c2 + kappa * cu, kappa * su
    beta = _safe_atan2(B, A, tiny)  # angle between the upper arm and the wrist direction
    degenerate = s_sq < tiny
    inv_s = 1.0 / jnp.sqrt(jnp.where(degenerate, jnp.ones_like(s_sq), s_sq))
    # gamma = u - beta from the triangle; theta23 = phi + sign * gamma - psi3.
    cg, sg = (cu * A + su * B) * inv_s, (su * A - cu * B) * inv_s
    cphi = jnp.where(degenerate, 1.0, dz * inv_s)
    sphi = jnp.where(degenerate, 0.0, nx * inv_s)
    # Elbow axis: "up" is u > 0 on the front shoulder and u < 0 on the back one.
    sign = jnp.asarray([[1.0, -1.0], [-1.0, 1.0]], dtype=dtype).reshape((2, 2) + (1,) * k)
    E = lambda x: x[:, None]  # noqa: E731  (shoulder,) -> (shoulder, elbow)
    t2 = E(phi) - sign * E(beta)
    t3 = sign * E(u) - psi3
    sgs = sign * E(sg)
    ca_ = E(cphi) * E(cg) - E(sphi) * sgs
    sa_ = E(sphi) * E(cg) + E(cphi) * sgs
    c23 = ca_ * cp3 + sa_ * sp3
    s23 = sa_ * cp3 - ca_ * sp3
    C1, S1 = E(co1), E(s1)
    F = (
        (C1 * c23, S1 * c23, -s23),
        (-S1, C1, jnp.zeros_like(S1)),
        (C1 * s23, S1 * s23, c23),
    )
    t4, t5, t6 = _zyz(_wrist_entries(F, R), _wrist_tiny(dtype))
    W = lambda x: x[:, :, None]  # noqa: E731  (shoulder, elbow) -> (shoulder, elbow, wrist)
    flip = _branch_consts(dtype, [0.0, PI], 2, 3, k)
    wsign = _branch_consts(dtype, [1.0, -1.0], 2, 3, k)
    joints = [W(E(t1)), W(t2), W(t3), W(t4) + flip, wsign * W(t5), W(t6) + flip]
    return joints, W(E(ok))


def opw_ik(
    params: OPWParameters, target: jax.Array, *, lower=None, upper=None
) -> AnalyticIKSolutions:
    """All 8 IK solutions of an OPW arm (ortho-parallel basis, spherical wrist).

    Position (Brandstötter et al. 2014, eqs. for theta1-3): with the wrist centre
    c = p - c4 z_tool, n = sqrt(cx^2 + cy^2 - b^2) and psi = atan2(cy, cx),
    theta1 = psi - atan2(b, n) (front) or psi + atan2(b, n) - pi (back); in the arm plane the
    wrist lies at (nx, dz) = (n - a1 or -(n + a1), cz - c1) from joint 2, and the triangle
    (c2, kappa = |(a2, c3)|, s = |(nx, dz)|) gives cos u = (s^2 - c2^2 - kappa^2)/(2 c2 kappa),
    theta3 = +-u - atan2(a2, c3) and theta2 = atan2(nx, dz) - atan2(kappa sin u,
    c2 + kappa cos u) (the last from the exact geometry, so theta2 stays consistent with
    theta3 where the arccosine is ill-conditioned). Orientation: `spherical_wrist` with
    R_0_3 = Rz(theta1) Ry(theta2 + theta3). Finally q = (theta + offsets) * sign_corrections.

    Unreachable branches (|cos u| > 1, or the wrist centre within |b| of axis 1) are invalid
    with finite q. Singular wrist: theta4 = 0 (see `spherical_wrist`).

    Args:
        params: `OPWParameters` (floats or arrays; differentiable leaves).
        target: (..., 4, 4) flange poses in the OPW base frame.
        lower, upper: optional (6,) joint limits in the q convention; solutions outside
            become invalid (keyword-only).
    Returns:
        `AnalyticIKSolutions` with q (..., 8, 6) in `OPW_BRANCHES` order and valid (..., 8).
    Raises:
        ValueError: on a target that is not (..., 4, 4) floats.
    """
    target = _check_target(target, "opw_ik")
    dtype = target.dtype
    joints, valid = _opw_geometric(params, target)
    off = [_leaf(v, dtype) for v in params.offsets]
    sgn = [_leaf(v, dtype) for v in params.sign_corrections]
    joints = [(t + off[i]) * sgn[i] for i, t in enumerate(joints)]
    return _finish(joints, valid, 3, lower, upper, (True,) * 6)


# ---- PUMA-type (standard DH) ----------------------------------------------------------------


def _puma_to_opw(P: PumaParameters) -> OPWParameters:
    """The OPW form of a PUMA-type DH arm.

    Matching the two zero poses and axes (DH: upper arm along x1, joint 2 about -y; OPW:
    upper arm along z, joint 2 about +y): theta_opw = (pi/2 - q2, -q3 - pi/2, -q5) for joints
    2, 3, 5 and equal otherwise, with a1 = a1, c1 = d1, c2 = a2, a2_opw = a3, c3 = d4,
    b = -d3 (the shoulder offset runs along z1 = -y) and c4 = d6. DH theta offsets (DH
    theta = q + theta_offset) fold into the OPW offsets.
    """
    sign = (1.0, -1.0, -1.0, 1.0, -1.0, 1.0)
    base_off = (0.0, -PI / 2, PI / 2, 0.0, 0.0, 0.0)
    off = tuple(o - s * t for o, s, t in zip(base_off, sign, P.theta_offset, strict=True))
    return OPWParameters(
        a1=P.a1, a2=P.a3, b=-P.d3, c1=P.d1, c2=P.a2, c3=P.d4, c4=P.d6,
        offsets=off, sign_corrections=sign,
    )  # fmt: skip


def puma_ik(
    params: PumaParameters, target: jax.Array, *, lower=None, upper=None
) -> AnalyticIKSolutions:
    """All 8 IK solutions of a PUMA-type arm (standard DH, spherical wrist).

    The PUMA geometry is the OPW special case a1 = a1, c1 = d1, c2 = a2, a2 = a3, c3 = d4,
    b = -d3, c4 = d6 (`_puma_to_opw` derives the joint signs and offsets); the position part is
    the classical shoulder (2) x elbow (2) solution of the wrist centre and the wrist is
    `spherical_wrist` with R_3_6 = Rz(q4) Ry(-q5) Rz(q6).

    Args:
        params: `PumaParameters`.
        target: (..., 4, 4) poses of DH frame 6 in DH frame 0.
        lower, upper: optional (6,) joint limits (keyword-only).
    Returns:
        `AnalyticIKSolutions`: q (..., 8, 6) DH joint values in `PUMA_BRANCHES` order,
        valid (..., 8).
    References:
        Handbook of Robotics (2016) section 1.7.1; Craig, Introduction to Robotics, 4.7
        (PUMA 560); Brandstötter et al. 2014.
    """
    target = _check_target(target, "puma_ik")
    return opw_ik(_puma_to_opw(params), target, lower=lower, upper=upper)


# ---- Stanford-type (RRP + spherical wrist) --------------------------------------------------


def stanford_ik(
    params: StanfordParameters, target: jax.Array, *, lower=None, upper=None
) -> AnalyticIKSolutions:
    """The 4 IK solutions with d3 >= 0 of a Stanford-type RRP arm with a spherical wrist.

    Wrist centre p_c = p - d6 z_tool = (0, 0, d1) + d2 z1 + d3 z2 with
    z1 = (-sin t1, cos t1, 0), z2 = (cos t1 sin t2, sin t1 sin t2, cos t2) (Spong et al.,
    section 5.3). The lateral condition p_c . z1 = d2 gives t1 = psi - atan2(d2, n) ("front",
    p_c . x1 = n) or psi + atan2(d2, n) - pi ("back", p_c . x1 = -n) with
    n = sqrt(px^2 + py^2 - d2^2); then d3 = |(p_c . x1, pz - d1)| >= 0 and
    t2 = atan2(p_c . x1, pz - d1). The negative-d3 twins (t2 + pi, -d3) are left out.
    The wrist is ZYZ (`spherical_wrist`) with R_0_3 = Rz(t1) Rx(-pi/2) Rz(t2) Rx(pi/2)
    Rz(theta3). Singular: d3 = 0 gives t2 = 0; the wrist split is that of `spherical_wrist`.

    Args:
        params: `StanfordParameters`.
        target: (..., 4, 4) poses of DH frame 6 in DH frame 0.
        lower, upper: optional (6,) joint limits (keyword-only).
    Returns:
        `AnalyticIKSolutions`: q (..., 4, 6) in `STANFORD_BRANCHES` order, q3 the prismatic
        coordinate (d3 - d3_offset), valid (..., 4).
    """
    target = _check_target(target, "stanford_ik")
    dtype = target.dtype
    eps = _eps(dtype)
    slack = 1e3 * eps
    tiny = eps * eps
    k = target.ndim - 2
    d1, d2, d6, th3, d3_off = (_leaf(v, dtype) for v in params)
    R, p = _split(target)
    cx, cy, cz = (p[i] - d6 * R[i][2] for i in range(3))
    n2 = cx * cx + cy * cy - d2 * d2
    ok = n2 >= -slack * (d2 * d2 + 1.0)
    n = safe_sqrt(n2)
    psi = _safe_atan2(cy, cx, tiny)
    t = _safe_atan2(d2, n, tiny)
    dz = cz - d1
    d3 = jnp.sqrt(n * n + dz * dz)
    c3, s3 = jnp.cos(th3), jnp.sin(th3)
    # Shoulder axis: front (p_c . x1 = n), back (p_c . x1 = -n).
    t1 = jnp.stack([psi - t, psi + t - PI])
    t2 = _safe_atan2(jnp.stack([n, -n]), dz, tiny)
    s1, co1 = jnp.sin(t1), jnp.cos(t1)
    s2, co2 = jnp.sin(t2), jnp.cos(t2)
    x2 = (co1 * co2, s1 * co2, -s2)
    y2 = (-s1, co1, jnp.zeros_like(s1))
    z2 = (co1 * s2, s1 * s2, co2)
    x3 = tuple(c3 * u + s3 * v for u, v in zip(x2, y2, strict=True))
    y3 = tuple(-s3 * u + c3 * v for u, v in zip(x2, y2, strict=True))
    t4, t5, t6 = _zyz(_wrist_entries((x3, y3, z2), R), _wrist_tiny(dtype))
    W = lambda x: x[:, None]  # noqa: E731  (shoulder,) -> (shoulder, wrist)
    flip = _branch_consts(dtype, [0.0, PI], 1, 2, k)
    wsign = _branch_consts(dtype, [1.0, -1.0], 1, 2, k)
    joints = [W(t1), W(t2), d3 - d3_off, W(t4) + flip, wsign * W(t5), W(t6) + flip]
    return _finish(joints, ok, 2, lower, upper, (True, True, False, True, True, True))


# ---- UR family ------------------------------------------------------------------------------


def ur_ik(
    params: URParameters, target: jax.Array, *, lower=None, upper=None
) -> AnalyticIKSolutions:
    """All 8 IK solutions of a Universal-Robots-type arm (Hawkins 2013, rederived).

    With z1 = (sin t1, -cos t1, 0) the common direction of axes 2-4 and a, n, s the tool's
    z, x, y axes: the frame-5 origin p5 = p - d6 a satisfies p5 . z1 = d4, so
    t1 = psi + asin(d4/r) or psi + pi - asin(d4/r) (r, psi: polar radius and angle of p5);
    z1 in tool coordinates is (cos t6 sin t5, -sin t6 sin t5, cos t5), so
    t5 = atan2(+-|(n.z1, s.z1)|, a.z1) (well conditioned near t5 = 0) and
    t6 = atan2(-s.z1, n.z1) * sign(sin t5); then z4 = -(sin t6 n + cos t6 s), the frame-4
    origin p5 - d5 z4 gives the planar 2R problem for t2, t3 (law of cosines, t2 from the
    exact geometry) and t4 = atan2(z4 . x1, -z4 . y1) - t2 - t3.

    Unreachable: r < |d4| or |cos t3| > 1 (finite q, valid False). Singular wrist
    (sin t5 = 0): t6 = 0 and t2..t4 take the rest.

    Args:
        params: `URParameters`.
        target: (..., 4, 4) poses of DH frame 6 in DH frame 0.
        lower, upper: optional (6,) joint limits (keyword-only).
    Returns:
        `AnalyticIKSolutions`: q (..., 8, 6) in `UR_BRANCHES` order, valid (..., 8).
    """
    target = _check_target(target, "ur_ik")
    dtype = target.dtype
    eps = _eps(dtype)
    slack = 1e3 * eps
    tiny = eps * eps
    k = target.ndim - 2
    d1, a2, a3, d4, d5, d6 = (_leaf(v, dtype) for v in params)
    R, p = _split(target)
    nv, sv, av = _col(R, 0), _col(R, 1), _col(R, 2)
    px, py, pz = (p[i] - d6 * av[i] for i in range(3))
    r2 = px * px + py * py
    h2 = r2 - d4 * d4
    ok1 = h2 >= -slack * (d4 * d4 + 1.0)
    h = safe_sqrt(h2)
    # theta1 = psi + t or psi + pi - t, t = atan2(d4, h): cos/sin from (px, py)/r, (h, d4)/r.
    on_axis = r2 < tiny
    inv = 1.0 / jnp.where(on_axis, jnp.ones_like(r2), r2)
    one = jnp.ones_like(r2)
    c1 = jnp.where(on_axis, jnp.stack([one, -one]),
                   jnp.stack([px * h - py * d4, -(px * h + py * d4)]) * inv)  # fmt: skip
    s1 = jnp.where(on_axis, 0.0, jnp.stack([py * h + px * d4, px * d4 - py * h]) * inv)
    t1 = atan2(s1, c1)
    # z1 = (s1, -c1, 0) in tool coordinates: (cos t6 sin t5, -sin t6 sin t5, cos t5).
    nz = nv[0] * s1 - nv[1] * c1
    sz = sv[0] * s1 - sv[1] * c1
    az = av[0] * s1 - av[1] * c1
    s5_sq = nz * nz + sz * sz
    sing = s5_sq < _wrist_tiny(dtype)
    s5 = jnp.sqrt(jnp.where(sing, jnp.ones_like(s5_sq), s5_sq))
    c6 = jnp.where(sing, 1.0, nz / s5)
    s6 = jnp.where(sing, 0.0, -sz / s5)
    t5 = atan2(jnp.where(sing, safe_sqrt(s5_sq), s5), az)
    t6 = atan2(s6, c6)
    # z4 = -(sin t6 n + cos t6 s) on wrist_pos; the wrist_neg twin (t6 + pi) flips it.
    z4 = [-(s6 * nv[i] + c6 * sv[i]) for i in range(3)]
    t234 = atan2(z4[0] * c1 + z4[1] * s1, -z4[2])
    # Branch grid (shoulder, elbow, wrist, ...): per-shoulder values get two axes.
    G = lambda x: x[:, None, None]  # noqa: E731
    w = _branch_consts(dtype, [1.0, -1.0], 2, 3, k)
    flip = _branch_consts(dtype, [0.0, PI], 2, 3, k)
    e = _branch_consts(dtype, [1.0, -1.0], 1, 3, k)
    C1, S1 = G(c1), G(s1)
    # Frame-4 origin p5 - d5 z4; in the arm plane X along x1, Y along z0 from joint 2.
    X = (px - w * d5 * G(z4[0])) * C1 + (py - w * d5 * G(z4[1])) * S1
    Y = pz - w * d5 * G(z4[2]) - d1
    s3abs, c3, ok3 = _cos_root((X * X + Y * Y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3), slack)
    phi = _safe_atan2(Y, X, tiny)
    t3 = atan2(s3abs, c3)
    beta = _safe_atan2(a3 * s3abs, a2 + a3 * c3, tiny)
    t2 = phi - e * beta
    t3 = e * t3
    t4 = G(t234) + flip - t2 - t3
    joints = [G(t1), t2, t3, t4, w * G(t5), G(t6) + flip]
    return _finish(joints, ok1 & ok3, 3, lower, upper, (True,) * 6)


# ---- robots -> solver parameters ------------------------------------------------------------


class AnalyticModel(NamedTuple):
    """How a `Robot`'s chain maps onto one closed-form solver (host-side constants).

    ``T_world_link = base @ T_solver(theta) @ tool`` with ``q = sign * theta + offset``
    (per joint) and `params` the solver's parameters; limits are the robot's.

    Attributes:
        family: "opw", "puma", "stanford" or "ur".
        params: the solver's parameter NamedTuple (floats).
        base: (4, 4) pose of the solver's base frame in the robot's root frame.
        tool: (4, 4) pose of the robot's link in the solver's tool frame.
        sign: (6,) +-1 per joint.
        offset: (6,) per-joint offset.
        lower, upper: (6,) robot joint limits.
        link: the robot link the solutions place at the target.
    """

    family: str
    params: tuple
    base: np.ndarray
    tool: np.ndarray
    sign: np.ndarray
    offset: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    link: str


_SOLVERS = {"opw": opw_ik, "puma": puma_ik, "stanford": stanford_ik, "ur": ur_ik}
_REVOLUTE = {
    "opw": (True,) * 6,
    "puma": (True,) * 6,
    "stanford": (True, True, False, True, True, True),
    "ur": (True,) * 6,
}


def _np(x) -> np.ndarray:
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        raise ValueError(
            "analytic_ik: the robot's geometry must be concrete (close over the robot in "
            "jax.jit instead of passing it as a traced argument)"
        ) from None


def _chain(robot, link: str) -> list[int]:
    """Joint indices (into robot.joints) of the moving joints above `link`, root first."""
    joints = [robot.link_joint[i] for i in robot.ancestors(link) if robot.link_joint[i] >= 0]
    return [j for j in joints if robot.joints[j].kind != "fixed"]


def _np_chain(robot, link: str, q) -> tuple[np.ndarray, list[np.ndarray]]:
    """Host float64 FK of the chain to `link`: T_world_link and each moving joint's frame.

    The joint frames are T_world_parent @ T_parent_joint (before the joint's motion), so
    their rotation applied to ``robot.axis`` is the joint axis in world. Only fixed,
    revolute, continuous and prismatic joints (no mimic) are supported here.
    """
    Tp, Tc = _np(robot.T_parent_joint), _np(robot.T_joint_child)
    axis, off = _np(robot.axis), _np(robot.q_offset)
    T = np.eye(4)
    frames = []
    for i in robot.ancestors(link):
        j = robot.link_joint[i]
        if j < 0:
            continue
        info = robot.joints[j]
        F = T @ Tp[j]
        motion = np.eye(4)
        if info.kind != "fixed":
            if info.mimic >= 0 or info.kind not in ("revolute", "continuous", "prismatic"):
                raise ValueError(f"joint {info.name!r}: kind {info.kind!r} is not supported")
            frames.append(F)
            v = float(q[info.q_index[0]]) + off[j]
            if info.kind == "prismatic":
                motion = host.trans(*(v * axis[j]))
            else:
                motion = host.rot_axis(axis[j], v)
        T = F @ motion @ (Tc[j] if info.has_post else np.eye(4))
    return T, frames


def _dh_rows(robot, joints, kinds: str) -> tuple[list, np.ndarray]:
    """Standard-DH rows (a, alpha, d, theta) of a `from_dh` chain, and its base transform.

    Revolute rows come from origin = I, post = Tz(d) Tx(a) Rx(alpha), theta offset =
    ``q_offset``; prismatic rows from origin = Rz(theta), post = Tx(a) Rx(alpha), d offset =
    ``q_offset`` (`jaxkin.model.dh`). The first joint's origin is the base. Raises
    ValueError naming the joint that was not built that way.
    """
    Tp = _np(robot.T_parent_joint)
    Tc = _np(robot.T_joint_child)
    off = _np(robot.q_offset)
    ax = _np(robot.axis)
    rows, base = [], np.eye(4)
    for k, (j, kind) in enumerate(zip(joints, kinds, strict=True)):
        info = robot.joints[j]
        want = "revolute" if kind == "R" else "prismatic"
        if info.kind != want or info.mimic >= 0 or not np.allclose(ax[j], (0, 0, 1)):
            raise ValueError(f"joint {info.name!r}: expected a {want} DH joint about z")
        post = Tc[j] if info.has_post else np.eye(4)
        a, alpha = float(post[0, 3]), float(np.arctan2(post[2, 1], post[1, 1]))
        if kind == "R":
            d, theta = float(post[2, 3]), float(off[j])
            fixed = np.eye(4)
        else:
            if k == 0:
                raise ValueError(f"joint {info.name!r}: a prismatic first joint is not supported")
            d = float(off[j])
            theta = float(np.arctan2(Tp[j][1, 0], Tp[j][0, 0]))
            fixed = host.rot_z(theta)
        want_post = host.dh_transform(a, alpha, d if kind == "R" else 0.0, 0.0)
        if not np.allclose(post, want_post, atol=1e-9):
            raise ValueError(f"joint {info.name!r}: post-transform is not Tz(d) Tx(a) Rx(alpha)")
        if k == 0:
            base = Tp[j] @ host.inverse(fixed)
        elif not np.allclose(Tp[j], fixed, atol=1e-9):
            raise ValueError(f"joint {info.name!r}: origin is not a standard DH origin")
        rows.append((a, alpha, d, theta))
    return rows, base


def _dh_fk_np(rows, kinds: str, q) -> np.ndarray:
    """Standard DH FK (host, float64) of rows (a, alpha, d, theta_off) at q."""
    T = np.eye(4)
    for (a, alpha, d, th), kind, qi in zip(rows, kinds, q, strict=True):
        theta, dd = (qi + th, d) if kind == "R" else (th, qi + d)
        T = T @ host.dh_transform(a, alpha, dd, theta)
    return T


def _check_alpha(rows, want, name):
    got = np.array([r[1] for r in rows])
    if not np.allclose(np.cos(got - np.asarray(want)), 1.0, atol=1e-12):
        raise ValueError(f"{name}: DH alpha {np.round(got, 6).tolist()} != {want}")


def _puma_model(robot, link, joints):
    rows, base = _dh_rows(robot, joints, "RRRRRR")
    _check_alpha(rows, (np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0), "puma")
    (a1, _, d1, _), (a2, _, d2, _), (a3, _, d3, _), (a4, _, d4, _), (a5, _, d5, _), (
        a6, _, d6, _) = rows  # fmt: skip
    if max(abs(a4), abs(a5), abs(a6), abs(d5)) > 1e-12:
        raise ValueError("puma: needs a4 = a5 = a6 = d5 = 0 (spherical wrist)")
    params = PumaParameters(
        d1=d1, a1=a1, a2=a2, a3=a3, d3=d2 + d3, d4=d4, d6=d6,
        theta_offset=tuple(r[3] for r in rows),
    )  # fmt: skip
    return "puma", params, base, np.ones(6), np.zeros(6), rows, "RRRRRR"


def _stanford_model(robot, link, joints):
    rows, base = _dh_rows(robot, joints, "RRPRRR")
    _check_alpha(rows, (-np.pi / 2, np.pi / 2, 0, -np.pi / 2, np.pi / 2, 0), "stanford")
    if max(abs(r[0]) for r in rows) > 1e-12 or max(abs(rows[i][2]) for i in (3, 4)) > 1e-12:
        raise ValueError("stanford: needs a = 0 and d4 = d5 = 0")
    theta = [r[3] for r in rows]
    params = StanfordParameters(
        d1=rows[0][2], d2=rows[1][2], d6=rows[5][2], theta3=theta[2], d3_offset=rows[2][2]
    )
    # The solver returns DH thetas (robot q = theta - theta_offset) and the prismatic
    # coordinate d3 - d_table directly; its FK rows carry no revolute theta offsets.
    offset = np.array([-theta[0], -theta[1], 0.0, -theta[3], -theta[4], -theta[5]])
    solver_rows = [(a, al, d, th if i == 2 else 0.0) for i, (a, al, d, th) in enumerate(rows)]
    return "stanford", params, base, np.ones(6), offset, solver_rows, "RRPRRR"


def _closest_points(p1, w1, p2, w2):
    """Closest points of lines p1 + s w1 and p2 + t w2 (non-parallel)."""
    n = np.cross(w1, w2)
    nn = n @ n
    if nn < 1e-18:
        raise ValueError("ur: expected intersecting (non-parallel) axes")
    d = p2 - p1
    s = np.cross(d, w2) @ n / nn
    t = np.cross(d, w1) @ n / nn
    return p1 + s * w1, p2 + t * w2


def _ur_model(robot, link, joints):
    """UR DH parameters, base and joint signs from the zero-pose joint axes (any model).

    The robot's q = 0 must be the UR DH zero pose (arm stretched perpendicular to axis 1,
    axis 5 parallel to axis 1, axis 6 parallel to axis 2), as in Universal Robots' own
    models and in MR Example 4.5; offsets, if any, are left to the FK check to reject.
    """
    for j in joints:
        if robot.joints[j].kind not in ("revolute", "continuous") or robot.joints[j].mimic >= 0:
            raise ValueError(f"ur: joint {robot.joints[j].name!r} is not revolute")
    M, frames = _np_chain(robot, link, np.zeros(robot.num_joints))
    ax = _np(robot.axis)
    w = np.stack([F[:3, :3] @ ax[j] for F, j in zip(frames, joints, strict=True)])
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    pts = np.stack([F[:3, 3] for F in frames])  # a point on each joint axis
    tol = 1e-9
    z0 = w[0]
    for i, j in ((1, 2), (1, 3)):
        if np.linalg.norm(np.cross(w[i], w[j])) > tol:
            raise ValueError("ur: axes 2, 3, 4 must be parallel")
    if abs(w[0] @ w[1]) > tol or abs(w[3] @ w[4]) > tol or abs(w[4] @ w[5]) > tol:
        raise ValueError("ur: needs axis 1 _|_ 2, 4 _|_ 5, 5 _|_ 6")
    o1, o1b = _closest_points(pts[0], w[0], pts[1], w[1])
    if np.linalg.norm(o1 - o1b) > tol:
        raise ValueError("ur: axes 1 and 2 must intersect")
    d23 = pts[2] - pts[1]
    d23 -= (d23 @ w[1]) * w[1]
    a2 = float(np.linalg.norm(d23))
    if a2 < 1e-9 or abs(d23 @ z0) > tol:
        raise ValueError("ur: at q = 0 the upper arm must be perpendicular to axis 1")
    x0 = d23 / a2
    y0 = np.cross(z0, x0)
    z1 = -y0
    o4, o4b = _closest_points(pts[3], w[3], pts[4], w[4])
    o5, o5b = _closest_points(pts[4], w[4], pts[5], w[5])
    if max(np.linalg.norm(o4 - o4b), np.linalg.norm(o5 - o5b)) > tol:
        raise ValueError("ur: axes 4, 5 and 5, 6 must intersect")
    a3 = float((pts[3] - pts[2]) @ x0)
    d4 = float((o4 - o1) @ z1)
    z4, z5 = -z0, z1
    d5 = float((o5 - o4) @ z4)
    d6 = float((M[:3, 3] - o5) @ z5)
    origin0 = pts[0]
    d1 = float((o1 - origin0) @ z0)
    base = np.eye(4)
    base[:3, :3] = np.stack([x0, y0, z0], axis=1)
    base[:3, 3] = origin0
    dirs = [z0, z1, z1, z1, z4, z5]
    sign = np.array([np.sign(w[i] @ dirs[i]) for i in range(6)])
    if np.any(np.abs([w[i] @ dirs[i] for i in range(6)]) < 1 - 1e-9):
        raise ValueError("ur: the zero pose is not the UR DH zero pose")
    params = URParameters(d1=d1, a2=a2, a3=a3, d4=d4, d5=d5, d6=d6)
    rows = [(0.0, np.pi / 2, d1, 0.0), (a2, 0.0, 0.0, 0.0), (a3, 0.0, 0.0, 0.0),
            (0.0, np.pi / 2, d4, 0.0), (0.0, -np.pi / 2, d5, 0.0), (0.0, 0.0, d6, 0.0)]  # fmt: skip
    return "ur", params, base, sign, np.zeros(6), rows, "RRRRRR"


_EXTRACTORS = (("ur", _ur_model), ("puma", _puma_model), ("stanford", _stanford_model))
_CACHE: dict = {}


def analytic_model(robot, link: str | None = None) -> AnalyticModel:
    """Map `robot`'s chain to `link` onto a closed-form solver, checked by FK.

    Tries each structure in turn (UR family from the zero-pose screw axes; PUMA-type and
    Stanford-type from standard-DH rows as built by `jaxkin.from_dh`), derives the solver's
    parameters, its base frame in the robot's root, the tool transform to `link`, and the
    per-joint signs and offsets, then checks ``T_world_link(q) == base @ T_solver(theta(q))
    @ tool`` at random configurations (host-side, float64, 1e-9). Results are cached per
    robot object and link.

    Args:
        robot: a `Robot` with concrete leaves (6 moving joints above `link`).
        link: the end-effector link (default `jaxkin.robots.end_effector(robot)`).
    Returns:
        `AnalyticModel`.
    Raises:
        ValueError: if no solver's structure fits, listing why each one was rejected.
        KeyError: for an unknown link.
    """
    from jaxkin.robots import end_effector

    link = end_effector(robot) if link is None else robot.link_names[robot.link_index(link)]
    key = (id(robot), link)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is robot:
        return hit[1]
    model = _build_model(robot, link)
    try:
        ref = weakref.ref(robot)
        _CACHE[key] = (ref, model)
    except TypeError:  # pragma: no cover - robots support weak references
        pass
    return model


def _build_model(robot, link: str) -> AnalyticModel:
    joints = _chain(robot, link)
    if len(joints) != 6 or robot.num_joints != 6:
        raise ValueError(
            f"analytic_ik: robot {robot.name!r} has {len(joints)} moving joints above "
            f"{link!r} and {robot.num_joints} coordinates; the closed-form solvers need 6"
        )
    q_index = [robot.joints[j].q_index[0] for j in joints]
    if q_index != list(range(6)):
        raise ValueError("analytic_ik: q must be ordered along the chain")
    _np(robot.T_parent_joint)  # raises a clear ValueError for traced geometry
    reasons = []
    for name, extract in _EXTRACTORS:
        try:
            family, params, base, sign, offset, rows, kinds = extract(robot, link, joints)
        except ValueError as err:
            reasons.append(f"{name}: {err}")
            continue
        T0, _ = _np_chain(robot, link, np.zeros(6))
        # Solver tool frame at the robot's q = 0, then the fixed tool transform to `link`.
        theta0 = (np.zeros(6) - offset) * sign
        tool = host.inverse(base @ _dh_fk_np(rows, kinds, theta0)) @ T0
        model = AnalyticModel(
            family=family, params=params, base=base, tool=tool, sign=sign, offset=offset,
            lower=_np(robot.lower), upper=_np(robot.upper), link=link,
        )  # fmt: skip
        err = _fk_mismatch(robot, model, rows, kinds)
        if err > 1e-9:
            reasons.append(f"{name}: FK check failed (error {err:.2e})")
            continue
        return model
    raise ValueError(
        f"analytic_ik: no closed-form solver matches robot {robot.name!r} at link {link!r}: "
        + "; ".join(reasons)
    )


def _fk_mismatch(robot, model: AnalyticModel, rows, kinds) -> float:
    """Largest entry-wise difference of robot FK and mapped solver FK at 8 random q."""
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    err = 0.0
    for q in rng.uniform(lo, hi, size=(8, 6)):
        T, _ = _np_chain(robot, model.link, q)
        theta = (q - model.offset) * model.sign
        T_s = model.base @ _dh_fk_np(rows, kinds, theta) @ model.tool
        err = max(err, float(np.max(np.abs(T_s - T))))
    return err


def _apply_const(A: np.ndarray | None, R, p, B: np.ndarray | None):
    """Components of A @ T @ B for host constants A, B (None = identity), skipping zeros."""

    def mul(M, R, p, left: bool):
        if M is None or np.allclose(M, np.eye(4), atol=0.0, rtol=0.0):
            return R, p

        def terms(coeffs, vals):
            out = None
            for c, v in zip(coeffs, vals, strict=True):
                c = float(c)
                if abs(c) < 1e-15:
                    continue
                t = v if abs(c - 1.0) < 1e-15 else (-v if abs(c + 1.0) < 1e-15 else c * v)
                out = t if out is None else out + t
            return out if out is not None else jnp.zeros_like(vals[0])

        if left:  # M @ T
            R2 = [[terms(M[i, :3], [R[0][j], R[1][j], R[2][j]]) for j in range(3)]
                  for i in range(3)]  # fmt: skip
            p2 = [terms(M[i, :3], p) + _const(M[i, 3]) for i in range(3)]
        else:  # T @ M
            R2 = [[terms(M[:3, j], R[i]) for j in range(3)] for i in range(3)]
            p2 = [(terms(M[:3, 3], R[i]) if np.any(np.abs(M[:3, 3]) >= 1e-15) else 0.0) + p[i]
                  for i in range(3)]  # fmt: skip
        return R2, p2

    R, p = mul(A, R, p, True)
    R, p = mul(B, R, p, False)
    return R, p


def _const(c) -> float:
    c = float(c)
    return 0.0 if abs(c) < 1e-15 else c


def _assemble(R, p):
    """(..., 4, 4) from components (inverse of `_split`)."""
    zero = jnp.zeros_like(p[0])
    one = jnp.ones_like(p[0])
    rows = [jnp.stack([R[i][0], R[i][1], R[i][2], p[i]], -1) for i in range(3)]
    rows.append(jnp.stack([zero, zero, zero, one], -1))
    return jnp.stack(rows, -2)


def analytic_ik(
    robot, target: jax.Array, link: str | None = None, *, within_limits: bool = True
) -> AnalyticIKSolutions:
    """All closed-form IK solutions of a bundled (or structurally matching) 6-DOF robot.

    Supported: `jaxkin.robots.ur5()` (UR family, `ur_ik`), `puma560()` (`puma_ik`),
    `stanford_arm()` (`stanford_ik`), and any robot whose chain has one of these structures
    (e.g. a UR10 from its DH table or URDF with the UR zero pose, a PUMA-type `from_dh`
    model). `analytic_model` maps the robot's frames, offsets and joint directions onto the
    solver and checks the mapping by FK; the solutions come back in the robot's q
    convention, so ``jaxkin.link_pose(robot, q, link)`` reproduces the target.

    Args:
        robot: the robot (concrete leaves; close over it under `jax.jit`).
        target: (..., 4, 4) poses of `link` in the robot's root frame.
        link: end-effector link (default: `jaxkin.robots.end_effector(robot)`), placed after
            the last joint by fixed joints only.
        within_limits: mark solutions outside the robot's joint limits invalid (after moving
            revolute angles by +-2 pi into the limits where possible). Keyword-only.
    Returns:
        `AnalyticIKSolutions` with q (..., n_solutions, 6) (8 for UR/PUMA, 4 for Stanford;
        slots as in `UR_BRANCHES` / `PUMA_BRANCHES` / `STANFORD_BRANCHES`) and valid.
    Raises:
        ValueError: bad target shape, or no solver fits the robot.
    """
    target = _check_target(target, "analytic_ik")
    model = analytic_model(robot, link)
    R, p = _split(target)
    R, p = _apply_const(host.inverse(model.base), R, p, host.inverse(model.tool))
    sol = _SOLVERS[model.family](model.params, _assemble(R, p))
    dtype = target.dtype
    sign = jnp.asarray(model.sign, dtype)
    q = sol.q * sign + jnp.asarray(model.offset, dtype)
    rev = np.asarray(_REVOLUTE[model.family])
    if not (np.all(model.sign == 1) and np.all(model.offset == 0)):
        q = jnp.where(jnp.asarray(rev), wrap_angle(q), q)
    valid = sol.valid
    if within_limits:
        q, valid = _apply_limits(q, valid, model.lower, model.upper, rev)
    return AnalyticIKSolutions(q, valid)
