"""Closed-form IK for a `Robot`: read a solver's parameters from the robot, then solve.

Internal to `jaxkin.ik.closed_form` (import the public names from there). `analytic_model`
maps a robot's chain onto one of the solvers in `jaxkin.ik.closed_form.solvers` (host-side,
float64, checked by FK) and `analytic_ik` applies that mapping around the solver.
"""

from __future__ import annotations

import functools
import weakref
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.ik.closed_form.chain import chain_fk, concrete
from jaxkin.ik.closed_form.polish import polish, pose_residual
from jaxkin.ik.closed_form.solvers import (
    AnalyticIKSolutions,
    OPWParameters,
    PumaParameters,
    StanfordParameters,
    URParameters,
    apply_limits,
    check_target,
    opw_ik,
    puma_ik,
    split_pose,
    stanford_ik,
    ur_ik,
)
from jaxkin.ik.closed_form.srs import srs_analytic_ik
from jaxkin.ik.problem import check_positive
from jaxkin.lie import host
from jaxkin.lie._numerics import wrap_angle

__all__ = [
    "DEVIATION_SAMPLES",
    "NEAR_LIMIT",
    "POLISH_ITERATIONS",
    "AnalyticModel",
    "analytic_ik",
    "analytic_model",
    "default_tolerances",
]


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
        deviation: (position m, rotation rad): the largest FK difference between the robot
            and this nominal model over `DEVIATION_SAMPLES` random configurations within
            limits (rounding error, ~1e-16, for a robot of the family).
        exact: the robot is of the family (FK agrees to 1e-9 entry-wise): `analytic_ik`
            returns the closed form as is; False: the robot is near it (`NEAR_LIMIT`), and
            `analytic_ik` polishes each branch on the robot's own FK.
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
    deviation: tuple = (0.0, 0.0)
    exact: bool = True


_SOLVERS = {"opw": opw_ik, "puma": puma_ik, "stanford": stanford_ik, "ur": ur_ik}
_REVOLUTE = {
    "opw": (True,) * 6,
    "puma": (True,) * 6,
    "stanford": (True, True, False, True, True, True),
    "ur": (True,) * 6,
}


def _np(x) -> np.ndarray:
    return concrete(x, "analytic_ik")


def _chain(robot, link: str) -> list[int]:
    """Joint indices (into robot.joints) of the moving joints above `link`, root first."""
    joints = [robot.link_joint[i] for i in robot.ancestors(link) if robot.link_joint[i] >= 0]
    return [j for j in joints if robot.joints[j].kind != "fixed"]


def _np_chain(robot, link: str, q) -> tuple[np.ndarray, list[np.ndarray]]:
    """Host float64 FK of the chain to `link` at coordinates q (with ``robot.q_offset``):
    T_world_link and each moving joint's frame before its motion (`chain.chain_fk`)."""
    off = _np(robot.q_offset)
    motions = [float(q[robot.joints[j].q_index[0]]) + off[j] if robot.joints[j].mimic < 0
               else 0.0 for j in _chain(robot, link)]
    T, frames, _ = chain_fk(robot, link, motions, who="analytic_ik")
    return T, frames


def _dh_rows(robot, joints, kinds: str, tol: float) -> tuple[list, np.ndarray]:
    """Standard-DH rows (a, alpha, d, theta) of a `from_dh` chain, and its base transform.

    Revolute rows come from origin = I, post = Tz(d) Tx(a) Rx(alpha), theta offset =
    ``q_offset``; prismatic rows from origin = Rz(theta), post = Tx(a) Rx(alpha), d offset =
    ``q_offset`` (`jaxkin.model.dh`). The first joint's origin is the base. Raises
    ValueError naming the joint that was not built that way (entries off by more than `tol`).
    """
    Tp = _np(robot.T_parent_joint)
    Tc = _np(robot.T_joint_child)
    off = _np(robot.q_offset)
    ax = _np(robot.axis)
    rows, base = [], np.eye(4)
    for k, (j, kind) in enumerate(zip(joints, kinds, strict=True)):
        info = robot.joints[j]
        want = "revolute" if kind == "R" else "prismatic"
        if info.kind != want or info.mimic >= 0 or not np.allclose(ax[j], (0, 0, 1), atol=tol):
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
        if not np.allclose(post, want_post, atol=tol):
            raise ValueError(f"joint {info.name!r}: post-transform is not Tz(d) Tx(a) Rx(alpha)")
        if k == 0:
            base = Tp[j] @ host.inverse(fixed)
        elif not np.allclose(Tp[j], fixed, atol=tol):
            raise ValueError(f"joint {info.name!r}: origin is not a standard DH origin")
        rows.append((a, alpha, d, theta))
    if tol > EXACT_TOL:
        base = _rigid(base)
    return rows, base


