"""The `Robot` pytree: static kinematic-tree topology plus differentiable geometry.

A robot is a tree of links joined by joints (`jaxkin.model.joints`). Each non-root link has
exactly one parent joint; link 0 is the root (base) and links are stored in depth-first
topological order (every parent before its children, each serial branch contiguous), so FK
is one pass in storage order.

Topology (names, parents, joint kinds, which q entries drive which joint) is static pytree
metadata: hashable, part of the treedef, never traced. Geometry (placements, axes, pitches,
radii, limits, mimic multipliers and offsets) are float leaves, so ``jax.grad`` with respect
to a `Robot` works for calibration, and ``jax.vmap`` over a stacked robot works for domain
randomisation. Batch the configuration ``q``, not the robot, for throughput.

Build robots with `RobotBuilder` (used by `load_urdf`, `from_dh`, `from_poe`), never by hand.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.model.joints import (
    AXIS_CODED_KINDS,
    JOINT_DOF,
    SCALAR_KINDS,
    UNBOUNDED_KINDS,
    check_kind,
    coordinate_names,
)

__all__ = ["Robot", "JointInfo", "RobotBuilder", "closest_names"]


def closest_names(name: str, options: Sequence[str], n: int = 3) -> list[str]:
    """The few entries of `options` closest to `name` (for error messages on typos)."""
    close = difflib.get_close_matches(name, list(options), n=n, cutoff=0.4)
    return close or list(options)[:n]


def _unknown(kind: str, name, options: Sequence[str]) -> KeyError:
    return KeyError(
        f"unknown {kind} {name!r}; closest: {closest_names(str(name), options)} "
        f"({len(options)} {kind}s in all)"
    )


# Static classification of a 1-DOF joint axis, used to specialise FK: "x", "-x", ..., or "".
_AXIS_CODES = {(1, 0, 0): "x", (0, 1, 0): "y", (0, 0, 1): "z"}


def axis_code(axis: np.ndarray) -> str:
    """'x', 'y', 'z' (optionally prefixed '-') if `axis` is exactly a coordinate axis, else ''."""
    a = tuple(float(v) for v in axis)
    for ref, code in _AXIS_CODES.items():
        if a == ref:
            return code
        if a == tuple(-v for v in ref):
            return "-" + code
    return ""


_FLOATS = frozenset(jnp.dtype(t) for t in ("float16", "bfloat16", "float32", "float64"))


@dataclasses.dataclass(frozen=True)
class JointInfo:
    """Static description of one joint (hashable; part of the Robot's treedef).

    Attributes:
        name: joint name.
        kind: joint kind (see `jaxkin.model.joints`).
        parent: index of the parent link.
        child: index of the child link.
        q_index: indices into q of this joint's own coordinates (empty for fixed and mimic).
        mimic: index into q of the driving coordinate for a mimic joint, else -1.
        axis_code: static specialisation of the axis ("z", "-x", ...) or "" for general.
        has_post: whether T_joint_child is applied (False means it is the identity).
    """

    name: str
    kind: str
    parent: int
    child: int
    q_index: tuple[int, ...]
    mimic: int = -1
    axis_code: str = ""
    has_post: bool = False


_LEAVES = (
    "T_parent_joint",
    "T_joint_child",
    "axis",
    "axis2",
    "pitch",
    "radius",
    "q_scale",
    "q_offset",
    "lower",
    "upper",
    "velocity_limit",
    "effort_limit",
    "T_world_base",
)
_META = ("name", "link_names", "joint_names", "joints", "link_parent", "link_joint", "tip",
         "stack_size")


@dataclasses.dataclass(frozen=True)
class Robot:
    """A kinematic tree as a JAX pytree.

    Static attributes (pytree metadata):
        name: robot name.
        link_names: link names; link 0 is the root; topological order.
        joint_names: names of the independent coordinates, in q order (``num_joints`` of them).
            A multi-DOF joint contributes ``"<joint>:<coordinate>"`` entries.
        joints: per-joint `JointInfo`, in the order of their child links (joint j moves link
            ``joints[j].child``).
        link_parent: parent link index per link (-1 for the root).
        link_joint: index into `joints` of the joint above each link (-1 for the root).
        tip: index of the default tip (end-effector) link, used wherever a link is optional
            (`link_pose`, `jacobian`, `solve_ik`, ...); see `tip_link`.

    Leaves (float arrays; n_j = number of joints including fixed ones):
        T_parent_joint: (n_j, 4, 4) joint placement in the parent link frame.
        T_joint_child: (n_j, 4, 4) post-transform (used where ``has_post``).
        axis: (n_j, 3) unit joint axis in the joint frame (first axis of universal joints).
        axis2: (n_j, 3) second axis (universal) or in-plane direction u (planar), else 0.
        pitch: (n_j,) helical pitch (m/rad), else 0.
        radius: (n_j, 2) (r_parent, r_child) of rolling joints, else 0.
        q_scale: (n_j,) multiplier on the driving coordinate of 1-DOF joints (mimic), else 1.
        q_offset: (n_j,) offset added to that coordinate (mimic offset, DH theta/d offset).
        lower, upper: (num_joints,) position limits (+-inf where unbounded).
        velocity_limit, effort_limit: (num_joints,) (inf where unknown).
        T_world_base: None (the root link is the world frame), or the pose of the root link in
            the world, (4, 4) or (..., 4, 4) per configuration element (`with_base`).

    A stack of robots (`jaxkin.stack`) has ``stack_size`` R > 0 and every leaf carries a
    leading robot axis of length R; every kinematics entry point then takes q as (R, ..., n).
    """

    name: str
    link_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    joints: tuple[JointInfo, ...]
    link_parent: tuple[int, ...]
    link_joint: tuple[int, ...]
    T_parent_joint: jax.Array
    T_joint_child: jax.Array
    axis: jax.Array
    axis2: jax.Array
    pitch: jax.Array
    radius: jax.Array
    q_scale: jax.Array
    q_offset: jax.Array
    lower: jax.Array
    upper: jax.Array
    velocity_limit: jax.Array
    effort_limit: jax.Array
    tip: int = -1
    T_world_base: jax.Array | None = None
    stack_size: int = 0

    # ---- sizes -------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        """Number of independent coordinates (the length of q)."""
        return len(self.joint_names)

    @property
    def num_links(self) -> int:
        return len(self.link_names)

    @property
    def dtype(self):
        return self.T_parent_joint.dtype

    @property
    def all_joint_names(self) -> tuple[str, ...]:
        """Names of every joint, fixed and mimic ones included."""
        return tuple(j.name for j in self.joints)

    @property
    def continuous(self) -> tuple[bool, ...]:
        """Per coordinate: True for coordinates of continuous (wrapping) joints."""
        flags = [False] * self.num_joints
        for j in self.joints:
            if j.kind in UNBOUNDED_KINDS:
                for i in j.q_index:
                    flags[i] = True
        return tuple(flags)

    @property
    def root_link(self) -> str:
        return self.link_names[0]

    @property
    def tip_link(self) -> str:
        """The default tip (end-effector) link: set by the constructor that built the robot
        (bundled robots: their flange or tool point; `load_urdf`: the deepest link of the
        longest chain unless told; `from_dh`/`from_poe`: the last link), or by `with_tip`."""
        return self.link_names[self.tip if self.tip >= 0 else default_tip(self)]

    def with_tip(self, link: str | int) -> Robot:
        """The same robot with another default tip link."""
        return dataclasses.replace(self, tip=self.link_index(link))

    def with_base(self, T_world_base) -> Robot:
        """The same robot standing on a base pose: every world pose becomes T_world_base @ T.

        Args:
            T_world_base: (4, 4) pose of the root link in the world, or (..., 4, 4) with one
                base per configuration element (a mobile base, a per-sample mounting); its
                batch axes broadcast against those of q. ``None`` removes the base. For a
                stack of R robots, (R, 4, 4) gives each robot its own base.
        Returns:
            A Robot whose FK, Jacobians (space and world-aligned frames are the world's),
            IK targets and workspace samples are in the world frame.
        Raises:
            ValueError: T_world_base does not end in (4, 4).
        """
        if T_world_base is None:
            return dataclasses.replace(self, T_world_base=None)
        T = jnp.asarray(T_world_base)
        if not jnp.issubdtype(T.dtype, jnp.floating):
            T = T.astype(self.dtype)
        if T.ndim < 2 or T.shape[-2:] != (4, 4):
            raise ValueError(f"T_world_base: expected shape (..., 4, 4), got {tuple(T.shape)}")
        if self.stack_size and (T.ndim < 3 or T.shape[0] != self.stack_size):
            T = jnp.broadcast_to(T, (self.stack_size, *T.shape))
        return dataclasses.replace(self, T_world_base=T.astype(self.dtype))

    # ---- lookups -----------------------------------------------------------------------
    def link_index(self, link: str | int) -> int:
        """Index of a link by name (or a checked integer index); KeyError lists close names."""
        if isinstance(link, bool | np.bool_):
            raise TypeError(f"link: expected a link name or an int index, got {link!r} (a bool)")
        if isinstance(link, int | np.integer):
            if not -self.num_links <= int(link) < self.num_links:
                raise KeyError(f"link index {link} out of range for {self.num_links} links")
            return int(link) % self.num_links
        try:
            return self.link_names.index(link)
        except ValueError:
            raise _unknown("link", link, self.link_names) from None

    def joint_index(self, joint: str) -> int:
        """Index into q of a coordinate by name; KeyError lists close names."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise _unknown("joint", joint, self.joint_names) from None

    def joint_info(self, joint: str) -> JointInfo:
        """The `JointInfo` of any joint (fixed and mimic included) by name."""
        names = self.all_joint_names
        try:
            return self.joints[names.index(joint)]
        except ValueError:
            raise _unknown("joint", joint, names) from None

    def ancestors(self, link: str | int) -> tuple[int, ...]:
        """Link indices from the root down to `link`, inclusive."""
        i = self.link_index(link)
        chain = []
        while i >= 0:
            chain.append(i)
            i = self.link_parent[i]
        return tuple(reversed(chain))

    def chain_coordinates(self, link: str | int) -> tuple[int, ...]:
        """Indices into q of the coordinates that move `link` (mimic sources included)."""
        out: set[int] = set()
        for i in self.ancestors(link):
            j = self.link_joint[i]
            if j >= 0:
                out.update(self.joints[j].q_index)
                if self.joints[j].mimic >= 0:
                    out.add(self.joints[j].mimic)
        return tuple(sorted(out))

    def children(self, link: str | int) -> tuple[int, ...]:
        i = self.link_index(link)
        return tuple(k for k, p in enumerate(self.link_parent) if p == i)

    def check_q(self, q) -> jax.Array:
        """q as an array, checked to end in (num_joints,) at trace time."""
        # A float jax.Array (what loops pass) skips jnp.asarray, a few us per eager call.
        if not (isinstance(q, jax.Array) and q.dtype in _FLOATS):
            q = jnp.asarray(q)
            if not jnp.issubdtype(q.dtype, jnp.floating):
                q = q.astype(self.dtype)
        if q.ndim == 0 or q.shape[-1] != self.num_joints:
            raise ValueError(
                f"q: expected shape (..., {self.num_joints}) for the {self.num_joints} "
                f"coordinates of robot {self.name!r} (robot.num_joints), got {tuple(q.shape)}"
            )
        return q

    def astype(self, dtype) -> Robot:
        """The same robot with float leaves cast to `dtype` (float32 or float64)."""
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def replace(self, **changes) -> Robot:
        """A copy with some leaves replaced (e.g. perturbed placements for calibration)."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        kinds: dict[str, int] = {}
        for j in self.joints:
            kinds[j.kind] = kinds.get(j.kind, 0) + 1
        summary = ", ".join(f"{n} {k}" for k, n in sorted(kinds.items()))
        stack = f"stack of {self.stack_size} robots, " if self.stack_size else ""
        return (
            f"Robot({self.name!r}, {stack}{self.num_links} links, {self.num_joints} coordinates; "
            f"joints: {summary}; dtype={self.dtype})"
        )


jax.tree_util.register_dataclass(Robot, data_fields=list(_LEAVES), meta_fields=list(_META))


def default_tip(robot: Robot) -> int:
    """The deepest link of the longest chain: most moving joints from the root, then most
    links, then the first in storage order."""
    best, key = 0, (-1, -1)
    for i in range(robot.num_links):
        chain = robot.ancestors(i)
        moving = sum(robot.joints[robot.link_joint[k]].kind != "fixed" for k in chain[1:])
        if (moving, len(chain)) > key:
            best, key = i, (moving, len(chain))
    return best


def _as_transform(T, where: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{where}: expected a 4x4 transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{where}: transform has non-finite entries:\n{T}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or abs(np.linalg.det(R) - 1) > 1e-6:
        raise ValueError(f"{where}: rotation block is not a rotation matrix:\n{R}")
    if np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-12:
        raise ValueError(f"{where}: last row must be [0, 0, 0, 1], got {T[3]}")
    return T


def _unit(v, where: str, what: str = "axis") -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{where}: {what} must be 3 finite numbers, got {v}")
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ValueError(f"{where}: {what} has zero length")
    return v / n


def perpendicular(a: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to unit `a`, chosen deterministically."""
    e = np.eye(3)[int(np.argmin(np.abs(a)))]
    u = e - a * (a @ e)
    return u / np.linalg.norm(u)


@dataclasses.dataclass
class _JointSpec:
    name: str
    kind: str
    parent: str
    child: str
    T_parent_joint: np.ndarray
    T_joint_child: np.ndarray | None
    axis: np.ndarray
    axis2: np.ndarray
    pitch: float
    radius: tuple[float, float]
    lower: list[float]
    upper: list[float]
    velocity: list[float]
    effort: list[float]
    mimic: tuple[str, float, float] | None
    offset: float
    coordinates: tuple[str, ...] | None = None


class RobotBuilder:
    """Host-side (numpy) accumulator that validates a tree and emits a `Robot`.

    Example:
        b = RobotBuilder("arm", root="base")
        b.add_joint("j1", "revolute", "base", "link1", origin=T, axis=(0, 0, 1),
                    lower=-np.pi, upper=np.pi)
        robot = b.build()

    Validation (ValueError naming the joint/link and `source`): duplicate names, unknown
    parent links (with close names), several roots, cycles, unsupported kinds, non-finite
    numbers, zero axes, mimic joints that point at a missing or non-scalar joint or chain.
    """

    def __init__(self, name: str, root: str | None = None, source: str = "") -> None:
        self.name = name
        self.root = root
        self.source = source
        self._joints: list[_JointSpec] = []
        self._links: list[str] = [] if root is None else [root]

    def _where(self, joint: str) -> str:
        return f"{self.source + ': ' if self.source else ''}joint {joint!r}"

    def add_link(self, name: str) -> None:
        """Declare a link (links are otherwise declared by the joints that name them)."""
        if name not in self._links:
            self._links.append(name)

    def add_joint(
        self,
        name: str,
        kind: str,
        parent: str,
        child: str,
        origin=None,
        axis=(0.0, 0.0, 1.0),
        *,
        axis2=None,
        post=None,
        pitch: float = 0.0,
        radius: tuple[float, float] = (0.0, 0.0),
        lower=None,
        upper=None,
        velocity=None,
        effort=None,
        mimic: tuple[str, float, float] | None = None,
        offset: float = 0.0,
        coordinates: Sequence[str] | None = None,
    ) -> None:
        """Add a joint moving `child` relative to `parent`.

        Args:
            name: unique joint name.
            kind: a kind from `jaxkin.model.joints.JOINT_DOF`.
            parent: parent link name.
            child: child link name (must not have a parent yet).
            origin: 4x4 placement of the joint frame in the parent frame (default identity).
            axis: joint axis in the joint frame (normalised here).
            axis2: second axis of a universal joint (default: perpendicular to axis).
            post: optional fixed 4x4 transform from the moved joint frame to the child frame.
            pitch: helical pitch in metres per radian.
            radius: (r_parent, r_child) for rolling joints.
            lower, upper, velocity, effort: scalars or per-coordinate sequences
                (default: unbounded / inf; continuous joints are always unbounded).
            mimic: (driving joint name, multiplier, offset) for a mimic joint.
            offset: constant added to a 1-DOF joint's coordinate (e.g. DH theta offset).
            coordinates: names of the joint's entries of q (default
                `jaxkin.model.joints.coordinate_names`: the joint's name for 1-DOF joints,
                ``"<joint>:<coordinate>"`` for multi-DOF ones).
        """
        where = self._where(name)
        check_kind(kind, where)
        if any(j.name == name for j in self._joints):
            raise ValueError(f"{where}: duplicate joint name")
        if any(j.child == child for j in self._joints):
            raise ValueError(f"{where}: link {child!r} already has a parent joint")
        dof = JOINT_DOF[kind]
        origin = np.eye(4) if origin is None else _as_transform(origin, f"{where} origin")
        post_T = None if post is None else _as_transform(post, f"{where} post-transform")
        # The axis of fixed and free joints is meaningless (URDFs often write "0 0 0").
        moving_axis = dof > 0 and kind != "free" and axis is not None
        a = _unit(axis, where) if moving_axis else np.array([0.0, 0.0, 1.0])
        if kind in ("universal", "planar"):
            a2 = perpendicular(a) if axis2 is None else _unit(axis2, where, "second axis")
            if abs(a2 @ a) > 1e-9:
                raise ValueError(f"{where}: second axis must be perpendicular to the first")
        else:
            a2 = np.zeros(3)
        for value, what in ((pitch, "pitch"), (offset, "offset")):
            if not np.isfinite(value):
                raise ValueError(f"{where}: {what} must be finite, got {value}")
        if kind == "rolling":
            rp, rc = (float(r) for r in radius)
            if not (np.isfinite(rp) and np.isfinite(rc)) or rc <= 0 or rp + rc == 0:
                raise ValueError(f"{where}: rolling radii must be finite with r_child > 0")
        if mimic is not None and kind not in SCALAR_KINDS:
            raise ValueError(f"{where}: only 1-DOF joints can mimic, not {kind!r}")
        if coordinates is not None:
            coordinates = tuple(str(c) for c in coordinates)
            if len(coordinates) != dof or mimic is not None:
                raise ValueError(f"{where}: coordinates: expected {dof} names for a {kind} "
                                 f"joint{' (none for a mimic joint)' if mimic else ''}, "
                                 f"got {coordinates}")

        def per_coordinate(v, default, what):
            if v is None:
                return [default] * dof
            arr = np.broadcast_to(np.asarray(v, dtype=np.float64), (dof,)).tolist()
            if any(np.isnan(x) for x in arr):
                raise ValueError(f"{where}: {what} is NaN")
            return arr

        lo = per_coordinate(lower, -np.inf, "lower limit")
        hi = per_coordinate(upper, np.inf, "upper limit")
        if kind in UNBOUNDED_KINDS:
            lo, hi = [-np.inf] * dof, [np.inf] * dof
        if any(low > high for low, high in zip(lo, hi, strict=True)):
            raise ValueError(f"{where}: lower limit {lo} above upper limit {hi}")
        self._joints.append(
            _JointSpec(
                name=name,
                kind=kind,
                parent=parent,
                child=child,
                T_parent_joint=origin,
                T_joint_child=post_T,
                axis=a,
                axis2=a2,
                pitch=float(pitch),
                radius=(float(radius[0]), float(radius[1])),
                lower=lo,
                upper=hi,
                velocity=per_coordinate(velocity, np.inf, "velocity limit"),
                effort=per_coordinate(effort, np.inf, "effort limit"),
                mimic=mimic,
                offset=float(offset),
                coordinates=coordinates,
            )
        )
        self.add_link(parent)
        self.add_link(child)

    def build(self, dtype=None, tip: str | None = None) -> Robot:
        """Validate the tree and emit a `Robot` with leaves of `dtype` (default float).

        Args:
            dtype: float dtype of the leaves.
            tip: the default tip link (`Robot.tip_link`); default the deepest link of the
                longest chain (`default_tip`).
        """
        src = f"{self.source}: " if self.source else ""
        children = {j.child for j in self._joints}
        roots = [link for link in self._links if link not in children]
        if self.root is not None and self.root in children:
            raise ValueError(f"{src}declared root link {self.root!r} has a parent joint")
        if len(roots) != 1:
            if not roots:
                raise ValueError(f"{src}kinematic graph has no root link (it contains a cycle)")
            raise ValueError(
                f"{src}kinematic tree has {len(roots)} root links {roots}; exactly one is "
                "required (join them with a fixed or free joint to a common base)"
            )
        root = roots[0]
        by_parent: dict[str, list[_JointSpec]] = {}
        for j in self._joints:
            by_parent.setdefault(j.parent, []).append(j)
        # Depth-first order from the root (children in insertion order): parents before
        # children, and every serial branch contiguous, as in Pinocchio.
        order: list[str] = [root]
        joint_order: list[_JointSpec] = []
        stack = list(reversed(by_parent.get(root, [])))
        while stack:
            j = stack.pop()
            if j.child in order:
                continue
            order.append(j.child)
            joint_order.append(j)
            stack.extend(reversed(by_parent.get(j.child, [])))
        if len(order) != len(self._links):
            missing = sorted(set(self._links) - set(order))
            raise ValueError(f"{src}links {missing} are not connected to root {root!r} (cycle)")
        link_idx = {name: i for i, name in enumerate(order)}

        # Coordinates: independent ones in joint order; mimic joints resolved afterwards.
        coord_names: list[str] = []
        lower: list[float] = []
        upper: list[float] = []
        vel: list[float] = []
        eff: list[float] = []
        q_index: dict[str, tuple[int, ...]] = {}
        owner: dict[str, str] = {}
        for j in joint_order:
            if j.mimic is not None:
                continue
            names = j.coordinates or coordinate_names(j.name, j.kind)
            for c in names:
                if c in owner:
                    raise ValueError(
                        f"{src}coordinate name {c!r} is given by joint {owner[c]!r} and by "
                        f"joint {j.name!r}; q names must be unique (rename one joint, or pass "
                        "coordinates= to add_joint)"
                    )
                owner[c] = j.name
            q_index[j.name] = tuple(range(len(coord_names), len(coord_names) + len(names)))
            coord_names.extend(names)
            lower.extend(j.lower)
            upper.extend(j.upper)
            vel.extend(j.velocity)
            eff.extend(j.effort)
        by_name = {j.name: j for j in self._joints}
        infos: list[JointInfo] = []
        scale, offset = [], []
        for j in joint_order:
            mimic_src = -1
            s, o = 1.0, j.offset
            if j.mimic is not None:
                target, mult, off = j.mimic
                where = self._where(j.name)
                if target not in by_name:
                    raise ValueError(
                        f"{where}: mimics unknown joint {target!r}; closest: "
                        f"{closest_names(target, list(by_name))}"
                    )
                if by_name[target].mimic is not None:
                    raise ValueError(f"{where}: mimics {target!r}, itself a mimic joint")
                if by_name[target].kind not in SCALAR_KINDS:
                    raise ValueError(f"{where}: mimics {target!r}, which is not a 1-DOF joint")
                mimic_src = q_index[target][0]
                # URDF semantics: q_eff = multiplier * q[target coordinate] + offset (plus
                # this joint's own constant offset, if it was given one).
                s, o = float(mult), float(off) + j.offset
                if not (np.isfinite(s) and np.isfinite(o)):
                    raise ValueError(f"{where}: mimic multiplier/offset must be finite")
            code = axis_code(j.axis) if j.kind in AXIS_CODED_KINDS else ""
            infos.append(
                JointInfo(
                    name=j.name,
                    kind=j.kind,
                    parent=link_idx[j.parent],
                    child=link_idx[j.child],
                    q_index=q_index.get(j.name, ()),
                    mimic=mimic_src,
                    axis_code=code,
                    has_post=j.T_joint_child is not None,
                )
            )
            scale.append(s)
            offset.append(o)
        link_parent = [-1] * len(order)
        link_joint = [-1] * len(order)
        for ji, info in enumerate(infos):
            link_parent[info.child] = info.parent
            link_joint[info.child] = ji

        dtype = jnp.result_type(float) if dtype is None else dtype
        n = len(joint_order)

        def arr(values, shape):  # cast on the host: no conversion program per leaf
            a = np.asarray(values, dtype=np.float64).reshape(shape)
            return jnp.asarray(a.astype(np.dtype(dtype)), dtype=dtype)

        eye = np.eye(4)
        robot = Robot(
            name=self.name,
            link_names=tuple(order),
            joint_names=tuple(coord_names),
            joints=tuple(infos),
            link_parent=tuple(link_parent),
            link_joint=tuple(link_joint),
            T_parent_joint=arr([j.T_parent_joint for j in joint_order], (n, 4, 4)),
            T_joint_child=arr(
                [eye if j.T_joint_child is None else j.T_joint_child for j in joint_order],
                (n, 4, 4),
            ),
            axis=arr([j.axis for j in joint_order], (n, 3)),
            axis2=arr([j.axis2 for j in joint_order], (n, 3)),
            pitch=arr([j.pitch for j in joint_order], (n,)),
            radius=arr([j.radius for j in joint_order], (n, 2)),
            q_scale=arr(scale, (n,)),
            q_offset=arr(offset, (n,)),
            lower=arr(lower, (len(coord_names),)),
            upper=arr(upper, (len(coord_names),)),
            velocity_limit=arr(vel, (len(coord_names),)),
            effort_limit=arr(eff, (len(coord_names),)),
        )
        if tip is None:
            return dataclasses.replace(robot, tip=default_tip(robot))
        if tip not in link_idx:
            raise ValueError(f"{src}tip link {tip!r} is not a link; closest: "
                             f"{closest_names(tip, order)}")
        return dataclasses.replace(robot, tip=link_idx[tip])
