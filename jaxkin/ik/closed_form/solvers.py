"""Closed-form IK solvers: the math of each structure, on solver parameters and poses.

Internal to `jaxkin.ik.closed_form` (import the public names from there). Besides the
solvers it holds the helpers that `jaxkin.ik.closed_form.models` shares (`check_target`,
`split_pose`, `apply_limits`); see the package docstring for the conventions, the branch
slots and the singular cases.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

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
    "OPWParameters",
    "PumaParameters",
    "StanfordParameters",
    "URParameters",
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
        residual: (..., n_solutions, 2) position (m) and rotation (rad) error of each
            slot's FK pose against its target, from `analytic_ik` (on the robot itself, for
            robots near a family or with ``residual=True``); None otherwise (and from the
            parameter-level solvers `ur_ik`, `opw_ik`, ...).
    """

    q: jax.Array
    valid: jax.Array
    residual: jax.Array | None = None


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


def check_target(target, where: str) -> jax.Array:
    target = jnp.asarray(target)
    if not jnp.issubdtype(target.dtype, jnp.floating):
        raise ValueError(f"{where}: target must be a float array, got dtype {target.dtype}")
    if target.ndim < 2 or target.shape[-2:] != (4, 4):
        raise ValueError(
            f"{where}: target: expected homogeneous transforms of shape (..., 4, 4), got "
            f"{tuple(target.shape)}"
        )
    return target


def split_pose(T):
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


def apply_limits(q, valid, lower, upper, revolute):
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
        q, valid = apply_limits(q, valid, lo, hi, rev)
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
    R, p = split_pose(target)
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
    target = check_target(target, "opw_ik")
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
    target = check_target(target, "puma_ik")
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
    target = check_target(target, "stanford_ik")
    dtype = target.dtype
    eps = _eps(dtype)
    slack = 1e3 * eps
    tiny = eps * eps
    k = target.ndim - 2
    d1, d2, d6, th3, d3_off = (_leaf(v, dtype) for v in params)
    R, p = split_pose(target)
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
    target = check_target(target, "ur_ik")
    dtype = target.dtype
    eps = _eps(dtype)
    slack = 1e3 * eps
    tiny = eps * eps
    k = target.ndim - 2
    d1, a2, a3, d4, d5, d6 = (_leaf(v, dtype) for v in params)
    R, p = split_pose(target)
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
