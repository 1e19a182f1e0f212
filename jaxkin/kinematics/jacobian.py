"""Manipulator Jacobians in closed form from one FK pass, and by autodiff (MR 5.1; Handbook 1.8).

Every Jacobian has shape (..., 6, num_joints), rows [angular; linear]. Frames:

* ``"space"`` (the default everywhere): MR's space Jacobian J_s; column k is the screw axis
  S_k(q) of coordinate k in the world frame, so the link's spatial twist is V_s = J_s qdot
  (MR eq. 5.11).
* ``"body"``: MR's body Jacobian J_b = Ad_{T_world_link^-1} J_s (MR eqs. 5.18, 5.22).
* ``"world_aligned"``: angular velocity and the velocity of the link origin, both in world
  coordinates (the Handbook's geometric Jacobian, Table 1.11; Pinocchio's
  LOCAL_WORLD_ALIGNED with its rows swapped): [w; v_o] = [[I, 0], [-[p], I]] J_s.

Closed form: the screw axes come from the joint frames that FK passes through, as in the
Handbook's Table 1.11; the twist each coordinate contributes in its joint frame is the joint
table's (`jaxkin.model.joints.KINDS`: a revolute joint (a, 0), a prismatic one (0, a),
multi-DOF joints one twist per coordinate), moved to the world by the frame's adjoint.
Columns of coordinates that do not move the link are zero; a mimic joint adds its column,
times its multiplier, to its driver's column. Every entry point compiles itself (see
`jaxkin.kinematics.fk`). Second derivatives (the Hessian, J-dot, accelerations) are in
`jaxkin.kinematics.hessian`; `jacobian_dot` is re-exported here.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp

from jaxkin.compiled import program
from jaxkin.kinematics import tree
from jaxkin.kinematics.fk import link_poses, resolve_links
from jaxkin.kinematics.hessian import jacobian_dot as jacobian_dot  # closed form, H qdot
from jaxkin.kinematics.tree import FRAMES as FRAMES
from jaxkin.lie import components as C
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots

__all__ = ["FRAMES", "jacobian", "jacobians", "jacobian_autodiff", "point_jacobian",
           "jacobian_dot"]


@program(static_argnames=("links", "frame", "traversal", "single"))
def _jacobians(robot: Robot, q: jax.Array, links: tuple[int, ...], frame: str,
               traversal: str, single: bool = False) -> jax.Array:
    robot_c, qb, batch = tree.prepare(robot, q)
    _, J = tree.transforms_and_jacobians(robot_c, qb, links, frame, traversal=traversal)
    n = robot.num_joints
    return J.reshape(*batch, 6, n) if single else J.reshape(*batch, len(links), 6, n)


@over_robots("q")
def jacobians(
    robot: Robot, q: jax.Array, links: Sequence[str | int], frame: str = "space", *,
    traversal: str = "auto",
) -> jax.Array:
    """Closed-form Jacobians of several links from one FK pass.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        links: link names or indices.
        frame: "space" (default), "body" or "world_aligned" (see the module docstring).
        traversal: "auto", "unrolled" or "levels": how FK walks the tree (same results;
            `jaxkin.kinematics.tree`).
    Returns:
        (..., len(links), 6, num_joints) Jacobians, rows [angular; linear], dtype of q; a
        robot without moving joints gives (..., len(links), 6, 0).
    """
    tree.check_frame(frame)
    idx = resolve_links(robot, links, traversal)
    q = robot.check_q(q)
    return _jacobians(robot, q, idx, frame, traversal)


@over_robots("q")
def jacobian(
    robot: Robot, q: jax.Array, link: str | int | None = None, frame: str = "space", *,
    traversal: str = "auto",
) -> jax.Array:
    """Closed-form Jacobian of one link (MR 5.1.1-5.1.2; Handbook Table 1.11).

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index; default the robot's tip link (`Robot.tip_link`).
        frame: "space" (MR J_s, the default), "body" (MR J_b) or "world_aligned" (link-origin
            velocity and angular velocity in world coordinates).
        traversal: "auto", "unrolled" or "levels" (see `jacobians`).
    Returns:
        (..., 6, num_joints) Jacobian, rows [angular; linear].
    Raises:
        ValueError: unknown frame or wrong q shape; KeyError: unknown link.
    """
    tree.check_frame(frame)
    link = robot.tip_link if link is None else link
    idx = resolve_links(robot, [link], traversal)
    return _jacobians(robot, robot.check_q(q), idx, frame, traversal, single=True)


@over_robots("q", "point")
def point_jacobian(robot: Robot, q: jax.Array, link: str | int | None, point) -> jax.Array:
    """Jacobian of a point fixed on a link: rows [w; v_point], both in world coordinates.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index (None: the tip link).
        point: (..., 3) the point in the link frame.
    Returns:
        (..., 6, num_joints); the last three rows map qdot to the point's world velocity.
    """
    link = robot.tip_link if link is None else link
    Js = jacobian(robot, q, link, "space")
    T = link_poses(robot, q, [link])[..., 0, :, :]
    point = jnp.asarray(point, Js.dtype)
    return tree.change_frame(Js, T, "world_aligned", point=point)


@over_robots("q")
def jacobian_autodiff(
    robot: Robot, q: jax.Array, link: str | int | None = None, frame: str = "space"
) -> jax.Array:
    """Jacobian by forward-mode autodiff through FK: [dT/dq_k T^-1]^vee, then `frame`.

    Independent of the closed form above (it only uses FK), so the two check each other.
    Costs num_joints forward-mode tangents through FK.

    Returns:
        (..., 6, num_joints), same conventions as `jacobian`.
    """
    tree.check_frame(frame)
    link = robot.tip_link if link is None else link
    idx = resolve_links(robot, [link])
    q = robot.check_q(q)
    return _jacobian_autodiff(robot, q, idx, frame)


@program(static_argnames=("links", "frame"))
def _jacobian_autodiff(robot: Robot, q: jax.Array, links: tuple[int, ...], frame: str):
    robot_c, qb, batch = tree.prepare(robot, q)

    def pose(qq):
        return tree.transforms(robot_c, qq, links)[:, 0]

    T = pose(qb)
    n = robot.num_joints
    eye = jnp.eye(n, dtype=qb.dtype)
    tangents = jnp.broadcast_to(eye, (qb.shape[0], n, n))
    # One forward-mode tangent per coordinate, vectorised: dT has shape (B, n, 4, 4).
    dT = jax.vmap(lambda t: jax.jvp(pose, (qb,), (t,))[1], in_axes=-2, out_axes=-3)(tangents)
    # The spatial twists [dT T^-1]^vee = (vee(dR R^T), dp - w x p), written out elementwise:
    # as a batched (4, 4) matmul XLA:CPU took 1.4x as long for the whole Jacobian.
    R, p = T[:, None, :3, :3], T[:, None, :3, 3]
    dR, dp = dT[..., :3, :3], dT[..., :3, 3]

    def row_dot(a, b):  # row a of dR . row b of R, (B, n)
        return jnp.sum(dR[..., a, :] * R[..., b, :], axis=-1)

    w = jnp.stack([row_dot(2, 1), row_dot(0, 2), row_dot(1, 0)], axis=-2)  # (B, 3, n)
    pt = jnp.swapaxes(jnp.broadcast_to(p, dp.shape), -1, -2)  # (B, 3, n)
    w_x_p = jnp.stack(C.cross([w[:, k] for k in range(3)], [pt[:, k] for k in range(3)]), axis=-2)
    v = jnp.swapaxes(dp, -1, -2) - w_x_p
    J = tree.change_frame(jnp.concatenate([w, v], axis=-2), T, frame)
    return J.reshape(*batch, 6, n)
