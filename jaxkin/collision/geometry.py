"""`Geometry`: per-link collision primitives in link frames, as a pytree beside the `Robot`.

Every link carries spheres, capsules and boxes, stored kind by kind as arrays (the shape
parameters are float leaves, so gradients with respect to a radius work) plus static tables
(which link each primitive rides on, which link pairs are checked for self-collision).

Where the shapes come from:

* URDF ``<collision>`` (`from_urdf`): sphere, box and capsule exactly; cylinder as a capsule
  of the same radius and axis length; mesh as covering spheres.
* MJCF geoms (`from_mjcf`): sphere, capsule and box exactly; cylinder as a capsule; ellipsoid as
  a capsule along its longest axis; mesh as covering spheres.
* `from_spheres`: spheres per link (the format of cuRobo's robot files).
* `from_links`: capsules along the kinematic tree, for robots without collision elements.

The approximations are conservative (they contain the shape they stand for).
A cylinder of radius r and half-length h becomes the capsule on the same axis segment [-h, h]
with radius r: it covers the cylinder and sticks out by r beyond each flat end. An ellipsoid with
semi-axes a >= b >= c becomes the capsule along its a-axis with radius b and segment [-(a - b),
a - b], which contains the ellipsoid. Meshes are covered by spheres within a tolerance
(`jaxkin.collision.mesh.cover_mesh`).

Self-collision pairs (static): every pair of links with geometry, minus pairs on the same rigid
body, adjacent links (joined by one moving joint, skipping links without geometry), SRDF
``<disable_collisions>`` entries, and, after `prune_pairs`, the pairs that random configurations
show to be always or never in collision (as MoveIt's setup assistant does).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision.mesh import cover_mesh, load_mesh
from jaxkin.model.robot import Robot, closest_names

__all__ = ["Geometry", "from_urdf", "from_mjcf", "from_spheres", "from_links", "read_srdf"]

KINDS = ("sphere", "capsule", "box")

_LEAVES = ("sphere_center", "sphere_radius", "capsule_a", "capsule_b", "capsule_radius",
           "box_pose", "box_half")
_META = ("link_names", "sphere_link", "capsule_link", "box_link", "pairs")


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Collision primitives of a robot, in the frames of the links they ride on.

    Leaves (float arrays; Ns, Nc, Nb primitives of each kind):
        sphere_center: (Ns, 3) centres; sphere_radius: (Ns,).
        capsule_a, capsule_b: (Nc, 3) segment end points; capsule_radius: (Nc,).
        box_pose: (Nb, 4, 4) T_link_box (the box's centre and axes); box_half: (Nb, 3) half
            extents along the box's axes.
    Static:
        link_names: the robot's link names (checked against the robot at every call).
        sphere_link, capsule_link, box_link: link index of each primitive.
        pairs: (i, j) link index pairs, i < j, checked for self-collision.

    Primitives are numbered spheres first, then capsules, then boxes (`primitive_links`).
    """

    sphere_center: jax.Array
    sphere_radius: jax.Array
    capsule_a: jax.Array
    capsule_b: jax.Array
    capsule_radius: jax.Array
    box_pose: jax.Array
    box_half: jax.Array
    link_names: tuple[str, ...]
    sphere_link: tuple[int, ...]
    capsule_link: tuple[int, ...]
    box_link: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]

    @property
    def num_primitives(self) -> int:
        return len(self.sphere_link) + len(self.capsule_link) + len(self.box_link)

    @property
    def primitive_links(self) -> tuple[int, ...]:
        """Link index of every primitive, spheres, then capsules, then boxes."""
        return self.sphere_link + self.capsule_link + self.box_link

    @property
    def primitive_kinds(self) -> tuple[str, ...]:
        return (("sphere",) * len(self.sphere_link) + ("capsule",) * len(self.capsule_link)
                + ("box",) * len(self.box_link))

    @property
    def links(self) -> tuple[int, ...]:
        """Indices of the links that carry geometry, sorted."""
        return tuple(sorted(set(self.primitive_links)))

    @property
    def dtype(self):
        return self.sphere_radius.dtype

    def with_pairs(self, pairs) -> Geometry:
        """The same geometry checking another list of link pairs (names or indices)."""
        return dataclasses.replace(self, pairs=_normal_pairs(self.link_names, pairs))

    def pair_names(self) -> list[tuple[str, str]]:
        """The self-collision link pairs by name."""
        return [(self.link_names[i], self.link_names[j]) for i, j in self.pairs]

    def astype(self, dtype) -> Geometry:
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def check(self, robot: Robot) -> None:
        """ValueError unless this geometry was built for `robot`'s links."""
        if tuple(robot.link_names) != self.link_names:
            missing = [n for n in self.link_names if n not in robot.link_names][:3]
            raise ValueError(
                f"geometry was built for another robot ({len(self.link_names)} links, "
                f"{robot.num_links} in robot {robot.name!r}"
                + (f"; e.g. {missing} are not its links)" if missing else "; order differs)")
            )

    def __repr__(self) -> str:
        return (f"Geometry({len(self.sphere_link)} spheres, {len(self.capsule_link)} capsules, "
                f"{len(self.box_link)} boxes on {len(self.links)} links; {len(self.pairs)} "
                f"self-collision link pairs)")


