"""Batches of robots: many robots of one topology, with different parameters, in one call.

`stack` turns R robots that share their kinematic structure (links, joints, kinds, q order)
into one Robot whose leaves carry a leading robot axis of length R: calibration populations,
domain randomisation of link lengths, morphology search. Every kinematics entry point accepts
such a stack with q of shape (R, ..., n) and returns (R, ...) results, equal to R separate
calls; it runs as one program (`jax.vmap` over the robot axis), differentiable with respect
to the stacked parameters and shardable along the robot axis like any other batch axis.

    robots = jaxkin.stack([ur5_nominal, ur5_calibrated_1, ur5_calibrated_2])
    T = jaxkin.link_pose(robots, q)            # q (3, B, 6) -> T (3, B, 4, 4)

Entry points opt in with the `over_robots` decorator, naming the arguments that carry the
robot axis; the others (link names, options, a PRNG key) are shared by all robots.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.model.robot import Robot

__all__ = ["stack", "unstack", "over_robots"]


def _structure(robot: Robot, which: int) -> tuple:
    if not isinstance(robot, Robot):
        raise TypeError(f"robots[{which}]: expected a jaxkin Robot, got {type(robot).__name__}")
    if robot.stack_size:
        raise ValueError(f"robots[{which}] is already a stack of {robot.stack_size} robots")
    return robot.link_names, robot.joint_names, robot.link_parent, robot.link_joint


def stack(robots: Sequence[Robot]) -> Robot:
    """One Robot from R robots of the same topology, leaves stacked on a leading axis.

    The robots must have the same links, joints, joint kinds and coordinate order (their
    placements, axes, limits, mimic multipliers and bases may differ). Where the robots
    disagree on a joint's static specialisation (an axis exactly along z in one robot, slightly
    off in a calibrated one), the stack takes the general form for that joint.

    Args:
        robots: R >= 1 robots; dtype of the first (the others are cast to it).
    Returns:
        A Robot with ``stack_size == R``; name, links and tip of the first robot.
    Raises:
        ValueError: the robots differ in structure (naming the first difference), or some have
            a base (`Robot.with_base`) and others not.
    """
    robots = list(robots)
    if not robots:
        raise ValueError("stack: expected at least one robot, got none")
    first = robots[0]
    ref = _structure(first, 0)
    what = ("link names", "joint names (q order)", "link parents", "link joints")
    for k, r in enumerate(robots[1:], 1):
        s = _structure(r, k)
        for name, a, b in zip(what, ref, s, strict=True):
            if a != b:
                raise ValueError(
                    f"stack: robots[{k}] ({r.name!r}) differs from robots[0] ({first.name!r}) "
                    f"in its {name}; a stack needs robots of one topology")
        for ja, jb in zip(first.joints, r.joints, strict=True):
            if (ja.name, ja.kind, ja.q_index, ja.mimic) != (jb.name, jb.kind, jb.q_index, jb.mimic):
                raise ValueError(
                    f"stack: joint {ja.name!r} of robots[0] ({ja.kind}) and joint {jb.name!r} "
                    f"of robots[{k}] ({jb.kind}) differ in kind, coordinates or mimic source")
    has_base = {r.T_world_base is not None for r in robots}
    if len(has_base) > 1:
        raise ValueError("stack: some robots have a base (with_base) and others not; give "
                         "every robot a base (the identity where there is none)")
    joints = tuple(
        dataclasses.replace(
            j,
            axis_code=j.axis_code if all(r.joints[i].axis_code == j.axis_code for r in robots)
            else "",
            has_post=any(r.joints[i].has_post for r in robots))
        for i, j in enumerate(first.joints))
    dtype = first.dtype
    leaves = [jax.tree_util.tree_leaves(r.astype(dtype)) for r in robots]
    shapes = {tuple(x.shape for x in ls) for ls in leaves}
    if len(shapes) > 1:
        raise ValueError("stack: the robots' parameter arrays differ in shape (a per-element "
                         "base of another batch shape?)")
    treedef = jax.tree_util.tree_structure(dataclasses.replace(first, joints=joints))
    stacked = [jnp.stack(xs) for xs in zip(*leaves, strict=True)]
    out = jax.tree_util.tree_unflatten(treedef, stacked)
    return dataclasses.replace(out, stack_size=len(robots))


def unstack(robots: Robot) -> list[Robot]:
    """The R robots of a stack, as separate Robots (the inverse of `stack`)."""
    R = robots.stack_size
    if not R:
        raise ValueError("unstack: expected a stack of robots (jaxkin.stack), got one robot")
    one = dataclasses.replace(robots, stack_size=0)
    return [jax.tree_util.tree_map(lambda x, i=i: x[i], one) for i in range(R)]


def _leading(name: str, value, R: int) -> None:
    for x in jax.tree_util.tree_leaves(value):
        shape = np.shape(x)
        if not shape or shape[0] != R:
            raise ValueError(
                f"{name}: with a stack of {R} robots, expected a leading robot axis of "
                f"length {R}, got shape {tuple(shape)}")


def over_robots(*mapped: str):
    """Decorator: let ``fn(robot, ...)`` take a stack of robots.

    With a single robot the call goes straight through. With a stack of R robots, the
    arguments named in `mapped` (q, targets, velocities, ...) must have a leading axis of
    length R; `fn` runs once per robot under `jax.vmap` and its outputs gain that axis.
    Arguments not named are shared by all robots.
    """

    def decorate(fn):
        sig = inspect.signature(fn)
        unknown = set(mapped) - set(sig.parameters)
        if unknown:
            raise TypeError(f"over_robots: {fn.__name__} has no argument {sorted(unknown)}")

        @functools.wraps(fn)
        def call(robot, *args, **kwargs):
            if not isinstance(robot, Robot) or not robot.stack_size:
                return fn(robot, *args, **kwargs)
            bound = sig.bind(robot, *args, **kwargs)
            R = robot.stack_size
            per_robot = {}
            for name in mapped:
                value = bound.arguments.get(name)
                if value is not None:
                    _leading(name, value, R)
                    per_robot[name] = value
            first = next(iter(sig.parameters))

            def one(r, values):
                call = inspect.BoundArguments(sig, dict(bound.arguments, **values, **{first: r}))
                return fn(*call.args, **call.kwargs)

            return jax.vmap(one)(dataclasses.replace(robot, stack_size=0), per_robot)

        return call

    return decorate
