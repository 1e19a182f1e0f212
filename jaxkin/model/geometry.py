"""Collision elements of a URDF and disabled pairs of an SRDF, read as plain host data.

`read_urdf_collisions` returns one `ShapeRecord` per ``<collision>`` element: the link, the
shape kind and its parameters, and the placement ``T_link_shape`` of the shape in the link
frame (``<origin xyz rpy>``, fixed-axis roll-pitch-yaw as for joints: Trans(xyz) Rz Ry Rx).
Nothing here needs JAX; `jaxkin.collision` turns the records into a differentiable geometry.
The XML is read with `xml.etree` (the URDF was already validated by `load_urdf` when the robot
was built from it; errors here name the file and link).

==========  =============================================  ==============================
element     ``params``                                     shape frame
==========  =============================================  ==============================
sphere      ``radius``                                     centre at the origin
box         ``size`` (3 full edge lengths)                 centred, edges along x, y, z
cylinder    ``radius``, ``length``                         centred, axis z
capsule     ``radius``, ``length`` (of the cylinder part)  centred, axis z
mesh        ``filename`` (resolved path), ``scale`` (3)    the mesh file's own frame
==========  =============================================  ==============================

``<capsule>`` is not in the URDF specification but appears in files written for Drake
(``<drake:capsule>``) and some simulators; both spellings are read. Mesh file names
``package://pkg/rest`` are resolved against `package_dirs` and then against the directories
above the URDF file (a directory named ``pkg``, or one containing ``pkg``); ``file://`` and
relative names are resolved against the URDF's directory. A mesh that cannot be found keeps
its original name with ``params["found"] = False``; the caller decides whether that is an
error.

MJCF geoms are read elsewhere (the MJCF loader); they enter `jaxkin.collision` through the same
`ShapeRecord` list.

References:
    ROS URDF XML specification, ``<link>`` / ``<collision>`` (wiki.ros.org/urdf/XML/link).
    MoveIt SRDF specification, ``<disable_collisions>`` (wiki.ros.org/srdf).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

__all__ = ["SHAPE_KINDS", "ShapeRecord", "read_srdf_disabled_pairs", "read_urdf_collisions",
           "rpy_transform"]

SHAPE_KINDS = ("sphere", "box", "cylinder", "capsule", "mesh")


@dataclasses.dataclass(frozen=True)
class ShapeRecord:
    """One collision shape attached to a link (host data, float64 numpy).

    Attributes:
        link: link name.
        kind: one of `SHAPE_KINDS` (MJCF loaders may add "ellipsoid", which
            `jaxkin.collision` rejects with a clear error).
        params: shape parameters (see the module table).
        origin: (4, 4) pose T_link_shape of the shape frame in the link frame.
        name: the element's ``name`` attribute, or "".
    """

    link: str
    kind: str
    params: dict
    origin: np.ndarray
    name: str = ""


def rpy_transform(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll) as a (4, 4) float64 array (URDF ``<origin>``)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = [float(v) for v in xyz]
    return T


def _read_xml(source, what: str) -> tuple[ET.Element, str, pathlib.Path | None]:
    """(root element, label for messages, directory of the file or None)."""
    if isinstance(source, bytes):
        data, label, base = source, "<string>", None
    elif isinstance(source, str) and source.lstrip("\ufeff \t\r\n").startswith("<"):
        data, label, base = source.encode("utf-8"), "<string>", None
    elif isinstance(source, str | os.PathLike):
        path = pathlib.Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"{what} file {str(path)!r} does not exist "
                                    "(XML text must start with '<')")
        data, label, base = path.read_bytes(), str(path), path.resolve().parent
    else:
        raise TypeError(f"{what}: expected a path or XML text, got {type(source).__name__}")
    try:
        return ET.fromstring(data), label, base
    except ET.ParseError as e:
        raise ValueError(f"{label}: malformed XML: {e}") from None


def _numbers(text: str | None, n: int, where: str, default: str | None = None) -> list[float]:
    if text is None:
        if default is None:
            raise ValueError(f"{where}: missing attribute")
        text = default
    try:
        values = [float(t) for t in text.split()]
    except ValueError:
        raise ValueError(f"{where}: cannot parse {text!r} as {n} numbers") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{where}: expected {n} finite numbers, got {text!r}")
    return values


def _resolve_mesh(name: str, base: pathlib.Path | None,
                  package_dirs: Sequence[str | os.PathLike]) -> tuple[str, bool]:
    """(resolved path, found) for a URDF mesh file name."""
    candidates: list[pathlib.Path] = []
    if name.startswith("package://"):
        pkg, _, rest = name[len("package://"):].partition("/")
        for d in package_dirs:
            d = pathlib.Path(d)
            candidates += [d / pkg / rest, d / rest]
        if base is not None:
            for up in (base, *base.parents):
                if up.name == pkg:
                    candidates.append(up / rest)
                candidates.append(up / pkg / rest)
    else:
        path = name[len("file://"):] if name.startswith("file://") else name
        p = pathlib.Path(path)
        if p.is_absolute():
            candidates.append(p)
        else:
            candidates += [pathlib.Path(d) / p for d in package_dirs]
            if base is not None:
                candidates.append(base / p)
    for c in candidates:
        if c.is_file():
            return str(c), True
    return name, False


def read_urdf_collisions(source, *, package_dirs: Sequence[str | os.PathLike] = ()
                         ) -> list[ShapeRecord]:
    """The ``<collision>`` elements of a URDF as `ShapeRecord`s, in file order.

    Args:
        source: a path or the URDF XML text.
        package_dirs: directories searched first for ``package://`` and relative mesh names.
    Returns:
        The records (empty if the file has no collision elements).
    Raises:
        ValueError: malformed XML, a ``<collision>`` without a known geometry, or malformed or
            non-positive shape parameters (naming the file and link).
        FileNotFoundError: a path that does not exist.
    """
    root, label, base = _read_xml(source, "URDF")
    records: list[ShapeRecord] = []
    for link in root.findall("link"):
        lname = link.get("name", "")
        for k, col in enumerate(link.findall("collision")):
            where = f"{label}: link {lname!r} <collision> #{k}"
            origin = col.find("origin")
            T = np.eye(4)
            if origin is not None:
                T = rpy_transform(_numbers(origin.get("xyz"), 3, f"{where} <origin xyz>", "0 0 0"),
                                  _numbers(origin.get("rpy"), 3, f"{where} <origin rpy>", "0 0 0"))
            geom = col.find("geometry")
            shapes = [] if geom is None else list(geom)
            if len(shapes) != 1:
                raise ValueError(f"{where}: expected one shape inside <geometry>, got "
                                 f"{[s.tag for s in shapes]}")
            el = shapes[0]
            tag = el.tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]  # drake:capsule -> capsule
            params: dict
            if tag == "sphere":
                params = {"radius": _numbers(el.get("radius"), 1, f"{where} <sphere radius>")[0]}
            elif tag == "box":
                params = {"size": _numbers(el.get("size"), 3, f"{where} <box size>")}
            elif tag in ("cylinder", "capsule"):
                params = {"radius": _numbers(el.get("radius"), 1, f"{where} <{tag} radius>")[0],
                          "length": _numbers(el.get("length"), 1, f"{where} <{tag} length>")[0]}
            elif tag == "mesh":
                fname = el.get("filename")
                if not fname:
                    raise ValueError(f"{where}: <mesh> has no filename")
                path, found = _resolve_mesh(fname, base, package_dirs)
                params = {"filename": path, "found": found,
                          "scale": _numbers(el.get("scale"), 3, f"{where} <mesh scale>",
                                            "1 1 1")}
            else:
                raise ValueError(f"{where}: unknown geometry <{el.tag}>; URDF shapes are "
                                 "sphere, box, cylinder, mesh (and capsule)")
            sizes = [v for key, v in params.items() if key in ("radius", "length")]
            sizes += list(params.get("size", []))
            if any(v < 0 for v in sizes) or (tag != "capsule" and any(v == 0 for v in sizes)):
                raise ValueError(f"{where}: <{tag}> sizes must be positive, got {params}")
            records.append(ShapeRecord(lname, tag, params, T, col.get("name", "")))
    return records


def read_srdf_disabled_pairs(source) -> list[tuple[str, str]]:
    """The (link1, link2) pairs of an SRDF's ``<disable_collisions>`` elements, in file order.

    Raises:
        ValueError: malformed XML or an element without both link attributes.
    """
    root, label, _ = _read_xml(source, "SRDF")
    pairs = []
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if not a or not b:
            raise ValueError(f"{label}: <disable_collisions> needs link1 and link2, got "
                             f"{el.attrib}")
        pairs.append((a, b))
    return pairs
