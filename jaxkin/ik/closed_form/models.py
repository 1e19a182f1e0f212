"""Closed-form IK for a `Robot`: read a solver's parameters from the robot, then solve.

Internal to `jaxkin.ik.closed_form` (import the public names from there). `analytic_model`
maps a robot's chain onto one of the solvers in `jaxkin.ik.closed_form.solvers` (host-side,
float64, checked by FK) and `analytic_ik` applies that mapping around the solver.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.ik.closed_form.solvers import (
    AnalyticIKSolutions,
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
from jaxkin.lie import host
from jaxkin.lie._numerics import wrap_angle

__all__ = ["AnalyticModel", "analytic_ik", "analytic_model"]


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
        link: the end-effector link (default the robot's tip link, `Robot.tip_link`).
    Returns:
        `AnalyticModel`.
    Raises:
        ValueError: if no solver's structure fits, listing why each one was rejected.
        KeyError: for an unknown link.
    """
    link = robot.tip_link if link is None else robot.link_names[robot.link_index(link)]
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
    """(..., 4, 4) from components (inverse of `solvers.split_pose`)."""
    zero = jnp.zeros_like(p[0])
    one = jnp.ones_like(p[0])
    rows = [jnp.stack([R[i][0], R[i][1], R[i][2], p[i]], -1) for i in range(3)]
    rows.append(jnp.stack([zero, zero, zero, one], -1))
    return jnp.stack(rows, -2)


def analytic_ik(
    robot, target: jax.Array, link: str | None = None, *, within_limits: bool = True,
    arm_angle=None,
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
        link: end-effector link (default: `Robot.tip_link`), placed after
            the last joint by fixed joints only.
        within_limits: mark solutions outside the robot's joint limits invalid (after moving
            revolute angles by +-2 pi into the limits where possible). Keyword-only.
        arm_angle: 7-DOF SRS arms only (`jaxkin.robots.iiwa14()`): (...) arm angles,
            broadcasting against the target's leading axes; the solutions are those of
            `srs_ik`, q (..., 8, 7) in `SRS_BRANCHES` order. Keyword-only.
    Returns:
        `AnalyticIKSolutions` with q (..., n_solutions, 6) (8 for UR/PUMA, 4 for Stanford;
        slots as in `UR_BRANCHES` / `PUMA_BRANCHES` / `STANFORD_BRANCHES`) and valid.
    Raises:
        ValueError: bad target shape, or no solver fits the robot.
    """
    target = check_target(target, "analytic_ik")
    if arm_angle is not None or robot.num_joints == 7:  # 7-DOF SRS arms (closed_form/srs.py)
        return srs_analytic_ik(robot, target, arm_angle, link, within_limits=within_limits)
    model = analytic_model(robot, link)
    R, p = split_pose(target)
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
        q, valid = apply_limits(q, valid, model.lower, model.upper, rev)
    return AnalyticIKSolutions(q, valid)
