"""First-order propagation of joint and model-parameter covariance to a link pose.

The pose error is a twist xi (6,) in [angular; linear] order, defined by a perturbation on
the right (frame="body": T_true = T exp(xi), xi in the link frame) or on the left
(frame="space": T_true = exp(xi) T, xi in the world frame at the world origin). To first
order xi = J_q dq + J_x dx, so with independent joint errors dq ~ N(0, Sigma_q) and model
errors dx ~ N(0, Sigma_x)

    Sigma_xi = J_q Sigma_q J_q^T + J_x Sigma_x J_x^T,

J_q the body or space Jacobian (`jaxkin.jacobian`, MR 5.1) and J_x the parameter Jacobian
of a `ParameterMap` (`jaxkin.kinematics.parameters.parameter_jacobian`); the space form is
Ad_T times the body form. The approximation error is second order in the standard
deviations (relative error ~ sigma times the arm's curvature, ~1e-3 for milliradian joint
noise on a metre-scale arm).

References:
    Lynch & Park, Modern Robotics (2017), ch. 5 (Jacobians) and 3.3 (adjoint map).
    T. D. Barfoot, P. T. Furgale, "Associating uncertainty with three-dimensional poses for use
    in estimation problems", IEEE T-RO 30(3):679-693, 2014 (perturbations on SE(3)).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxkin.kinematics.fk import link_pose
from jaxkin.kinematics.jacobian import jacobian
from jaxkin.kinematics.parameters import ParameterMap, parameter_jacobian
from jaxkin.lie import se3
from jaxkin.model.robot import Robot

__all__ = ["pose_covariance"]

_FRAMES = ("body", "space")


def _as_cov(C, n: int, name: str, dtype) -> jax.Array:
    C = jnp.asarray(C, dtype)
    if C.ndim >= 1 and C.shape[-1] == n and (C.ndim == 1 or C.shape[-2:] != (n, n)):
        return C[..., :, None] * jnp.eye(n, dtype=dtype)  # variances -> diagonal matrix
    if C.ndim < 2 or C.shape[-2:] != (n, n):
        raise ValueError(f"{name}: expected variances (..., {n}) or a covariance (..., {n}, {n}),"
                         f" got {tuple(C.shape)}")
    return C


def pose_covariance(
    robot: Robot, q: jax.Array, link: str | int, *, joint_cov=None, param_cov=None,
    params: ParameterMap | None = None, frame: str = "body", T_world_base=None,
    T_link_tool=None,
) -> jax.Array:
    """6x6 covariance of a link pose in twist coordinates [angular; linear], first order.

    Args:
        robot: the robot.
        q: (..., num_joints) configurations.
        link: link name or index.
        joint_cov: (..., n) joint variances or (..., n, n) covariance (None: no joint error).
        param_cov: (P,) variances or (P, P) covariance of the parameters of `params`.
        params: the `ParameterMap` that `param_cov` refers to (required with it).
        frame: "body" (right perturbation, link frame) or "space" (left, world frame).
        T_world_base, T_link_tool: base and tool transforms of the parameter model (default
            I; the pose is then that of the tool frame T_world_base T_base_link T_link_tool,
            and joint errors are propagated to it as well).
    Returns:
        (..., 6, 6) covariance, dtype of the robot.
    Raises:
        ValueError: unknown frame, bad shapes, param_cov without params, or neither covariance.
    """
    if frame not in _FRAMES:
        raise ValueError(f"frame: expected one of {_FRAMES}, got {frame!r}")
    if joint_cov is None and param_cov is None:
        raise ValueError("pose_covariance: give joint_cov, param_cov or both")
    if param_cov is not None and params is None:
        raise ValueError("param_cov: needs `params`, the ParameterMap its entries refer to")
    q = robot.check_q(q)
    dtype = q.dtype
    eye4 = jnp.eye(4, dtype=dtype)
    Tb = eye4 if T_world_base is None else jnp.asarray(T_world_base, dtype)
    Tt = eye4 if T_link_tool is None else jnp.asarray(T_link_tool, dtype)
    Cq = None if joint_cov is None else _as_cov(joint_cov, robot.num_joints, "joint_cov", dtype)
    Cx = None if param_cov is None else _as_cov(param_cov, params.size, "param_cov", dtype)
    link = robot.link_names[robot.link_index(link)]
    return _covariance(robot, q, Cq, Cx, Tb, Tt, link=link, params=params, frame=frame)


@functools.partial(jax.jit, static_argnames=("link", "params", "frame"))
def _covariance(robot, q, Cq, Cx, Tb, Tt, *, link, params, frame):
    cov = jnp.zeros((*q.shape[:-1], 6, 6), q.dtype)
    if Cq is not None:
        # Body Jacobian of the tool frame: the link's, moved by Ad(T_link_tool^-1).
        Jq = se3.adjoint(se3.inverse(Tt)) @ jacobian(robot, q, link, "body")
        cov = cov + Jq @ Cq @ jnp.swapaxes(Jq, -1, -2)
    if Cx is not None:
        Jx = parameter_jacobian(params, robot, q, link, measure="pose", T_world_base=Tb,
                                T_link_tool=Tt)
        cov = cov + Jx @ Cx @ jnp.swapaxes(Jx, -1, -2)
    if frame == "space":
        Ad = se3.adjoint(Tb @ link_pose(robot, q, link) @ Tt)
        cov = Ad @ cov @ jnp.swapaxes(Ad, -1, -2)
    return cov
