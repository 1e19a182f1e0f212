"""MJCF import (`load_mjcf`) through MuJoCo's own compiler, and MuJoCo qpos <-> jaxkin q.

The file is compiled by MuJoCo (``mujoco.MjModel``; the optional extra ``jaxkin[mjcf]``), and the
*compiled* model is read: defaults and classes, ``childclass``, ``<compiler angle eulerseq
autolimits>``, ``<include>``, ``<frame>`` and every orientation form (quat, axisangle, euler,
xyaxes, zaxis) are therefore exactly MuJoCo's; no MJCF is parsed here (`load_robot_file` only
peeks at a file's root element to tell a URDF named ``.xml`` from an MJCF).

Mapping (MuJoCo's ``mj_kinematics``; body and joint frames are relative to the parent body):

=============  ===========  ==============================================================
MuJoCo         jaxkin       notes
=============  ===========  ==============================================================
worldbody      root link    named after MuJoCo's body 0 (``"world"``)
body           link         ``body_pos``/``body_quat`` as the placement in its parent
hinge          revolute     ``continuous`` when not limited; rotation about ``jnt_axis``
                            through ``jnt_pos`` (an offset inside the body)
slide          prismatic    translation along ``jnt_axis``
ball           spherical    q = rotation vector (exponential coordinates) about ``jnt_pos``
free           free         q = (x, y, z, rx, ry, rz); the body's world pose (top level only)
site           link         fixed to its body at ``site_pos``/``site_quat``
equality       mimic        ``<equality><joint>`` with a linear ``polycoef``, and
                            ``<equality><tendon>`` on one fixed tendon over two joints; all
                            other equality constraints are reported in one `UserWarning`
=============  ===========  ==============================================================

A body with several joints becomes a chain: joint k moves an intermediate link named
``"<body>__<joint k>"`` (the body frame after the first k joints) and the last joint moves the
body's own link, so the motions compose in MuJoCo's order. A body with no joint is attached by
a fixed joint ``"<body>_fixed"``, a site by a fixed joint ``"<site>_site"``. Unnamed elements
get ``"body<id>"``, ``"joint<id>"``, ``"site<id>"``; a site whose name is also a body name gets
the link name ``"<site>_site"`` (names stay unique). Mocap bodies are fixed at their model pose.

Coordinates and MuJoCo's qpos: ``robot.joint_names`` lists MuJoCo's joints in MuJoCo's order
(``jnt_qposadr`` increasing), mimic joints left out. For hinge and slide joints q *is* qpos:
MuJoCo measures the angle from ``ref`` (``M(qpos - qpos0)``), and the ``ref`` rotation is folded
into the placement, so the same number means the same pose in both. Ball and free joints store
a unit quaternion (w, x, y, z) in qpos, jaxkin their rotation vector::

    hinge, slide   qpos[a]        = q[i]
    ball           qpos[a:a+4]    = quat(exp([q[i:i+3]]))
    free           qpos[a:a+3]    = q[i:i+3],  qpos[a+3:a+7] = quat(exp([q[i+3:i+6]]))
    joint mimic    qpos[a]        = polycoef[1] * (qpos[b] - ref_b) + polycoef[0] + ref_a
    tendon mimic   qpos[a]        = (length0 + polycoef[0] - c_b qpos[b]) / c_a

`from_qpos` and `to_qpos` convert (batched, jittable). Velocities: MuJoCo's qvel equals q-dot
for hinge and slide; for ball joints (and the rotational half of free joints) qvel is the
angular velocity in the body frame, ``J_r(r) r-dot`` with `jaxkin.so3.right_jacobian`; the
linear half of a free joint's qvel is the world velocity of the body origin, as in q-dot.

Limits: ``jnt_range`` where ``jnt_limited`` (in qpos units, so equal to q's); a ball joint's
cone limit ``|r| <= range[1]`` is given as the box ``[-range[1], range[1]]^3`` around it.
Effort: ``jnt_actfrcrange`` where ``jnt_actfrclimited`` (largest magnitude), else inf.

End effectors in MJCF are usually sites; `default_site` names the obvious one (the only site,
or the only one named like an end effector) or returns None.

References:
    MuJoCo documentation, "Modeling" (joint ref, equality/joint polycoef) and "Computation"
    (mj_kinematics), mujoco.readthedocs.io.
"""

