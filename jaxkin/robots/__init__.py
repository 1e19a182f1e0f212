"""Bundled robot models: published kinematic parameters as data, each with its source.

Every constructor is cheap (host-side numpy, no files, no network) and returns a fresh `Robot`:

============== ====== ============================ ============================================
name           DOF    built from                   default end effector
============== ====== ============================ ============================================
ur5            6      PoE (MR Example 4.5)         ``ee``
panda          7      modified DH (Franka docs)    ``panda_hand_tcp`` (``panda_link8`` = flange)
puma560        6      standard DH (Corke)          ``link6``
stanford_arm   6      standard DH, RRP + wrist     ``link6``
iiwa14         7      modified DH (KST toolbox)    ``iiwa_link_7`` (flange)
planar_3r      3      standard DH                  ``link3``
two_arm_torso  8      RobotBuilder tree            ``left_hand`` (also ``right_hand``)
============== ====== ============================ ============================================

End effectors: `END_EFFECTOR` maps each registry name to the link a user most likely wants
to control; `end_effector(robot_or_name)` looks it up for a name or a built `Robot` (falling
back to the last link of a serial robot built without that link, e.g. ``panda(hand=False)``).
Use `get(name)` / `list_robots()` to reach the models by name.

Angles are radians and lengths metres throughout; joint limits are the manufacturers' where
they publish them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from jaxkin.lie import host
from jaxkin.model.dh import add_dh_chain, from_dh
from jaxkin.model.poe import from_poe
from jaxkin.model.robot import Robot, RobotBuilder, closest_names

__all__ = [
    "END_EFFECTOR",
    "end_effector",
    "get",
    "iiwa14",
    "list_robots",
    "panda",
    "planar_3r",
    "puma560",
    "stanford_arm",
    "two_arm_torso",
    "ur5",
]

_DEG = np.pi / 180.0
_INCH = 0.0254


def _tipped(constructor):
    """Give the built robot its registered end effector as its default tip link."""

    @functools.wraps(constructor)
    def build(*args, **kwargs) -> Robot:
        robot = constructor(*args, **kwargs)
        link = END_EFFECTOR.get(robot.name)
        return robot.with_tip(link) if link in robot.link_names else robot

    return build


# ---- Universal Robots UR5 -------------------------------------------------------------------


@_tipped
def ur5(dtype=None) -> Robot:
    """Universal Robots UR5 as a space-frame product of exponentials.

    Dimensions, screw axes and home pose exactly as in Lynch & Park, Modern Robotics (2017),
    Example 4.5: W1 = 0.109, W2 = 0.082, L1 = 0.425, L2 = 0.392, H1 = 0.089,
    H2 = 0.095 m, with S_i = (omega_i, v_i) from the book's table and

        M = [[-1, 0, 0, L1 + L2], [0, 0, 1, W1 + W2], [0, 1, 0, H1 - H2], [0, 0, 0, 1]].

    The book's check, q = (0, -pi/2, 0, 0, pi/2, 0), puts the end effector at
    (0.095, 0.109, 0.988). Joint limits: +-2 pi on every joint (Universal Robots UR5 technical
    specifications, working range +-360 deg). Links "link1".."link6" are the PoE joint frames
    of `from_poe` (space-aligned at q = 0), not Universal Robots' URDF frames; "ee" is the
    end-effector frame M.
    """
    W1, W2, L1, L2, H1, H2 = 0.109, 0.082, 0.425, 0.392, 0.089, 0.095
    S = np.array(
        [
            [0, 0, 1, 0, 0, 0],
            [0, 1, 0, -H1, 0, 0],
            [0, 1, 0, -H1, 0, L1],
            [0, 1, 0, -H1, 0, L1 + L2],
            [0, 0, -1, -W1, L1 + L2, 0],
            [0, 1, 0, H2 - H1, 0, L1 + L2],
        ],
        dtype=np.float64,
    )
    M = np.array(
        [[-1, 0, 0, L1 + L2], [0, 0, 1, W1 + W2], [0, 1, 0, H1 - H2], [0, 0, 0, 1]],
        dtype=np.float64,
    )
    return from_poe(
        S,
        M,
        name="ur5",
        lower=-2 * np.pi,
        upper=2 * np.pi,
        link_names=["base", *(f"link{i}" for i in range(1, 7)), "ee"],
        joint_names=[f"joint{i}" for i in range(1, 7)],
        dtype=dtype,
    )


# ---- Franka Emika Panda ---------------------------------------------------------------------

# Franka's modified (Craig) DH table: rows (a_{i-1}, d_i, alpha_{i-1}), theta_i = q_i.
_PANDA_A = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
_PANDA_D = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
_PANDA_ALPHA = (0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2)
_PANDA_FLANGE_D = 0.107
_PANDA_Q_MIN = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
_PANDA_Q_MAX = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
_PANDA_DQ_MAX = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)
_PANDA_TAU_MAX = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
_PANDA_TCP_Z = 0.1034


@_tipped
def panda(hand: bool = True, dtype=None) -> Robot:
    """Franka Emika Panda (FER) arm from Franka's modified DH table, with the Franka Hand.

    Kinematics: the Denavit-Hartenberg table in Franka's FCI documentation, "Robot and
    interface specifications" (frankaemika.github.io/docs/control_parameters.html), Craig
    convention: a = (0, 0, 0, 0.0825, -0.0825, 0, 0.088), d = (0.333, 0, 0.316, 0, 0.384,
    0, 0), alpha = (0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2), theta_i = q_i, and the flange
    row d = 0.107. Links "panda_link1".."panda_link7" are the DH frames and "panda_link8" is
    the flange; at q = 0 the flange sits at x = 0.088, z = 0.926 with axes diag(1, -1, -1).
    These frames coincide with those of Franka's franka_description URDF.

    With `hand` (default), two fixed links follow as in franka_description's hand model:
    "panda_hand" (rotated -45 deg about the flange z-axis) and "panda_hand_tcp" 0.1034 m
    further along z, between the fingertips. The default end effector is "panda_hand_tcp";
    without the hand it is the flange "panda_link8".

    Limits (position, velocity, torque): "Limits for Panda" in the same Franka documentation.
    """
    b = RobotBuilder("panda", root="panda_link0", source="jaxkin.robots.panda")
    add_dh_chain(
        b,
        "panda_link0",
        _PANDA_A,
        _PANDA_ALPHA,
        _PANDA_D,
        convention="modified",
        link_names=[f"panda_link{i}" for i in range(1, 8)],
        joint_names=[f"panda_joint{i}" for i in range(1, 8)],
        lower=_PANDA_Q_MIN,
        upper=_PANDA_Q_MAX,
        velocity=_PANDA_DQ_MAX,
        effort=_PANDA_TAU_MAX,
    )
    flange = host.trans(z=_PANDA_FLANGE_D)
    b.add_joint("panda_joint8", "fixed", "panda_link7", "panda_link8", origin=flange)
    if hand:
        hand_mount = host.rot_z(-np.pi / 4)
        b.add_joint("panda_hand_joint", "fixed", "panda_link8", "panda_hand", origin=hand_mount)
        b.add_joint(
            "panda_hand_tcp_joint",
            "fixed",
            "panda_hand",
            "panda_hand_tcp",
            origin=host.trans(z=_PANDA_TCP_Z),
        )
    return b.build(dtype)


# ---- Unimation PUMA 560 ---------------------------------------------------------------------


@_tipped
def puma560(dtype=None) -> Robot:
    """Unimation PUMA 560, standard DH.

    Parameters as in P. Corke's Robotics Toolbox (mdl_puma560; Corke, Robotics, Vision and
    Control, section 7.2), which takes them from Corke & Armstrong-Helouvry, "A search for
    consensus among model parameters reported for the PUMA 560 robot", ICRA 1994:
    a = (0, 0.4318, 0.0203, 0, 0, 0), d = (0, 0, 0.15005, 0.4318, 0, 0),
    alpha = (pi/2, 0, -pi/2, pi/2, -pi/2, 0), theta offsets 0. Joint limits (deg)
    (+-160, [-45, 225], [-225, 45], [-110, 170], +-100, +-266), from Wang & Chen, IEEE
    Trans. Robotics and Automation 7(4), 1991, as used in the same toolbox model.

    Frame 0 is at the shoulder (no pedestal offset); at q = 0 ("qz", the L-shaped pose) the
    wrist centre / link6 frame sits at (0.4521, -0.15005, 0.4318) with identity rotation.
    """
    return from_dh(
        a=(0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
        alpha=(np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0),
        d=(0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0),
        theta_offset=np.zeros(6),
        convention="standard",
        name="puma560",
        lower=np.array([-160, -45, -225, -110, -100, -266]) * _DEG,
        upper=np.array([160, 225, 45, 170, 100, 266]) * _DEG,
        dtype=dtype,
    )


# ---- Stanford (Scheinman) arm ---------------------------------------------------------------


@_tipped
def stanford_arm(dtype=None) -> Robot:
    """Stanford (Scheinman) arm: RRP with a spherical wrist, standard DH.

    Structure as in Spong et al., Robot Modeling and Control, section 3.3 (Stanford
    manipulator); numeric values from P. Corke's Robotics Toolbox for MATLAB (mdl_stanford,
    after Stanford AIM-177, Fig. 2.3): d = (0.412, 0.154, q3, 0, 0, 0.263),
    a = 0, alpha = (-pi/2, pi/2, 0, -pi/2, pi/2, 0), theta_3 = -pi/2 fixed for the prismatic
    joint 3 (its coordinate is d_3 itself). Joint limits as in the Robotics Toolbox for
    Python's Stanford model: +-170 deg for joints 1, 2, 4, 6, +-90 deg for joint 5, and
    d_3 in [12, 50] in = [0.3048, 1.27] m.
    """
    r170 = 170 * _DEG
    return from_dh(
        a=np.zeros(6),
        alpha=(-np.pi / 2, np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, 0.0),
        d=(0.412, 0.154, 0.0, 0.0, 0.0, 0.263),
        theta_offset=(0.0, 0.0, -np.pi / 2, 0.0, 0.0, 0.0),
        joint_types="RRPRRR",
        convention="standard",
        name="stanford_arm",
        lower=(-r170, -r170, 12 * _INCH, -r170, -90 * _DEG, -r170),
        upper=(r170, r170, 50 * _INCH, r170, 90 * _DEG, r170),
        dtype=dtype,
    )


# ---- KUKA LBR iiwa 14 R820 ------------------------------------------------------------------


@_tipped
def iiwa14(dtype=None) -> Robot:
    """KUKA LBR iiwa 14 R820, modified DH, frame 7 at the flange.

    Kinematics from the KUKA Sunrise Toolbox (M. Safeea & P. Neto, "KUKA Sunrise Toolbox",
    IEEE Robotics & Automation Magazine 26(1), 2019; functions constDhDataOf14R820 and
    directKinematics), Craig convention with a = 0, alpha_{i-1} = (0, -pi/2, pi/2, pi/2,
    -pi/2, -pi/2, pi/2), d = (0.36, 0, 0.42, 0, 0.4, 0, 0.126), theta_i = q_i; d_7 = 0.126 m
    ends at the plain flange (no media flange). At q = 0 the arm stands straight up with the
    flange at z = 1.306 m and joint axes z, y, z, -y, z, y, z (matching the iiwa14 screw
    table published by the Explicit robotics project).

    Limits: +-(170, 120, 170, 120, 170, 120, 175) deg; velocity (85, 85, 100, 75, 130, 135,
    135) deg/s; torque (320, 320, 176, 176, 110, 40, 40) N m (KUKA LBR iiwa brochure and
    data sheet, "Axis data" for the LBR iiwa 14 R820).
    """
    q_max = np.array([170, 120, 170, 120, 170, 120, 175]) * _DEG
    b = RobotBuilder("iiwa14", root="iiwa_link_0", source="jaxkin.robots.iiwa14")
    add_dh_chain(
        b,
        "iiwa_link_0",
        np.zeros(7),
        (0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2),
        (0.36, 0.0, 0.42, 0.0, 0.4, 0.0, 0.126),
        convention="modified",
        link_names=[f"iiwa_link_{i}" for i in range(1, 8)],
        joint_names=[f"iiwa_joint_{i}" for i in range(1, 8)],
        lower=-q_max,
        upper=q_max,
        velocity=np.array([85, 85, 100, 75, 130, 135, 135]) * _DEG,
        effort=(320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0),
    )
    return b.build(dtype)


# ---- Textbook and synthetic models ----------------------------------------------------------


@_tipped
def planar_3r(l1: float = 1.0, l2: float = 1.0, l3: float = 1.0, dtype=None) -> Robot:
    """Planar 3R arm in the x-y plane, standard DH with a = (l1, l2, l3), alpha = d = 0.

    The textbook planar arm (MR chapter 4; Spong et al. Example 3.1 for two links):
    link3's frame is at the tip, x along the last link; at q = 0 the arm lies on the x-axis.
    No joint limits.
    """
    return from_dh(
        a=(l1, l2, l3),
        alpha=np.zeros(3),
        d=np.zeros(3),
        theta_offset=np.zeros(3),
        name="planar_3r",
        dtype=dtype,
    )


@_tipped
def two_arm_torso(dtype=None) -> Robot:
    """A small synthetic branching tree (not a real robot) for tests and examples.

    base -> torso (``torso_yaw``, about z) -> chest (fixed) with three branches:

    * ``head``: fixed, tilted 0.2 rad about y (a camera mount);
    * left arm, 4 DOF: ``left_shoulder_pitch`` (y), ``left_shoulder_roll`` (x),
      ``left_elbow`` (y), ``left_wrist_roll`` (x), then the fixed ``left_hand``;
    * right arm, 3 DOF: ``right_shoulder`` about the non-axis-aligned unit axis
      (0, 0.6, 0.8), ``right_elbow`` (y), ``right_wrist`` (-z), then the fixed
      ``right_hand`` (rotated 90 deg about x).

    Shoulders sit 0.22 m to either side of the chest, each mount tilted 15 deg about x;
    upper arms 0.3 m and forearms 0.25 m along x, hands 0.08 m beyond the wrists. The
    default end effector is "left_hand"; "right_hand" is the other.
    """
    b = RobotBuilder("two_arm_torso", root="base", source="jaxkin.robots.two_arm_torso")
    b.add_joint("torso_yaw", "revolute", "base", "torso", origin=host.trans(z=0.35),
                axis=(0, 0, 1), lower=-np.pi, upper=np.pi)
    b.add_joint("chest_fixed", "fixed", "torso", "chest", origin=host.trans(z=0.45))
    b.add_joint("head_fixed", "fixed", "chest", "head", origin=host.trans(z=0.2) @ host.rot_y(0.2))
    tilt = 15 * _DEG
    b.add_joint("left_shoulder_pitch", "revolute", "chest", "left_shoulder",
                origin=host.trans(y=0.22) @ host.rot_x(-tilt), axis=(0, 1, 0),
                lower=-2.5, upper=2.5)
    b.add_joint("left_shoulder_roll", "revolute", "left_shoulder", "left_upper_arm",
                axis=(1, 0, 0), lower=-1.5, upper=1.5)
    b.add_joint("left_elbow", "revolute", "left_upper_arm", "left_forearm",
                origin=host.trans(x=0.3), axis=(0, 1, 0), lower=-2.5, upper=0.0)
    b.add_joint("left_wrist_roll", "revolute", "left_forearm", "left_wrist",
                origin=host.trans(x=0.25), axis=(1, 0, 0), lower=-np.pi, upper=np.pi)
    b.add_joint("left_hand_fixed", "fixed", "left_wrist", "left_hand", origin=host.trans(x=0.08))
    b.add_joint("right_shoulder", "revolute", "chest", "right_shoulder_link",
                origin=host.trans(y=-0.22) @ host.rot_x(tilt), axis=(0, 0.6, 0.8),
                lower=-2.5, upper=2.5)
    b.add_joint("right_elbow", "revolute", "right_shoulder_link", "right_forearm",
                origin=host.trans(x=0.3), axis=(0, 1, 0), lower=-2.5, upper=0.0)
    b.add_joint("right_wrist", "revolute", "right_forearm", "right_wrist_link",
                origin=host.trans(x=0.25), axis=(0, 0, -1), lower=-1.5, upper=1.5)
    b.add_joint("right_hand_fixed", "fixed", "right_wrist_link", "right_hand",
                origin=host.trans(x=0.08) @ host.rot_x(np.pi / 2))
    return b.build(dtype)


# ---- Registry -------------------------------------------------------------------------------

_CONSTRUCTORS: dict[str, Callable[..., Robot]] = {
    "ur5": ur5,
    "panda": panda,
    "puma560": puma560,
    "stanford_arm": stanford_arm,
    "iiwa14": iiwa14,
    "planar_3r": planar_3r,
    "two_arm_torso": two_arm_torso,
}

END_EFFECTOR: dict[str, str] = {
    "ur5": "ee",
    "panda": "panda_hand_tcp",
    "puma560": "link6",
    "stanford_arm": "link6",
    "iiwa14": "iiwa_link_7",
    "planar_3r": "link3",
    "two_arm_torso": "left_hand",
}
"""Default end-effector link of each bundled robot, by registry name."""


def list_robots() -> tuple[str, ...]:
    """Names accepted by `get`, sorted."""
    return tuple(sorted(_CONSTRUCTORS))


def _lookup(name: str, table: dict):
    try:
        return table[name]
    except KeyError:
        raise KeyError(
            f"unknown robot {name!r}; closest: {closest_names(name, sorted(table))} "
            f"(all: {sorted(table)})"
        ) from None


def get(name: str, **kwargs) -> Robot:
    """The bundled robot `name`, built with `kwargs` passed to its constructor.

    Raises:
        KeyError: for an unknown name, listing the closest names.
    """
    return _lookup(name, _CONSTRUCTORS)(**kwargs)


def end_effector(robot: Robot | str) -> str:
    """The default end-effector link of a bundled robot by name, or `Robot.tip_link`.

    Kept for existing callers: every `Robot` now carries its tip link (bundled constructors set
    the registered one; ``panda(hand=False)`` gets its flange, the deepest link).

    Raises:
        KeyError: for an unknown robot name.
    """
    if isinstance(robot, str):
        return _lookup(robot, END_EFFECTOR)
    return robot.tip_link
