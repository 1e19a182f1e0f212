"""Kinematic model parameters as a flat vector: a mask over the Robot pytree (calibration).

A `ParameterMap` names a set of small perturbations of a robot's geometry and maps a flat
vector x (P,) onto them; x = 0 is the nominal model. It is what `jaxkin.calibration`
identifies and what `jaxkin.uncertainty` propagates. The groups, per joint j (any joint,
fixed ones included, unless noted):

=============  ===========================================  ============================
group          perturbation (x-components)                  names
=============  ===========================================  ============================
q_offset       q_offset[j] += dx (1-DOF joints)             ``<joint>.q_offset``
placement      T_parent_joint[j] <- T_parent_joint[j] exp(dxi)  ``<joint>.placement.rx`` ...
post           T_joint_child[j] <- T_joint_child[j] exp(dxi)    ``<joint>.post.rx`` ...
dh             T_joint_child[j] <- Tz(dd) T_joint_child[j] Tx(da) Rx(dalpha)
                                                            ``<joint>.dh.d|a|alpha``
base           T_world_base <- T_world_base exp(dxi)        ``base.rx`` ... ``base.tz``
tool           T_link_tool <- T_link_tool exp(dxi)          ``tool.rx`` ... ``tool.tz``
=============  ===========================================  ============================

Twist perturbations dxi = (rx, ry, rz, tx, ty, tz) are [angular; linear] and act on the
right, in the frame being perturbed (a minimal 6-parameter chart of SE(3) about the nominal
placement). The dh group is exact for standard-DH joints built by `jaxkin.from_dh`, whose
T_joint_child is Tz(d) Tx(a) Rx(alpha): Tz commutes into the front and Tx(a), Rx(alpha) with
each other, so Tz(d + dd) Tx(a + da) Rx(alpha + dalpha) = Tz(dd) T_joint_child Tx(da) Rx(dalpha)
(theta is the q_offset group). The base transform T_world_base (the robot's root in the
measurement frame) and the tool transform T_link_tool (the measured point or frame on the
link) are not Robot leaves; they are passed alongside and default to the identity.

`measurement_pose` evaluates T_world_tool(q; x) = T_world_base exp(xi_b) FK(robot(x), q)
T_link_tool exp(xi_t), and `parameter_jacobian` its body-twist derivative with respect to x.

References:
    J. M. Hollerbach, W. Khalil, M. Gautier, "Model identification", Springer Handbook of
    Robotics (2016), ch. 6 (kinematic calibration, minimal parameter sets).
    Lynch & Park, Modern Robotics (2017), ch. 3 (exponential coordinates of SE(3)).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.kinematics.fk import forward_kinematics, link_pose
from jaxkin.lie import se3
from jaxkin.model.robot import Robot

__all__ = [
    "GROUPS",
    "TWIST_COMPONENTS",
    "ParameterMap",
    "parameter_map",
    "measurement_pose",
    "parameter_jacobian",
    "parameter_jacobian_autodiff",
]

GROUPS = ("q_offset", "placement", "post", "dh", "base", "tool")
TWIST_COMPONENTS = ("rx", "ry", "rz", "tx", "ty", "tz")
DH_COMPONENTS = ("d", "a", "alpha")
_SCALAR = ("revolute", "prismatic", "continuous")
_TWIST_UNITS = ("rad",) * 3 + ("m",) * 3
_UNITS = {"placement": _TWIST_UNITS, "post": _TWIST_UNITS, "base": _TWIST_UNITS,
          "tool": _TWIST_UNITS, "dh": ("m", "m", "rad")}


@dataclasses.dataclass(frozen=True)
class ParameterMap:
    """Which geometric perturbations a flat parameter vector x holds (static, hashable).

    Attributes:
        robot_name: the robot it was built for.
        num_joints_all: number of joints (fixed included) of that robot.
        names: (P,) parameter names, e.g. ``"joint3.placement.ty"``, ``"base.rz"``.
        entries: (P,) (group, joint index or -1, component index) per parameter.
        units: (P,) "rad" or "m" per parameter.
    """

    robot_name: str
    num_joints_all: int
    names: tuple[str, ...]
    entries: tuple[tuple[str, int, int], ...]
    units: tuple[str, ...]

    @property
    def size(self) -> int:
        """P, the length of x."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of a parameter in x by name (KeyError with close names)."""
        try:
            return self.names.index(name)
        except ValueError:
            import difflib

            close = difflib.get_close_matches(name, self.names, n=3, cutoff=0.4)
            raise KeyError(f"unknown parameter {name!r}; closest: {close}") from None

    def group_indices(self, group: str) -> np.ndarray:
        """Indices into x of the parameters of one group."""
        if group not in GROUPS:
            raise ValueError(f"group: expected one of {GROUPS}, got {group!r}")
        return np.asarray([k for k, e in enumerate(self.entries) if e[0] == group], np.int64)

    def _check(self, robot: Robot, x: jax.Array) -> jax.Array:
        if robot.name != self.robot_name or len(robot.joints) != self.num_joints_all:
            raise ValueError(f"params: built for robot {self.robot_name!r} with "
                             f"{self.num_joints_all} joints, got {robot.name!r} with "
                             f"{len(robot.joints)}")
        x = jnp.asarray(x, robot.dtype)
        if x.shape != (self.size,):
            raise ValueError(f"x: expected shape ({self.size},) for {self.size} parameters, "
                             f"got {tuple(x.shape)}")
        return x

    def _twists(self, x: jax.Array, group: str, n: int) -> jax.Array:
        """(n, k) per-joint (or per-frame) components of `group` scattered from x."""
        k = 3 if group == "dh" else 6
        rows = [(e[1] if e[1] >= 0 else 0, e[2], i) for i, e in enumerate(self.entries)
                if e[0] == group]
        out = jnp.zeros((n, k), x.dtype)
        if not rows:
            return out
        j, c, i = (np.asarray(v) for v in zip(*rows, strict=True))
        return out.at[j, c].set(x[i])

    def twists(self, x: jax.Array, n: int) -> jax.Array:
        """All twist perturbations stacked, (2 n + 2, 6) + dh (n, 3) (internal layout).

        Rows: placement of each joint, post of each joint, base, tool; absent entries are 0.
        """
        return jnp.concatenate([self._twists(x, "placement", n), self._twists(x, "post", n),
                                self._twists(x, "base", 1), self._twists(x, "tool", 1)])

    def transforms(self, x: jax.Array, n: int) -> dict[str, jax.Array]:
        """exp of every perturbation in one batched call (one compile, not six).

        Returns:
            {"placement": (n, 4, 4), "post": (n, 4, 4), "dh_z": (n, 4, 4) Tz(dd),
            "dh_x": (n, 4, 4) Tx(da) Rx(dalpha), "base": (4, 4), "tool": (4, 4)}.
        """
        dh = self._twists(x, "dh", n)  # (n, 3): d, a, alpha
        z = jnp.zeros_like(dh[:, 0])
        tw = jnp.concatenate([
            self.twists(x, n),
            jnp.stack([z, z, z, z, z, dh[:, 0]], axis=-1),
            jnp.stack([dh[:, 2], z, z, dh[:, 1], z, z], axis=-1),  # a screw along x: Tx Rx
        ])
        E = se3.exp(tw)
        return {"placement": E[:n], "post": E[n:2 * n], "base": E[2 * n],
                "tool": E[2 * n + 1], "dh_z": E[2 * n + 2:3 * n + 2], "dh_x": E[3 * n + 2:]}

    def apply(self, robot: Robot, x: jax.Array, transforms: dict | None = None) -> Robot:
        """`robot` with the joint-level perturbations of x applied (base/tool excluded).

        Args:
            robot: the nominal robot (the one the map was built for).
            x: (P,) parameters; x = 0 returns the nominal leaves (to rounding).
            transforms: `transforms(x, n)` if already computed.
        Returns:
            A `Robot` with q_offset, T_parent_joint and T_joint_child updated.
        """
        x = self._check(robot, x)
        n = len(robot.joints)
        E = self.transforms(x, n) if transforms is None else transforms
        groups = {e[0] for e in self.entries}
        changes = {}
        if "q_offset" in groups:
            changes["q_offset"] = robot.q_offset + self._twists(x, "q_offset", n)[:, 0]
        if "placement" in groups:
            changes["T_parent_joint"] = robot.T_parent_joint @ E["placement"]
        if "post" in groups or "dh" in groups:
            changes["T_joint_child"] = E["dh_z"] @ robot.T_joint_child @ E["post"] @ E["dh_x"]
        return robot.replace(**changes)

    def base_tool(self, x: jax.Array, dtype) -> tuple[jax.Array, jax.Array]:
        """(exp(xi_base), exp(xi_tool)), each (4, 4), from the base and tool entries of x."""
        x = jnp.asarray(x, dtype)
        return se3.exp(self._twists(x, "base", 1)[0]), se3.exp(self._twists(x, "tool", 1)[0])


