"""URDF import (`load_urdf`) and export (`to_urdf`); the only jaxkin module importing yourdfpy.

A URDF joint places its child link as ``T_parent_child(q) = T_origin @ M(q)`` with
``T_origin = Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll)`` (fixed-axis roll-pitch-yaw) and ``M`` the
motion of the joint type about/along its ``<axis>`` (ROS REP 103, the URDF spec). The kinds map
onto `jaxkin.model.joints` as:

==========  ==========  ===================================================================
URDF type   jaxkin      notes
==========  ==========  ===================================================================
revolute    revolute    ``<limit>`` required; lower/upper default 0 as in the spec
continuous  continuous  unbounded
prismatic   prismatic   ``<limit>`` required
fixed       fixed       kept as a link, so its frame can be queried
floating    free        q = (x, y, z, rx, ry, rz), rotation in exponential coordinates
planar      planar      axis = plane normal; q = (x, y, theta)
==========  ==========  ===================================================================

``<mimic joint= multiplier= offset=>`` gives ``q_eff = multiplier * q[joint] + offset``
(defaults 1 and 0); chains of mimic joints are resolved to the joint at their end.
Effort and velocity default to inf when missing, and a limit of magnitude
``numpy.finfo(float64).max`` (what `to_urdf` writes for an unbounded limit) reads as inf.

The raw XML is read first here, as urdfdom (ROS, Pinocchio) reads it: expat without namespace
processing, as TinyXML does, so prefixes are plain names. What yourdfpy accepts silently
(broken XML, which it recovers, malformed or non-finite numbers, unknown joint types, missing
links) is checked on that tree, and every error names the file (or ``"<string>"``) and the
joint or link. yourdfpy then parses only the links' names and the joints' kinematic elements,
so geometry, meshes, inertia and vendor extensions are never read and mesh files need not
exist. The repairs `load_urdf` makes to load files as urdfdom does are listed there.
"""

from __future__ import annotations

import io
import math
import os
import pathlib
import re
import warnings
import xml.etree.ElementTree as ET
import xml.parsers.expat as expat
from typing import NamedTuple

import numpy as np
import yourdfpy

from jaxkin.lie import host
from jaxkin.model.joints import COORDINATE_SUFFIXES, JOINT_DOF
from jaxkin.model.robot import Robot, RobotBuilder, closest_names, perpendicular

__all__ = ["LinkVisual", "link_visuals", "load_urdf", "to_urdf"]

# URDF joint type -> jaxkin joint kind.
_KINDS = {
    "revolute": "revolute",
    "continuous": "continuous",
    "prismatic": "prismatic",
    "fixed": "fixed",
    "floating": "free",
    "planar": "planar",
}
_MOVING_AXIS = ("revolute", "continuous", "prismatic", "planar")  # types whose axis matters
_LIMIT_REQUIRED = ("revolute", "prismatic")
_SCALAR = ("revolute", "continuous", "prismatic")
_FLOAT_MAX = float(np.finfo(np.float64).max)


# ------------------------------------------------------------------------------------------------
# Reading the source
# ------------------------------------------------------------------------------------------------


class _Repairs:
    """What `load_urdf` changed to load a file as Pinocchio and ROS do.

    Each repair is one sentence naming the file, the joint or link and what was done. With
    ``strict=True`` the first one raises ValueError with the same words; otherwise they are
    collected and `emit` issues one UserWarning each (at the caller of `load_urdf`).
    """

    def __init__(self, label: str, strict: bool) -> None:
        self.label = label
        self.strict = strict
        self.messages: list[str] = []

    def __call__(self, what: str) -> None:
        msg = f"{self.label}: {what}"
        if self.strict:
            raise ValueError(f"{msg} (strict=True refuses this repair)")
        if msg not in self.messages:
            self.messages.append(msg)

    def emit(self, stacklevel: int) -> None:
        for msg in self.messages:
            warnings.warn(msg, UserWarning, stacklevel=stacklevel + 1)


def _read_source(source) -> tuple[bytes | None, object | None, str]:
    """(xml bytes or None, yourdfpy.URDF or None, label used in error messages)."""
    if isinstance(source, yourdfpy.URDF):
        name = getattr(source.robot, "name", "?")
        return None, source, f"<yourdfpy.URDF {name!r}>"
    if isinstance(source, bytes):
        return source, None, "<string>"
    if isinstance(source, str) and not source.strip():
        raise ValueError(
            "load_urdf: source is an empty string; expected a URDF path or the XML text"
        )
    if isinstance(source, str) and source.lstrip("\ufeff \t\r\n").startswith("<"):
        # A triple-quoted literal often starts with a newline: not a repair worth a warning.
        return source.lstrip("\ufeff \t\r\n").encode("utf-8"), None, "<string>"
    if isinstance(source, str | os.PathLike):
        path = pathlib.Path(source)
        shown = str(path) if len(str(path)) < 200 else str(path)[:200] + "..."
        if path.is_dir():
            raise IsADirectoryError(f"URDF path {shown!r} is a directory, not a URDF file")
        if not path.is_file():
            raise FileNotFoundError(
                f"URDF file {shown!r} does not exist (XML text must start with '<')"
            )
        return path.read_bytes(), None, str(path)
    raise TypeError(
        "load_urdf: source must be a path, a URDF XML string or a yourdfpy.URDF, got "
        f"{type(source).__name__}"
    )


