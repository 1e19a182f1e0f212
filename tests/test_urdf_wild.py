"""`load_urdf` on URDFs as they are found: the repairs of ``strict=False``, the errors of both
modes, and a sweep over every URDF shipped by example-robot-data.

Oracle: Pinocchio (urdfdom's parser). Each hand-written fixture imitates a file a package
ships (airo-models' UR e-series and Robotiq gripper, Talos' grippers, pybullet's data) in a few
lines; where Pinocchio loads it, every link's pose agrees to 1e-9 in float64 (helpers from
test_urdf.py). Where Pinocchio refuses a file (no links, '1_0', fullwidth digits), so must we.

The sweep compares the loaded model, not the FK kernel, which test_urdf.py checks against
Pinocchio on fixtures and random trees: XLA compiles FK of a 100-link tree in seconds, so the
sweep runs each robot's FK on the host (`_host_fk`, numpy, from the Robot's documented leaves).
"""

from __future__ import annotations

import importlib.metadata
import pathlib
import re
import warnings

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin.model.robot import RobotBuilder
from jaxkin.model.urdf import load_urdf
from tests.test_urdf import BAD, assert_poses, ours, pin_poses, random_q

pin = pytest.importorskip("pinocchio")

LIMIT = '<limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>'


def _robot(body: str, name: str = "wild", head: str = "") -> str:
    return f'{head}<robot name="{name}">{body}</robot>'


