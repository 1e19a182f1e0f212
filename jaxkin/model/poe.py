"""Product-of-exponentials models: robots from screw axes, and screw axes from robots.

Space form (MR eq. 4.14) and body form (MR eq. 4.16) of serial-chain FK::

    T(q) = exp([S_1] q_1) ... exp([S_n] q_n) M = M exp([B_1] q_1) ... exp([B_n] q_n),

with S_i the screw axes in the space frame at the home configuration q = 0,
B_i = Ad_{M^-1} S_i the same axes in the end-effector frame (MR section 4.1.3), and M the
home pose of the end effector. Screw axes are rows ``(omega, v)``, angular first.

`from_poe` compiles a PoE description into the common `Robot` form (placement x joint motion
about an axis through the joint origin), so PoE robots share FK, Jacobians and IK with URDF and
DH robots. `to_poe` goes the other way for the serial chain between any two links of any
`Robot`. It is written in jax.numpy, so it is differentiable in the robot's leaves.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import host, se3
from jaxkin.model import joints as joint_table
from jaxkin.model.dh import parse_joint_types
from jaxkin.model.robot import Robot, RobotBuilder

__all__ = ["from_poe", "to_poe", "poe_coordinates"]

# Tolerance on |omega| in {0, 1}, |v| = 1 for prismatic screws and on the helical pitch.
_UNIT_TOL = 1e-6
_PITCH_TOL = 1e-9

# 1-DOF screw joints (the joint table's kinds with a `screw`, fixed excepted).
_SCREW_KINDS = tuple(k for k in joint_table.KINDS if k in joint_table.LEVEL_KINDS and k != "fixed")


def _infer_kind(w: np.ndarray, v: np.ndarray, i: int, where: str) -> str:
    nw = float(np.linalg.norm(w))
    if abs(nw - 1.0) <= _UNIT_TOL:
        return "helical" if abs(float(w @ v)) > _PITCH_TOL else "revolute"
    if nw <= _UNIT_TOL:
        nv = float(np.linalg.norm(v))
        if abs(nv - 1.0) > _UNIT_TOL:
            raise ValueError(
                f"{where}[{i}]: prismatic screw (omega = 0) needs |v| = 1, got |v| = {nv:.9g}"
            )
        return "prismatic"
    raise ValueError(
        f"{where}[{i}]: |omega| = {nw:.9g}; a screw axis needs |omega| = 1 (revolute or "
        "helical) or omega = 0 with |v| = 1 (prismatic), MR Definition 3.24"
    )


def from_poe(
    screws,
    M,
    *,
    body: bool = False,
    joint_types: str | Sequence[str] | None = None,
    name: str = "poe_robot",
    lower=None,
    upper=None,
    velocity=None,
    effort=None,
    link_names: Sequence[str] | None = None,
    joint_names: Sequence[str] | None = None,
    dtype=None,
) -> Robot:
    """A serial `Robot` whose end-effector FK is the product of exponentials.

    ``link_pose(robot, q, link_names[-1])`` equals MR's ``FKinSpace(M, S.T, q)`` (or
    ``FKinBody(M, B.T, q)`` with ``body=True``).

    Each joint gets a link frame whose axes are parallel to the space frame's at q = 0 and
    whose origin p_i is on the joint's screw axis, at the point closest to the previous joint
    origin (p_0 = space-frame origin; prismatic joints keep the previous origin). The joint
    then moves its link by a plain rotation, translation or screw motion about an axis through
    that origin, and for q = 0 up to joint i::

        T_world_link_i(q) = exp([S_1] q_1) ... exp([S_i] q_i) Trans(p_i).

    These joint frames are the robot's intermediate links; the last link is the end effector,
    placed by M.

    Args:
        screws: (n, 6) screw axes (omega, v), one row per joint: space frame S_i, or body
            frame B_i if `body` is True.
        M: (4, 4) home pose of the end effector in the space frame.
        body: screws are body-frame axes B_i (MR section 4.1.3); converted as S_i = Ad_M B_i.
        joint_types: None to infer from each screw (|omega| = 1: revolute, or helical with
            pitch h = omega . v when that is nonzero; omega = 0: prismatic), or "RRPH..." /
            a list of "R", "P", "H", "C" (continuous) or kind names, checked against the
            screws.
        name: robot name.
        lower, upper, velocity, effort: scalars or (n,) limits (default unbounded).
        link_names: n + 2 names: root (space frame), the n joint frames, the end effector.
            Default "base", "link1".."linkn", "ee".
        joint_names: n names (default "joint1".."jointn"); the fixed joint to the end
            effector is named "<end effector>_joint".
        dtype: float dtype of the Robot's leaves.
    Returns:
        The `Robot`.
    Raises:
        ValueError: on malformed screws (|omega| not 0 or 1, prismatic |v| != 1), a joint
            type that contradicts its screw, or a bad M.
    References:
        Lynch & Park, Modern Robotics (2017), section 4.1 (eqs. 4.14, 4.16).
    """
    S = np.asarray(screws, dtype=np.float64)
    if S.ndim == 1 and S.shape == (6,):
        S = S[None]
    if S.ndim != 2 or S.shape[1] != 6 or S.shape[0] == 0:
        raise ValueError(
            f"screws: expected shape (n, 6) with rows (omega, v), one per joint, got {S.shape}"
            " (MR's Slist is (6, n): pass Slist.T)"
        )
    if not np.all(np.isfinite(S)):
        raise ValueError("screws: entries must be finite")
    M = np.asarray(M, dtype=np.float64)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ValueError(f"M: expected a finite 4x4 home pose, got shape {M.shape}")
    R = M[:3, :3]
    if (
        np.abs(R.T @ R - np.eye(3)).max() > _UNIT_TOL
        or abs(np.linalg.det(R) - 1.0) > _UNIT_TOL
        or np.abs(M[3] - [0.0, 0.0, 0.0, 1.0]).max() > 0.0
    ):
        raise ValueError(
            "M: expected a homogeneous transform (rotation block in SO(3) to 1e-6, last row "
            f"[0, 0, 0, 1]); got\n{M}\n(jaxkin.se3.project gives the nearest valid pose)"
        )
    n = S.shape[0]
    where = "B" if body else "screws"
    if body:
        S = S @ host.adjoint(M).T
    links = (
        ["base", *(f"link{i + 1}" for i in range(n)), "ee"]
        if link_names is None
        else list(link_names)
    )
    if len(links) != n + 2:
        raise ValueError(
            f"link_names: expected {n + 2} names (base, {n} joint frames, end effector), "
            f"got {len(links)}"
        )
    names = [f"joint{i + 1}" for i in range(n)] if joint_names is None else list(joint_names)
    if len(names) != n:
        raise ValueError(f"joint_names: expected {n} names, got {len(names)}")
    inferred = [_infer_kind(S[i, :3], S[i, 3:], i, where) for i in range(n)]
    if joint_types is None:
        kinds = inferred
    else:
        kinds = parse_joint_types(joint_types, n, _SCREW_KINDS, "joint_types")
        for i, (k, k0) in enumerate(zip(kinds, inferred, strict=True)):
            if (k == "continuous" and k0 == "revolute") or k == k0:
                continue
            raise ValueError(
                f"joint_types[{i}] = {k!r} contradicts {where}[{i}] = {S[i].tolist()}, "
                f"which is a {k0} screw"
            )

    def per_joint(values, what):
        if values is None:
            return [None] * n
        v = np.asarray(values, dtype=np.float64)
        if v.ndim == 0:
            return [float(v)] * n
        if v.shape != (n,):
            raise ValueError(f"{what}: expected a scalar or {n} values, got shape {v.shape}")
        return [float(x) for x in v]

    lo, hi = per_joint(lower, "lower"), per_joint(upper, "upper")
    vel, eff = per_joint(velocity, "velocity"), per_joint(effort, "effort")
    builder = RobotBuilder(name, root=links[0], source=f"from_poe({name!r})")
    p_prev = np.zeros(3)
    for i in range(n):
        w, v = S[i, :3], S[i, 3:]
        pitch = 0.0
        if kinds[i] == "prismatic":
            axis, p = v, p_prev
        else:
            w = w / np.linalg.norm(w)
            pitch = float(w @ v) if kinds[i] == "helical" else 0.0
            q0 = np.cross(w, v)  # the point of the axis closest to the space-frame origin
            p = q0 + w * (w @ (p_prev - q0))
            axis = w
        builder.add_joint(
            names[i],
            kinds[i],
            links[i],
            links[i + 1],
            origin=host.trans(*(p - p_prev)),
            axis=axis,
            pitch=pitch,
            lower=lo[i],
            upper=hi[i],
            velocity=vel[i],
            effort=eff[i],
        )
        p_prev = p
    builder.add_joint(
        f"{links[-1]}_joint", "fixed", links[n], links[n + 1], origin=host.trans(*(-p_prev)) @ M
    )
    return builder.build(dtype)


def _serial_joints(robot: Robot, link, base_link) -> list[int]:
    """Joint indices from `base_link` down to `link`, checked to be PoE-representable."""
    tip = robot.link_index(robot.tip_link if link is None else link)
    base = 0 if base_link is None else robot.link_index(base_link)
    path = robot.ancestors(tip)
    if base not in path:
        raise ValueError(
            f"base_link {robot.link_names[base]!r} is not an ancestor of link "
            f"{robot.link_names[tip]!r}; the chain from it is "
            f"{[robot.link_names[i] for i in path]}"
        )
    joints = [robot.link_joint[i] for i in path[path.index(base) + 1 :]]
    for j in joints:
        info = robot.joints[j]
        if info.kind != "fixed" and info.kind not in _SCREW_KINDS:
            raise ValueError(
                f"joint {info.name!r} is a {info.kind} joint; a product of exponentials "
                "needs 1-DOF screw joints (revolute, continuous, prismatic, helical) and "
                "fixed joints only"
            )
        if info.mimic >= 0:
            raise ValueError(
                f"joint {info.name!r} mimics coordinate "
                f"{robot.joint_names[info.mimic]!r}; a product of exponentials needs one "
                "independent coordinate per screw"
            )
    return joints


def poe_coordinates(robot: Robot, link: str | int | None = None, base_link=None) -> tuple:
    """Indices into q of the coordinates the rows of `to_poe`'s screws multiply, in order.

    ``T_base_link(q) = PoE(S, M, q[..., poe_coordinates(robot, link, base_link)])``.
    """
    joints = _serial_joints(robot, link, base_link)
    return tuple(robot.joints[j].q_index[0] for j in joints if robot.joints[j].kind != "fixed")


def to_poe(
    robot: Robot,
    link: str | int | None = None,
    base_link: str | int | None = None,
    *,
    body: bool = False,
) -> tuple[jax.Array, jax.Array]:
    """Screw axes and home pose of the serial chain from `base_link` to `link`.

    With T_base_joint_i the pose of joint i's frame (before its motion) at q = 0 and a_i its
    unit axis there, the screw of joint i is S_i = Ad_{T_base_joint_i} s_i with
    s_i = (a, 0) for revolute/continuous, (0, a) for prismatic and (a, h a) for helical
    joints; in terms of a point p on the axis and w = R a that is (w, -w x p),
    (0, w), (w, -w x p + h w) (MR section 4.1.1). Joint offsets (``q_offset``, e.g. DH theta
    offsets) are part of the home configuration, so ``q = 0`` means every coordinate is 0.

    Args:
        robot: any `Robot`.
        link: the tip link (default: `Robot.tip_link`).
        base_link: the frame the screws and M are expressed in (default: the root). It must
            be an ancestor of `link`.
        body: return body-frame screws B_i = Ad_{M^-1} S_i (MR eq. 4.16) instead.
    Returns:
        (S, M): (n, 6) screw rows (omega, v) in chain order (their coordinates are
        `poe_coordinates(robot, link, base_link)`) and the (4, 4) home pose T_base_link(0),
        both in the robot's dtype. MR's Slist is ``S.T``.
    Raises:
        ValueError: if `base_link` is not an ancestor of `link`, or the chain has a joint
            that is not a 1-DOF screw joint (multi-DOF, rolling) or is a mimic joint; the
            message names the joint.
    References:
        Lynch & Park, Modern Robotics (2017), section 4.1.
    """
    joints = _serial_joints(robot, link, base_link)
    dtype = robot.dtype
    T = jnp.eye(4, dtype=dtype)
    rows = []
    for j in joints:
        info = robot.joints[j]
        A = T @ robot.T_parent_joint[j]
        if info.kind != "fixed":
            # The joint table's motion and twist at the home value (the offset).
            motion, local = joint_table.evaluate(robot, j, (robot.q_offset[j],))
            rows.append(se3.adjoint(A) @ local[0])
            A = A @ motion
        if info.has_post:
            A = A @ robot.T_joint_child[j]
        T = A
    S = jnp.stack(rows) if rows else jnp.zeros((0, 6), dtype)
    if body:
        S = S @ se3.adjoint(se3.inverse(T)).T
    return S, T