# A decimal number as urdfdom reads it (std::istringstream in the C locale): ASCII digits only,
# so '1_0' (Python's digit grouping) and fullwidth digits are refused. inf and nan are accepted
# here only to be reported as non-finite.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:inf|infinity|nan)",
                     re.ASCII | re.IGNORECASE)


def _floats(text: str | None, n: int, where: str, default: str) -> list[float]:
    """Parse `n` whitespace-separated finite numbers (the attribute's `default` if absent)."""
    text = default if text is None else text
    tokens = text.split()
    for t in tokens:
        if not _NUMBER.fullmatch(t):
            what = f"{n} numbers" if n > 1 else "a number"
            raise ValueError(f"{where}: cannot parse {text!r} as {what} ({t!r} is not a "
                             "decimal number)")
    values = [float(t) for t in tokens]
    if len(values) != n:
        raise ValueError(f"{where}: expected {n} numbers, got {len(values)} in {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{where}: non-finite number (NaN or inf) in {text!r}")
    return values


def _xml_tree(data: bytes, label: str, repair: _Repairs) -> ET.Element:
    """Parse without namespace processing, as urdfdom's TinyXML does.

    ``drake:member`` stays a plain element name, so undeclared prefixes left by vendor tools
    are not an error; the caller then ignores prefixed names, as urdfdom does.
    """
    body = data[3:] if data.startswith(b"\xef\xbb\xbf") else data
    stripped = body.lstrip(b" \t\r\n")
    if stripped is not body and stripped.startswith(b"<?xml"):
        repair("whitespace before the XML declaration '<?xml ...?>' (not well-formed XML) "
               "was removed")
        body = stripped
    builder = ET.TreeBuilder()
    parser = expat.ParserCreate()  # no namespace_separator: prefixes are kept in the names
    parser.buffer_text = True
    parser.StartElementHandler = builder.start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(body, True)
    except expat.ExpatError as e:
        raise ValueError(f"{label}: malformed XML: {e}") from None
    return builder.close()


def _prefix(name: str) -> str | None:
    return name.split(":", 1)[0] if ":" in name else None


def _check_namespaces(root: ET.Element, repair: _Repairs) -> list[str]:
    """Report xacro leftovers and undeclared prefixes (urdfdom ignores both); the xacro tags."""
    declared = {}
    for el in root.iter():
        for k, v in el.attrib.items():
            if k.startswith("xmlns:"):
                declared[k[6:]] = v
    used: dict[str, list[str]] = {}
    xacro: list[str] = []

    def where(top: ET.Element) -> str:
        if top.tag in ("link", "joint") and top.get("name"):
            return f"{top.tag} {top.get('name')!r}"
        return f"<{top.tag}>"

    def visit(el: ET.Element, top: ET.Element) -> None:
        p = _prefix(el.tag)
        if p == "xacro" or "xacro" in declared.get(p or "", ""):
            if f"<{el.tag}>" not in xacro:
                xacro.append(f"<{el.tag}>")
            return
        for name in [el.tag, *el.attrib]:
            p = _prefix(name)
            if p is not None and p != "xmlns" and p not in declared:
                places = used.setdefault(p, [])
                if where(top) not in places:
                    places.append(where(top))
        for child in el:
            visit(child, child if el is root else top)

    visit(root, root)
    for p, places in used.items():
        shown = ", ".join(places[:4]) + (f" and {len(places) - 4} more" if len(places) > 4 else "")
        repair(f"namespace prefix '{p}:' is not declared (not well-formed XML); its elements "
               f"and attributes (in {shown}) are ignored, as urdfdom ignores them")
    if xacro:
        repair(f"xacro elements {', '.join(xacro[:4])} are ignored, as urdfdom ignores them "
               "(a xacro file? run xacro first)")
    return xacro


_GEOMETRY = ("box", "cylinder", "sphere", "mesh", "capsule")  # urdfdom's, plus capsule


def _check_geometry(link: ET.Element, label: str, repair: _Repairs) -> None:
    """Geometry never stops a kinematic model loading: unknown kinds are reported, skipped."""
    for part in ("visual", "collision"):
        for el in link.findall(part):
            for geom in el.findall("geometry"):
                for shape in geom:
                    if _prefix(shape.tag) is None and shape.tag not in _GEOMETRY:
                        repair(f"link {link.get('name')!r}: <{part}> geometry <{shape.tag}> is "
                               f"not a URDF geometry ({', '.join(_GEOMETRY)}); skipped "
                               "(geometry does not affect kinematics)")


# What of a <joint> is copied for yourdfpy: everything else (geometry, inertia, materials,
# transmissions, <dynamics>, <safety_controller>, vendor extensions) is never read.
_JOINT_PARTS = {
    "parent": ("link",),
    "child": ("link",),
    "origin": ("xyz", "rpy"),
    "axis": ("xyz",),
    "limit": ("lower", "upper", "effort", "velocity"),
    "mimic": ("joint", "multiplier", "offset"),
}


