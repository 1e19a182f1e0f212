"""Resolved-rate control: the Panda's tool centre point traces a circle, orientation held.

Whitney's resolved-rate scheme (MR 11.3 kinematic control; Handbook 1.9): at each control
step the desired end-effector twist, feedforward plus a proportional correction of the pose
error,

    V = [K so3.log(R_d R^T);  v_d(t + dt/2) + K (p_d(t) - p)]     (world-aligned twist),

is resolved into joint rates with damped least squares (adaptive damping: zero away from
singularities, growing near them) and a joint-centring motion in the Jacobian's null space,

    qdot = J^T (J J^T + lambda^2 I)^-1 V + (I - J^+ J) k0 (q_mid - q) / q_halfrange^2,

then integrated (explicit Euler) with `lax.scan`. The Panda has 7 joints and the task 6
rows, so the null-space term keeps the joints away from their limits without disturbing the
tracking.

With ``--order 2`` the law works at the acceleration level instead (Haviland & Corke, Part II,
IEEE RAM 2023; Siciliano et al., Robotics, 3.7.2): the task acceleration, feedforward plus a PD
correction of the pose error e = [so3.log(R_d R^T); p_d - p] and its rate e-dot = [-w; v_d - p-dot],

    xddot = [0; a_d] + K_d e-dot + K_p e,       K_p = omega_n^2, K_d = 2 omega_n,

is resolved into joint accelerations with the bias term J-dot q-dot from the closed-form
second-order kinematics (`jaxkin.link_acceleration` at zero q-ddot, in the world-aligned frame
whose linear rows are the classical acceleration of the tool point),

    qddot = J^T (J J^T + lambda^2 I)^-1 (xddot - J-dot qdot)
            + (I - J^+ J) (k0^2 (q_mid - q) / q_halfrange^2 - 2 k0 qdot),

a damped joint-centring acceleration in the null space. q-ddot is held over each control step
(q += dt q-dot + dt^2/2 q-ddot, q-dot += dt q-ddot), starting from the joint velocity that puts
the tool on the circle's velocity.

Run ``python examples/resolved_rate.py`` (``--small`` for a quick run: 100 steps; ``--order 2``
for the acceleration-level law). It prints the largest position and orientation tracking errors
and checks every joint stayed inside its limits. CPU, a few seconds, no network.
"""

from __future__ import annotations

import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin.kinematics import velocity
from jaxkin.lie import so3

# The Panda's "ready" pose (franka_ros / MoveIt default).
Q_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)


def circle(t, center, radius, u, v, period, *, acceleration=False):
    """Point on the circle center + radius (cos wt - 1) u + radius sin(wt) v, and its velocity
    (and, with `acceleration`, its acceleration).

    The circle starts at `center` (t = 0) and lies in the plane spanned by the unit vectors u, v.
    """
    w = 2 * math.pi / period
    c, s = jnp.cos(w * t), jnp.sin(w * t)
    p = center + radius * ((c - 1) * u + s * v)
    pdot = radius * w * (-s * u + c * v)
    if acceleration:
        return p, pdot, -radius * w * w * (c * u + s * v)
    return p, pdot


def simulate(robot, link, q0, *, steps, period, radius, u, v, alpha, k_null, threshold,
             max_damping):
    """One period of the circle in `steps` control steps; returns per-step logs."""
    dtype = q0.dtype
    dt = period / steps
    K = alpha / dt  # fraction `alpha` of the error corrected per step
    T0 = jaxkin.link_pose(robot, q0, link)
    R_d, start = T0[:3, :3], T0[:3, 3]
    lower, upper = robot.lower.astype(dtype), robot.upper.astype(dtype)
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)

    def step(q, k):
        t = k.astype(dtype) * dt
        T = jaxkin.link_pose(robot, q, link)
        J = jaxkin.jacobian(robot, q, link, "world_aligned")  # rows (omega, v_origin), world
        p_d, _ = circle(t, start, radius, u, v, period)
        _, v_ff = circle(t + 0.5 * dt, start, radius, u, v, period)  # midpoint feedforward
        e_rot = so3.log(R_d @ T[:3, :3].T)
        e_pos = p_d - T[:3, 3]
        V = jnp.concatenate([K * e_rot, v_ff + K * e_pos])
        qdot = velocity.damped(J, V, threshold=threshold, max_damping=max_damping)
        z = k_null * (mid - q) / (half * half)  # descent on sum ((q - mid) / half)^2 / 2
        qdot = qdot + velocity.nullspace_projector(J) @ z
        q_next = q + dt * qdot
        log = (jnp.linalg.norm(e_pos), jnp.linalg.norm(e_rot), q_next, qdot)
        return q_next, log

    q_end, (e_pos, e_rot, qs, qdots) = jax.lax.scan(step, q0, jnp.arange(steps))
    # Errors of the final configuration, at t = period (back at the start point).
    T = jaxkin.link_pose(robot, q_end, link)
    e_pos = jnp.concatenate([e_pos, jnp.linalg.norm(start - T[:3, 3])[None]])
    e_rot = jnp.concatenate([e_rot, jnp.linalg.norm(so3.log(R_d @ T[:3, :3].T))[None]])
    return e_pos, e_rot, qs, qdots