def _select_joints(robot: Robot, spec, group: str, allowed) -> list[int]:
    names = robot.all_joint_names
    if spec is False or spec is None:
        return []
    if spec is True:
        return [j for j, info in enumerate(robot.joints) if allowed(info)]
    if isinstance(spec, str):
        spec = (spec,)
    out = []
    for name in spec:
        info = robot.joint_info(name)  # KeyError with close names
        if not allowed(info):
            raise ValueError(f"{group}: joint {name!r} ({info.kind}) has no {group} parameter")
        out.append(names.index(name))
    return out


def parameter_map(
    robot: Robot, *, q_offset: bool | Sequence[str] = True,
    placement: bool | Sequence[str] = True, post: bool | Sequence[str] = False,
    dh: bool | Sequence[str] = False, base: bool = False, tool: bool = False,
    exclude: Sequence[str] = (),
) -> ParameterMap:
    """Choose the parameters to identify or propagate: a mask over the Robot pytree.

    Each group is True (every joint it applies to), False, or a sequence of joint names.
    q_offset applies to 1-DOF joints that are not mimic joints; placement to every joint
    (fixed included); post and dh to joints with a post-transform (``JointInfo.has_post``,
    e.g. standard-DH robots). Order in x: per joint in storage order, q_offset, placement
    (rx..tz), post (rx..tz), dh (d, a, alpha); then base, then tool.

    Args:
        robot: the nominal robot.
        q_offset, placement, post, dh: joint selections (see above).
        base, tool: include the 6 base / tool twist parameters.
        exclude: parameter names to leave out (e.g. `Identifiability.dependent`, which
            leaves a minimal identifiable set).
    Returns:
        A `ParameterMap`.
    Raises:
        KeyError: unknown joint name; ValueError: a joint that has no such parameter, or
        an empty selection.
    """
    sel = {
        "q_offset": _select_joints(robot, q_offset, "q_offset",
                                   lambda i: i.kind in _SCALAR and i.mimic < 0),
        "placement": _select_joints(robot, placement, "placement", lambda i: True),
        "post": _select_joints(robot, post, "post", lambda i: i.has_post),
        "dh": _select_joints(robot, dh, "dh", lambda i: i.has_post),
    }
    names: list[str] = []
    entries: list[tuple[str, int, int]] = []
    units: list[str] = []
    for j, info in enumerate(robot.joints):
        if j in sel["q_offset"]:
            names.append(f"{info.name}.q_offset")
            entries.append(("q_offset", j, 0))
            units.append("m" if info.kind == "prismatic" else "rad")
        for group, comps in (("placement", TWIST_COMPONENTS), ("post", TWIST_COMPONENTS),
                             ("dh", DH_COMPONENTS)):
            if j in sel[group]:
                for c, comp in enumerate(comps):
                    names.append(f"{info.name}.{group}.{comp}")
                    entries.append((group, j, c))
                    units.append(_UNITS[group][c])
    for group, on in (("base", base), ("tool", tool)):
        if on:
            for c, comp in enumerate(TWIST_COMPONENTS):
                names.append(f"{group}.{comp}")
                entries.append((group, -1, c))
                units.append(_UNITS[group][c])
    unknown = sorted(set(exclude) - set(names))
    if unknown:
        raise KeyError(f"exclude: unknown parameter names {unknown}")
    keep = [k for k, nm in enumerate(names) if nm not in set(exclude)]
    names, entries, units = ([v[k] for k in keep] for v in (names, entries, units))
    if not names:
        raise ValueError("parameter_map: no parameters selected")
    return ParameterMap(robot.name, len(robot.joints), tuple(names), tuple(entries),
                        tuple(units))