jax.tree_util.register_dataclass(Geometry, data_fields=list(_LEAVES), meta_fields=list(_META))


def _normal_pairs(link_names, pairs) -> tuple[tuple[int, int], ...]:
    out = set()
    for a, b in pairs:
        i, j = (_link_index(link_names, x) for x in (a, b))
        if i != j:
            out.add((min(i, j), max(i, j)))
    return tuple(sorted(out))


def _link_index(link_names, link) -> int:
    if isinstance(link, int | np.integer):
        return int(link)
    try:
        return link_names.index(link)
    except ValueError:
        raise KeyError(f"unknown link {link!r}; closest: {closest_names(link, link_names)}"
                       ) from None


# ------------------------------------------------------------------------------------------------
# Host-side accumulation
# ------------------------------------------------------------------------------------------------


class _Shapes:
    """Host (numpy float64) lists of primitives per kind, turned into a Geometry once."""

    def __init__(self, robot: Robot, source: str) -> None:
        self.robot, self.source = robot, source
        self.spheres: list[tuple[int, np.ndarray, float]] = []
        self.capsules: list[tuple[int, np.ndarray, np.ndarray, float]] = []
        self.boxes: list[tuple[int, np.ndarray, np.ndarray]] = []

    def link(self, name: str) -> int:
        if name not in self.robot.link_names:
            raise ValueError(
                f"{self.source}: collision geometry on link {name!r}, which robot "
                f"{self.robot.name!r} does not have (closest: "
                f"{closest_names(name, self.robot.link_names)})"
            )
        return self.robot.link_names.index(name)

    @staticmethod
    def _positive(x, what: str, where: str) -> float:
        x = float(x)
        if not (math.isfinite(x) and x >= 0):
            raise ValueError(f"{where}: {what} must be a finite length >= 0, got {x}")
        return x

    def sphere(self, link: int, T: np.ndarray, r: float, where: str = "") -> None:
        self.spheres.append((link, T[:3, 3].copy(), self._positive(r, "radius", where)))

    def capsule(self, link: int, T: np.ndarray, r: float, half: float, where: str = "") -> None:
        """Capsule along the z axis of T, segment [-half, half]."""
        half = self._positive(half, "half length", where)
        a, b = T[:3, 3] - half * T[:3, 2], T[:3, 3] + half * T[:3, 2]
        self.capsules.append((link, a, b, self._positive(r, "radius", where)))

    def box(self, link: int, T: np.ndarray, half, where: str = "") -> None:
        half = np.array([self._positive(h, "half extent", where) for h in half])
        self.boxes.append((link, T.copy(), half))

    def ellipsoid(self, link: int, T: np.ndarray, semi, where: str = "") -> None:
        semi = np.array([self._positive(s, "semi-axis", where) for s in semi])
        order = np.argsort(-semi)
        a, b = semi[order[0]], semi[order[1]]
        R = T[:3, :3][:, [order[1], order[2], order[0]]]  # the longest axis becomes z
        if np.linalg.det(R) < 0:
            R = R * np.array([1.0, 1.0, -1.0])
        Tz = np.eye(4)
        Tz[:3, :3], Tz[:3, 3] = R, T[:3, 3]
        self.capsule(link, Tz, b, a - b, where)

    def mesh(self, link: int, T: np.ndarray, vertices, faces, tolerance: float) -> None:
        centres, radii = cover_mesh(vertices, faces, tolerance)
        for c, r in zip(centres, radii, strict=True):
            self.spheres.append((link, T[:3, :3] @ c + T[:3, 3], float(r)))

    def build(self, dtype, pairs=None) -> Geometry:
        dtype = dtype or self.robot.dtype
        arr = lambda x, shape: jnp.asarray(np.asarray(x, np.float64).reshape(shape), dtype)  # noqa: E731
        s, c, b = self.spheres, self.capsules, self.boxes
        geom = Geometry(
            sphere_center=arr([x[1] for x in s], (-1, 3)),
            sphere_radius=arr([x[2] for x in s], (-1,)),
            capsule_a=arr([x[1] for x in c], (-1, 3)),
            capsule_b=arr([x[2] for x in c], (-1, 3)),
            capsule_radius=arr([x[3] for x in c], (-1,)),
            box_pose=arr([x[1] for x in b], (-1, 4, 4)),
            box_half=arr([x[2] for x in b], (-1, 3)),
            link_names=tuple(self.robot.link_names),
            sphere_link=tuple(x[0] for x in s),
            capsule_link=tuple(x[0] for x in c),
            box_link=tuple(x[0] for x in b),
            pairs=(),
        )
        if geom.num_primitives == 0:
            raise ValueError(
                f"{self.source}: robot {self.robot.name!r} has no collision geometry; build "
                "capsules along its links with jaxkin.collision.from_links(robot, radius)"
            )
        default = default_pairs(self.robot, geom)
        if pairs:
            drop = set(_normal_pairs(geom.link_names, pairs))
            default = tuple(p for p in default if p not in drop)
        return dataclasses.replace(geom, pairs=default)


