"""Forward kinematics of kinematic trees, batched over any leading axes of q (MR ch. 4).

    T_world_child = T_world_parent @ T_parent_joint @ M_kind(q) @ T_joint_child

The pass over the tree is `jaxkin.kinematics.tree`'s (see there for the two traversals and how
"auto" picks one). `link_pose` and `link_poses` compute only the ancestors of the links asked
for. Every entry point compiles itself: called outside `jax.jit` it still runs as one compiled
program (one compilation per robot topology, link set, shape and dtype), and inside `jax.jit`,
`grad` or `vmap` it traces through as usual.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from jaxkin.compiled import program
from jaxkin.kinematics import tree
from jaxkin.kinematics.tree import LEVELS_MIN_JOINTS as LEVELS_MIN_JOINTS
from jaxkin.kinematics.tree import TRAVERSALS as TRAVERSALS
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots

__all__ = ["forward_kinematics", "link_pose", "link_poses", "TRAVERSALS", "LEVELS_MIN_JOINTS"]


@program(static_argnames=("links", "traversal", "single"))
def _poses(robot: Robot, q: jax.Array, links: tuple[int, ...], traversal: str,
           single: bool = False) -> jax.Array:
    robot_c, qb, batch = tree.prepare(robot, q)
    out = tree.transforms(robot_c, qb, links, traversal=traversal)
    return out.reshape(*batch, 4, 4) if single else out.reshape(*batch, len(links), 4, 4)


_RESOLVED: dict = {}
"""Answers of `resolve_links` by (topology, links, traversal): an eager call on a robot it has
seen skips the name lookups and the traversal check. The key holds the ids of the robot's
static tuples and the value the tuples themselves, so an id is never reused while cached."""


def resolve_links(robot: Robot, links, traversal: str = "auto") -> tuple[int, ...]:
    """Link indices for names/indices (KeyError with close names), checked before tracing."""
    if isinstance(links, str) or not hasattr(links, "__iter__"):
        raise TypeError(f"links: expected a sequence of link names or indices, got {links!r}")
    links = tuple(links)
    try:  # (bools hash like 0 and 1 but are refused as indices, below)
        key = (None if any(isinstance(x, bool | np.bool_) for x in links)
               else (id(robot.link_names), id(robot.joints), links, traversal))
        hit = None if key is None else _RESOLVED.get(key)
    except TypeError:  # an unhashable entry: resolved below, which names it
        key = hit = None
    if hit is not None and hit[0] is robot.link_names and hit[1] is robot.joints:
        return hit[2]
    idx = tuple(robot.link_index(link) for link in links)
    tree.choose_traversal(robot, idx, traversal)  # validates `traversal` at call time
    if key is not None:
        if len(_RESOLVED) >= 1024:
            _RESOLVED.clear()
        _RESOLVED[key] = (robot.link_names, robot.joints, idx)
    return idx


@over_robots("q")
def link_poses(
    robot: Robot, q: jax.Array, links: Sequence[str | int], *, traversal: str = "auto"
) -> jax.Array:
    """World poses of several links, computing only what they need.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        links: link names or indices.
        traversal: "auto" (default), "unrolled" or "levels": how the tree is walked (same
            results; `jaxkin.kinematics.tree`). "auto" keeps arm-sized robots on the
            straight-line program and bounds compile time for large ones.
    Returns:
        (..., len(links), 4, 4) poses T_world_link, in the order of `links`, dtype of q.
    Raises:
        ValueError: at trace time, if q does not end in (num_joints,), or for an unknown
            traversal; KeyError: unknown link (with the closest names).
    """
    idx = resolve_links(robot, links, traversal)
    q = robot.check_q(q)
    return _poses(robot, q, idx, traversal)


@over_robots("q")
def forward_kinematics(robot: Robot, q: jax.Array, *, traversal: str = "auto") -> jax.Array:
    """World poses of all links (MR ch. 4; Handbook section 1.6).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations in ``robot.joint_names`` order; any leading axes.
        traversal: "auto", "unrolled" or "levels" (see `link_poses`).
    Returns:
        (..., num_links, 4, 4) poses T_world_link in ``robot.link_names`` order, dtype of q.
    Raises:
        ValueError: at trace time, if q does not end in (num_joints,), or for an unknown
            traversal (or "levels" on a robot with joint kinds it does not support).
    """
    return link_poses(robot, q, range(robot.num_links), traversal=traversal)


@over_robots("q")
def link_pose(
    robot: Robot, q: jax.Array, link: str | int | None = None, *, traversal: str = "auto"
) -> jax.Array:
    """World pose of one link; only its ancestors are computed.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name (KeyError with the closest names on a typo) or index; default the
            robot's tip link (`Robot.tip_link`).
        traversal: "auto", "unrolled" or "levels" (see `link_poses`).
    Returns:
        (..., 4, 4) pose T_world_link, dtype of q.
    """
    link = robot.tip_link if link is None else link
    idx = resolve_links(robot, [link], traversal)
    return _poses(robot, robot.check_q(q), idx, traversal, single=True)
