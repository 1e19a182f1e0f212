"""`RobotGeometry`: the collision shapes of a robot's links, a pytree beside the `Robot`.

Each shape is attached to one link and given in that link's frame. Three kinds are kept, each
exact (signed distances in `jaxkin.collision.distance`):

* spheres: centre (Ns, 3), radius (Ns,);
* capsules: segment end points a, b (Nc, 3), radius (Nc,);
* boxes: pose T_link_box (Nb, 4, 4), half extents (Nb, 3).

Shape parameters are float leaves, so ``jax.grad`` with respect to a `RobotGeometry` works (a
radius, a box size, a sphere centre); the kinds, the link of every shape and the self-collision
pair list are static metadata (part of the treedef: changing them retraces).

Sources (`from_records` is the one entry point; the others build records for it):

* URDF ``<collision>`` elements (`jaxkin.model.geometry.read_urdf_collisions`, wrapped by
  `jaxkin.collision.from_urdf`): spheres, boxes and capsules stay exact primitives; cylinders
  become the capsule of the same radius and axis length (which contains the cylinder and sticks
  out by at most the radius beyond its flat caps: a conservative stand-in, since no cheap exact
  cylinder distance exists) or, with ``cylinder="spheres"``, a sphere cover of the cylinder;
  meshes become sphere covers within ``mesh_tolerance`` (`jaxkin.collision.spheres`).
* MJCF geoms: an MJCF loader produces the same `ShapeRecord` list (sphere, capsule, box,
  cylinder, mesh; ellipsoids are rejected with a clear error until they get a sphere cover).
* A sphere file per link (`load_sphere_file`, cuRobo's format), which replaces the records of
  the links it lists.
* `capsules_from_links`: capsules along the links of the kinematic tree, for robots without
  collision elements.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision import spheres as _spheres
from jaxkin.kinematics.fk import forward_kinematics
from jaxkin.model.geometry import ShapeRecord
from jaxkin.model.robot import Robot

__all__ = ["RobotGeometry", "capsules_from_links", "from_records", "sphere_geometry"]

KINDS = ("sphere", "capsule", "box")


class NoCollisionGeometryError(ValueError):
    """The robot description has no collision elements (use `capsules_from_links`)."""


_LEAVES = ("sphere_center", "sphere_radius", "capsule_a", "capsule_b", "capsule_radius",
           "box_pose", "box_half")
_META = ("robot_name", "link_names", "sphere_link", "capsule_link", "box_link", "pairs")


@dataclasses.dataclass(frozen=True)
class RobotGeometry:
    """Collision shapes per link of one robot (a pytree; see the module docstring).

    Static attributes:
        robot_name: name of the robot it was built for.
        link_names: the robot's link names (checked against the robot at every query).
        sphere_link, capsule_link, box_link: link index of every shape of each kind.
        pairs: self-collision link pairs (i, j), i < j, checked by `self_distances`.

    Leaves (link frame, metres; dtype of the robot):
        sphere_center (Ns, 3), sphere_radius (Ns,);
        capsule_a, capsule_b (Nc, 3), capsule_radius (Nc,);
        box_pose (Nb, 4, 4) T_link_box, box_half (Nb, 3).
    """

    robot_name: str
    link_names: tuple[str, ...]
    sphere_link: tuple[int, ...]
    capsule_link: tuple[int, ...]
    box_link: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]
    sphere_center: jax.Array
    sphere_radius: jax.Array
    capsule_a: jax.Array
    capsule_b: jax.Array
    capsule_radius: jax.Array
    box_pose: jax.Array
    box_half: jax.Array

    @property
    def dtype(self):
        return self.sphere_radius.dtype

    @property
    def links(self) -> tuple[int, ...]:
        """Sorted indices of the links that carry at least one shape."""
        return tuple(sorted(set(self.sphere_link + self.capsule_link + self.box_link)))

    @property
    def link_names_with_shapes(self) -> tuple[str, ...]:
        return tuple(self.link_names[i] for i in self.links)

    @property
    def num_shapes(self) -> int:
        return len(self.sphere_link) + len(self.capsule_link) + len(self.box_link)

    @property
    def shape_link(self) -> tuple[int, ...]:
        """Link index of every shape in the order spheres, capsules, boxes."""
        return self.sphere_link + self.capsule_link + self.box_link

    @property
    def pair_names(self) -> tuple[tuple[str, str], ...]:
        return tuple((self.link_names[i], self.link_names[j]) for i, j in self.pairs)

    def check(self, robot: Robot) -> None:
        """Raise ValueError if this geometry was built for a robot with other links."""
        if robot.link_names != self.link_names:
            raise ValueError(
                f"geometry was built for robot {self.robot_name!r} with links "
                f"{list(self.link_names)[:4]}..., not for {robot.name!r} with links "
                f"{list(robot.link_names)[:4]}... (build it from the same Robot)")

    def with_pairs(self, pairs: Sequence[tuple[str | int, str | int]]) -> RobotGeometry:
        """The same shapes with another self-collision pair list (names or link indices)."""
        idx = []
        for a, b in pairs:
            i, j = (_link_index(self.link_names, x) for x in (a, b))
            if i == j:
                raise ValueError(f"pairs: a link cannot be paired with itself ({a!r})")
            idx.append((min(i, j), max(i, j)))
        with_shapes = set(self.links)
        bad = [self.link_names[i] for p in idx for i in p if i not in with_shapes]
        if bad:
            raise ValueError(f"pairs: links {sorted(set(bad))} have no collision shapes")
        return dataclasses.replace(self, pairs=tuple(sorted(set(idx))))

    def all_pairs(self) -> tuple[tuple[int, int], ...]:
        """Every pair of distinct links with shapes."""
        L = self.links
        return tuple((L[a], L[b]) for a in range(len(L)) for b in range(a + 1, len(L)))

    def astype(self, dtype) -> RobotGeometry:
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def replace(self, **changes) -> RobotGeometry:
        return dataclasses.replace(self, **changes)

    def spheres_of(self, link: str | int) -> np.ndarray:
        """(k, 4) host array [x, y, z, r] of the spheres of one link (link frame)."""
        i = _link_index(self.link_names, link)
        sel = [k for k, li in enumerate(self.sphere_link) if li == i]
        c = np.asarray(self.sphere_center)[sel]
        r = np.asarray(self.sphere_radius)[sel]
        return np.concatenate([c, r[:, None]], axis=1)

    def __repr__(self) -> str:
        return (f"RobotGeometry({self.robot_name!r}: {len(self.sphere_link)} spheres, "
                f"{len(self.capsule_link)} capsules, {len(self.box_link)} boxes on "
                f"{len(self.links)} links; {len(self.pairs)} self-collision pairs)")


jax.tree_util.register_dataclass(RobotGeometry, data_fields=list(_LEAVES),
                                 meta_fields=list(_META))


def _link_index(names: tuple[str, ...], link) -> int:
    if isinstance(link, int | np.integer):
        if not 0 <= int(link) < len(names):
            raise KeyError(f"link index {link} out of range for {len(names)} links")
        return int(link)
    try:
        return names.index(link)
    except ValueError:
        import difflib

        close = difflib.get_close_matches(str(link), names, n=3, cutoff=0.4)
        raise KeyError(f"unknown link {link!r}; closest: {close or list(names[:3])}") from None


class _Accumulator:
    """Host lists of shapes per kind, emitted as a `RobotGeometry`."""

    def __init__(self):
        self.spheres: list[tuple[int, np.ndarray, float]] = []
        self.capsules: list[tuple[int, np.ndarray, np.ndarray, float]] = []
        self.boxes: list[tuple[int, np.ndarray, np.ndarray]] = []

    def add_spheres(self, link: int, T: np.ndarray, rows: np.ndarray) -> None:
        for x, y, z, r in np.asarray(rows, np.float64).reshape(-1, 4):
            self.spheres.append((link, T[:3, :3] @ [x, y, z] + T[:3, 3], float(r)))

    def add_capsule(self, link: int, T: np.ndarray, radius: float, length: float) -> None:
        half = 0.5 * length * T[:3, 2]
        self.capsules.append((link, T[:3, 3] - half, T[:3, 3] + half, float(radius)))

    def add_box(self, link: int, T: np.ndarray, size) -> None:
        self.boxes.append((link, np.asarray(T, np.float64), 0.5 * np.asarray(size, np.float64)))

    def build(self, robot: Robot, dtype) -> RobotGeometry:
        def arr(values, shape):
            return jnp.asarray(np.asarray(values, np.float64).reshape(shape), dtype=dtype)

        # Sort each kind by link: shapes of one link are contiguous (cheap per-link minima).
        self.spheres.sort(key=lambda s: s[0])
        self.capsules.sort(key=lambda s: s[0])
        self.boxes.sort(key=lambda s: s[0])
        S, C, B = self.spheres, self.capsules, self.boxes
        return RobotGeometry(
            robot_name=robot.name,
            link_names=robot.link_names,
            sphere_link=tuple(s[0] for s in S),
            capsule_link=tuple(c[0] for c in C),
            box_link=tuple(b[0] for b in B),
            pairs=(),
            sphere_center=arr([s[1] for s in S], (len(S), 3)),
            sphere_radius=arr([s[2] for s in S], (len(S),)),
            capsule_a=arr([c[1] for c in C], (len(C), 3)),
            capsule_b=arr([c[2] for c in C], (len(C), 3)),
            capsule_radius=arr([c[3] for c in C], (len(C),)),
            box_pose=arr([b[1] for b in B], (len(B), 4, 4)),
            box_half=arr([b[2] for b in B], (len(B), 3)),
        )


@functools.lru_cache(maxsize=64)
def _cylinder_spheres(radius: float, length: float, tolerance: float) -> np.ndarray:
    import trimesh

    return _spheres.mesh_spheres(trimesh.creation.cylinder(radius, length, sections=48),
                                 tolerance)


def from_records(
    robot: Robot,
    records: Sequence[ShapeRecord],
    *,
    mesh_tolerance: float = 0.01,
    cylinder: str = "capsule",
    spheres: Mapping[str, np.ndarray] | str | os.PathLike | None = None,
    missing: str = "error",
    cache: bool = True,
    dtype=None,
) -> RobotGeometry:
    """Collision geometry from shape records (URDF ``<collision>``, MJCF geoms or your own).

    This is the hook for every source of shapes: a record is (link, kind, params, origin),
    see `jaxkin.model.geometry.ShapeRecord`. The returned geometry has no self-collision
    pairs yet (`jaxkin.collision.self_collision_pairs`, `RobotGeometry.with_pairs`).

    Args:
        robot: the robot the links belong to.
        records: the shapes. Kinds: "sphere" (radius), "capsule" (radius, length along the
            shape z axis), "box" (size: full edges), "cylinder" (radius, length), "mesh"
            (filename, scale).
        mesh_tolerance: metres; meshes (and cylinders with ``cylinder="spheres"``) become
            sphere covers within this tolerance (`jaxkin.collision.spheres.mesh_spheres`).
        cylinder: "capsule" (the containing capsule, default) or "spheres".
        spheres: optional spheres per link (a mapping link -> (k, 4) [x, y, z, r] in the link
            frame, or a JSON/YAML file of that mapping): they replace every record of the
            links they name (meshes of those links are then never loaded).
        missing: "error" (default) or "skip" for records whose link is not in the robot, and
            for mesh files that cannot be found.
        cache: use the on-disk sphere cache for meshes.
        dtype: leaf dtype (default: the robot's).
    Returns:
        The `RobotGeometry`.
    Raises:
        NoCollisionGeometryError (a ValueError): no records and no spheres.
        ValueError / KeyError / FileNotFoundError: unknown kinds, links or files (named).
    """
    if missing not in ("error", "skip"):
        raise ValueError(f"missing: expected 'error' or 'skip', got {missing!r}")
    if cylinder not in ("capsule", "spheres"):
        raise ValueError(f"cylinder: expected 'capsule' or 'spheres', got {cylinder!r}")
    dtype = robot.dtype if dtype is None else dtype
    if spheres is not None and not isinstance(spheres, Mapping):
        spheres = _spheres.load_sphere_file(spheres)
    user = dict(spheres or {})
    if not records and not user:
        raise NoCollisionGeometryError(
            f"robot {robot.name!r}: no collision elements; build capsules along the links "
            "with jaxkin.collision.capsules_from_links(robot, radius), or pass spheres=")
    acc = _Accumulator()
    eye = np.eye(4)
    for link, rows in user.items():
        if link not in robot.link_names:
            if missing == "skip":
                continue
            _link_index(robot.link_names, link)  # raises with close names
        acc.add_spheres(robot.link_names.index(link), eye, rows)
    for rec in records:
        if rec.link in user:
            continue
        if rec.link not in robot.link_names:
            if missing == "skip":
                continue
            raise KeyError(f"collision record for link {rec.link!r}, which is not a link of "
                           f"robot {robot.name!r} (pass missing='skip' to ignore it)")
        li = robot.link_names.index(rec.link)
        T = np.asarray(rec.origin, np.float64).reshape(4, 4)
        p = rec.params
        if rec.kind == "sphere":
            acc.add_spheres(li, T, [[0.0, 0.0, 0.0, p["radius"]]])
        elif rec.kind == "capsule":
            acc.add_capsule(li, T, p["radius"], p["length"])
        elif rec.kind == "box":
            acc.add_box(li, T, p["size"])
        elif rec.kind == "cylinder":
            if cylinder == "capsule":
                acc.add_capsule(li, T, p["radius"], p["length"])
            else:
                acc.add_spheres(li, T, _cylinder_spheres(float(p["radius"]), float(p["length"]),
                                                         float(mesh_tolerance)))
        elif rec.kind == "mesh":
            if not p.get("found", True) or not os.path.isfile(p["filename"]):
                if missing == "skip":
                    continue
                raise FileNotFoundError(
                    f"link {rec.link!r}: mesh {p['filename']!r} not found (pass package_dirs=, "
                    "spheres= for this link, or missing='skip')")
            rows = _spheres.mesh_file_spheres(p["filename"], mesh_tolerance,
                                              scale=p.get("scale", (1.0, 1.0, 1.0)), cache=cache)
            acc.add_spheres(li, T, rows)
        else:
            raise ValueError(f"link {rec.link!r}: unsupported collision shape {rec.kind!r}; "
                             "supported: sphere, capsule, box, cylinder, mesh")
    return acc.build(robot, dtype)


def sphere_geometry(robot: Robot, spheres, *, dtype=None) -> RobotGeometry:
    """Geometry made only of spheres per link (a mapping or a JSON/YAML file, cuRobo style)."""
    return from_records(robot, [], spheres=spheres, dtype=dtype)


def capsules_from_links(robot: Robot, radius, *, q=None, min_length: float = 1e-3
                        ) -> RobotGeometry:
    """Capsules along the links of the kinematic tree, for robots without collision elements.

    Every link with children gets one capsule per child whose origin is at least `min_length`
    away: from the link's origin to the child's origin (in the link frame, at configuration
    `q`, default zeros clipped to the limits; the child's origin does not move in the parent
    frame for revolute joints, and this is a snapshot for prismatic ones). Leaf links and links
    whose children coincide with them get a sphere of the same radius at their origin.

    Args:
        robot: the robot.
        radius: capsule radius in metres (a scalar, or a mapping link name -> radius).
        q: (num_joints,) configuration the link offsets are read at.
        min_length: shorter offsets count as coincident.
    Returns:
        A `RobotGeometry` (without self-collision pairs).
    """
    if q is None:
        q = jnp.clip(jnp.zeros(robot.num_joints, robot.dtype), robot.lower, robot.upper)
    T = np.asarray(forward_kinematics(robot, jnp.asarray(q, robot.dtype)), np.float64)
    acc = _Accumulator()

    def rad(name):
        r = radius.get(name) if isinstance(radius, Mapping) else radius
        if r is None:
            return None
        if not float(r) > 0:
            raise ValueError(f"radius of link {name!r}: expected > 0, got {r}")
        return float(r)

    for i, name in enumerate(robot.link_names):
        r = rad(name)
        if r is None:
            continue
        inv = np.linalg.inv(T[i])
        added = False
        for c in robot.children(i):
            p = (inv @ T[c])[:3, 3]
            if np.linalg.norm(p) >= min_length:
                acc.capsules.append((i, np.zeros(3), p, r))
                added = True
        if not added:
            acc.spheres.append((i, np.zeros(3), r))
    return acc.build(robot, robot.dtype)