from __future__ import annotations

import math
import os
import pathlib
import warnings
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import rotations
from jaxkin.model.robot import Robot, RobotBuilder

__all__ = ["load_mjcf", "from_qpos", "to_qpos", "qpos_size", "default_site", "load_robot_file"]

# MuJoCo's mjtJoint: 0 free, 1 ball, 2 slide, 3 hinge.
_FREE, _BALL, _SLIDE, _HINGE = 0, 1, 2, 3
_EQ_NAMES = {0: "connect", 1: "weld", 2: "joint", 3: "tendon", 4: "flex"}
_EQ_JOINT, _EQ_TENDON, _WRAP_JOINT = 2, 3, 1  # mjtEq, mjtWrap
# Width of a joint kind's block in qpos (kinds a MuJoCo model can produce).
_QPOS_WIDTH = {"revolute": 1, "continuous": 1, "prismatic": 1, "spherical": 4, "free": 7}
# Lower-case name fragments that mark a site as an end effector (for `default_site`).
_TIP_WORDS = ("end_effector", "endeffector", "eef", "tcp", "gripper", "grip", "pinch",
              "attachment", "tool", "flange", "fingertip", "tip")  # fmt: skip


def _mujoco():
    """The mujoco module, or an ImportError with the one-line install hint."""
    try:
        import mujoco
    except ImportError:
        raise ImportError(
            "load_mjcf needs MuJoCo's compiler: pip install 'jaxkin[mjcf]' (or: pip install mujoco)"
        ) from None
    return mujoco


# ------------------------------------------------------------------------------------------------
# Compiling the source
# ------------------------------------------------------------------------------------------------


def _one_line(message: str) -> str:
    return "; ".join(part.strip() for part in str(message).splitlines() if part.strip())


def _compile_error(label: str, error: Exception) -> ValueError:
    return ValueError(f"{label}: MuJoCo could not compile the model: {_one_line(error)}")


def _compile(source, assets):
    """(compiled MjModel, label for messages, fallback robot name)."""
    mujoco = _mujoco()
    if isinstance(source, mujoco.MjModel):
        return source, "<MjModel>", "mjcf"
    if isinstance(source, bytes):
        source = source.decode("utf-8")
        if not source.lstrip("\ufeff \t\r\n").startswith("<"):
            raise ValueError("load_mjcf: bytes must be MJCF XML text (starting with '<')")
    if isinstance(source, str) and source.lstrip("\ufeff \t\r\n").startswith("<"):
        label, stem = "<string>", "mjcf"
        try:
            model = mujoco.MjModel.from_xml_string(source.lstrip("\ufeff \t\r\n"), assets)
        except Exception as e:  # the binding raises ValueError with a multi-line message
            raise _compile_error(label, e) from None
        return model, label, stem
    if isinstance(source, str | os.PathLike):
        text = os.fspath(source)
        if text == "":
            raise FileNotFoundError("load_mjcf: empty path (XML text must start with '<')")
        path = pathlib.Path(text)
        shown = text if len(text) < 200 else text[:200] + "..."
        if path.is_dir():
            raise FileNotFoundError(f"MJCF path {shown!r} is a directory, not a file")
        if not path.is_file():
            raise FileNotFoundError(
                f"MJCF file {shown!r} does not exist (XML text must start with '<')"
            )
        try:
            if path.suffix.lower() == ".mjb":
                model = mujoco.MjModel.from_binary_path(str(path), assets)
            else:
                model = mujoco.MjModel.from_xml_path(str(path), assets)
        except Exception as e:
            raise _compile_error(str(path), e) from None
        return model, str(path), path.stem
    raise TypeError(
        "load_mjcf: source must be a path, MJCF XML text (a str starting with '<', or bytes) or "
        f"a mujoco.MjModel, got {type(source).__name__}"
    )