def simulate_acceleration(robot, link, q0, *, steps, period, radius, u, v, alpha, k_null,
                          threshold, max_damping):
    """The acceleration-level law of the module docstring over one period; per-step logs."""
    dtype = q0.dtype
    dt = period / steps
    omega_n = alpha / dt  # natural frequency of the error dynamics, a fraction of the step rate
    Kp, Kd = omega_n * omega_n, 2.0 * omega_n
    T0 = jaxkin.link_pose(robot, q0, link)
    R_d, start = T0[:3, :3], T0[:3, 3]
    lower, upper = robot.lower.astype(dtype), robot.upper.astype(dtype)
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    zero = jnp.zeros(robot.num_joints, dtype)

    # Start on the circle's velocity: qdot0 = J^+ [0; v_d(0)].
    _, v0 = circle(jnp.zeros((), dtype), start, radius, u, v, period)
    J0 = jaxkin.jacobian(robot, q0, link, "world_aligned")
    qd0 = velocity.pinv(J0, jnp.concatenate([jnp.zeros(3, dtype), v0]))

    def step(state, k):
        q, qd = state
        t = (k.astype(dtype) + 0.5) * dt  # the step's midpoint: its acceleration acts over dt
        T = jaxkin.link_pose(robot, q, link)
        J = jaxkin.jacobian(robot, q, link, "world_aligned")
        bias = jaxkin.link_acceleration(robot, q, qd, zero, link, "world_aligned")  # J-dot qdot
        p_d, v_d, a_d = circle(t - 0.5 * dt, start, radius, u, v, period, acceleration=True)
        _, _, a_ff = circle(t, start, radius, u, v, period, acceleration=True)
        twist = J @ qd  # [w; p-dot]
        e = jnp.concatenate([so3.log(R_d @ T[:3, :3].T), p_d - T[:3, 3]])
        e_dot = jnp.concatenate([-twist[:3], v_d - twist[3:]])
        xdd = jnp.concatenate([jnp.zeros(3, dtype), a_ff]) + Kd * e_dot + Kp * e
        qdd = velocity.damped(J, xdd - bias, threshold=threshold, max_damping=max_damping)
        z = k_null * k_null * (mid - q) / (half * half) - 2.0 * k_null * qd
        qdd = qdd + velocity.nullspace_projector(J) @ z
        # qddot held over the step (the double integrator's exact update).
        qd_next = qd + dt * qdd
        q_next = q + dt * qd + (0.5 * dt * dt) * qdd
        log = (jnp.linalg.norm(e[3:]), jnp.linalg.norm(e[:3]), q_next, qd_next)
        return (q_next, qd_next), log

    (q_end, _), (e_pos, e_rot, qs, qdots) = jax.lax.scan(step, (q0, qd0), jnp.arange(steps))
    T = jaxkin.link_pose(robot, q_end, link)
    e_pos = jnp.concatenate([e_pos, jnp.linalg.norm(start - T[:3, 3])[None]])
    e_rot = jnp.concatenate([e_rot, jnp.linalg.norm(so3.log(R_d @ T[:3, :3].T))[None]])
    return e_pos, e_rot, qs, qdots


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per circle")
    parser.add_argument("--period", type=float, default=4.0, help="seconds per circle")
    parser.add_argument("--radius", type=float, default=0.1, help="circle radius (m)")
    parser.add_argument("--alpha", type=float, default=0.5,
                        help="fraction of the pose error corrected per step (gain K = alpha/dt; "
                             "--order 2: natural frequency omega_n = alpha/dt)")
    parser.add_argument("--k-null", type=float, default=1.0, help="joint-centring gain (1/s)")
    parser.add_argument("--small", action="store_true", help="100 steps (what the tests run)")
    parser.add_argument("--order", type=int, choices=(1, 2), default=1,
                        help="1: velocity-level law (default); 2: acceleration-level law")
    args = parser.parse_args(argv)
    if args.small:
        args.steps = 100

    dtype = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
    robot = jaxkin.robots.panda(dtype=dtype)
    link = jaxkin.robots.end_effector("panda")
    q0 = jnp.asarray(Q_READY, dtype)
    # Circle in the world y-z plane (vertical, facing the robot), starting at the ready pose.
    u = jnp.asarray([0.0, 1.0, 0.0], dtype)
    v = jnp.asarray([0.0, 0.0, 1.0], dtype)

    sim = simulate if args.order == 1 else simulate_acceleration
    run = jax.jit(sim, static_argnames=("link", "steps", "period", "radius", "alpha",
                                             "k_null", "threshold", "max_damping"))
    kwargs = dict(steps=args.steps, period=args.period, radius=args.radius, u=u, v=v,
                  alpha=args.alpha, k_null=args.k_null, threshold=0.05, max_damping=0.1)
    t0 = time.perf_counter()
    out = jax.block_until_ready(run(robot, link, q0, **kwargs))
    t1 = time.perf_counter()
    e_pos, e_rot, qs, qdots = (np.asarray(x) for x in out)

    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    margin = np.minimum(qs - lower, upper - qs).min()
    vel_ratio = (np.abs(qdots) / np.asarray(robot.velocity_limit)).max()
    summary = {
        "steps": args.steps,
        "order": args.order,
        "dtype": str(jnp.dtype(dtype)),
        "max_position_error": float(e_pos.max()),
        "max_orientation_error": float(e_rot.max()),
        "joint_limits_ok": bool(margin > 0.0),
        "min_limit_margin": float(margin),
        "max_velocity_ratio": float(vel_ratio),
        "seconds": t1 - t0,
    }
    law = "velocity" if args.order == 1 else "acceleration"
    print(f"Panda resolved-rate circle ({law} level): r = {args.radius} m, period {args.period} s, "
          f"{args.steps} steps ({summary['dtype']}, {summary['seconds']:.2f} s incl. compile)")
    print(f"max position tracking error    {summary['max_position_error']:.3e} m")
    print(f"max orientation tracking error {summary['max_orientation_error']:.3e} rad")
    print(f"joint limits respected: {summary['joint_limits_ok']} "
          f"(smallest margin {summary['min_limit_margin']:.3f} rad)")
    print(f"peak |qdot| / velocity limit   {summary['max_velocity_ratio']:.3f}")
    return summary


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