def default_pairs(robot: Robot, geom: Geometry) -> tuple[tuple[int, int], ...]:
    """Link pairs with geometry, minus pairs on one rigid body and adjacent links."""
    has = set(geom.primitive_links)

    def body(i: int) -> int:  # the link that starts i's rigid body (fixed joints merged)
        while i > 0 and robot.joints[robot.link_joint[i]].kind == "fixed":
            i = robot.link_parent[i]
        return i

    def geometric_parent(i: int) -> int:  # nearest ancestor with geometry, or -1
        i = robot.link_parent[i]
        while i >= 0 and i not in has:
            i = robot.link_parent[i]
        return i

    adjacent = set()
    for i in has:
        g = geometric_parent(i)
        if g >= 0:
            adjacent.add((min(i, g), max(i, g)))
        root = body(i)
        if root > 0:  # the body above i's body is adjacent to every link of i's body
            up = body(robot.link_parent[root])
            for k in has:
                if body(k) == up:
                    adjacent.add((min(i, k), max(i, k)))
    links = sorted(has)
    return tuple((i, j) for n, i in enumerate(links) for j in links[n + 1:]
                 if body(i) != body(j) and (i, j) not in adjacent)


# ------------------------------------------------------------------------------------------------
# URDF
# ------------------------------------------------------------------------------------------------


