"""Collision-aware inverse kinematics (the smooth collision cost as `solve_ik`'s secondary
objective, the clearance of the returned configurations in the success test) and the
collision-free filter of the workspace maps.

    res, clearance = collision.solve_ik(robot, geom, T_target, "panda_hand",
                                        obstacles=scene, margin=0.02)

The pose task stays the primary one (Levenberg-Marquardt on the pose residual); the collision
cost `collision_cost(..., margin)` is descended in the null space of the task Jacobian from
configurations that meet the task (`solve_ik(nullspace=...)`), and among the seeds that meet the
task the one with the lowest collision cost is kept. A seed that is in collision thus slides
along its self-motion manifold out of collision; a target that needs all the arm's freedom
(no null space) gets the pose only, and the clearance test then reports failure.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxkin.collision.geometry import Geometry
from jaxkin.collision.scene import Obstacles, collision_cost, in_collision, min_distance
from jaxkin.ik import solve as pose_ik
from jaxkin.ik.solve import IKResult
from jaxkin.model.robot import Robot

__all__ = ["ik_cost", "collision_free", "solve_ik"]


class _Bound:
    """collision_cost (kind "cost") or not in_collision (kind "free") as f(robot, q), hashed by
    the identity of its geometry and obstacles, so that solve_ik and the workspace maps (which
    treat the callable as static) reuse their compiled programs for the same scene objects."""

    batched = True
    """Called on (N, n) batches by solve_ik: the distance kernels keep the batch contiguous,
    which a vmap over single configurations would not."""

    def __init__(self, kind: str, geom, obstacles, margin: float, self_collision: bool) -> None:
        self.kind, self.geom, self.obstacles = kind, geom, obstacles
        self.margin, self.self_collision = float(margin), bool(self_collision)

    def _key(self):
        return (self.kind, id(self.geom), id(self.obstacles), self.margin, self.self_collision)

    def __hash__(self) -> int:
        return hash(self._key())

    def __eq__(self, other) -> bool:
        return isinstance(other, _Bound) and self._key() == other._key()

    def __call__(self, robot: Robot, q: jax.Array) -> jax.Array:
        if self.kind == "cost":
            return collision_cost(robot, self.geom, q, self.obstacles, margin=self.margin,
                                  self_collision=self.self_collision)
        return ~in_collision(robot, self.geom, q, self.obstacles, margin=self.margin,
                             self_collision=self.self_collision)


_clearance = jax.jit(min_distance, static_argnames=("self_collision",))


def ik_cost(geom: Geometry, obstacles: Obstacles | None = None, *, margin: float = 0.02,
            self_collision: bool = True) -> Callable:
    """cost(robot, q) -> scalar on one configuration, for ``solve_ik(nullspace=...)`` (lm,
    newton) or ``solve_ik(cost=...)`` (gradient): `collision_cost` with this geometry, these
    obstacles and `margin`. Obstacles are in the robot's root frame.

    `solve_ik` compiles its loop for each distinct cost: the returned callable compares equal
    for the same geometry and obstacles objects, so repeated solves in one scene compile once;
    a new `Obstacles` object means a new compilation (its arrays are constants of the program).
    """
    if not margin > 0:
        raise ValueError(f"margin: expected a positive distance in metres, got {margin}")
    return _Bound("cost", geom, obstacles, margin, self_collision)


def collision_free(geom: Geometry, obstacles: Obstacles | None = None, *, margin: float = 0.0,
                   self_collision: bool = True) -> Callable:
    """free(robot, q (..., n)) -> (...,) bool, True where every clearance is >= `margin`: the
    `admissible=` filter of `jaxkin.workspace.reachability_map` for collision-free maps.
    Compares equal for the same geometry and obstacles objects (see `ik_cost`)."""
    return _Bound("free", geom, obstacles, margin, self_collision)


def solve_ik(robot: Robot, geom: Geometry, target, link=None, *,
             obstacles: Obstacles | None = None, self_collision: bool = True,
             margin: float = 0.02, restarts: int = 8, nullspace_gain: float = 5.0,
             **kwargs) -> tuple[IKResult, jax.Array]:
    """`jaxkin.solve_ik` that also keeps clear of obstacles and of the robot itself.

    Args:
        robot, geom: the robot (without a base pose: obstacles are in its root frame) and its
            `Geometry`.
        target, link: as for `jaxkin.solve_ik`.
        obstacles: world `Obstacles` of one scene (no scene axes).
        self_collision: check the geometry's self-collision pairs too.
        margin: clearance (m, > 0) below which the cost acts.
        restarts: seeds per target (more than `solve_ik`'s default, since a seed near the
            target can sit on the wrong side of an obstacle).
        nullspace_gain: step size of the null-space descent of the collision cost.
        **kwargs: passed to `jaxkin.solve_ik` (method "lm" or "newton"; key, q0, weights, ...).
    Returns:
        (result, clearance): the `IKResult`, whose ``success`` also requires clearance >= 0
        (no penetration) on the returned q, and the clearance (...,) in metres (the smallest
        signed distance over the checked pairs).
    Raises:
        ValueError: method "gradient" (pass `ik_cost` as its `cost=` instead), a robot on a
            base, or anything `jaxkin.solve_ik` refuses.
    """
    if kwargs.get("method", "lm") == "gradient":
        raise ValueError("collision.solve_ik uses the null space of lm/newton; with "
                         "method='gradient' pass cost=collision.ik_cost(...) to jaxkin.solve_ik")
    if robot.T_world_base is not None:
        raise ValueError("collision.solve_ik: robot has a base pose; give the obstacles in its "
                         "root frame and call it on robot.with_base(None)")
    if obstacles is not None and any(x.ndim > 1 for x in (
            obstacles.sphere_radius, obstacles.capsule_radius, obstacles.halfspace_offset)):
        raise ValueError("collision.solve_ik: obstacles have scene axes; solve one scene per "
                         "call (its arrays are constants of the compiled IK loop)")
    cost = ik_cost(geom, obstacles, margin=margin, self_collision=self_collision)
    res = pose_ik.solve_ik(robot, target, link, restarts=restarts, nullspace=cost,
                          nullspace_gain=nullspace_gain, **kwargs)
    clearance = _clearance(robot, geom, jax.lax.stop_gradient(res.q), obstacles,
                           self_collision=self_collision)
    return res._replace(success=res.success & (clearance >= jnp.zeros_like(clearance))), \
        clearance
