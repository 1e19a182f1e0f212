"""Collision-aware inverse kinematics on top of `jaxkin.solve_ik`.

Two ways in:

* `CollisionCost(geom, obstacles, margin=...)` is a cost ``cost(robot, q) -> scalar`` on one
  configuration: pass it as ``solve_ik(..., method="gradient", cost=...)`` (added to the pose
  error) or as ``solve_ik(..., nullspace=...)`` (minimised in the null space of the pose task
  by the Levenberg-Marquardt solver, so the pose is not traded against clearance).
* `solve_ik_collision_free` runs those solves in rounds and reports success only where the
  pose is within tolerance *and* the clearance measured on the returned q is at least
  `margin`. Round 1 is LM with the cost in the null space; later rounds re-solve the failures
  from fresh seeds (another key, more restarts), alternating with gradient rounds that start
  from the best configuration so far. A target whose link geometry must overlap an obstacle
  (a target inside a box) never meets the clearance test and reports failure.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxkin.collision.geometry import RobotGeometry
from jaxkin.collision.queries import clearance, collision_cost
from jaxkin.collision.world import Obstacles
from jaxkin.ik.solve import solve_ik
from jaxkin.model.robot import Robot

__all__ = ["CollisionCost", "CollisionIKResult", "solve_ik_collision_free"]


class CollisionCost:
    """``cost(robot, q)``: weight x `collision_cost` at one configuration (see the module).

    It hashes by identity (jit treats it as a static argument): build it once per scene and
    reuse it, or each new object retraces the solver.
    """

    def __init__(self, geom: RobotGeometry, obstacles: Obstacles | None = None, *,
                 margin: float = 0.03, self_collision: bool = True, weight: float = 1.0):
        self.geom, self.obstacles = geom, obstacles
        self.margin, self.self_collision, self.weight = float(margin), bool(self_collision), \
            float(weight)

    def __call__(self, robot: Robot, q) -> jax.Array:
        c = collision_cost(robot, self.geom, q, self.obstacles, margin=self.margin,
                           self_collision=self.self_collision)
        return jnp.asarray(self.weight, c.dtype) * c


class CollisionIKResult(NamedTuple):
    """Result of `solve_ik_collision_free` (a pytree).

    Attributes:
        q: (..., num_joints) the best configuration found per target.
        success: (...) pose within tolerance and clearance >= margin.
        pose_success: (...) pose within tolerance (clearance not required).
        clearance: (...) metres, the smallest signed distance at q (self and world).
        position_error, rotation_error: (...) pose errors at q (metres, radians).
        rounds: number of solve rounds run (a Python int).
    """

    q: jax.Array
    success: jax.Array
    pose_success: jax.Array
    clearance: jax.Array
    position_error: jax.Array
    rotation_error: jax.Array
    rounds: int


def _score(b):
    """Prefer success, then a reached pose, then the larger clearance."""
    c = b[3]
    return 2.0 * b[1].astype(c.dtype) + b[2].astype(c.dtype) + 0.5 * jnp.tanh(c)


def solve_ik_collision_free(
    robot: Robot,
    geom: RobotGeometry,
    target,
    link,
    *,
    obstacles: Obstacles | None = None,
    self_collision: bool = True,
    margin: float = 0.0,
    cost_margin: float | None = None,
    key: jax.Array | None = None,
    rounds: int = 4,
    restarts: int = 4,
    pos_tol: float = 1e-5,
    rot_tol: float = 1e-4,
    weights=None,
    **ik_options,
) -> CollisionIKResult:
    """Collision-free IK: solve, measure clearance, re-solve the failures.

    Args:
        robot, geom: the robot and its collision geometry (``geom.pairs`` for self-collision).
        target: (..., 4, 4) target poses of `link`.
        link: the target link.
        obstacles: the world (optional).
        self_collision: check ``geom.pairs`` too.
        margin: required clearance in metres (0: not penetrating).
        cost_margin: activation distance of the collision cost (default margin + 0.03 m, so
            solutions are pushed a little beyond the required clearance).
        key: PRNG key (default PRNGKey(0)); each round uses a fresh split.
        rounds: maximum number of solve rounds (stops early when every target succeeds).
        restarts: seeds per target in the first round (later rounds use twice as many).
        pos_tol, rot_tol: pose tolerances (metres, radians).
        weights: pose residual weights, as for `solve_ik`.
        **ik_options: further `solve_ik` options (max_iters, seed_pool, ...).
    Returns:
        `CollisionIKResult`.
    """
    if int(rounds) < 1:
        raise ValueError(f"rounds: expected >= 1, got {rounds}")
    key = jax.random.PRNGKey(0) if key is None else key
    cm = float(margin) + 0.03 if cost_margin is None else float(cost_margin)
    if cm < float(margin):
        raise ValueError(f"cost_margin ({cm}) must be >= margin ({margin})")
    cost = CollisionCost(geom, obstacles, margin=cm, self_collision=self_collision)

    def measure(res):
        c = clearance(robot, geom, res.q, obstacles, self_collision=self_collision)
        return c, res.success & (c >= margin)

    common = dict(pos_tol=pos_tol, rot_tol=rot_tol, weights=weights, **ik_options)
    best = None
    used = 0
    for r in range(int(rounds)):
        key, k = jax.random.split(key)
        if r == 0:
            res = solve_ik(robot, target, link, key=k, restarts=restarts, method="lm",
                           nullspace=cost, **common)
        elif r % 2 == 1:
            res = solve_ik(robot, target, link, key=k, q0=best[0], restarts=1,
                           method="gradient", cost=cost, **common)
        else:
            res = solve_ik(robot, target, link, key=k, restarts=2 * restarts, method="lm",
                           nullspace=cost, **common)
        c, ok = measure(res)
        used = r + 1
        cand = (res.q, ok, res.success, c, res.position_error, res.rotation_error)
        if best is None:
            best = cand
        else:
            take = _score(cand) > _score(best)
            best = tuple(jnp.where(take.reshape(take.shape + (1,) * (x.ndim - take.ndim)), x, y)
                         for x, y in zip(cand, best, strict=True))
        if bool(jnp.all(best[1])):
            break
    q, ok, pose_ok, c, pos, rot = best
    return CollisionIKResult(q, ok, pose_ok, c, pos, rot, used)
