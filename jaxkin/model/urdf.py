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

yourdfpy is used only as the parser (no meshes and no scene graph are ever loaded, so mesh
files need not exist). What it accepts silently (broken XML, which it recovers, malformed or
non-finite numbers, unknown joint types, missing links) is checked here first, on the raw XML
with `xml.etree`, and every error names the file (or ``"<string>"``) and the joint or link.
"""

from __future__ import annotations

import io
import math
import os
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import yourdfpy

from jaxkin.lie import host
from jaxkin.model.robot import Robot, RobotBuilder, closest_names, perpendicular

__all__ = ["load_urdf", "to_urdf"]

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


def _read_source(source) -> tuple[bytes | None, object | None, str]:
    """(xml bytes or None, yourdfpy.URDF or None, label used in error messages)."""
    if isinstance(source, yourdfpy.URDF):
        name = getattr(source.robot, "name", "?")
        return None, source, f"<yourdfpy.URDF {name!r}>"
    if isinstance(source, bytes):
        return source, None, "<string>"
    if isinstance(source, str) and source.lstrip("\ufeff \t\r\n").startswith("<"):
        return source.encode("utf-8"), None, "<string>"
    if isinstance(source, str | os.PathLike):
        path = pathlib.Path(source)
        if not path.is_file():
            shown = str(path) if len(str(path)) < 200 else str(path)[:200] + "..."
            raise FileNotFoundError(
                f"URDF file {shown!r} does not exist (XML text must start with '<')"
            )
        return path.read_bytes(), None, str(path)
    raise TypeError(
        "load_urdf: source must be a path, a URDF XML string or a yourdfpy.URDF, got "
        f"{type(source).__name__}"
    )


def _floats(text: str | None, n: int, where: str, default: str) -> list[float]:
    """Parse `n` whitespace-separated finite numbers (the attribute's `default` if absent)."""
    text = default if text is None else text
    try:
        values = [float(t) for t in text.split()]
    except ValueError:
        raise ValueError(f"{where}: cannot parse {text!r} as {n} numbers") from None
    if len(values) != n:
        raise ValueError(f"{where}: expected {n} numbers, got {len(values)} in {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{where}: non-finite number (NaN or inf) in {text!r}")
    return values


def _check_xml(data: bytes, label: str) -> None:
    """Syntax-level checks on the raw XML, before yourdfpy (which recovers or hides errors)."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise ValueError(f"{label}: malformed XML: {e}") from None
    if root.tag != "robot":
        hint = " (a xacro file? run xacro first)" if "xacro" in root.tag else ""
        raise ValueError(f"{label}: root element is <{root.tag}>, expected <robot>{hint}")
    if not root.get("name"):
        raise ValueError(f"{label}: the <robot> element has no 'name' attribute")
    if any("xacro" in el.tag for el in root.iter()):
        raise ValueError(f"{label}: contains xacro elements; run xacro first")
    links: set[str] = set()
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ValueError(f"{label}: a <link> has no 'name' attribute")
        if name in links:
            raise ValueError(f"{label}: link {name!r} is declared twice")
        links.add(name)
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


def _resolve_mimic(joint, by_name: dict, label: str) -> tuple[str, float, float]:
    """Follow a chain of mimic joints to an independent joint: (target, multiplier, offset)."""
    where = f"{label}: joint {joint.name!r}"
    mult, off, seen = 1.0, 0.0, [joint.name]
    current = joint
    while current.mimic is not None:
        m = current.mimic
        target = m.joint
        s = 1.0 if m.multiplier is None else float(m.multiplier)
        o = 0.0 if m.offset is None else float(m.offset)
        _finite([s, o], f"{label}: joint {current.name!r}", "<mimic>")
        if target not in by_name:
            raise ValueError(
                f"{label}: joint {current.name!r}: <mimic joint={target!r}> names a joint that "
                "does not exist; closest joint names: "
                f"{closest_names(str(target), [n for n in by_name if n != current.name])}"
            )
        # q_cur = s * q_target + o and q_joint = mult * q_cur + off.
        mult, off = mult * s, mult * o + off
        if target in seen:
            raise ValueError(f"{where}: mimic joints form a cycle {seen + [target]}")
        seen.append(target)
        current = by_name[target]
    if current.type not in _SCALAR:
        raise ValueError(
            f"{where}: mimics joint {current.name!r} of type {current.type!r}; only revolute, "
            "continuous and prismatic joints can be mimicked"
        )
    return current.name, mult, off


def _convert(urdf, label: str, dtype, root: str | None) -> Robot:
    model = urdf.robot
    links = [link.name for link in model.links]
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
                kwargs["lower"] = _limit_value(lim.lower, 0.0)
                kwargs["upper"] = _limit_value(lim.upper, 0.0)
        if j.mimic is not None:
            if j.type not in _SCALAR:
                raise ValueError(
                    f"{where}: a {j.type} joint cannot mimic; only revolute, continuous and "
                    "prismatic joints can"
                )
            target, mult, off = _resolve_mimic(j, by_name, label)
            if target not in kept:
                raise ValueError(
                    f"{where}: mimics joint {target!r}, which is outside the subtree below "
                    f"root {root!r}"
                )
            kwargs["mimic"] = (target, mult, off)
        builder.add_joint(
            j.name,
            kind,
            j.parent,
            j.child,
            origin=origin,
            axis=None if kind == "fixed" else (0.0, 0.0, 1.0) if kind == "free" else axis,
            **kwargs,
        )
    return builder.build(dtype)


def load_urdf(source, *, dtype=None, root: str | None = None) -> Robot:
    """Load a URDF into a `Robot`.

    Every ``<link>`` becomes a link (fixed-joint children included, so their frames can be
    queried with `link_pose`); joint kinds map as in the module table. Origins are
    ``Trans(xyz) Rz(yaw) Ry(pitch) Rx(roll)``; axes are normalised. Meshes are never loaded.

    Args:
        source: a path (``str`` or ``pathlib.Path``), the URDF XML text (a ``str`` starting
            with ``<``, or ``bytes``), or a ``yourdfpy.URDF``.
        dtype: float dtype of the robot's leaves (default: JAX's default float).
        root: optional link to use as the root; only the subtree below it is loaded (its
            parent joint and everything outside are dropped). Default: the URDF's unique root.
    Returns:
        The robot; q follows ``robot.joint_names`` (floating joints contribute
        ``"<joint>:x" ... "<joint>:rz"``, planar ones ``"<joint>:x", ":y", ":theta"``).
    Raises:
        FileNotFoundError: if a path does not exist.
        ValueError: naming the file (or ``"<string>"``) and the joint or link, for malformed XML,
            unknown joint types, undeclared parent/child links (with the closest names),
            cycles, several roots, mimic joints naming missing joints, NaN/inf or malformed
            numbers, zero axes, and revolute/prismatic joints without ``<limit>``.
        KeyError: if `root` is not a link of the URDF (with the closest names).
    References:
        ROS URDF XML specification (wiki.ros.org/urdf/XML/joint); REP 103.
    """
    data, urdf, label = _read_source(source)
    if data is not None:
        _check_xml(data, label)
        urdf = _parse(data, label)
    return _convert(urdf, label, dtype, root)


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