def _kinematic_xml(root: ET.Element) -> bytes:
    """The links and joints alone, without namespaces: what yourdfpy is given to parse."""
    out = ET.Element("robot", name=root.get("name", ""))
    for el in root:
        if el.tag == "link":
            ET.SubElement(out, "link", name=el.get("name", ""))
        elif el.tag == "joint":
            j = ET.SubElement(out, "joint", name=el.get("name", ""), type=el.get("type", ""))
            for tag, attrs in _JOINT_PARTS.items():
                sub = el.find(tag)
                if sub is not None:
                    ET.SubElement(j, tag, {a: sub.get(a) for a in attrs if sub.get(a) is not None})
    return ET.tostring(out)


def _check_xml(data: bytes, label: str, repair: _Repairs) -> bytes:
    """Checks on the raw XML before yourdfpy (which recovers or hides errors).

    Returns the kinematic part of the document (see `_kinematic_xml`).
    """
    root = _xml_tree(data, label, repair)
    if root.tag != "robot":
        hint = " (a xacro file? run xacro first)" if "xacro" in root.tag else ""
        raise ValueError(f"{label}: root element is <{root.tag}>, expected <robot>{hint}")
    if not root.get("name"):
        raise ValueError(f"{label}: the <robot> element has no 'name' attribute")
    xacro = _check_namespaces(root, repair)
    if root.find("link") is None:
        others = sorted({f"<{el.tag}>" for el in root if _prefix(el.tag) is None})
        found = f" (it has {', '.join(others)})" if others else ""
        if "<deformable>" in others:
            found += "; a pybullet <deformable> body is a mesh, not a kinematic tree"
        if xacro:
            found += f"; it has xacro elements {', '.join(xacro[:4])}: run xacro first"
        raise ValueError(f"{label}: no <link> elements; a URDF needs at least one{found}")
    links: set[str] = set()
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ValueError(f"{label}: a <link> has no 'name' attribute")
        if name in links:
            raise ValueError(f"{label}: link {name!r} is declared twice")
        links.add(name)
        _check_geometry(el, label, repair)
    joints: set[str] = set()
    for el in root.findall("joint"):
        name = el.get("name")
        if not name:
            raise ValueError(f"{label}: a <joint> has no 'name' attribute")
        where = f"{label}: joint {name!r}"
        if name in joints:
            raise ValueError(f"{where}: joint name used twice")
        joints.add(name)
        jtype = el.get("type")
        if jtype not in _KINDS:
            raise ValueError(
                f"{where}: unknown joint type {jtype!r}; URDF types are {sorted(_KINDS)}"
            )
        for tag in ("parent", "child"):
            sub = el.find(tag)
            if sub is None or not sub.get("link"):
                raise ValueError(f"{where}: missing <{tag} link=...>")
        origin = el.find("origin")
        if origin is not None:
            _floats(origin.get("xyz"), 3, f"{where} <origin xyz>", "0 0 0")
            _floats(origin.get("rpy"), 3, f"{where} <origin rpy>", "0 0 0")
        axis = el.find("axis")
        if axis is not None:
            xyz = _floats(axis.get("xyz"), 3, f"{where} <axis xyz>", "1 0 0")
            if jtype in _MOVING_AXIS and math.hypot(*xyz) < 1e-12:
                raise ValueError(f"{where}: <axis xyz={axis.get('xyz')!r}> has zero length")
        limit = el.find("limit")
        if limit is not None:
            for attr in ("lower", "upper", "effort", "velocity"):
                if limit.get(attr) is not None:
                    _floats(limit.get(attr), 1, f"{where} <limit {attr}>", "0")
        elif jtype in _LIMIT_REQUIRED:
            raise ValueError(f"{where}: a {jtype} joint requires a <limit> element")
        mimic = el.find("mimic")
        if mimic is not None:
            if not mimic.get("joint"):
                raise ValueError(f"{where}: <mimic> has no 'joint' attribute")
            _floats(mimic.get("multiplier"), 1, f"{where} <mimic multiplier>", "1")
            _floats(mimic.get("offset"), 1, f"{where} <mimic offset>", "0")
    return _kinematic_xml(root)


def _parse(data: bytes, label: str):
    try:
        return yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as e:  # yourdfpy raises bare KeyError/ValueError/AttributeError
        raise ValueError(f"{label}: yourdfpy could not parse the URDF: {e!r}") from None


# ------------------------------------------------------------------------------------------------
# yourdfpy model -> RobotBuilder
# ------------------------------------------------------------------------------------------------


def _finite(x, where: str, what: str) -> None:
    if not np.all(np.isfinite(np.asarray(x, dtype=np.float64))):
        raise ValueError(f"{where}: {what} has a non-finite number (NaN or inf): {x}")


def _limit_value(v, default: float) -> float:
    if v is None:
        return default
    v = float(v)
    if abs(v) >= _FLOAT_MAX:  # what to_urdf writes for an unbounded limit
        return math.copysign(math.inf, v)
    return v


def _subtree(root: str, children: dict[str, list]) -> list:
    """Joints below `root` in breadth-first order."""
    out, queue, seen = [], [root], {root}
    while queue:
        link = queue.pop(0)
        for j in children.get(link, []):
            if j.child in seen:
                continue
            seen.add(j.child)
            out.append(j)
            queue.append(j.child)
    return out


def _cycle(start: str, parent_joint: dict) -> str:
    """Describe the cycle reached by following parent joints up from `start`."""
    path, link = [], start
    while link not in path:
        path.append(link)
        link = parent_joint[link].parent
    loop = path[path.index(link) :] + [link]
    return " <- ".join(repr(x) for x in loop)