# ------------------------------------------------------------------------------------------------
# Names and placements
# ------------------------------------------------------------------------------------------------


class _Names:
    """Link and joint names for a compiled model, unique within each namespace."""

    def __init__(self, m) -> None:
        self.links: set[str] = set()
        self.joints: set[str] = set()
        self.body = [self._fresh(self.links, m.body(i).name or f"body{i}") for i in range(m.nbody)]
        self.joint = [self._fresh(self.joints, m.joint(j).name or f"joint{j}")
                      for j in range(m.njnt)]  # fmt: skip
        self.site = []
        for s in range(m.nsite):
            name = m.site(s).name or f"site{s}"
            self.site.append(self._fresh(self.links, name if name not in self.links else
                                         f"{name}_site"))  # fmt: skip

    @staticmethod
    def _fresh(used: set[str], base: str) -> str:
        name, k = base, 1
        while name in used:
            k += 1
            name = f"{base}{k}"
        used.add(name)
        return name

    def link(self, base: str) -> str:
        return self._fresh(self.links, base)

    def fixed_joint(self, base: str) -> str:
        return self._fresh(self.joints, base)


def _pose(pos, quat) -> np.ndarray:
    """4x4 transform of a MuJoCo (pos, wxyz quat) pair, on the host in float64."""
    w, x, y, z = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = pos
    return T


