"""Robots from Denavit-Hartenberg tables, standard (Spong) and modified (Craig) conventions.

Row i of a table holds ``(a, alpha, d, theta)`` and gives the transform from frame i-1 to
frame i:

* standard (Handbook section 1.4, Fig. 1.2; Spong, Robot Modeling and Control, eq. 3.10)::

      T_{i-1,i} = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)

* modified (Craig, Introduction to Robotics, eq. 3.6), where the row of joint i holds
  ``a_{i-1}`` and ``alpha_{i-1}`` of the link before it::

      T_{i-1,i} = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)

A revolute joint moves theta: ``theta_i = q_i + theta_offset_i`` with d_i fixed. A prismatic
joint moves d: ``d_i = q_i + d_i(table)``, the table's d acting as the offset, with theta_i
fixed at its ``theta_offset`` column value.

The rows become `RobotBuilder` joints so that **link i's frame is DH frame i**
(``T_parent_child = origin @ motion(q) @ post``, `jaxkin.model.joints`):

=========  =========  ==================================  =============  =====================
convention joint      origin (T_parent_joint)             motion         post (T_joint_child)
=========  =========  ==================================  =============  =====================
standard   revolute   I                                   Rz(q + theta)  Tz(d) Tx(a) Rx(alpha)
standard   prismatic  Rz(theta)                           Tz(q + d)      Tx(a) Rx(alpha)
modified   revolute   Rx(alpha) Tx(a) Tz(d)               Rz(q + theta)  -
modified   prismatic  Rx(alpha) Tx(a) Rz(theta)           Tz(q + d)      -
=========  =========  ==================================  =============  =====================

(Rz commutes with Tz, so each row equals the formula above.) The offset is the Robot leaf
``q_offset`` and the fixed parts are the leaves ``T_parent_joint`` / ``T_joint_child``, so
kinematic calibration can differentiate FK with respect to every DH parameter. The optional
``base`` transform is folded into the first joint's origin: link 0 (the root) is the frame
``base`` is given in, and for ``base = I`` it is DH frame 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from jaxkin.lie import host
from jaxkin.model.robot import Robot, RobotBuilder

__all__ = ["from_dh", "add_dh_chain", "parse_joint_types"]

_KIND_ALIASES = {
    "r": "revolute",
    "revolute": "revolute",
    "p": "prismatic",
    "prismatic": "prismatic",
    "h": "helical",
    "helical": "helical",
    "c": "continuous",
    "continuous": "continuous",
}


def parse_joint_types(
    joint_types: str | Sequence[str] | None, n: int, allowed: Sequence[str], where: str
) -> list[str]:
    """Per-joint kinds from a string like "RRPRRR" or a list of letters / kind names.

    Returns full kind names ("revolute", ...); None means all revolute. Raises ValueError
    naming `where` on a wrong length or a kind outside `allowed`.
    """
    if joint_types is None:
        return ["revolute"] * n
    items = list(joint_types) if isinstance(joint_types, str) else list(joint_types)
    if len(items) != n:
        raise ValueError(
            f"{where}: joint_types has {len(items)} entries for {n} joints: {joint_types!r}"
        )
    kinds = []
    for i, t in enumerate(items):
        kind = _KIND_ALIASES.get(str(t).lower())
        if kind is None or kind not in allowed:
            letters = sorted({k[0].upper() for k in allowed})
            raise ValueError(
                f"{where}: joint_types[{i}] = {t!r} is not supported; expected one of "
                f"{letters} or {sorted(allowed)}"
            )
        kinds.append(kind)
    return kinds


def _column(values, n: int | None, name: str) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 0 and n is not None:
        v = np.full(n, float(v))
    if v.ndim != 1 or (n is not None and v.shape[0] != n):
        want = "a 1-D sequence" if n is None else f"{n} values (one per joint)"
        raise ValueError(f"{name}: expected {want}, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: entries must be finite, got {v}")
    return v


def _per_joint(values, n: int, name: str) -> list:
    """None, a scalar, or n values -> list of n (None or float)."""
    if values is None:
        return [None] * n
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 0:
        return [float(v)] * n
    if v.shape != (n,):
        raise ValueError(f"{name}: expected a scalar or {n} values, got shape {v.shape}")
    return [float(x) for x in v]


def add_dh_chain(
    builder: RobotBuilder,
    parent: str,
    a,
    alpha,
    d,
    theta_offset=None,
    *,
    convention: str = "standard",
    joint_types: str | Sequence[str] | None = None,
    link_names: Sequence[str] | None = None,
    joint_names: Sequence[str] | None = None,
    base=None,
    lower=None,
    upper=None,
    velocity=None,
    effort=None,
) -> tuple[str, ...]:
    """Append a serial DH chain to `builder`, starting at link `parent` (its DH frame 0).

    Use it to mount DH arms on a larger tree (a torso, a mobile base) or to add fixed tool
    frames after the chain; `from_dh` is this plus a `RobotBuilder` and an optional tool.

    Args:
        builder: the builder to extend.
        parent: existing (or new root) link that carries frame 0 (after `base`).
        a, alpha, d, theta_offset: (n,) DH columns (see the module docstring for the
            convention; theta_offset defaults to 0).
        convention: "standard" (Spong / Handbook) or "modified" (Craig).
        joint_types: "RRP..." or a list of "R"/"P" (or "revolute"/"prismatic"); default all R.
        link_names: n names for DH frames 1..n (default "link1".."linkn").
        joint_names: n joint names (default "joint1".."jointn").
        base: optional 4x4 placement of DH frame 0 in `parent`.
        lower, upper, velocity, effort: scalars or (n,) per-joint limits (default unbounded).
    Returns:
        The names of the n links added, in chain order.
    Raises:
        ValueError: on columns of unequal length, non-finite values, an unknown convention or
            joint type, or name lists of the wrong length.
    """
    if convention not in ("standard", "modified"):
        raise ValueError(
            f"convention: expected 'standard' (Spong) or 'modified' (Craig), got {convention!r}"
        )
    a = _column(a, None, "a")
    n = a.shape[0]
    if n == 0:
        raise ValueError("a: a DH table needs at least one row")
    alpha = _column(alpha, n, "alpha")
    d = _column(d, n, "d")
    theta = np.zeros(n) if theta_offset is None else _column(theta_offset, n, "theta_offset")
    kinds = parse_joint_types(joint_types, n, ("revolute", "prismatic"), "joint_types")
    links = [f"link{i + 1}" for i in range(n)] if link_names is None else list(link_names)
    names = [f"joint{i + 1}" for i in range(n)] if joint_names is None else list(joint_names)
    if len(links) != n:
        raise ValueError(f"link_names: expected {n} names (DH frames 1..{n}), got {len(links)}")
    if len(names) != n:
        raise ValueError(f"joint_names: expected {n} names, got {len(names)}")
    B = np.eye(4) if base is None else np.asarray(base, dtype=np.float64)
    if B.shape != (4, 4):
        raise ValueError(f"base: expected a 4x4 transform, got shape {B.shape}")
    lo, hi = _per_joint(lower, n, "lower"), _per_joint(upper, n, "upper")
    vel, eff = _per_joint(velocity, n, "velocity"), _per_joint(effort, n, "effort")

    prev = parent
    for i in range(n):
        revolute = kinds[i] == "revolute"
        if convention == "standard":
            if revolute:
                origin, offset = np.eye(4), theta[i]
                post = host.trans(z=d[i]) @ host.trans(x=a[i]) @ host.rot_x(alpha[i])
            else:
                origin, offset = host.rot_z(theta[i]), d[i]
                post = host.trans(x=a[i]) @ host.rot_x(alpha[i])
        else:
            fixed = host.rot_x(alpha[i]) @ host.trans(x=a[i])
            if revolute:
                origin, offset = fixed @ host.trans(z=d[i]), theta[i]
            else:
                origin, offset = fixed @ host.rot_z(theta[i]), d[i]
            post = None
        if i == 0:
            origin = B @ origin
        builder.add_joint(
            names[i],
            kinds[i],
            prev,
            links[i],
            origin=origin,
            axis=(0.0, 0.0, 1.0),
            post=post,
            lower=lo[i],
            upper=hi[i],
            velocity=vel[i],
            effort=eff[i],
            offset=float(offset),
        )
        prev = links[i]
    return tuple(links)


def from_dh(
    a,
    alpha,
    d,
    theta_offset=None,
    *,
    convention: str = "standard",
    joint_types: str | Sequence[str] | None = None,
    name: str = "dh_robot",
    lower=None,
    upper=None,
    velocity=None,
    effort=None,
    base=None,
    tool=None,
    link_names: Sequence[str] | None = None,
    joint_names: Sequence[str] | None = None,
    dtype=None,
) -> Robot:
    """A serial `Robot` from a Denavit-Hartenberg table.

    Link i's frame is DH frame i (module docstring). q_i = 0 puts every joint at its table
    value: revolute theta_i = q_i + theta_offset_i, prismatic d_i = q_i + d_i.

    Args:
        a, alpha, d, theta_offset: (n,) DH columns in metres / radians (theta_offset default
            0; for a prismatic joint it is its fixed theta). Standard convention: row i is
            (a_i, alpha_i, d_i, theta_i). Modified convention: row i is
            (a_{i-1}, alpha_{i-1}, d_i, theta_i), as in Craig's tables.
        convention: "standard" or "modified".
        joint_types: "RRPRRR"-style string or list ("R"/"P" or "revolute"/"prismatic").
        name: robot name.
        lower, upper, velocity, effort: scalars or (n,) limits (default unbounded).
        base: optional 4x4 pose of DH frame 0 in the root link.
        tool: optional 4x4 fixed transform after the last DH frame (flange or TCP); it adds a
            fixed joint and one more link.
        link_names: n + 1 names (root, frames 1..n), plus one for the tool link when `tool`
            is given. Default "base", "link1".."linkn", "tool".
        joint_names: n names, plus optionally one for the tool's fixed joint. Default
            "joint1".."jointn", "tool_joint".
        dtype: float dtype of the Robot's leaves (default: JAX's default float).
    Returns:
        The `Robot`; its last link is the tool link if `tool` is given, else DH frame n.
    Raises:
        ValueError: on malformed tables, conventions, joint types, names or transforms.
    References:
        Handbook of Robotics (2016), section 1.4; Spong et al., Robot Modeling and Control,
        section 3.2; Craig, Introduction to Robotics, section 3.4.
    """
    n = _column(a, None, "a").shape[0]
    n_links = n + 1 + (tool is not None)
    links = (
        ["base", *(f"link{i + 1}" for i in range(n))] + (["tool"] if tool is not None else [])
        if link_names is None
        else list(link_names)
    )
    if len(links) != n_links:
        extra = " (root, DH frames, tool)" if tool is not None else " (root and DH frames)"
        raise ValueError(f"link_names: expected {n_links} names{extra}, got {len(links)}")
    joints = None if joint_names is None else list(joint_names)
    tool_joint = "tool_joint"
    if joints is not None:
        if len(joints) == n + 1 and tool is not None:
            tool_joint = joints.pop()
        elif len(joints) != n:
            raise ValueError(
                f"joint_names: expected {n} names"
                + (f" or {n + 1} with the tool joint" if tool is not None else "")
                + f", got {len(joints)}"
            )
    builder = RobotBuilder(name, root=links[0], source=f"from_dh({name!r})")
    add_dh_chain(
        builder,
        links[0],
        a,
        alpha,
        d,
        theta_offset,
        convention=convention,
        joint_types=joint_types,
        link_names=links[1 : n + 1],
        joint_names=joints,
        base=base,
        lower=lower,
        upper=upper,
        velocity=velocity,
        effort=effort,
    )
    if tool is not None:
        builder.add_joint(tool_joint, "fixed", links[n], links[n + 1], origin=tool)
    return builder.build(dtype)