def _mimics(joints: list, by_name: dict, label: str, repair: _Repairs) -> dict:
    """{joint: (target, multiplier, offset)} of the <mimic> elements that are kept.

    A <mimic> on a fixed joint (Talos' grippers) and one naming a joint the file does not have
    are what Pinocchio ignores: they are repairs, the joint fixed or independent.
    """
    out = {}
    for j in joints:
        m = j.mimic
        if m is None:
            continue
        where = f"joint {j.name!r}"
        if j.type == "fixed":
            repair(f"{where}: a fixed joint has a <mimic joint={m.joint!r}>; the <mimic> is "
                   "ignored (the joint stays fixed)")
            continue
        if j.type not in _SCALAR:
            raise ValueError(
                f"{label}: {where}: a {j.type} joint cannot mimic; only revolute, continuous "
                "and prismatic joints can"
            )
        s = 1.0 if m.multiplier is None else float(m.multiplier)
        o = 0.0 if m.offset is None else float(m.offset)
        _finite([s, o], f"{label}: {where}", "<mimic>")
        if m.joint not in by_name:
            others = [n for n in by_name if n != j.name]
            close = f" (closest: {closest_names(str(m.joint), others)})" if others else ""
            repair(f"{where}: <mimic joint={m.joint!r}> names a joint that does not exist"
                   f"{close}; the <mimic> is ignored and {j.name!r} is an independent joint")
            continue
        out[j.name] = (m.joint, s, o)
    return out


def _resolve_mimic(name: str, mimics: dict, by_name: dict, label: str) -> tuple[str, float, float]:
    """Follow a chain of mimic joints to an independent joint: (target, multiplier, offset)."""
    where = f"{label}: joint {name!r}"
    mult, off, seen = 1.0, 0.0, [name]
    current = name
    while current in mimics:
        target, s, o = mimics[current]
        # q_cur = s * q_target + o and q_joint = mult * q_cur + off.
        mult, off = mult * s, mult * o + off
        if target in seen:
            raise ValueError(f"{where}: mimic joints form a cycle {seen + [target]}")
        seen.append(target)
        current = target
    if by_name[current].type not in _SCALAR:
        raise ValueError(
            f"{where}: mimics joint {current!r} of type {by_name[current].type!r}; only "
            "revolute, continuous and prismatic joints can be mimicked"
        )
    return current, mult, off


def _coordinate_names(joints: list, mimics: dict, repair: _Repairs) -> dict:
    """{joint: coordinate names} for the multi-DOF joints whose default names are taken.

    A floating joint 'base' names its coordinates 'base:x' ... 'base:rz'. Where a joint of the
    file is itself called 'base:x' (legal in URDF, and Pinocchio loads it), that joint keeps
    its name and the generated ones take one more colon ('base::x', ...).
    """
    taken = {j.name for j in joints if j.name not in mimics and JOINT_DOF[_KINDS[j.type]] == 1}
    out = {}
    for j in joints:
        kind = _KINDS[j.type]
        if JOINT_DOF[kind] < 2:
            continue
        sep = ":"
        while True:
            names = [f"{j.name}{sep}{s}" for s in COORDINATE_SUFFIXES[kind]]
            if not taken & set(names):
                break
            sep += ":"
        if sep != ":":
            clash = sorted(taken & {f"{j.name}:{s}" for s in COORDINATE_SUFFIXES[kind]})
            repair(f"joint {j.name!r} ({j.type}): its coordinate names would repeat the joint "
                   f"names {clash}; its coordinates are named {names[0]!r} ... {names[-1]!r}")
            out[j.name] = tuple(names)
        taken |= set(names)
    return out