def _trans(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _rot(axis, angle: float) -> np.ndarray:
    half = 0.5 * angle
    return _pose(np.zeros(3), [math.cos(half), *(math.sin(half) * np.asarray(axis))])


# ------------------------------------------------------------------------------------------------
# Equality constraints
# ------------------------------------------------------------------------------------------------


def _coupling(m, e: int, names: _Names):
    """(follower, driver, scale, offset) of a joint-coupling equality, or why it is not one.

    ``qpos[follower] = scale * qpos[driver] + offset``. Two forms are couplings: a joint equality
    with a linear polynomial, ``qpos1 - ref1 = a0 + a1 (qpos2 - ref2)``, and a tendon equality
    on one fixed tendon over two joints, ``c_a qpos_a + c_b qpos_b - length0 = a0`` (the joint
    later in the tree follows the other).
    """
    kind = int(m.eq_type[e])
    coef = np.asarray(m.eq_data[e, :5], dtype=np.float64)
    o1, o2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
    if kind not in (_EQ_JOINT, _EQ_TENDON):
        return None
    if not bool(m.eq_active0[e]):
        return "inactive"
    if kind == _EQ_JOINT:
        if o2 < 0:
            return f"{names.joint[o1]!r} alone: a locked joint"
        pair, (j1, j2) = f"{names.joint[o1]!r} = f({names.joint[o2]!r})", (o1, o2)
        if np.any(coef[2:] != 0.0):
            return f"{pair}: polycoef not linear"
        ref1, ref2 = (float(m.qpos0[m.jnt_qposadr[j]]) for j in (j1, j2))
        scale, offset = float(coef[1]), ref1 + float(coef[0]) - float(coef[1]) * ref2
    else:
        if o2 >= 0:
            return "couples two tendons"
        adr, num = int(m.tendon_adr[o1]), int(m.tendon_num[o1])
        if np.any(m.wrap_type[adr : adr + num] != _WRAP_JOINT) or num != 2:
            return "not a fixed tendon over two joints"
        (ja, jb), (ca, cb) = m.wrap_objid[adr : adr + 2], m.wrap_prm[adr : adr + 2]
        if ja > jb:
            (ja, jb), (ca, cb) = (jb, ja), (cb, ca)
        j1, j2, pair = int(jb), int(ja), f"{names.joint[jb]!r} = f({names.joint[ja]!r})"
        if cb == 0.0:
            return f"{pair}: zero coefficient"
        scale = -float(ca) / float(cb)
        offset = (float(m.tendon_length0[o1]) + float(coef[0])) / float(cb)
    if j1 == j2 or any(int(m.jnt_type[j]) not in (_HINGE, _SLIDE) for j in (j1, j2)):
        return f"{pair}: not between two hinge/slide joints"
    return j1, j2, scale, offset


def _mimics(m, names: _Names, label: str) -> dict[int, tuple[int, float, float]]:
    """Joint id -> (driving joint id, scale, offset) with qpos[j] = scale * qpos[src] + offset.

    Every equality constraint that is not an active joint coupling (`_coupling`) is named in
    one UserWarning.
    """
    direct: dict[int, tuple[int, float, float]] = {}
    skipped: list[str] = []
    for e in range(m.neq):
        kind = int(m.eq_type[e])
        what = f"{_EQ_NAMES.get(kind, f'type {kind}')} {m.eq(e).name or f'#{e}'!r}"
        found = _coupling(m, e, names)
        if isinstance(found, tuple) and found[0] in direct:
            found = f"{names.joint[found[0]]!r} already follows another joint"
        if not isinstance(found, tuple):
            skipped.append(what if found is None else f"{what} ({found})")
            continue
        direct[found[0]] = found[1:]
    # Resolve chains (j1 follows j2 follows j3 ...) to an independent joint.
    resolved: dict[int, tuple[int, float, float]] = {}
    for j in list(direct):
        src, s, o = direct[j]
        seen = [j]
        while src in direct and src not in seen:
            seen.append(src)
            s2, o2 = direct[src][1], direct[src][2]
            src, s, o = direct[src][0], s * s2, s * o2 + o
        if src in seen or src in direct:
            skipped.append(f"coupling of {names.joint[j]!r} (the couplings form a cycle)")
            continue
        resolved[j] = (src, s, o)
    if skipped:
        warnings.warn(
            f"{label}: {len(skipped)} equality constraint(s) not represented (a jaxkin Robot is "
            "an open tree; only linear couplings of two joints become mimic joints): "
            + "; ".join(skipped),
            UserWarning,
            stacklevel=4,
        )
    return resolved


# ------------------------------------------------------------------------------------------------
# Compiled model -> RobotBuilder
# ------------------------------------------------------------------------------------------------


def _model_name(m, fallback: str) -> str:
    raw = bytes(m.names)
    name = raw[: raw.find(b"\0")].decode("utf-8", "replace") if raw else ""
    return name or fallback


def _convert(m, label: str, stem: str, dtype, sites: bool) -> Robot:
    names = _Names(m)
    mimic = _mimics(m, names, label)
    builder = RobotBuilder(_model_name(m, stem), root=names.body[0], source=label)
    sites_of: dict[int, list[int]] = {}
    for s in range(m.nsite if sites else 0):
        sites_of.setdefault(int(m.site_bodyid[s]), []).append(s)

    def add_sites(body: int) -> None:
        for s in sites_of.get(body, []):
            builder.add_joint(
                names.fixed_joint(f"{names.site[s]}_site"), "fixed", names.body[body],
                names.site[s], origin=_pose(m.site_pos[s], m.site_quat[s]),
            )  # fmt: skip

    add_sites(0)
    for b in range(1, m.nbody):
        body, parent = names.body[b], names.body[int(m.body_parentid[b])]
        placement = _pose(m.body_pos[b], m.body_quat[b])
        first, count = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        if count == 0:
            builder.add_joint(names.fixed_joint(f"{body}_fixed"), "fixed", parent, body,
                              origin=placement)  # fmt: skip
        link = parent
        for k, j in enumerate(range(first, first + count)):
            jname, jtype = names.joint[j], int(m.jnt_type[j])
            where = f"{label}: joint {jname!r}"
            child = body if k == count - 1 else names.link(f"{body}__{jname}")
            before = placement if k == 0 else np.eye(4)
            axis = np.asarray(m.jnt_axis[j], dtype=np.float64)
            p = np.asarray(m.jnt_pos[j], dtype=np.float64)
            adr = int(m.jnt_qposadr[j])
            limited = bool(m.jnt_limited[j])
            lo, hi = (float(v) for v in m.jnt_range[j])
            kw: dict = {}
            if jtype in (_HINGE, _SLIDE) and bool(m.jnt_actfrclimited[j]):
                kw["effort"] = float(np.max(np.abs(m.jnt_actfrcrange[j])))
            if jtype == _FREE:
                if int(m.body_parentid[b]) != 0:  # MuJoCo's compiler refuses this too
                    raise ValueError(f"{where}: a free joint must be in a top-level body")
                # The world pose comes from qpos alone (body_pos/quat are only its qpos0).
                builder.add_joint(jname, "free", link, child, origin=np.eye(4))
            elif jtype == _BALL:
                if limited:
                    kw.update(lower=-hi, upper=hi)
                builder.add_joint(
                    jname, "spherical", link, child, origin=before @ _trans(p),
                    post=None if not p.any() else _trans(-p), **kw,
                )  # fmt: skip
            elif jtype in (_HINGE, _SLIDE):
                ref = float(m.qpos0[adr])
                if limited:
                    kw.update(lower=lo, upper=hi)
                if j in mimic:
                    src, scale, offset = mimic[j]
                    kw = {"mimic": (names.joint[src], scale, offset)}
                if jtype == _HINGE:
                    # M(qpos - ref) about the axis through p:
                    # Trans(p) Rot(a, -ref) Rot(a, qpos) Trans(-p).
                    kind = "revolute" if limited else "continuous"
                    origin = before @ _trans(p) @ _rot(axis, -ref)
                    post = None if not p.any() else _trans(-p)
                else:
                    kind, origin, post = "prismatic", before @ _trans(-ref * axis), None
                builder.add_joint(jname, kind, link, child, origin=origin, axis=axis, post=post,
                                  **kw)  # fmt: skip
            else:
                raise ValueError(f"{where}: unknown MuJoCo joint type {jtype}")
            link = child
        add_sites(b)
    # The default tip link: the obvious end-effector site, else the deepest link.
    robot = builder.build(dtype, tip=_tip_site(m, names) if sites else None)
    _check_layout(robot, m, names, mimic, label)
    return robot


def _check_layout(robot: Robot, m, names: _Names, mimic, label: str) -> None:
    """The qpos layout derived from the Robot must be MuJoCo's (guards the builder's order)."""
    layout = _layout(robot)
    expected = [(names.joint[j], int(m.jnt_qposadr[j])) for j in range(m.njnt)]
    got = [(robot.joints[ji].name, adr) for ji, adr, _ in layout]
    if got != expected or _qpos_total(layout) != m.nq:
        raise RuntimeError(
            f"{label}: internal error: jaxkin's qpos layout {got} differs from MuJoCo's "
            f"{expected}; please report this with the file"
        )


# ------------------------------------------------------------------------------------------------
# Public constructors
# ------------------------------------------------------------------------------------------------


def load_mjcf(source, *, dtype=None, assets: dict | None = None, sites: bool = True) -> Robot:
    """Load a MuJoCo MJCF model into a `Robot`, through MuJoCo's own compiler.

    Bodies become links, hinge/slide/ball/free joints become revolute (continuous when not
    limited)/prismatic/spherical/free joints, sites become links fixed to their body (usable by
    name in `link_pose`, `jacobian`, `solve_ik`), linear couplings of two joints (joint and
    fixed-tendon equality constraints) become mimic joints; see the module docstring for the
    exact mapping and for q against MuJoCo's qpos.

    Args:
        source: a path to an ``.xml`` (or compiled ``.mjb``) file, the MJCF text (a ``str``
            starting with ``<``, or ``bytes``), or a compiled ``mujoco.MjModel``. Relative
            ``<include>`` and asset paths resolve as MuJoCo resolves them (from the file's folder;
            from the working directory for text).
        dtype: float dtype of the robot's leaves (default: JAX's default float).
        assets: optional ``{filename: bytes}`` passed to MuJoCo (meshes, included files) for
            models given as text.
        sites: whether to add a link per site (default True).
    Returns:
        The robot; q follows ``robot.joint_names`` = MuJoCo's joint order (ball joints give
        ``"<joint>:rx", ":ry", ":rz"``, free joints ``"<joint>:x" ... ":rz"``). Convert MuJoCo
        states with `from_qpos` / `to_qpos`.
    Raises:
        ImportError: with the install hint, if the ``mujoco`` package is missing.
        FileNotFoundError: for a path that does not exist or is a directory.
        ValueError: one line naming the file (or ``"<string>"``) and MuJoCo's message, for
            malformed XML and every compile error MuJoCo reports.
    Warns:
        UserWarning: once, naming every equality constraint that is not a mimic joint (connect,
            weld, flex; tendons over other than two joints; nonlinear, inactive or locking
            joint equalities).
    """
    m, label, stem = _compile(source, assets)
    return _convert(m, label, stem, dtype, sites)


def compile_model(source, *, assets: dict | None = None):
    """The compiled ``mujoco.MjModel`` of anything `load_mjcf` accepts (internal: used by
    `jaxkin.collision` to read geoms with the same compiler)."""
    return _compile(source, assets)[0]


def body_links(m) -> list[str]:
    """The `load_mjcf` link name of every body of a compiled model, in body order (body b is
    the link ``body_links(m)[b]``; the world body is the root link)."""
    return list(_Names(m).body)


def pose(pos, quat) -> np.ndarray:
    """4x4 float64 transform of a MuJoCo (pos, wxyz quat) pair (internal, host side)."""
    return _pose(pos, quat)


def default_site(source, *, assets: dict | None = None) -> str | None:
    """The link name of the obvious end-effector site of an MJCF model, or None.

    Obvious means: the model's only site, else the only site whose lower-case name contains an
    end-effector word (``tcp``, ``eef``, ``end_effector``, ``grip``, ``pinch``, ``attachment``,
    ``tool``, ``flange``, ``tip`` ...). Ties and models without sites give None.

    Args:
        source: anything `load_mjcf` accepts (a compiled ``mujoco.MjModel`` avoids compiling
            twice).
        assets: as for `load_mjcf`.
    Returns:
        The site's link name in the robot `load_mjcf` builds, or None.
    """
    m, _, _ = _compile(source, assets)
    return _tip_site(m, _Names(m))


def _tip_site(m, names: _Names) -> str | None:
    if m.nsite == 1:
        return names.site[0]
    hits = [names.site[s] for s in range(m.nsite)
            if any(w in (m.site(s).name or "").lower() for w in _TIP_WORDS)]  # fmt: skip
    return hits[0] if len(hits) == 1 else None


def _root_tag(path: pathlib.Path) -> str | None:
    """The root element's tag of an XML file (read lazily), or None if it cannot be read."""
    try:
        for _, element in ET.iterparse(path, events=("start",)):
            return element.tag
    except (ET.ParseError, OSError):
        return None
    return None


def load_robot_file(path, **kwargs) -> Robot:
    """Load a robot file by its extension: ``.mjcf``/``.mjb`` -> `load_mjcf`, ``.xml`` by its
    root element (``<robot>`` -> `load_urdf`, otherwise `load_mjcf`), anything else `load_urdf`.

    Args:
        path: a file path.
        **kwargs: passed to the loader.
    Returns:
        The robot.
    """
    from jaxkin.model.urdf import load_urdf

    p = pathlib.Path(os.fspath(path))
    suffix = p.suffix.lower()
    if suffix in (".mjcf", ".mjb") or (suffix == ".xml" and _root_tag(p) != "robot"):
        return load_mjcf(path, **kwargs)
    return load_urdf(path, **kwargs)


# ------------------------------------------------------------------------------------------------
# qpos <-> q
# ------------------------------------------------------------------------------------------------


def _layout(robot: Robot) -> list[tuple[int, int, int]]:
    """(joint index, qpos address, width) for every moving joint, in storage order."""
    out, adr = [], 0
    for ji, info in enumerate(robot.joints):
        if info.kind == "fixed":
            continue
        width = _QPOS_WIDTH.get(info.kind)
        if width is None:
            raise ValueError(
                f"robot {robot.name!r}: joint {info.name!r} is {info.kind!r}, which MuJoCo has "
                "not; from_qpos/to_qpos take robots built by load_mjcf"
            )
        out.append((ji, adr, width))
        adr += width
    return out


def _qpos_total(layout) -> int:
    return sum(width for _, _, width in layout)


def qpos_size(robot: Robot) -> int:
    """MuJoCo's ``nq`` for a robot built by `load_mjcf` (mimic joints included)."""
    return _qpos_total(_layout(robot))


def _float(x, robot: Robot) -> jax.Array:
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(robot.dtype)
    return x


def from_qpos(robot: Robot, qpos) -> jax.Array:
    """jaxkin q of MuJoCo qpos, for a robot built by `load_mjcf`.

    Hinge and slide entries are copied; ball and free quaternions (wxyz, need not be unit, as
    MuJoCo normalises them) become rotation vectors with angle in [0, pi]
    (`jaxkin.rotations.quat_to_rotvec`). The qpos entries of mimic joints are ignored (q has
    only the independent coordinates). Jittable; any leading batch axes.

    Args:
        robot: a robot from `load_mjcf`.
        qpos: (..., nq) MuJoCo positions (``data.qpos``, ``model.qpos0``, ``model.key_qpos``).
    Returns:
        (..., robot.num_joints) configurations, dtype of qpos.
    Raises:
        ValueError: at trace time, if qpos does not end in (nq,).
    """
    layout = _layout(robot)
    nq = _qpos_total(layout)
    qpos = _float(qpos, robot)
    if qpos.ndim == 0 or qpos.shape[-1] != nq:
        raise ValueError(
            f"qpos: expected shape (..., {nq}) for MuJoCo's nq of robot {robot.name!r}, got "
            f"{tuple(qpos.shape)}"
        )
    pieces: list[tuple[int, jax.Array]] = []
    for ji, adr, _ in layout:
        info = robot.joints[ji]
        if info.mimic >= 0:
            continue
        if info.kind == "spherical":
            piece = rotations.quat_to_rotvec(qpos[..., adr : adr + 4])
        elif info.kind == "free":
            rv = rotations.quat_to_rotvec(qpos[..., adr + 3 : adr + 7])
            piece = jnp.concatenate([qpos[..., adr : adr + 3], rv], axis=-1)
        else:
            piece = qpos[..., adr : adr + 1]
        pieces.append((info.q_index[0], piece))
    if not pieces:
        return jnp.zeros(qpos.shape[:-1] + (0,), dtype=qpos.dtype)
    pieces.sort(key=lambda item: item[0])
    return jnp.concatenate([p for _, p in pieces], axis=-1)


def to_qpos(robot: Robot, q) -> jax.Array:
    """MuJoCo qpos of jaxkin q, for a robot built by `load_mjcf`.

    Hinge and slide entries are copied; rotation vectors become unit quaternions wxyz
    (`jaxkin.rotations.rotvec_to_quat`, not sign-canonicalised); mimic joints get the value
    their equality constraint prescribes, so MuJoCo's constraint residual is zero.
    Jittable; any leading batch axes; differentiable.

    Args:
        robot: a robot from `load_mjcf`.
        q: (..., robot.num_joints) configurations.
    Returns:
        (..., nq) MuJoCo positions, dtype of q.
    """
    layout = _layout(robot)
    q = robot.check_q(q)
    pieces = []
    for ji, _, _ in layout:
        info = robot.joints[ji]
        if info.mimic >= 0:
            s = robot.q_scale[ji].astype(q.dtype)
            o = robot.q_offset[ji].astype(q.dtype)
            pieces.append(s * q[..., info.mimic : info.mimic + 1] + o)
            continue
        i = info.q_index[0]
        if info.kind == "spherical":
            pieces.append(rotations.rotvec_to_quat(q[..., i : i + 3]))
        elif info.kind == "free":
            quat = rotations.rotvec_to_quat(q[..., i + 3 : i + 6])
            pieces.append(jnp.concatenate([q[..., i : i + 3], quat], axis=-1))
        else:
            pieces.append(q[..., i : i + 1])
    if not pieces:
        return jnp.zeros(q.shape[:-1] + (0,), dtype=q.dtype)
    return jnp.concatenate(pieces, axis=-1)