def _dh_fk_np(rows, kinds: str, q) -> np.ndarray:
    """Standard DH FK (host, float64) of rows (a, alpha, d, theta_off) at q."""
    T = np.eye(4)
    for (a, alpha, d, th), kind, qi in zip(rows, kinds, q, strict=True):
        theta, dd = (qi + th, d) if kind == "R" else (th, qi + d)
        T = T @ host.dh_transform(a, alpha, dd, theta)
    return T


def _check_alpha(rows, want, name, tol):
    got = np.array([r[1] for r in rows])
    if not np.allclose(np.cos(got - np.asarray(want)), 1.0, atol=max(tol, 1e-12)):
        raise ValueError(f"{name}: DH alpha {np.round(got, 6).tolist()} != {want}")


def _rigid(T: np.ndarray) -> np.ndarray:
    """The rigid transform nearest to T (rotation block projected onto SO(3) by SVD)."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.eye(4)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    out[:3, 3] = T[:3, 3]
    return out


def _puma_model(robot, link, joints, tol):
    rows, base = _dh_rows(robot, joints, "RRRRRR", tol)
    want = (np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0)
    _check_alpha(rows, want, "puma", tol)
    (a1, _, d1, _), (a2, _, d2, _), (a3, _, d3, _), (a4, _, d4, _), (a5, _, d5, _), (
        a6, _, d6, _) = rows  # fmt: skip
    if max(abs(a4), abs(a5), abs(a6), abs(d5)) > max(tol, 1e-12):
        raise ValueError("puma: needs a4 = a5 = a6 = d5 = 0 (spherical wrist)")
    params = PumaParameters(
        d1=d1, a1=a1, a2=a2, a3=a3, d3=d2 + d3, d4=d4, d6=d6,
        theta_offset=tuple(r[3] for r in rows),
    )  # fmt: skip
    if tol > EXACT_TOL:  # the nominal table: the exact alphas, a spherical wrist
        rows = [(a1, want[0], d1, rows[0][3]), (a2, 0.0, d2, rows[1][3]),
                (a3, want[2], d3, rows[2][3]), (0.0, want[3], d4, rows[3][3]),
                (0.0, want[4], 0.0, rows[4][3]), (0.0, 0.0, d6, rows[5][3])]  # fmt: skip
    fk = lambda theta: _dh_fk_np(rows, "RRRRRR", theta)  # noqa: E731
    return "puma", params, base, np.ones(6), np.zeros(6), fk


def _stanford_model(robot, link, joints, tol):
    rows, base = _dh_rows(robot, joints, "RRPRRR", tol)
    want = (-np.pi / 2, np.pi / 2, 0, -np.pi / 2, np.pi / 2, 0)
    _check_alpha(rows, want, "stanford", tol)
    small = max(tol, 1e-12)
    if max(abs(r[0]) for r in rows) > small or max(abs(rows[i][2]) for i in (3, 4)) > small:
        raise ValueError("stanford: needs a = 0 and d4 = d5 = 0")
    theta = [r[3] for r in rows]
    params = StanfordParameters(
        d1=rows[0][2], d2=rows[1][2], d6=rows[5][2], theta3=theta[2], d3_offset=rows[2][2]
    )
    # The solver returns DH thetas (robot q = theta - theta_offset) and the prismatic
    # coordinate d3 - d_table directly; its FK rows carry no revolute theta offsets.
    offset = np.array([-theta[0], -theta[1], 0.0, -theta[3], -theta[4], -theta[5]])
    solver_rows = [(a, al, d, th if i == 2 else 0.0) for i, (a, al, d, th) in enumerate(rows)]
    if tol > EXACT_TOL:  # the nominal table
        pairs = enumerate(zip(solver_rows, want, strict=True))
        solver_rows = [(0.0, al, 0.0 if i in (3, 4) else d, th) for i, ((_, _, d, th), al) in pairs]
    fk = lambda theta: _dh_fk_np(solver_rows, "RRPRRR", theta)  # noqa: E731
    return "stanford", params, base, np.ones(6), offset, fk


def _closest_points(p1, w1, p2, w2):
    """Closest points of lines p1 + s w1 and p2 + t w2 (non-parallel)."""
    n = np.cross(w1, w2)
    nn = n @ n
    if nn < 1e-18:
        raise ValueError("expected intersecting (non-parallel) axes")
    d = p2 - p1
    s = np.cross(d, w2) @ n / nn
    t = np.cross(d, w1) @ n / nn
    return p1 + s * w1, p2 + t * w2


def _zero_pose_axes(robot, link, joints):
    """Tool pose, unit joint axes (6, 3) and a point on each axis (6, 3) at q = 0 (world)."""
    for j in joints:
        if robot.joints[j].kind not in ("revolute", "continuous") or robot.joints[j].mimic >= 0:
            raise ValueError(f"joint {robot.joints[j].name!r} is not revolute")
    M, frames = _np_chain(robot, link, np.zeros(robot.num_joints))
    ax = _np(robot.axis)
    w = np.stack([F[:3, :3] @ ax[j] for F, j in zip(frames, joints, strict=True)])
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    pts = np.stack([F[:3, 3] for F in frames])
    return M, w, pts


def _unit(v):
    return v / np.linalg.norm(v)


def _ur_model(robot, link, joints, tol):
    """UR DH parameters, base and joint signs from the zero-pose joint axes (any model).

    The robot's q = 0 must be the UR DH zero pose (arm stretched perpendicular to axis 1,
    axis 5 parallel to axis 1, axis 6 parallel to axis 2), as in Universal Robots' own
    models and in MR Example 4.5; offsets, if any, are left to the FK check to reject.
    Near the family (tol > `EXACT_TOL`) the base frame is made orthonormal and the
    lengths are read the same way (projections onto the nominal directions).
    """
    try:
        M, w, pts = _zero_pose_axes(robot, link, joints)
    except ValueError as err:
        raise ValueError(f"ur: {err}") from None
    z0 = w[0]
    for i, j in ((1, 2), (1, 3)):
        if np.linalg.norm(np.cross(w[i], w[j])) > tol:
            raise ValueError("ur: axes 2, 3, 4 must be parallel")
    if abs(w[0] @ w[1]) > tol or abs(w[3] @ w[4]) > tol or abs(w[4] @ w[5]) > tol:
        raise ValueError("ur: needs axis 1 _|_ 2, 4 _|_ 5, 5 _|_ 6")
    try:
        o1, o1b = _closest_points(pts[0], w[0], pts[1], w[1])
        o4, o4b = _closest_points(pts[3], w[3], pts[4], w[4])
        o5, o5b = _closest_points(pts[4], w[4], pts[5], w[5])
    except ValueError as err:
        raise ValueError(f"ur: {err}") from None
    if np.linalg.norm(o1 - o1b) > tol:
        raise ValueError("ur: axes 1 and 2 must intersect")
    d23 = pts[2] - pts[1]
    d23 -= (d23 @ w[1]) * w[1]
    a2 = float(np.linalg.norm(d23))
    if a2 < 1e-9 or abs(d23 @ z0) > tol:
        raise ValueError("ur: at q = 0 the upper arm must be perpendicular to axis 1")
    x0 = d23 / a2
    if tol > EXACT_TOL:
        x0 = _unit(x0 - (x0 @ z0) * z0)
    y0 = np.cross(z0, x0)
    z1 = -y0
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
    if np.any(np.abs([w[i] @ dirs[i] for i in range(6)]) < 1 - max(tol, 1e-9)):
        raise ValueError("ur: the zero pose is not the UR DH zero pose")
    params = URParameters(d1=d1, a2=a2, a3=a3, d4=d4, d5=d5, d6=d6)
    rows = [(0.0, np.pi / 2, d1, 0.0), (a2, 0.0, 0.0, 0.0), (a3, 0.0, 0.0, 0.0),
            (0.0, np.pi / 2, d4, 0.0), (0.0, -np.pi / 2, d5, 0.0), (0.0, 0.0, d6, 0.0)]  # fmt: skip
    fk = lambda theta: _dh_fk_np(rows, "RRRRRR", theta)  # noqa: E731
    return "ur", params, base, sign, np.zeros(6), fk


def _opw_fk_np(P: OPWParameters, theta) -> np.ndarray:
    """Host float64 FK of the OPW chain (see `OPWParameters`) at geometric angles theta."""
    t1, t2, t3, t4, t5, t6 = (float(t) for t in theta)
    return (host.rot_z(t1) @ host.trans(P.a1, P.b, P.c1) @ host.rot_y(t2)
            @ host.trans(0.0, 0.0, P.c2) @ host.rot_y(t3) @ host.trans(P.a2, 0.0, P.c3)
            @ host.rot_z(t4) @ host.rot_y(t5) @ host.rot_z(t6)
            @ host.trans(0.0, 0.0, P.c4))  # fmt: skip


def _opw_model(robot, link, joints, tol):
    """OPW parameters, base, signs and offsets from the zero-pose joint axes (any model).

    The base frame puts axis 1 on z and axis 2 on y (so geometric theta1 = 0 at q = 0),
    its origin at joint 1's frame origin; in that frame joint 2's axis gives (a1, c1), joint
    3's axis c2 and the upper arm angle theta2, axis 4 the forearm angle theta2 + theta3 and,
    with the wrist centre (where axes 4, 5, 6 meet), a2, c3 and b; axes 5 and 6 give theta4
    and theta5 at q = 0, and c4 is the tool's distance from the wrist centre along axis 6.
    The geometric angles at q = 0 become the joint offsets; joint 3 may turn either way.
    """
    try:
        M, w, pts = _zero_pose_axes(robot, link, joints)
    except ValueError as err:
        raise ValueError(f"opw: {err}") from None
    if np.linalg.norm(np.cross(w[1], w[2])) > tol:
        raise ValueError("opw: axes 2 and 3 must be parallel")
    if max(abs(w[0] @ w[1]), abs(w[2] @ w[3]), abs(w[3] @ w[4]), abs(w[4] @ w[5])) > tol:
        raise ValueError("opw: needs axis 1 _|_ 2, 3 _|_ 4, 4 _|_ 5, 5 _|_ 6")
    try:
        c45 = _closest_points(pts[3], w[3], pts[4], w[4])
        c56 = _closest_points(pts[4], w[4], pts[5], w[5])
    except ValueError as err:
        raise ValueError(f"opw: {err}") from None
    corners = np.stack([*c45, *c56])
    centre = corners.mean(axis=0)
    if np.max(np.linalg.norm(corners - centre, axis=1)) > tol:
        raise ValueError("opw: axes 4, 5 and 6 must meet in one point (spherical wrist)")
    z0 = w[0]
    y0 = _unit(w[1] - (w[1] @ z0) * z0)
    x0 = np.cross(y0, z0)
    R0 = np.stack([x0, y0, z0], axis=1)
    origin = pts[0]
    local = lambda v: R0.T @ v  # noqa: E731
    a1, _, c1 = local(pts[1] - origin)
    x3, _, z3 = local(pts[2] - origin)
    c2 = float(np.hypot(x3 - a1, z3 - c1))
    if c2 < 1e-9:
        raise ValueError("opw: axes 2 and 3 coincide")
    t2 = float(np.arctan2(x3 - a1, z3 - c1))
    xc, b, zc = local(centre - origin)
    u4 = local(w[3])
    if abs(u4[1]) > tol:
        raise ValueError("opw: axis 4 must lie in the arm plane")
    phi = float(np.arctan2(u4[0], u4[2]))
    vx, vz = xc - x3, zc - z3
    a2 = float(np.cos(phi) * vx - np.sin(phi) * vz)
    c3 = float(np.sin(phi) * vx + np.cos(phi) * vz)
    R_phi = host.rot_y(phi)[:3, :3]
    u5 = R_phi.T @ local(w[4])
    t4 = float(np.arctan2(-u5[0], u5[1]))
    R4 = R_phi @ host.rot_z(t4)[:3, :3]
    u6 = R4.T @ local(w[5])
    t5 = float(np.arctan2(u6[0], u6[2]))
    c4 = float((M[:3, 3] - centre) @ w[5])
    theta0 = np.array([0.0, t2, phi - t2, t4, t5, 0.0])
    sign = np.array([1.0, 1.0, np.sign(w[2] @ y0), 1.0, 1.0, 1.0])
    base = np.eye(4)
    base[:3, :3] = R0
    base[:3, 3] = origin
    params = OPWParameters(a1=float(a1), a2=a2, b=float(b), c1=float(c1), c2=c2, c3=c3, c4=c4)
    return "opw", params, base, sign, -theta0 * sign, lambda theta: _opw_fk_np(params, theta)


EXACT_TOL = 1e-9
"""Structure and FK tolerance (float64, entry-wise) of a robot that is exactly of a family."""

NEAR_LIMIT = (0.02, 0.05)
"""How far a robot may be from the nearest nominal family model for `analytic_ik` to polish
its branches instead of refusing: (position m, rotation rad) of the largest FK difference
over `DEVIATION_SAMPLES` configurations (a UR5 with every joint placement off by 1 mm /
1 mrad is 1.5-5 mm / 1-3.5 mrad away)."""

DEVIATION_SAMPLES = 64
"""Random configurations (seeded, within limits clipped to +-pi) of the deviation figure."""

_NEAR_STRUCTURE_TOL = 0.2  # structure checks of the near reading (unit vectors, metres)
_EXTRACTORS = (("ur", _ur_model), ("puma", _puma_model), ("stanford", _stanford_model),
               ("opw", _opw_model))  # fmt: skip
_CACHE: dict = {}


def analytic_model(robot, link: str | None = None) -> AnalyticModel:
    """Map `robot`'s chain to `link` onto a closed-form solver, exactly or approximately.

    Tries each structure in turn (UR family and OPW (ortho-parallel basis, spherical wrist)
    from the zero-pose screw axes; PUMA-type and Stanford-type from standard-DH rows as built
    by `jaxkin.from_dh`), derives the solver's parameters, its base frame in the robot's root,
    the tool transform to `link`, and the per-joint signs and offsets, then checks
    ``T_world_link(q) == base @ T_solver(theta(q)) @ tool`` at random configurations
    (host-side, float64, `EXACT_TOL` entry-wise): a match is an exact model.

    If no family fits exactly (a calibrated robot: joint placements off by millimetres), the
    same readings run with loose structure checks, each giving the nominal family model
    nearest to the robot by that reading, and the one with the smallest FK deviation is
    returned with ``exact=False`` if its deviation is within `NEAR_LIMIT`. Its ``deviation``
    says how far the robot is from it. Results are cached per robot object and link.

    Args:
        robot: a `Robot` with concrete leaves (6 moving joints above `link`).
        link: the end-effector link (default the robot's tip link, `Robot.tip_link`).
    Returns:
        `AnalyticModel` (``family``, ``deviation``, ``exact`` say what was matched).
    Raises:
        ValueError: if no solver's structure fits, listing why each one was rejected, or if
            the nearest family is further than `NEAR_LIMIT` (naming it and the deviation).
        KeyError: for an unknown link.
    """
    return _entry(robot, link)[1]


def _entry(robot, link: str | None):
    """(robot weakref, model, per-options program cache) for `robot` and `link`."""
    link = robot.tip_link if link is None else robot.link_names[robot.link_index(link)]
    key = (id(robot), link)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is robot:
        return hit
    entry = (None, _build_model(robot, link), {})
    try:
        entry = (weakref.ref(robot), *entry[1:])
        weakref.finalize(robot, _CACHE.pop, key, None)
        _CACHE[key] = entry
    except TypeError:  # pragma: no cover - robots support weak references
        pass
    return entry


def _read(robot, link, joints, extract, tol) -> tuple[AnalyticModel, object]:
    family, params, base, sign, offset, fk = extract(robot, link, joints, tol)
    T0, _ = _np_chain(robot, link, np.zeros(6))
    # Solver tool frame at the robot's q = 0, then the fixed tool transform to `link`.
    theta0 = (np.zeros(6) - offset) * sign
    tool = host.inverse(base @ fk(theta0)) @ T0
    if tol > EXACT_TOL:
        tool = _rigid(tool)
    model = AnalyticModel(
        family=family, params=params, base=base, tool=tool, sign=sign, offset=offset,
        lower=_np(robot.lower), upper=_np(robot.upper), link=link,
    )  # fmt: skip
    return model, fk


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
            model, fk = _read(robot, link, joints, extract, EXACT_TOL)
        except ValueError as err:
            reasons.append(f"{name}: {err}" if not str(err).startswith(name) else str(err))
            continue
        err = _fk_mismatch(robot, model, fk)
        if err > EXACT_TOL:
            reasons.append(f"{name}: FK check failed (error {err:.2e})")
            continue
        return model._replace(deviation=_deviation(robot, model, fk))
    near = []
    for name, extract in _EXTRACTORS:
        try:
            model, fk = _read(robot, link, joints, extract, _NEAR_STRUCTURE_TOL)
        except ValueError:
            continue
        dev = _deviation(robot, model, fk)
        near.append((max(dev[0] / NEAR_LIMIT[0], dev[1] / NEAR_LIMIT[1]), name, model, dev))
    if near:
        score, name, model, dev = min(near, key=lambda c: c[0])
        if score <= 1.0:
            return model._replace(deviation=dev, exact=False)
        raise ValueError(
            f"analytic_ik: robot {robot.name!r} at link {link!r} is nearest to the {name!r} "
            f"closed-form family, but its FK deviates {dev[0]:.3g} m / {dev[1]:.3g} rad from "
            f"the nominal {name} model, beyond the near limit ({NEAR_LIMIT[0]} m / "
            f"{NEAR_LIMIT[1]} rad); use jaxkin.solve_ik"
        )
    raise ValueError(
        f"analytic_ik: no closed-form solver matches robot {robot.name!r} at link {link!r}: "
        + "; ".join(reasons)
    )


def _samples(model: AnalyticModel, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    return rng.uniform(lo, hi, size=(n, 6))


def _model_pose(model: AnalyticModel, fk, q) -> np.ndarray:
    return model.base @ fk((q - model.offset) * model.sign) @ model.tool


def _fk_mismatch(robot, model: AnalyticModel, fk) -> float:
    """Largest entry-wise difference of robot FK and mapped solver FK at 8 random q."""
    err = 0.0
    for q in _samples(model, 8):
        T, _ = _np_chain(robot, model.link, q)
        err = max(err, float(np.max(np.abs(_model_pose(model, fk, q) - T))))
    return err


def _deviation(robot, model: AnalyticModel, fk) -> tuple[float, float]:
    """Largest (position m, rotation rad) FK difference over `DEVIATION_SAMPLES` random q.

    Samples within the limits clipped to +-pi (joint ranges of +-2 pi repeat themselves).
    """
    lo, hi = np.maximum(model.lower, -np.pi), np.minimum(model.upper, np.pi)
    qs = np.random.default_rng(0).uniform(lo, hi, size=(DEVIATION_SAMPLES, 6))
    pos = rot = 0.0
    for q in qs:
        T, _ = _np_chain(robot, model.link, q)
        T_s = _model_pose(model, fk, q)
        pos = max(pos, float(np.linalg.norm(T_s[:3, 3] - T[:3, 3])))
        # |R_s - R|_F = 2 sqrt(2) sin(angle / 2)
        s = min(np.linalg.norm(T_s[:3, :3] - T[:3, :3]) / (2.0 * np.sqrt(2.0)), 1.0)
        rot = max(rot, float(2.0 * np.arcsin(s)))
    return pos, rot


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
    """(..., 4, 4) from components (inverse of `solvers.split_pose`)."""
    zero = jnp.zeros_like(p[0])
    one = jnp.ones_like(p[0])
    rows = [jnp.stack([R[i][0], R[i][1], R[i][2], p[i]], -1) for i in range(3)]
    rows.append(jnp.stack([zero, zero, zero, one], -1))
    return jnp.stack(rows, -2)


POLISH_ITERATIONS = 10
"""LM steps per branch on a robot near a family (quadratic convergence from mm-level starts)."""


def default_tolerances(dtype) -> tuple[float, float]:
    """Default (position m, rotation rad) residual below which a polished branch is valid:
    1e-9 in float64, 1e-4 in float32 (its FK alone rounds at ~1e-7 m on a 1 m arm)."""
    eps = float(jnp.finfo(dtype).eps)
    return (1e-9, 1e-9) if eps < 1e-12 else (1e-4, 1e-4)


def analytic_ik(
    robot, target: jax.Array, link: str | None = None, *, within_limits: bool = True,
    arm_angle=None,
    pos_tol: float | None = None, rot_tol: float | None = None, residual: bool | None = None,
) -> AnalyticIKSolutions:
    """All closed-form IK solutions of a 6-DOF robot of (or near) a closed-form family.

    Supported: `jaxkin.robots.ur5()` (UR family, `ur_ik`), `puma560()` (`puma_ik`),
    `stanford_arm()` (`stanford_ik`), and any robot whose chain has one of these structures
    or the OPW one (`opw_ik`; e.g. a UR10 from its DH table or URDF with the UR zero pose, a
    PUMA-type `from_dh` model, a KUKA / ABB arm built joint by joint). `analytic_model` maps
    the robot's frames, offsets and joint directions onto the solver and checks the mapping
    by FK; the solutions come back in the robot's q convention, so
    ``jaxkin.link_pose(robot, q, link)`` reproduces the target.

    A robot near a family (a calibrated one: ``analytic_model(robot).exact`` is False, its
    ``deviation`` within `NEAR_LIMIT`) gets the nominal family model's branches, each then
    polished by `POLISH_ITERATIONS` batched Levenberg-Marquardt steps on the robot's own FK
    (`jaxkin.ik.closed_form.polish`); a branch is valid if it exists on the nominal model,
    its polished residual is within (`pos_tol`, `rot_tol`) and (with `within_limits`) it
    lies within the limits. Targets next to a branch's reach boundary or a singularity may
    lose that branch (it does not exist on the nominal model, or LM has not converged).

    Called eagerly, the whole computation is one jitted program, cached per robot, link,
    options, target shape and dtype (the model is read once on the host and cached too).

    Args:
        robot: the robot (concrete leaves; close over it under `jax.jit`).
        target: (..., 4, 4) poses of `link` in the robot's root frame.
        link: end-effector link (default: `Robot.tip_link`), placed after
            the last joint by fixed joints only.
        within_limits: mark solutions outside the robot's joint limits invalid (after moving
            revolute angles by +-2 pi into the limits where possible). Keyword-only.
        arm_angle: 7-DOF SRS arms only (`jaxkin.robots.iiwa14()`): (...) arm angles,
            broadcasting against the target's leading axes; the solutions are those of
            `srs_ik`, q (..., 8, 7) in `SRS_BRANCHES` order. Keyword-only.
        pos_tol, rot_tol: residual (m, rad) below which a polished branch is valid; default
            `default_tolerances` of the target's dtype. Unused for exact models. Keyword-only.
        residual: measure each solution's residual by the robot's FK. None (default): on
            robots near a family (where it decides validity) and not on exact models (whose
            solutions are exact to rounding; the FK of every slot would triple the cost);
            True: on exact models too. Keyword-only.
    Returns:
        `AnalyticIKSolutions` with q (..., n_solutions, 6) (8 for UR/PUMA/OPW, 4 for
        Stanford; slots as in `UR_BRANCHES` / `PUMA_BRANCHES` / `OPW_BRANCHES` /
        `STANFORD_BRANCHES`), valid (..., n_solutions), and residual (..., n_solutions, 2)
        (None where not measured): position error (m) and rotation angle error (rad) of each
        slot's FK pose on the robot against its target (finite in invalid slots too).
    Raises:
        ValueError: bad target shape or tolerance, no solver fits the robot, or it is
            further than `NEAR_LIMIT` from the nearest family (the message names both).
    """
    target = check_target(target, "analytic_ik")
    if arm_angle is not None or robot.num_joints == 7:  # 7-DOF SRS arms (closed_form/srs.py)
        return srs_analytic_ik(robot, target, arm_angle, link, within_limits=within_limits)
    _, model, programs = _entry(robot, link)
    tols = default_tolerances(target.dtype)
    tols = tuple(
        d if v is None else check_positive(name, v, unit)
        for v, d, name, unit in ((pos_tol, tols[0], "pos_tol", "m"),
                                 (rot_tol, tols[1], "rot_tol", "rad"))
    )  # fmt: skip
    measure = (not model.exact) or bool(residual)
    key = (bool(within_limits), tols, measure)
    program = programs.get(key)
    if program is None:
        program = programs[key] = jax.jit(functools.partial(
            _solve, model, within_limits=bool(within_limits), tols=tols, measure=measure
        ))  # fmt: skip
    return program(robot, target)


def _solve(model: AnalyticModel, robot, target, *, within_limits: bool, tols, measure: bool):
    """The jitted body of `analytic_ik` (model and options static, robot and target traced)."""
    R, p = split_pose(target)
    R, p = _apply_const(host.inverse(model.base), R, p, host.inverse(model.tool))
    sol = _SOLVERS[model.family](model.params, _assemble(R, p))
    dtype = target.dtype
    sign = jnp.asarray(model.sign, dtype)
    q = sol.q * sign + jnp.asarray(model.offset, dtype)
    rev = np.asarray(_REVOLUTE[model.family])
    robot = robot.astype(dtype) if robot.dtype != dtype else robot
    if robot.T_world_base is not None:  # targets are in the root frame, as the model's
        robot = robot.replace(T_world_base=None)
    link = robot.link_index(model.link)
    if not model.exact:
        q = polish(robot, q, target, link, POLISH_ITERATIONS)
        q = jnp.where(jnp.asarray(rev), wrap_angle(q), q)
    elif not (np.all(model.sign == 1) and np.all(model.offset == 0)):
        q = jnp.where(jnp.asarray(rev), wrap_angle(q), q)
    valid = sol.valid
    if within_limits:
        q, valid = apply_limits(q, valid, model.lower, model.upper, rev)
    if not measure:
        return AnalyticIKSolutions(q, valid)
    residual = pose_residual(robot, q, target, link)
    if not model.exact:
        valid = valid & (residual[..., 0] <= tols[0]) & (residual[..., 1] <= tols[1])
    return AnalyticIKSolutions(q, valid, residual)