def _convert(urdf, label: str, dtype, root: str | None, repair: _Repairs,
             tip: str | None = None) -> Robot:
    model = urdf.robot
    links = [link.name for link in model.links]
    if not links:
        raise ValueError(f"{label}: no <link> elements; a URDF needs at least one")
    if len(set(links)) != len(links):
        dup = sorted({n for n in links if links.count(n) > 1})
        raise ValueError(f"{label}: links {dup} are declared more than once")
    link_set = set(links)
    by_name: dict = {}
    parent_joint: dict = {}
    children: dict[str, list] = {}
    for j in model.joints:
        where = f"{label}: joint {j.name!r}"
        if j.name in by_name:
            raise ValueError(f"{where}: joint name used twice")
        by_name[j.name] = j
        if j.type not in _KINDS:
            raise ValueError(
                f"{where}: unknown joint type {j.type!r}; URDF types are {sorted(_KINDS)}"
            )
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in link_set:
                raise ValueError(
                    f"{where}: {role} link {link!r} is not declared; closest link names: "
                    f"{closest_names(str(link), links)}"
                )
        if j.child in parent_joint:
            raise ValueError(
                f"{where}: link {j.child!r} already has parent joint "
                f"{parent_joint[j.child].name!r} (a URDF must be a tree)"
            )
        parent_joint[j.child] = j
        children.setdefault(j.parent, []).append(j)

    if root is None:
        roots = [link for link in links if link not in parent_joint]
        if not roots:
            raise ValueError(
                f"{label}: no root link, the joints form a cycle: "
                f"{_cycle(links[0], parent_joint)}"
            )
        if len(roots) > 1:
            raise ValueError(
                f"{label}: {len(roots)} root links (links without a parent joint) {roots}; a "
                "URDF needs exactly one: connect them with a fixed or floating joint, or pass "
                "root=<link> to load one subtree"
            )
        root = roots[0]
        joints = _subtree(root, children)
        if len(joints) != len(model.joints):
            lost = sorted(set(parent_joint) - {j.child for j in joints})
            raise ValueError(
                f"{label}: links {lost} are not connected to root {root!r}; the joints form a "
                f"cycle: {_cycle(lost[0], parent_joint)}"
            )
    else:
        if root not in link_set:
            raise KeyError(
                f"{label}: root link {root!r} is not in the URDF; closest: "
                f"{closest_names(str(root), links)}"
            )
        joints = _subtree(root, children)
    kept = {j.name for j in joints}
    # Keep the URDF declaration order (the builder orders children by insertion).
    joints = [j for j in model.joints if j.name in kept]
    mimics = _mimics(joints, by_name, label, repair)
    coordinates = _coordinate_names(joints, mimics, repair)

    builder = RobotBuilder(model.name or "robot", root=root, source=label)
    for j in joints:
        where = f"{label}: joint {j.name!r}"
        kind = _KINDS[j.type]
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)
        _finite(origin, where, "<origin>")
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, np.float64)
        _finite(axis, where, "<axis>")
        if j.type in _MOVING_AXIS and np.linalg.norm(axis) < 1e-12:
            raise ValueError(f"{where}: <axis> {axis} has zero length")
        kwargs: dict = {}
        lim = j.limit
        if lim is None and j.type in _LIMIT_REQUIRED:
            raise ValueError(f"{where}: a {j.type} joint requires a <limit> element")
        if lim is not None:
            values = [lim.lower, lim.upper, lim.effort, lim.velocity]
            _finite([float(v) for v in values if v is not None], where, "<limit>")
            if j.type in _SCALAR:
                kwargs["effort"] = _limit_value(lim.effort, math.inf)
                kwargs["velocity"] = _limit_value(lim.velocity, math.inf)
            if j.type in _LIMIT_REQUIRED:
                lo, hi = _limit_value(lim.lower, 0.0), _limit_value(lim.upper, 0.0)
                if lo > hi:
                    repair(f"joint {j.name!r} ({j.type}): <limit lower={lo!r} upper={hi!r}> has "
                           "lower > upper; treated as unbounded (pybullet's convention)")
                    lo, hi = -math.inf, math.inf
                kwargs["lower"], kwargs["upper"] = lo, hi
        if j.name in mimics:
            target, mult, off = _resolve_mimic(j.name, mimics, by_name, label)
            if target not in kept:
                raise ValueError(
                    f"{where}: mimics joint {target!r}, which is outside the subtree below "
                    f"root {root!r}"
                )
            kwargs["mimic"] = (target, mult, off)
        if j.name in coordinates:
            kwargs["coordinates"] = coordinates[j.name]
        builder.add_joint(
            j.name,
            kind,
            j.parent,
            j.child,
            origin=origin,
            axis=None if kind == "fixed" else (0.0, 0.0, 1.0) if kind == "free" else axis,
            **kwargs,
        )
    return builder.build(dtype, tip=tip)


def load_urdf(source, *, dtype=None, root: str | None = None, strict: bool = False,
              tip: str | None = None) -> Robot:
    """Load a URDF into a `Robot`.

    Every ``<link>`` becomes a link (fixed-joint children included, so their frames can be
    queried with `link_pose`); joint kinds map as in the module table. Origins are
    ``Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll)``; axes are normalised. Only links and joints are
    read: geometry, meshes (``package://`` or not), inertia, materials and transmissions are
    never parsed or loaded, so mesh files need not exist.

    URDFs as they are found: by default (``strict=False``) every file that Pinocchio and ROS
    load is loaded, with one `UserWarning` per repair, naming the file and the joint or link
    and what was done:

    * an undeclared namespace prefix (``drake:acceleration=``, ``<drake:member>``, left by
      xacro or vendor tools): its elements and attributes are ignored, as urdfdom ignores
      them (declared prefixes are ignored silently: they are valid XML); so are xacro
      elements left in a file (``<xacro:property>``), with a hint to run xacro first;
    * whitespace before the ``<?xml ...?>`` declaration is removed (files and bytes only;
      a ``str`` of XML text may start with whitespace);
    * a geometry element urdfdom does not know (``<plane>``, ``<cdf>``) is skipped;
    * a ``<mimic>`` on a fixed joint is ignored (the joint stays fixed), and one naming a joint
      the file does not have is ignored (the joint is independent), as in Pinocchio;
    * a revolute or prismatic ``<limit>`` with lower > upper is unbounded (pybullet's way of
      writing "no limit");
    * a floating or planar joint ``J`` whose coordinate names ``J:x`` ... would repeat another
      joint's name: that joint keeps its name (the name Pinocchio users look up) and ``J``'s
      coordinates are named ``J::x`` ....

    With ``strict=True`` each of these raises ValueError with the same words instead.
    Files that are broken keep their one-line errors in both modes (below).

    Args:
        source: a path (``str`` or ``pathlib.Path``), the URDF XML text (a ``str`` starting
            with ``<`` after optional whitespace, or ``bytes``), or a ``yourdfpy.URDF``.
        dtype: float dtype of the robot's leaves (default: JAX's default float).
        tip: the default tip link (`Robot.tip_link`); default the deepest link of the
            longest chain (most moving joints from the root).
        root: optional link to use as the root; only the subtree below it is loaded (its
            parent joint and everything outside are dropped). Default: the URDF's unique root.
        strict: raise instead of repairing (see above).
    Returns:
        The robot; q follows ``robot.joint_names`` (floating joints contribute
        ``"<joint>:x" ... "<joint>:rz"``, planar ones ``"<joint>:x", ":y", ":theta"``).
    Raises:
        FileNotFoundError: if a path does not exist (IsADirectoryError for a directory).
        ValueError: naming the file (or ``"<string>"``) and the joint or link, for an empty
            source string, malformed XML, a file without links (a pybullet ``<deformable>``),
            unknown joint types, undeclared parent/child links (with the closest names),
            cycles, several roots, NaN/inf or malformed numbers (urdfdom's decimal syntax:
            ``1_0`` and non-ASCII digits are refused), zero axes, revolute/prismatic joints
            without ``<limit>``; and, with ``strict=True``, the repairs.
        KeyError: if `root` is not a link of the URDF (with the closest names).
    References:
        ROS URDF XML specification (wiki.ros.org/urdf/XML/joint); REP 103.
    """
    data, urdf, label = _read_source(source)
    repair = _Repairs(label, bool(strict))
    if data is not None:
        urdf = _parse(_check_xml(data, label, repair), label)
    robot = _convert(urdf, label, dtype, root, repair, tip)
    repair.emit(stacklevel=2)
    return robot