def _frames(dtype, T_world_base, T_link_tool):
    eye = jnp.eye(4, dtype=dtype)
    Tb = eye if T_world_base is None else jnp.asarray(T_world_base, dtype)
    Tt = eye if T_link_tool is None else jnp.asarray(T_link_tool, dtype)
    for T, name in ((Tb, "T_world_base"), (Tt, "T_link_tool")):
        if T.shape != (4, 4):
            raise ValueError(f"{name}: expected a (4, 4) transform, got {tuple(T.shape)}")
    return Tb, Tt


def measurement_pose(
    params: ParameterMap, robot: Robot, x: jax.Array, q: jax.Array, link: str | int, *,
    T_world_base: jax.Array | None = None, T_link_tool: jax.Array | None = None,
) -> jax.Array:
    """T_world_tool(q; x) = T_world_base exp(xi_b) T_base_link(q; x) T_link_tool exp(xi_t).

    Args:
        params: the `ParameterMap`.
        robot: the nominal robot.
        x: (P,) parameters (0 = nominal).
        q: (..., num_joints) configurations.
        link: the measured link.
        T_world_base: (4, 4) nominal base (robot root in the measurement frame), default I.
        T_link_tool: (4, 4) nominal tool frame on `link`, default I.
    Returns:
        (..., 4, 4) poses, dtype of the robot.
    """
    x = params._check(robot, x)
    Tb, Tt = _frames(robot.dtype, T_world_base, T_link_tool)
    E = params.transforms(x, len(robot.joints))
    T = link_pose(params.apply(robot, x, E), robot.check_q(q), link)
    return (Tb @ E["base"]) @ T @ (Tt @ E["tool"])