def _joint(name, jtype, parent, child, inner="", xyz="0.1 0.2 0.3", rpy="0.3 -0.2 0.1"):
    return (f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>{inner}</joint>')


def _links(*names: str) -> str:
    return "".join(f'<link name="{n}"/>' for n in names)


def _load_warned(source, *parts: str, count: int = 1):
    """load_urdf(source) issues `count` UserWarnings, the first naming every one of `parts`."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_urdf(source, dtype=jnp.float64)
    messages = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    assert len(messages) == count == len(caught), messages
    for part in parts:
        assert part in messages[0], (part, messages[0])
    return robot, messages


def _check_pin(xml: str, robot, mimic: bool = True, seed: int = 0) -> None:
    qs = random_q(robot, np.random.default_rng(seed), n=3)
    assert_poses(ours(robot, qs), pin_poses(xml, robot, qs, mimic=mimic), 1e-9)


# ------------------------------------------------------------------------------------------------
# Repairs: a warning by default, a ValueError with the same words under strict=True
# ------------------------------------------------------------------------------------------------

# Each case: (XML, words the warning must contain besides the file name, mimic= for Pinocchio).
_ARM = _links("base", "l1", "l2")
REPAIRS = {
    # airo-models' ur3e: drake:acceleration on <limit>, and <drake:...> groups (Robotiq 2F-85).
    "namespace": (_robot(
        _ARM
        + _joint("shoulder", "revolute", "base", "l1", '<axis xyz="0 0 1"/><limit '
                 'drake:acceleration="2.5" lower="-3" upper="3" effort="1" velocity="1"/>')
        + _joint("elbow", "revolute", "l1", "l2", f'<axis xyz="0 1 0"/>{LIMIT}')
        + '<drake:collision_filter_group name="g"><drake:member link="l1"/>'
          '</drake:collision_filter_group>'),
        ["'drake:'", "joint 'shoulder'", "<drake:collision_filter_group>", "ignored"], True),
    # Talos' grippers: a fixed joint carrying a <mimic>.
    "mimic_on_fixed": (_robot(
        _ARM
        + _joint("finger", "revolute", "base", "l1", f'<axis xyz="1 0 0"/>{LIMIT}')
        + _joint("finger_double", "fixed", "l1", "l2", '<mimic joint="finger" multiplier="2"/>')),
        ["joint 'finger_double'", "fixed", "<mimic> is ignored"], True),
    # pybullet's cube_no_rotation: lower > upper means "no limit".
    "lower_above_upper": (_robot(
        _ARM
        + _joint("slide", "prismatic", "base", "l1",
                 '<axis xyz="0 1 1"/><limit lower="1" upper="-1" effort="0" velocity="9"/>')
        + _joint("turn", "revolute", "l1", "l2", f'<axis xyz="0 0 1"/>{LIMIT}')),
        ["joint 'slide'", "lower > upper", "unbounded"], True),
    # pybullet's plane_implicit and toys/concave_box: <plane>, <cdf> geometry.
    "unknown_geometry": (_robot(
        '<link name="base"><collision><geometry><plane normal="0 0 1"/></geometry></collision>'
        '<visual><geometry><box size="1 1 1"/></geometry></visual></link>'
        '<link name="l1"/>'
        + _joint("j", "continuous", "base", "l1", '<axis xyz="0 1 0"/>')),
        ["link 'base'", "<collision> geometry <plane>", "skipped"], True),
    # A xacro leftover in an otherwise complete URDF: urdfdom ignores it.
    "xacro_leftover": (_robot(
        '<xacro:property name="reach" value="0.3"/>' + _ARM
        + _joint("a", "revolute", "base", "l1", f'<axis xyz="0 0 1"/>{LIMIT}')
        + _joint("b", "fixed", "l1", "l2"), head="").replace(
            '<robot name="wild">',
            '<robot name="wild" xmlns:xacro="http://www.ros.org/wiki/xacro">'),
        ["xacro elements <xacro:property>", "ignored", "run xacro first"], True),
}


def _write(tmp_path: pathlib.Path, name: str, xml: str) -> pathlib.Path:
    path = tmp_path / f"{name}.urdf"
    path.write_text(xml)
    return path


@pytest.mark.parametrize("case", sorted(REPAIRS))
def test_repair_warns_and_matches_pinocchio(case, tmp_path):
    xml, parts, mimic = REPAIRS[case]
    path = _write(tmp_path, case, xml)
    robot, _ = _load_warned(path, str(path), *parts)
    _check_pin(xml, robot, mimic=mimic)


@pytest.mark.parametrize("case", sorted(REPAIRS))
def test_strict_raises_the_same_words(case, tmp_path):
    xml, parts, _ = REPAIRS[case]
    path = _write(tmp_path, case, xml)
    _, messages = _load_warned(path)
    with pytest.raises(ValueError) as info:
        load_urdf(path, strict=True)
    assert str(info.value).startswith(messages[0]), (str(info.value), messages[0])
    assert "strict=True" in str(info.value)


def test_declared_namespaces_load_silently():
    """Declared prefixes and a default namespace are valid XML: ignored without a warning."""
    xml = ('<robot name="ns" xmlns="http://example.org/urdf" xmlns:gazebo="http://gazebosim.org">'
           + _links("a", "b") + _joint("j", "revolute", "a", "b", f'<axis xyz="0 1 0"/>{LIMIT}'
                                       '<gazebo:damping value="2"/>')
           + '<gazebo:plugin name="p" gazebo:rate="100"/></robot>')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = load_urdf(xml, dtype=jnp.float64, strict=True)
    _check_pin(xml, robot)


def test_repaired_limits_are_unbounded():
    robot, _ = _load_warned(REPAIRS["lower_above_upper"][0], "'slide'")
    i = robot.joint_index("slide")
    assert robot.lower[i] == -np.inf and robot.upper[i] == np.inf
    assert float(robot.velocity_limit[i]) == 9.0  # the rest of <limit> is kept
    j = robot.joint_index("turn")
    assert float(robot.lower[j]) == -1.5 and float(robot.upper[j]) == 1.5


def test_mimic_on_fixed_joint_stays_fixed():
    robot, _ = _load_warned(REPAIRS["mimic_on_fixed"][0], "'finger_double'")
    assert robot.joint_info("finger_double").kind == "fixed"
    assert robot.joint_names == ("finger",)


def test_mimic_of_missing_joint_is_independent():
    """example-robot-data's alex_psyonic_hands: Pinocchio (mimic=False) loads it so."""
    path = BAD / "mimic_missing.urdf"
    robot, _ = _load_warned(path, str(path), "joint 'finger_b'", "'finger_x'", "'finger_a'",
                            "independent")
    assert robot.joint_names == ("finger_a", "finger_b")
    _check_pin(path.read_text(), robot, mimic=False)
    # A chain through the broken link: c mimics b, whose own <mimic> is ignored.
    xml = path.read_text().replace(
        "</robot>", '<link name="c"/><joint name="finger_c" type="revolute"><parent link="a"/>'
        f'<child link="c"/>{LIMIT}<mimic joint="finger_b" multiplier="0.5" offset="0.1"/>'
        "</joint></robot>")
    robot, _ = _load_warned(xml, "'finger_b'")
    assert robot.joint_names == ("finger_a", "finger_b")
    _check_pin(xml, robot, mimic=False)


def test_whitespace_before_declaration(tmp_path):
    """pybullet's diff_ring: strictly invalid XML, but urdfdom reads it."""
    body = _robot(_links("a", "b") + _joint("j", "revolute", "a", "b", LIMIT))
    xml = '\n  <?xml version="1.0"?>\n' + body
    path = _write(tmp_path, "diff_ring", xml)
    robot, _ = _load_warned(path, str(path), "whitespace before the XML declaration")
    _check_pin(xml, robot)
    _load_warned(xml.encode(), "<string>")  # bytes are a file's content
    with pytest.raises(ValueError, match="whitespace"):
        load_urdf(path, strict=True)
    # A str is XML text in Python source, whose triple quotes often start with a newline.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_urdf(xml).link_names == robot.link_names


def test_unknown_cdf_geometry_and_meshes_are_never_loaded(tmp_path, monkeypatch):
    import trimesh

    def refuse(*args, **kwargs):
        raise AssertionError("load_urdf tried to load a mesh")

    monkeypatch.setattr(trimesh, "load", refuse)
    monkeypatch.setattr(trimesh, "load_mesh", refuse)
    xml = _robot(
        '<link name="base"><visual><geometry><mesh filename="package://nowhere/base.dae"/>'
        '</geometry></visual><collision><geometry><cdf filename="concave_box.cdf"/>'
        '</geometry></collision><inertial><mass value="1"/></inertial></link>'
        '<link name="tool"><visual><geometry><mesh filename="meshes/missing.stl" scale="1 1 1"/>'
        '</geometry></visual></link>'
        + _joint("j", "prismatic", "base", "tool", f'<axis xyz="1 0 0"/>{LIMIT}'))
    path = _write(tmp_path, "concave_box", xml)
    robot, _ = _load_warned(path, "link 'base'", "<cdf>")
    _check_pin(xml, robot)


def test_floating_joint_coordinates_beside_a_joint_named_like_them():
    """'base' (floating) would name its coordinates 'base:x' ..., but 'base:x' is a joint.

    Pinocchio loads the file and looks joints up by name, so 'base:x' keeps its name and the
    floating joint's coordinates become 'base::x' ... 'base::rz'.
    """
    xml = _robot(_links("world", "trunk", "arm")
                 + _joint("base", "floating", "world", "trunk")
                 + _joint("base:x", "revolute", "trunk", "arm", f'<axis xyz="1 0 0"/>{LIMIT}'))
    robot, _ = _load_warned(xml, "joint 'base'", "'base:x'", "'base::x'")
    free = tuple(f"base::{c}" for c in ("x", "y", "z", "rx", "ry", "rz"))
    assert robot.joint_names == (*free, "base:x")
    assert len(set(robot.joint_names)) == robot.num_joints
    with pytest.raises(ValueError, match=r"joint 'base'.*'base:x'.*strict=True"):
        load_urdf(xml, strict=True)
    # Pinocchio: q = (xyz, quaternion xyzw, angle), joints 'base' and 'base:x'.
    model = pin.buildModelFromXML(xml)
    data = model.createData()
    assert [model.names[i] for i in range(1, model.njoints)] == ["base", "base:x"]
    for q in random_q(robot, np.random.default_rng(3), n=3):
        c = q[[robot.joint_index(n) for n in free]]
        q_pin = np.r_[c[:3], Rotation.from_rotvec(c[3:]).as_quat(), q[robot.joint_index("base:x")]]
        pin.forwardKinematics(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        T = ours(robot, q[None])
        for link in robot.link_names:
            expected = data.oMf[model.getFrameId(link, pin.BODY)].homogeneous
            np.testing.assert_allclose(T[link][0], expected, atol=1e-9, err_msg=link)


def test_builder_rejects_repeated_coordinate_names():
    b = RobotBuilder("clash", root="a")
    b.add_joint("p", "planar", "a", "b")
    b.add_joint("p:x", "revolute", "b", "c")
    with pytest.raises(ValueError, match=r"'p:x'.*joint 'p'.*joint 'p:x'"):
        b.build()


# ------------------------------------------------------------------------------------------------
# Broken in both modes: one clear line, and Pinocchio refuses them too
# ------------------------------------------------------------------------------------------------

_ONE = _links("a", "b") + _joint("j", "revolute", "a", "b", LIMIT)
BROKEN = {
    # pybullet's torus_deform.urdf: a <deformable> body and no link.
    "deformable": (_robot('<deformable name="torus"><inertial><mass value="3"/></inertial>'
                          '<visual filename="torus.vtk"/></deformable>'),
                   ["no <link> elements", "<deformable>"]),
    "no_links": (_robot(""), ["no <link> elements"]),
    "xacro_template": (_robot('<xacro:include filename="arm.xacro"/><xacro:arm prefix=""/>')
                       .replace('name="wild"', 'name="wild" xmlns:xacro="http://ros.org/xacro"'),
                       ["<xacro:include>", "run xacro first"]),
    "digit_grouping": (_robot(_ONE.replace('xyz="0.1 0.2 0.3"', 'xyz="1_0 0.2 0.3"')),
                       ["joint 'j'", "<origin xyz>", "'1_0'", "not a decimal number"]),
    "fullwidth_digit": (_robot(_ONE.replace('lower="-1.5"', 'lower="-\uff11"')),
                        ["joint 'j'", "<limit lower>", "not a decimal number"]),
    "trailing_garbage": (_robot(_ONE.replace('rpy="0.3 -0.2 0.1"', 'rpy="0.3 -0.2 0.1rad"')),
                         ["joint 'j'", "<origin rpy>", "'0.1rad'"]),
}


@pytest.mark.parametrize("strict", [False, True])
@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_file_raises_in_both_modes(case, strict, tmp_path):
    xml, parts = BROKEN[case]
    path = _write(tmp_path, case, xml)
    with pytest.raises(ValueError) as info:
        load_urdf(path, strict=strict)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg
    for part in parts:
        assert part in msg, (part, msg)
    if not strict:
        with pytest.raises(ValueError):
            pin.buildModelFromXML(xml)


def test_source_errors(tmp_path):
    with pytest.raises(ValueError, match="empty string"):
        load_urdf("")
    with pytest.raises(ValueError, match="empty string"):
        load_urdf("  \n")
    with pytest.raises(IsADirectoryError, match=f"{tmp_path.name}.*is a directory"):
        load_urdf(tmp_path)
    with pytest.raises(IsADirectoryError, match="is a directory"):
        load_urdf(str(tmp_path))


def test_bools_are_not_link_indices():
    robot = load_urdf(_robot(_ONE))
    for flag in (True, np.True_):
        with pytest.raises(TypeError, match="link: .*bool"):
            robot.link_index(flag)
        with pytest.raises(TypeError, match="link: .*bool"):
            jaxkin.link_pose(robot, jnp.zeros(1), flag)
    assert robot.link_index(1) == 1 and robot.link_index(np.int64(-1)) == 1


@pytest.mark.parametrize("links", ["b", ["a", "b"]])
def test_solve_ik_empty_batch(links):
    robot = load_urdf(_robot(_ONE), dtype=jnp.float64)
    shape = (0, 4, 4) if isinstance(links, str) else (0, 2, 4, 4)
    res = jaxkin.solve_ik(robot, jnp.zeros(shape), links)
    errors = (0,) if isinstance(links, str) else (0, 2)
    assert res.q.shape == (0, 1) and res.q.dtype == jnp.float64
    assert res.success.shape == (0,) and res.success.dtype == jnp.bool_
    assert res.position_error.shape == res.rotation_error.shape == errors
    assert res.iterations.shape == (0,) and res.iterations.dtype == jnp.int32


# ------------------------------------------------------------------------------------------------
# Every URDF of example-robot-data
# ------------------------------------------------------------------------------------------------


def _erd_files() -> list[pathlib.Path] | None:
    """example-robot-data's URDFs (a cmeel wheel: data under cmeel.prefix/share), or None."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    robots = pathlib.Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    return sorted(robots.rglob("*.urdf"))


def _host_fk(robot, q: np.ndarray) -> dict[str, np.ndarray]:
    """World pose of every link from the Robot's leaves, in numpy (module docstring).

    T_parent_child = T_parent_joint @ M(q) @ T_joint_child, M from the joint table of
    jaxkin.model.joints; a 1-DOF joint moves by q_scale * q[driver] + q_offset.
    """
    leaves = {k: np.asarray(getattr(robot, k), np.float64) for k in
              ("T_parent_joint", "T_joint_child", "axis", "axis2", "q_scale", "q_offset")}
    poses = [np.eye(4)] + [None] * (robot.num_links - 1)
    for ji, info in enumerate(robot.joints):
        a = leaves["axis"][ji]
        M = np.eye(4)
        if info.kind in ("revolute", "continuous", "prismatic"):
            driver = info.mimic if info.mimic >= 0 else info.q_index[0]
            t = leaves["q_scale"][ji] * q[driver] + leaves["q_offset"][ji]
            if info.kind == "prismatic":
                M[:3, 3] = t * a
            else:
                M[:3, :3] = Rotation.from_rotvec(t * a).as_matrix()
        elif info.kind == "free":
            x = q[list(info.q_index)]
            M[:3, 3], M[:3, :3] = x[:3], Rotation.from_rotvec(x[3:]).as_matrix()
        elif info.kind == "planar":
            x, y, t = q[list(info.q_index)]
            u = leaves["axis2"][ji]
            M[:3, 3] = x * u + y * np.cross(a, u)
            M[:3, :3] = Rotation.from_rotvec(t * a).as_matrix()
        else:
            assert info.kind == "fixed", info.kind
        T = poses[info.parent] @ leaves["T_parent_joint"][ji] @ M
        poses[info.child] = T @ leaves["T_joint_child"][ji] if info.has_post else T
    return dict(zip(robot.link_names, poses, strict=True))


ERD = _erd_files()


def test_host_fk_is_jaxkin_fk():
    """The sweep's host FK equals jaxkin.forward_kinematics (on a tree with every URDF kind)."""
    xml = _robot(
        _links("w", "b", "c", "d", "e", "f")
        + _joint("fl", "floating", "w", "b")
        + _joint("pl", "planar", "b", "c", '<axis xyz="0 0 1"/>')
        + _joint("pr", "prismatic", "c", "d", f'<axis xyz="0 0.6 0.8"/>{LIMIT}')
        + _joint("co", "continuous", "d", "e", '<axis xyz="1 0 0"/>')
        + _joint("mi", "revolute", "e", "f", f'<axis xyz="0 1 0"/>{LIMIT}'
                 '<mimic joint="pr" multiplier="-2" offset="0.3"/>'))
    robot = load_urdf(xml, dtype=jnp.float64)
    qs = random_q(robot, np.random.default_rng(4), n=3)
    host = [_host_fk(robot, q) for q in qs]
    assert_poses({k: np.stack([h[k] for h in host]) for k in robot.link_names},
                 ours(robot, qs), 1e-12)
    _check_pin(xml, robot, mimic=False)


@pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")
def test_example_robot_data_sweep():
    """jaxkin loads every example-robot-data URDF that Pinocchio loads, with the same FK."""
    loaded, refused = [], []
    rng = np.random.default_rng(5)
    assert ERD, "example-robot-data is installed but ships no URDF where expected"
    for path in ERD:
        xml = path.read_text()
        try:
            pin.buildModelFromXML(xml)
        except ValueError:
            refused.append(path.name)  # e.g. ur3.urdf: <robot> without a name
            with pytest.raises(ValueError, match=re.escape(path.name)):
                load_urdf(path)
            continue
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            robot = load_urdf(path, dtype=jnp.float64)
        try:
            pin.buildModelFromXML(xml, mimic=True)
            mimic = True
        except ValueError:  # Pinocchio 3 refuses some mimic joints; see pin_poses
            mimic = False
        qs = random_q(robot, rng, n=3)
        expected = pin_poses(xml, robot, qs, mimic=mimic)
        for k, q in enumerate(qs):
            got = _host_fk(robot, q)
            for link in robot.link_names:
                np.testing.assert_allclose(got[link], expected[link][k], atol=1e-9, rtol=0,
                                           err_msg=f"{path.name}: link {link!r}")
        loaded.append(path.name)
    assert len(loaded) >= 60 and len(refused) <= 2, (len(loaded), refused)
