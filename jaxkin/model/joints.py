"""Joint kinds: their degrees of freedom, coordinate order and motion (Handbook Tables 1.5-1.6).

Every joint places its child link relative to its parent link as

    T_parent_child(q) = T_parent_joint @ M_kind(q) @ T_joint_child

with ``T_parent_joint`` the fixed placement (URDF ``<origin>``), ``M_kind`` the joint motion
in the joint frame, and ``T_joint_child`` an optional fixed post-transform (identity for URDF,
the ``Tz(d) Tx(a) Rx(alpha)`` part of a standard DH link). The motions, with unit axis ``a``:

=============  ====  ============================  =========================================
kind           DOF   coordinates (q order)         M(q)
=============  ====  ============================  =========================================
fixed          0     -                             I
revolute       1     theta                         Rot(a, theta)
continuous     1     theta (unbounded)             Rot(a, theta)
prismatic      1     d                             Trans(d a)
helical        1     theta                         Rot(a, theta) Trans(h theta a), pitch h
cylindrical    2     theta, d                      Rot(a, theta) Trans(d a)
universal      2     theta1, theta2                Rot(a, theta1) Rot(a2, theta2)
spherical      3     rx, ry, rz                    exp([r]) (exponential coordinates)
planar         3     x, y, theta                   Trans(x u + y v) Rot(a, theta), u, v span a^perp
free           6     x, y, z, rx, ry, rz           Trans(x, y, z) exp([r]) (URDF floating)
rolling        1     theta                         disc of radius r_c rolling on a disc of
                                                   radius r_p in the joint x-y plane (below)
=============  ====  ============================  =========================================

Spherical and free joints use exponential coordinates for their rotation: exp is smooth and
surjective, so FK has no singularity; the map from q to angular velocity loses rank only at
|r| = 2 pi k (k >= 1), far from the default limits (|r| <= pi).

Rolling contact (Handbook section 1.3.2): the child disc (radius r_c) rolls without slipping on
the outside of the parent disc (radius r_p) centred at the joint frame origin. The coordinate
theta is the angle of the contact point about the joint z-axis; the child frame sits at the
child disc centre, (r_p + r_c) (cos theta, sin theta, 0), rotated about z by
theta (r_p + r_c) / r_c, so that the arc lengths r_p theta and r_c (phi - theta) agree.
A negative r_p rolls inside a ring of radius |r_p|.

Everything that depends on a joint's kind reads `KINDS`, the joint table below: its degrees of
freedom and coordinate names, its motion M(q), the local twist of each coordinate (the
Jacobian's columns), its coefficients in the level scan, and whether it takes a mimic relation.
Adding a kind means adding one `JointKind` entry here.

The motion and twist functions are written once on `jaxkin.lie.components` (tuples of arrays)
and take an `ops` namespace, `TRACED` (jax, inside the kernels) or `HOST` (numpy, float64, for
host-side model extraction), so host and traced code cannot disagree.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np

from jaxkin.lie import components as C
from jaxkin.lie._numerics import sincos, small_angle_threshold


@dataclasses.dataclass(frozen=True)
class JointParams:
    """The geometry of one joint as the table functions see it.

    Attributes:
        axis: unit axis (Vec); structural (0, 0, +-1) when `code` names a coordinate axis.
        axis2: second axis (universal) or in-plane direction u (planar), else zeros (Vec).
        pitch: helical pitch (m/rad).
        radius: (r_parent, r_child) of a rolling joint.
        code: static axis code ("z", "-x", ...) or "".
    """

    axis: tuple
    axis2: tuple
    pitch: object
    radius: tuple
    code: str = ""


@dataclasses.dataclass(frozen=True)
class JointKind:
    """One row of the joint table.

    Attributes:
        name: the kind, as written in URDF where URDF has it.
        dof: number of coordinates.
        suffixes: coordinate-name suffixes of multi-DOF kinds ("<joint>:<suffix>").
        scalar: a 1-DOF kind whose value accepts a mimic relation and an offset.
        unbounded: coordinates wrap (continuous) and carry no limits.
        angles: coordinates whose (cos, sin) the motion takes (computed once, batched).
        motion: (P, v, cs, ops) -> Motion M(q) in the joint frame; v the coordinate values,
            cs the (cos, sin) of the `angles` coordinates in that order.
        twists: (P, v, cs, ops) -> per coordinate k, the twist (w, v) of (dM/dq_k) M^-1 in the
            joint frame (angular, linear; Vecs): the Jacobian column before the frame change.
        screw: for kinds the level scan supports, P -> (kw, t): M(v) = [[Rot(a, kw v), v t]].
        constant_twists: the `twists` do not depend on the coordinate values, so the joint
            adds no term of its own to the kinematic Hessian (`jaxkin.kinematics.hessian`
            differentiates the others' twists by forward mode).
    """

    name: str
    dof: int
    motion: Callable
    twists: Callable
    suffixes: tuple[str, ...] = ()
    scalar: bool = False
    unbounded: bool = False
    angles: tuple[int, ...] = ()
    screw: Callable | None = None
    constant_twists: bool = False


def _so3_exp(r, ops):
    """Rotation (Mat) and left Jacobian (Mat) of the rotation vector r (Vec), series near 0."""
    xp = ops.xp
    t2 = C.dot(r, r)
    small = t2 < ops.small(t2)
    safe = xp.where(small, xp.ones_like(t2), t2)
    t = xp.sqrt(safe)
    s, c = xp.sin(t), xp.cos(t)
    a = xp.where(small, 1.0 - t2 / 6.0, s / t)                    # sin t / t
    b = xp.where(small, 0.5 - t2 / 24.0, (1.0 - c) / safe)        # (1 - cos t) / t^2
    d = xp.where(small, 1.0 / 6.0 - t2 / 120.0, (t - s) / (safe * t))  # (t - sin t) / t^3
    K = ((0.0, -r[2], r[1]), (r[2], 0.0, -r[0]), (-r[1], r[0], 0.0))
    K2 = C.mat_mul(K, K)

    def series(x, y):
        return tuple(tuple(C.add(C.add(1.0 if i == k else 0.0, C.mul(x, K[i][k])),
                                 C.mul(y, K2[i][k])) for k in range(3)) for i in range(3))

    return series(a, b), series(b, d)


def _host_small(x):
    return np.finfo(np.float64).eps ** 0.5


HOST = SimpleNamespace(xp=np, small=_host_small, sincos=lambda x: (np.sin(x), np.cos(x)))
"""numpy ops for host-side evaluation of the table (float64)."""


TRACED = SimpleNamespace(xp=jnp, small=lambda x: small_angle_threshold(x.dtype),
                         sincos=sincos)
"""jax ops for the traced kernels (the caller's dtype)."""


# ---- the kinds ------------------------------------------------------------------------------


def _fixed_motion(P, v, cs, ops):
    return None, None


def _revolute_motion(P, v, cs, ops):
    ((c, s),) = cs
    return C.rotation(P.axis, P.code, c, s), None


def _revolute_twists(P, v, cs, ops):
    return [(P.axis, C.ZERO3)]


def _prismatic_motion(P, v, cs, ops):
    return None, C.scale(v[0], P.axis)


def _prismatic_twists(P, v, cs, ops):
    return [(C.ZERO3, P.axis)]


def _helical_motion(P, v, cs, ops):
    ((c, s),) = cs
    return C.rotation(P.axis, P.code, c, s), C.scale(C.mul(P.pitch, v[0]), P.axis)


def _helical_twists(P, v, cs, ops):
    return [(P.axis, C.scale(P.pitch, P.axis))]


def _cylindrical_motion(P, v, cs, ops):
    ((c, s),) = cs
    return C.rotation(P.axis, P.code, c, s), C.scale(v[1], P.axis)


def _cylindrical_twists(P, v, cs, ops):
    return [(P.axis, C.ZERO3), (C.ZERO3, P.axis)]


def _universal_motion(P, v, cs, ops):
    (c1, s1), (c2, s2) = cs
    return C.mat_mul(C.rodrigues(P.axis, c1, s1), C.rodrigues(P.axis2, c2, s2)), None


def _universal_twists(P, v, cs, ops):
    (c1, s1), _ = cs
    return [(P.axis, C.ZERO3), (C.mat_vec(C.rodrigues(P.axis, c1, s1), P.axis2), C.ZERO3)]


def _spherical_motion(P, v, cs, ops):
    return _so3_exp(v, ops)[0], None


def _spherical_twists(P, v, cs, ops):
    Jl = _so3_exp(v, ops)[1]
    return [(C.column(Jl, k), C.ZERO3) for k in range(3)]


def _planar_point(P, v):
    w = C.cross(P.axis, P.axis2)
    return C.vadd(C.scale(v[0], P.axis2), C.scale(v[1], w)), w


def _planar_motion(P, v, cs, ops):
    ((c, s),) = cs
    return C.rodrigues(P.axis, c, s), _planar_point(P, v)[0]


def _planar_twists(P, v, cs, ops):
    p, w = _planar_point(P, v)
    return [(C.ZERO3, P.axis2), (C.ZERO3, w), (P.axis, C.cross(p, P.axis))]


def _free_motion(P, v, cs, ops):
    return _so3_exp(v[3:], ops)[0], tuple(v[:3])


def _free_twists(P, v, cs, ops):
    Jl = _so3_exp(v[3:], ops)[1]
    p = tuple(v[:3])
    cols = [C.column(Jl, k) for k in range(3)]
    return [(C.ZERO3, C.UNIT[a]) for a in "xyz"] + [(c, C.cross(p, c)) for c in cols]


def _rolling_terms(P, v, cs, ops):
    ((c, s),) = cs
    rp, rc = P.radius
    k = rp + rc
    sp, cp = ops.sincos(v[0] * (k / rc))
    return c, s, k, rp, rc, cp, sp


def _rolling_motion(P, v, cs, ops):
    c, s, k, _, _, cp, sp = _rolling_terms(P, v, cs, ops)
    return C.axis_rotation("z", cp, sp), (k * c, k * s, 0.0)


def _rolling_twists(P, v, cs, ops):
    c, s, k, rp, rc, _, _ = _rolling_terms(P, v, cs, ops)
    lin = k * rp / rc
    return [((0.0, 0.0, k / rc), (lin * s, -lin * c, 0.0))]


def _rotation_screw(P):
    return 1.0, C.ZERO3


def _prismatic_screw(P):
    return 0.0, P.axis


def _helical_screw(P):
    return 1.0, C.scale(P.pitch, P.axis)


def _fixed_screw(P):
    return 0.0, C.ZERO3


def _none(P, v, cs, ops):
    return []


KINDS: dict[str, JointKind] = {k.name: k for k in (
    JointKind("fixed", 0, _fixed_motion, _none, screw=_fixed_screw, constant_twists=True),
    JointKind("revolute", 1, _revolute_motion, _revolute_twists, scalar=True, angles=(0,),
              screw=_rotation_screw, constant_twists=True),
    JointKind("continuous", 1, _revolute_motion, _revolute_twists, scalar=True,
              unbounded=True, angles=(0,), screw=_rotation_screw, constant_twists=True),
    JointKind("prismatic", 1, _prismatic_motion, _prismatic_twists, scalar=True,
              screw=_prismatic_screw, constant_twists=True),
    JointKind("helical", 1, _helical_motion, _helical_twists, scalar=True, angles=(0,),
              screw=_helical_screw, constant_twists=True),
    JointKind("cylindrical", 2, _cylindrical_motion, _cylindrical_twists,
              suffixes=("theta", "d"), angles=(0,), constant_twists=True),
    JointKind("universal", 2, _universal_motion, _universal_twists,
              suffixes=("theta1", "theta2"), angles=(0, 1)),
    JointKind("spherical", 3, _spherical_motion, _spherical_twists, suffixes=("rx", "ry", "rz")),
    JointKind("planar", 3, _planar_motion, _planar_twists, suffixes=("x", "y", "theta"),
              angles=(2,)),
    JointKind("free", 6, _free_motion, _free_twists,
              suffixes=("x", "y", "z", "rx", "ry", "rz")),
    JointKind("rolling", 1, _rolling_motion, _rolling_twists, scalar=True, angles=(0,)),
)}
"""The joint table, by kind name."""

# Views of the table kept for callers that only need one column of it.
JOINT_DOF: dict[str, int] = {name: k.dof for name, k in KINDS.items()}
COORDINATE_SUFFIXES: dict[str, tuple[str, ...]] = {
    name: k.suffixes for name, k in KINDS.items() if k.suffixes}
SCALAR_KINDS = frozenset(name for name, k in KINDS.items() if k.scalar)
"""Kinds whose single coordinate accepts a mimic relation or an offset (q_eff = s q + o)."""
UNBOUNDED_KINDS = frozenset(name for name, k in KINDS.items() if k.unbounded)
"""Kinds whose coordinates are angles that wrap and carry no limits."""
LEVEL_KINDS = frozenset(name for name, k in KINDS.items() if k.screw is not None)
"""Kinds the level-scan traversal supports (1-DOF screw motions and fixed joints)."""
AXIS_CODED_KINDS = frozenset({"revolute", "continuous", "prismatic", "helical", "cylindrical"})
"""Kinds whose motion specialises on a coordinate-axis code (a static sparsity pattern)."""


def is_pure_rotation(kind: str) -> bool:
    """Whether M(q) is a rotation about the joint axis and nothing else (revolute-like)."""
    screw = KINDS[kind].screw
    if screw is None:
        return False
    gain, t = screw(JointParams(axis=(1.0, 0.0, 0.0), axis2=C.ZERO3, pitch=1.0, radius=(0, 1)))
    return gain == 1.0 and all(C.is_const(x, 0.0) for x in t)


def coordinate_names(joint_name: str, kind: str) -> tuple[str, ...]:
    """Names of the q entries a joint contributes, in q order."""
    k = KINDS[kind]
    if k.dof == 1:
        return (joint_name,)
    return tuple(f"{joint_name}:{s}" for s in k.suffixes)


def check_kind(kind: str, where: str) -> str:
    """Validate a joint kind, raising ValueError naming `where` and the valid kinds."""
    if kind not in KINDS:
        raise ValueError(
            f"{where}: unsupported joint type {kind!r}; expected one of {sorted(KINDS)}"
        )
    return kind


def params(robot, j: int) -> JointParams:
    """`JointParams` of joint j with the robot's (possibly traced) leaves as 0-d entries.

    Only the fields the kind reads are taken from the robot (the others are structural
    zeros), so tracing a kernel emits no indexing it does not need.
    """
    info = robot.joints[j]
    kind = info.kind
    zero3 = C.ZERO3
    axis = C.axis_vector(None, info.axis_code) if info.axis_code else (
        tuple(robot.axis[j, k] for k in range(3)))
    return JointParams(
        axis=axis,
        axis2=tuple(robot.axis2[j, k] for k in range(3)) if kind in _AXIS2_KINDS else zero3,
        pitch=robot.pitch[j] if kind == "helical" else 0.0,
        radius=(robot.radius[j, 0], robot.radius[j, 1]) if kind == "rolling" else (0.0, 1.0),
        code=info.axis_code,
    )


_AXIS2_KINDS = frozenset({"universal", "planar"})


def evaluate(robot, j: int, values, ops=TRACED):
    """(M(q) as a (4, 4) array, twists as a (dof, 6) array) of joint j, unbatched.

    `values` are the joint's coordinate values (effective values for 1-DOF kinds); `ops` is
    `TRACED` (jax, the robot's dtype) or `HOST` (numpy float64, concrete robots only).
    """
    kind = KINDS[robot.joints[j].kind]
    P = params(robot, j) if ops is TRACED else host_params(robot, j)
    v = tuple(values)
    cs = []
    for k in kind.angles:
        s, c = ops.sincos(v[k])
        cs.append((c, s))
    xp = ops.xp
    dtype = robot.dtype if ops is TRACED else np.float64

    def arr(x):
        return xp.asarray(x, dtype)

    R, p = C.filled(kind.motion(P, v, cs, ops))
    top = [xp.stack([arr(R[r][0]), arr(R[r][1]), arr(R[r][2]), arr(p[r])]) for r in range(3)]
    M = xp.stack([*top, xp.asarray([0.0, 0.0, 0.0, 1.0], dtype)])
    twists = [xp.stack([arr(x) for x in (*w, *u)]) for w, u in kind.twists(P, v, cs, ops)]
    S = xp.stack(twists) if twists else xp.zeros((0, 6), dtype)
    return M, S


def host_params(robot, j: int) -> JointParams:
    """`JointParams` of joint j as float64 numpy numbers (host side)."""
    info = robot.joints[j]
    axis = tuple(float(x) for x in np.asarray(robot.axis[j], np.float64))
    return JointParams(
        axis=C.axis_vector(axis, info.axis_code),
        axis2=tuple(float(x) for x in np.asarray(robot.axis2[j], np.float64)),
        pitch=float(robot.pitch[j]),
        radius=tuple(float(x) for x in np.asarray(robot.radius[j], np.float64)),
        code=info.axis_code,
    )


def host_motion(robot, j: int, values) -> np.ndarray:
    """M(q) of joint j as a float64 4x4 numpy array, for coordinate values `values`.

    `values` are the joint's own coordinate values (the effective value, scale * q + offset,
    for 1-DOF kinds); computed from the same table entry as the traced kernels.
    """
    kind = KINDS[robot.joints[j].kind]
    v = tuple(float(x) for x in np.atleast_1d(np.asarray(values, np.float64)))
    if len(v) != kind.dof:
        raise ValueError(f"joint {robot.joints[j].name!r}: expected {kind.dof} values, got {v}")
    return np.asarray(evaluate(robot, j, v, HOST)[0])