# ------------------------------------------------------------------------------------------------
# Visual geometry (for viewers; load_urdf never reads it)
# ------------------------------------------------------------------------------------------------


class LinkVisual(NamedTuple):
    """One ``<visual>`` element of a link, on the host (NumPy float64).

    Attributes:
        T_link_visual: (4, 4) pose of the geometry in its link's frame (the ``<origin>``).
        kind: "mesh", "box", "cylinder" or "sphere".
        size: (3,) box edge lengths; (2,) cylinder (radius, length), the axis along z;
            (1,) sphere radius; (3,) mesh scale per axis.
        filename: the mesh file resolved to a path (``package://`` and relative names are
            looked up next to the URDF and its parent folders), or None for primitives. The
            path may not exist: callers check.
        rgba: (4,) material colour in [0, 1], or None when the visual names none.
    """

    T_link_visual: np.ndarray
    kind: str
    size: np.ndarray
    filename: str | None
    rgba: np.ndarray | None


def link_visuals(path) -> dict[str, list[LinkVisual]]:
    """The visual geometry of every link of a URDF file, by link name (links without any omitted).

    Parsed by yourdfpy without loading meshes or building its scene graph; mesh file names
    are resolved the way yourdfpy resolves them (relative to the file, ``package://`` up the
    folder tree). Named materials are looked up in the robot's top-level ``<material>``s.

    Args:
        path: the URDF file.
    Returns:
        {link name: [LinkVisual, ...]} in file order.
    Raises:
        ValueError: yourdfpy cannot parse the file (the message names it).
    """
    path = pathlib.Path(os.fspath(path))
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False,
                                  load_collision_meshes=False,
                                  filename_handler=yourdfpy.filename_handler_null)
    except Exception as e:  # yourdfpy raises bare KeyError/ValueError/AttributeError
        raise ValueError(f"{path}: yourdfpy could not read the visual geometry: {e!r}") from None
    colours = {m.name: m.color.rgba for m in urdf.robot.materials
               if m.name is not None and m.color is not None}
    out: dict[str, list[LinkVisual]] = {}
    for link in urdf.robot.links:
        items = []
        for v in link.visuals:
            g = v.geometry
            if g is None:
                continue
            T = np.eye(4) if v.origin is None else np.asarray(v.origin, np.float64)
            filename = None
            if g.mesh is not None:
                kind = "mesh"
                scale = 1.0 if g.mesh.scale is None else g.mesh.scale
                size = np.broadcast_to(np.asarray(scale, np.float64), (3,)).copy()
                filename = yourdfpy.filename_handler_magic(g.mesh.filename, dir=str(path.parent))
            elif g.box is not None:
                kind, size = "box", np.asarray(g.box.size, np.float64).reshape(3)
            elif g.cylinder is not None:
                kind, size = "cylinder", np.array([g.cylinder.radius, g.cylinder.length], float)
            elif g.sphere is not None:
                kind, size = "sphere", np.array([g.sphere.radius], float)
            else:
                continue
            rgba = None
            m = v.material
            if m is not None and m.color is not None:
                rgba = m.color.rgba
            elif m is not None and m.name in colours:
                rgba = colours[m.name]
            rgba = None if rgba is None else np.asarray(rgba, np.float64).reshape(4)
            items.append(LinkVisual(T, kind, size, filename, rgba))
        if items:
            out[link.name] = items
    return out