def _rpy_xyz(origin) -> np.ndarray:
    T = np.eye(4)
    if origin is None:
        return T
    x, y, z = (float(v) for v in (origin.get("xyz") or "0 0 0").split())
    r, p, w = (float(v) for v in (origin.get("rpy") or "0 0 0").split())
    cr, sr, cp, sp, cw, sw = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(w), np.sin(w)
    T[:3, :3] = [[cw * cp, cw * sp * sr - sw * cr, cw * sp * cr + sw * sr],
                 [sw * cp, sw * sp * sr + cw * cr, sw * sp * cr - cw * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = x, y, z
    return T


def _resolve(filename: str, base: pathlib.Path, package_dirs) -> pathlib.Path:
    """A mesh path: package://pkg/rest (searched under package_dirs and above the URDF),
    file://, or relative to the URDF."""
    if filename.startswith("file://"):
        return pathlib.Path(filename[7:])
    if filename.startswith("package://"):
        pkg, _, rest = filename[10:].partition("/")
        roots = [pathlib.Path(d) for d in (package_dirs or [])] + [base, *base.parents]
        for root in roots:
            for cand in (root / pkg / rest, root / rest):
                if cand.is_file():
                    return cand
        raise FileNotFoundError(
            f"mesh {filename!r}: package {pkg!r} not found above {base} or in package_dirs")
    path = pathlib.Path(filename)
    return path if path.is_absolute() else base / path


def from_urdf(robot: Robot, source, *, mesh_tolerance: float = 0.02, package_dirs=None,
              srdf=None, dtype=None) -> Geometry:
    """Collision geometry from a URDF's ``<collision>`` elements.

    Args:
        robot: the robot loaded from the same file (``jaxkin.load_urdf(path)``).
        source: path of the URDF file (mesh paths are resolved from it).
        mesh_tolerance: how far (m) a mesh's covering spheres may stick out of the mesh.
        package_dirs: directories searched for ``package://`` mesh paths (the URDF's own
            ancestors are searched too).
        srdf: optional SRDF path or XML text whose ``<disable_collisions>`` pairs are dropped.
        dtype: leaf dtype (default the robot's).
    Returns:
        A `Geometry` with the default self-collision pairs (see the module docstring).
    Raises:
        ValueError: no collision elements at all (see `from_links`), a link the robot lacks,
            a geometry with no supported shape; FileNotFoundError: a missing mesh.
    """
    path = pathlib.Path(source)
    root = ET.parse(path).getroot()
    shapes = _Shapes(robot, str(path))
    for link in root.iter("link"):
        for k, col in enumerate(link.findall("collision")):
            where = f"{path}: link {link.get('name')!r} <collision> #{k}"
            T = _rpy_xyz(col.find("origin"))
            geometry = col.find("geometry")
            shape = None if geometry is None else next(iter(geometry), None)
            if shape is None:
                raise ValueError(f"{where}: no <geometry> shape")
            i = shapes.link(link.get("name"))
            f = lambda a, d="0": float(shape.get(a, d))  # noqa: E731, B023
            if shape.tag == "sphere":
                shapes.sphere(i, T, f("radius"), where)
            elif shape.tag == "box":
                shapes.box(i, T, [0.5 * float(v) for v in shape.get("size", "0 0 0").split()],
                           where)
            elif shape.tag in ("cylinder", "capsule"):
                shapes.capsule(i, T, f("radius"), 0.5 * f("length"), where)
            elif shape.tag == "mesh":
                scale = [float(v) for v in (shape.get("scale") or "1 1 1").split()]
                v, fc = load_mesh(_resolve(shape.get("filename", ""), path.parent,
                                           package_dirs), scale * (3 // len(scale)))
                shapes.mesh(i, T, v, fc, mesh_tolerance)
            else:
                raise ValueError(f"{where}: unsupported shape <{shape.tag}>")
    return shapes.build(dtype, read_srdf(srdf) if srdf is not None else None)


def read_srdf(srdf) -> list[tuple[str, str]]:
    """The ``<disable_collisions link1= link2=>`` pairs of an SRDF (path or XML text)."""
    text = str(srdf)
    root = ET.fromstring(text) if text.lstrip().startswith("<") else ET.parse(text).getroot()
    return [(e.get("link1"), e.get("link2")) for e in root.iter("disable_collisions")]


# ------------------------------------------------------------------------------------------------
# MJCF, sphere files, capsules along links
# ------------------------------------------------------------------------------------------------

_MJ_SPHERE, _MJ_CAPSULE, _MJ_ELLIPSOID, _MJ_CYLINDER, _MJ_BOX, _MJ_MESH = 2, 3, 4, 5, 6, 7


def from_mjcf(robot: Robot, source, *, mesh_tolerance: float = 0.02, assets=None,
              dtype=None) -> Geometry:
    """Collision geometry from an MJCF model's geoms (those with contype or conaffinity set).

    Args:
        robot: ``jaxkin.load_mjcf(source)``.
        source: anything `jaxkin.load_mjcf` accepts (a compiled ``mujoco.MjModel`` too).
        mesh_tolerance: see `from_urdf`. assets, dtype: as for `load_mjcf` / `from_urdf`.
    Returns:
        A `Geometry`; geoms of the world body are left out (they are not the robot's), as are
        planes and height fields.
    """
    from jaxkin.model.mjcf import body_links, compile_model, pose

    m = compile_model(source, assets=assets)
    names = body_links(m)
    shapes = _Shapes(robot, "MJCF")
    for g in range(m.ngeom):
        body = int(m.geom_bodyid[g])
        if body == 0 or not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        i = shapes.link(names[body])
        T = pose(m.geom_pos[g], m.geom_quat[g])
        size, kind = np.asarray(m.geom_size[g], np.float64), int(m.geom_type[g])
        where = f"MJCF geom {m.geom(g).name or g!r}"
        if kind == _MJ_SPHERE:
            shapes.sphere(i, T, size[0], where)
        elif kind in (_MJ_CAPSULE, _MJ_CYLINDER):
            shapes.capsule(i, T, size[0], size[1], where)
        elif kind == _MJ_BOX:
            shapes.box(i, T, size, where)
        elif kind == _MJ_ELLIPSOID:
            shapes.ellipsoid(i, T, size, where)
        elif kind == _MJ_MESH:
            k = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k])
            f0, nf = int(m.mesh_faceadr[k]), int(m.mesh_facenum[k])
            shapes.mesh(i, T, np.asarray(m.mesh_vert[v0:v0 + nv], np.float64),
                        np.asarray(m.mesh_face[f0:f0 + nf], np.int64), mesh_tolerance)
    return shapes.build(dtype)


def from_spheres(robot: Robot, spheres: dict, *, dtype=None) -> Geometry:
    """Geometry from spheres per link: ``{link: [(x, y, z, radius), ...]}`` in link frames
    (the format of cuRobo's robot files), e.g. read from a JSON or YAML file."""
    shapes = _Shapes(robot, "from_spheres")
    for name, rows in spheres.items():
        i = shapes.link(name)
        for row in rows:
            row = np.asarray(row, np.float64).reshape(-1)
            if row.shape != (4,):
                raise ValueError(f"from_spheres: link {name!r}: expected rows (x, y, z, radius)"
                                 f", got {row.tolist()}")
            T = np.eye(4)
            T[:3, 3] = row[:3]
            shapes.sphere(i, T, row[3], f"from_spheres: link {name!r}")
    return shapes.build(dtype)


def from_links(robot: Robot, radius: float = 0.05, *, dtype=None) -> Geometry:
    """Capsules of `radius` from every link's origin to each child link's origin (for robots
    without collision elements); zero-length offsets give a sphere at the joint."""
    shapes = _Shapes(robot, "from_links")
    T_parent = np.asarray(robot.T_parent_joint, np.float64)
    for j, info in enumerate(robot.joints):
        if robot.stack_size:
            raise ValueError("from_links: expected one robot, got a stack")
        a, b = np.zeros(3), T_parent[j, :3, 3]
        shapes.capsules.append((info.parent, a, b.copy(), float(radius)))
    return shapes.build(dtype)
