"""Host reading of a robot's serial chain, in float64 numpy, for the closed-form model readers
(`models` for the 6-DOF families, `srs` for 7-DOF arms). Nothing here is traced: the readers
run once per robot, before any solver is compiled."""

from __future__ import annotations

import jax
import numpy as np

from jaxkin.lie import host


def concrete(x, who: str) -> np.ndarray:
    """x as a float64 numpy array; a ValueError naming `who` when it is traced."""
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        raise ValueError(
            f"{who}: the robot's geometry must be concrete (close over the robot in "
            "jax.jit instead of passing it as a traced argument)"
        ) from None


def chain_fk(robot, link: str, motions, *, who: str, prismatic: bool = True):
    """Float64 FK of the chain to `link` with the given joint motions.

    Args:
        robot: the robot (concrete leaves).
        link: the end link.
        motions: one value per moving joint, root first (angle, or displacement for a
            prismatic joint); joints past the end of `motions` stay at zero motion.
        who: the entry point named in errors.
        prismatic: whether prismatic joints are allowed (else only revolute/continuous).
    Returns:
        (T_root_link (4, 4), the frame of each moving joint before its motion (its rotation
        maps ``robot.axis`` to the joint axis in the root frame), the moving joints' indices).
    Raises:
        ValueError: a mimic joint, or a kind other than fixed/revolute/continuous(/prismatic).
    """
    Tp, Tc, axis = (concrete(a, who) for a in (robot.T_parent_joint, robot.T_joint_child,
                                                robot.axis))
    kinds = ("revolute", "continuous", "prismatic") if prismatic else ("revolute", "continuous")
    T, frames, joints = np.eye(4), [], []
    for i in robot.ancestors(link):
        j = robot.link_joint[i]
        if j < 0:
            continue
        info = robot.joints[j]
        F = T @ Tp[j]
        M = np.eye(4)
        if info.kind != "fixed":
            if info.mimic >= 0 or info.kind not in kinds:
                raise ValueError(f"{who}: joint {info.name!r} ({info.kind}"
                                 f"{', mimic' if info.mimic >= 0 else ''}) is not supported")
            if len(joints) < len(motions):
                v = float(motions[len(joints)])
                M = host.trans(*(v * axis[j])) if info.kind == "prismatic" else \
                    host.rot_axis(axis[j], v)
            frames.append(F)
            joints.append(j)
        T = F @ M @ (Tc[j] if info.has_post else np.eye(4))
    return T, frames, joints