# ------------------------------------------------------------------------------------------------
# Export
# ------------------------------------------------------------------------------------------------


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Fixed-axis roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll).

    Yaw and pitch come from the first column; roll is then read from Rz(yaw)Ry(pitch))^T R,
    so the three angles reproduce R to rounding even at gimbal lock (pitch = +-pi/2).
    """
    yaw = math.atan2(R[1, 0], R[0, 0]) if math.hypot(R[0, 0], R[1, 0]) > 1e-12 else 0.0
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = (Rz @ Ry).T @ R
    roll = math.atan2(Rx[2, 1] - Rx[1, 2], Rx[1, 1] + Rx[2, 2])
    return roll, pitch, yaw


def _num(x: float) -> str:
    x = float(x)
    if math.isinf(x):
        x = math.copysign(_FLOAT_MAX, x)
    return repr(x)


class _Writer:
    """Accumulates URDF <link>/<joint> elements, inventing unique names for helper links."""

    def __init__(self, name: str, robot: Robot) -> None:
        self.root = ET.Element("robot", name=name)
        self.names = set(robot.link_names) | set(robot.all_joint_names)
        for link in robot.link_names:
            ET.SubElement(self.root, "link", name=link)

    def fresh(self, base: str) -> str:
        name, k = base, 1
        while name in self.names:
            k += 1
            name = f"{base}{k}"
        self.names.add(name)
        return name

    def link(self, base: str) -> str:
        name = self.fresh(base)
        ET.SubElement(self.root, "link", name=name)
        return name

    def joint(self, name, jtype, parent, child, origin, axis=None, limit=None, mimic=None):
        el = ET.SubElement(self.root, "joint", name=name, type=jtype)
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=child)
        origin = np.asarray(origin, dtype=np.float64)
        ET.SubElement(
            el,
            "origin",
            xyz=" ".join(_num(v) for v in origin[:3, 3]),
            rpy=" ".join(_num(v) for v in _rpy(origin[:3, :3])),
        )
        if axis is not None:
            ET.SubElement(el, "axis", xyz=" ".join(_num(v) for v in axis))
        if limit is not None:
            ET.SubElement(el, "limit", {k: _num(v) for k, v in limit.items()})
        if mimic is not None:
            src, mult, off = mimic
            ET.SubElement(el, "mimic", joint=src, multiplier=_num(mult), offset=_num(off))


def to_urdf(robot: Robot, *, name: str | None = None) -> str:
    """URDF XML text for a robot, such that ``load_urdf(to_urdf(robot))`` has the same FK.

    Fixed, revolute, continuous, prismatic, free (as ``floating``) and planar joints map
    directly; mimic joints become ``<mimic>``. Kinds URDF lacks are written faithfully as
    several URDF joints through helper links (named ``<joint>__...``): helical as a revolute
    plus a prismatic mimic (multiplier = pitch), cylindrical and universal as two joints named
    ``"<joint>:theta"``/``":d"`` and ``":theta1"``/``":theta2"`` (the coordinate names, so
    q names are kept), rolling as a revolute, a fixed offset ``r_p + r_c`` and a revolute mimic
    with multiplier ``(r_p + r_c) / r_c - 1``. A joint's post-transform (standard DH) becomes a
    helper link and a fixed joint; an offset on a 1-DOF coordinate is folded into the origin
    (rotation/translation along the axis commutes with the motion). Unbounded limits of
    revolute/prismatic joints and unknown effort/velocity are written as +-float64 max (URDF
    requires finite numbers), which `load_urdf` reads back as inf. Limits of planar and free
    joints are not written (URDF has none).

    Note that helper links change the breadth-first link order, so the re-imported robot may
    order its links and coordinates differently; compare them by name.

    Args:
        robot: a robot with concrete (not traced, not batched) leaves.
        name: the ``<robot name>``; default ``robot.name``.
    Returns:
        The XML text.
    Raises:
        ValueError: naming the joint, for spherical joints (exponential coordinates have no
            faithful URDF form), or for a traced or batched robot.
    """
    leaves = {}
    for field in ("T_parent_joint", "T_joint_child", "axis", "axis2", "pitch", "radius",
                  "q_scale", "q_offset", "lower", "upper", "velocity_limit", "effort_limit"):
        try:
            leaves[field] = np.asarray(getattr(robot, field), dtype=np.float64)
        except Exception as e:  # a tracer under jit/grad
            raise ValueError(
                f"to_urdf: robot {robot.name!r} has non-concrete leaves ({type(e).__name__}); "
                "call it outside jit/vmap/grad"
            ) from None
    n = len(robot.joints)
    if leaves["T_parent_joint"].shape != (n, 4, 4):
        raise ValueError(
            f"to_urdf: robot {robot.name!r} has batched leaves (T_parent_joint of shape "
            f"{leaves['T_parent_joint'].shape}, expected ({n}, 4, 4)); export one robot at a time"
        )
    for info in robot.joints:
        if info.kind == "spherical":
            raise ValueError(
                f"to_urdf: joint {info.name!r} is spherical (exponential coordinates); URDF "
                "has no faithful equivalent (three revolute joints are Euler angles)"
            )
    w = _Writer(robot.name if name is None else name, robot)
    owner = {}
    for info in robot.joints:
        if len(info.q_index) == 1:
            owner[info.q_index[0]] = info.name
    lower, upper = leaves["lower"], leaves["upper"]
    vel, eff = leaves["velocity_limit"], leaves["effort_limit"]

    def limit(i: int | None) -> dict:
        if i is None:  # a mimic joint has no limits of its own
            return {"lower": -math.inf, "upper": math.inf, "effort": math.inf,
                    "velocity": math.inf}
        return {"lower": lower[i], "upper": upper[i], "effort": eff[i], "velocity": vel[i]}

    def motion_limit(i: int | None) -> dict:
        d = limit(i)
        return {"effort": d["effort"], "velocity": d["velocity"]}

    for ji, info in enumerate(robot.joints):
        parent = robot.link_names[info.parent]
        child = robot.link_names[info.child]
        O = leaves["T_parent_joint"][ji]
        P = leaves["T_joint_child"][ji] if info.has_post else None
        a = leaves["axis"][ji]
        s, o = float(leaves["q_scale"][ji]), float(leaves["q_offset"][ji])
        qi = info.q_index[0] if len(info.q_index) == 1 else None
        src = owner[info.mimic] if info.mimic >= 0 else None

        def end(base: str, P=P, child=child, info=info) -> str:
            """The link the (last) moving joint should end in: `child`, or a helper link."""
            return child if P is None else w.link(f"{info.name}__{base}")

        def post(last: str, P=P, child=child, info=info) -> None:
            if P is not None:
                w.joint(w.fresh(f"{info.name}__post"), "fixed", last, child, P)

        kind = info.kind
        if kind == "fixed":
            w.joint(info.name, "fixed", parent, child, O if P is None else O @ P)
        elif kind in ("revolute", "continuous", "prismatic"):
            # A non-mimic offset commutes with the motion, so it joins the origin.
            if src is None and o != 0.0:
                O = O @ (host.trans(*(o * a)) if kind == "prismatic" else host.rot_axis(a, o))
            last = end("frame")
            if src is not None:
                lim = limit(None) if kind != "continuous" else None
                w.joint(info.name, kind, parent, last, O, a, lim, (src, s, o))
            else:
                lim = motion_limit(qi) if kind == "continuous" else limit(qi)
                w.joint(info.name, kind, parent, last, O, a, lim)
            post(last)
        elif kind in ("helical", "rolling"):
            # theta = s q_src + o (mimic) or q + o; the first joint carries theta itself.
            mimic = (src, s, o) if src is not None else None
            if src is None and o != 0.0:
                O = O @ host.rot_axis(a if kind == "helical" else np.array([0.0, 0.0, 1.0]), o)
            drive = src if src is not None else info.name
            mid = w.link(f"{info.name}__{'rotation' if kind == 'helical' else 'contact'}")
            first_axis = a if kind == "helical" else np.array([0.0, 0.0, 1.0])
            w.joint(info.name, "revolute", parent, mid, O, first_axis,
                    limit(None if src is not None else qi), mimic)
            last = end("frame")
            if kind == "helical":
                h = float(leaves["pitch"][ji])
                w.joint(w.fresh(f"{info.name}__translation"), "prismatic", mid, last, np.eye(4),
                        a, limit(None), (drive, h * s, h * o))
            else:
                rp, rc = leaves["radius"][ji]
                k = float(rp + rc)
                c = k / float(rc) - 1.0
                w.joint(w.fresh(f"{info.name}__spin"), "revolute", mid, last, host.trans(k),
                        np.array([0.0, 0.0, 1.0]), limit(None), (drive, c * s, c * o))
            post(last)
        elif kind in ("cylindrical", "universal"):
            i1, i2 = info.q_index
            n1, n2 = robot.joint_names[i1], robot.joint_names[i2]
            mid = w.link(f"{info.name}__{'rotation' if kind == 'cylindrical' else 'cross'}")
            w.joint(n1, "revolute", parent, mid, O, a, limit(i1))
            last = end("frame")
            if kind == "cylindrical":
                w.joint(n2, "prismatic", mid, last, np.eye(4), a, limit(i2))
            else:
                w.joint(n2, "revolute", mid, last, np.eye(4), leaves["axis2"][ji], limit(i2))
            post(last)
        elif kind == "planar":
            u = leaves["axis2"][ji]
            exact = tuple(abs(v) for v in a) in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
            if exact and np.array_equal(u, perpendicular(a)):
                last = end("frame")
                w.joint(info.name, "planar", parent, last, O, a)
                post(last)
            else:
                # Trans(x u + y v) Rot(a, t) = Rm (Trans(x, y, 0) Rot_z(t)) Rm^T, Rm = [u v a].
                Rm = np.eye(4)
                Rm[:3, :3] = np.stack([u, np.cross(a, u), a], axis=1)
                last = w.link(f"{info.name}__frame")
                w.joint(info.name, "planar", parent, last, O @ Rm, np.array([0.0, 0.0, 1.0]))
                rest = Rm.T if P is None else Rm.T @ P
                w.joint(w.fresh(f"{info.name}__post"), "fixed", last, child, rest)
        elif kind == "free":
            last = end("frame")
            w.joint(info.name, "floating", parent, last, O)
            post(last)
        else:
            raise ValueError(f"to_urdf: joint {info.name!r} of kind {kind!r} has no URDF form")
    ET.indent(w.root)
    return '<?xml version="1.0"?>\n' + ET.tostring(w.root, encoding="unicode") + "\n"