def parameter_jacobian(
    params: ParameterMap, robot: Robot, q: jax.Array, link: str | int, x: jax.Array | None = None,
    *, measure: str = "pose", T_world_base: jax.Array | None = None,
    T_link_tool: jax.Array | None = None,
) -> jax.Array:
    """Derivative of the measured pose or position with respect to the parameters.

    "pose": the body twist xi of T(x + dx) = T(x) exp(xi), xi = J dx, rows (omega, v) in the
    tool frame; "position": d p_world_tool / dx = R_world_tool xi_v. Closed form from one FK
    pass: a twist perturbation delta applied on the right of a frame F moves the tool by the
    body twist Ad(T_F_tool^-1) delta, so

    * placement of joint j: F = T_world_parent(j) T_parent_joint[j], column block
      Ad(T_F_tool^-1) Jr(x_j) (Jr the right Jacobian of SE(3) at the current twist x_j);
    * post of joint j: F = the child link, the same with its twist;
    * dh of joint j: d acts along z of the frame before T_joint_child, a and alpha along x
      of the child link (exact, module docstring);
    * q_offset of joint j: its screw (axis, 0) or (0, axis) in the frame after its motion
      (the body-Jacobian column of its coordinate);
    * base: F = the base frame; tool: the identity times Jr(x_tool).

    Joints that do not move `link` get zero columns.

    Args:
        params, robot, link, T_world_base, T_link_tool: as for `measurement_pose`.
        q: (..., num_joints) configurations.
        x: (P,) parameters at which to differentiate (default 0: the nominal model).
        measure: "pose" or "position".
    Returns:
        (..., 6, P) or (..., 3, P).
    """
    if measure not in ("pose", "position"):
        raise ValueError(f"measure: expected 'pose' or 'position', got {measure!r}")
    x = jnp.zeros(params.size, robot.dtype) if x is None else params._check(robot, x)
    q = robot.check_q(q)
    dtype = robot.dtype
    Tb, Tt = _frames(dtype, T_world_base, T_link_tool)
    n = len(robot.joints)
    E = params.transforms(x, n)
    dB, dT = E["base"], E["tool"]
    rob = params.apply(robot, x, E)
    Jr = se3.right_jacobian(params.twists(x, n))  # (2 n + 2, 6, 6), one batched call
    li = robot.link_index(link)
    chain = set(robot.ancestors(li))
    batch = q.shape[:-1]
    Ts = forward_kinematics(rob, q)  # (..., n_links, 4, 4), root frame
    T_link_tool_x = Tt @ dT
    T_root_tool = Ts[..., li, :, :] @ T_link_tool_x
    inv_tool = se3.inverse(T_root_tool)[..., None, :, :]

    def ad_to_tool(F):
        """Ad(T_F_tool^-1) for frames F (..., k, 4, 4) in the root frame: (..., k, 6, 6)."""
        return se3.adjoint(inv_tool @ F)

    parent = np.asarray([info.parent for info in robot.joints])
    child = np.asarray([info.child for info in robot.joints])
    moves = jnp.asarray([info.child in chain for info in robot.joints])[:, None, None]
    T_child = Ts[..., child, :, :]
    blocks = {  # per group: (..., n or 1, 6, k) columns before selection
        "placement": ad_to_tool(Ts[..., parent, :, :] @ rob.T_parent_joint) @ Jr[:n],
        "post": ad_to_tool(T_child @ se3.inverse(E["dh_x"])) @ Jr[n:2 * n],
    }
    # dh: d along z before the post-transform, a and alpha along x of the child link.
    Ad_child = ad_to_tool(T_child)
    Ad_pre = ad_to_tool(T_child @ se3.inverse(rob.T_joint_child))
    blocks["dh"] = jnp.stack([Ad_pre[..., :, 5], Ad_child[..., :, 3], Ad_child[..., :, 0]],
                             axis=-1)
    for g in ("placement", "post", "dh"):
        blocks[g] = jnp.where(moves, blocks[g], 0.0)
    blocks["base"] = ad_to_tool(jnp.eye(4, dtype=dtype)[None]) @ Jr[2 * n:2 * n + 1]
    blocks["tool"] = jnp.broadcast_to(Jr[2 * n + 1:], (*batch, 1, 6, 6))
    # q_offset: the joint's screw S in the frame after its motion (exp(S q) commutes with
    # exp(S dq)): revolute (axis, 0), prismatic (0, axis), joint frame.
    prismatic = jnp.asarray([info.kind == "prismatic" for info in robot.joints])[:, None]
    S = jnp.concatenate([jnp.where(prismatic, 0.0, rob.axis), jnp.where(prismatic, rob.axis, 0.0)],
                        axis=-1)  # (n, 6)
    blocks["q_offset"] = jnp.where(moves, jnp.einsum("...kij,kj->...ki", Ad_pre, S)[..., None],
                                   0.0)
    # One gather of every selected column from the stacked blocks (not P slices).
    order = ("placement", "post", "dh", "q_offset", "base", "tool")
    pad = [jnp.pad(blocks[g], [(0, 0)] * (blocks[g].ndim - 1) + [(0, 6 - blocks[g].shape[-1])])
           for g in order]
    start = np.cumsum([0] + [b.shape[-3] for b in pad])
    offset = dict(zip(order, start[:-1], strict=True))
    rows = np.asarray([offset[g] + max(j, 0) for g, j, _ in params.entries])
    comp = np.asarray([c for _, _, c in params.entries])
    pick = jnp.eye(6, dtype=dtype)[comp]  # (P, 6) one-hot column within each block
    J = jnp.einsum("...pic,pc->...ip", jnp.concatenate(pad, axis=-3)[..., rows, :, :], pick)
    if measure == "position":
        R_world_tool = (Tb @ dB)[:3, :3] @ T_root_tool[..., :3, :3]
        return R_world_tool @ J[..., 3:, :]
    return J


def parameter_jacobian_autodiff(
    params: ParameterMap, robot: Robot, q: jax.Array, link: str | int, x: jax.Array | None = None,
    *, measure: str = "pose", T_world_base: jax.Array | None = None,
    T_link_tool: jax.Array | None = None,
) -> jax.Array:
    """`parameter_jacobian` by forward-mode autodiff through FK (an independent check).

    Much slower to compile (P tangents through FK); same arguments and result.
    """
    if measure not in ("pose", "position"):
        raise ValueError(f"measure: expected 'pose' or 'position', got {measure!r}")
    x = jnp.zeros(params.size, robot.dtype) if x is None else params._check(robot, x)
    q = robot.check_q(q)

    def f(dx):
        return measurement_pose(params, robot, x + dx, q, link, T_world_base=T_world_base,
                                T_link_tool=T_link_tool)

    T0 = f(jnp.zeros_like(x))
    cols = jax.jacfwd(f)(jnp.zeros_like(x))  # (..., 4, 4, P)
    if measure == "position":
        return cols[..., :3, 3, :]
    R = T0[..., :3, :3]
    X = jnp.einsum("...ji,...jkp->...ikp", R, cols[..., :3, :, :])  # R^T dR | R^T dp
    return jnp.stack([X[..., 2, 1, :], X[..., 0, 2, :], X[..., 1, 0, :],
                      X[..., 0, 3, :], X[..., 1, 3, :], X[..., 2, 3, :]], axis=-2)
