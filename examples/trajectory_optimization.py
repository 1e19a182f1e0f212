"""Trajectory optimisation: a smooth Panda joint path whose tool traces a circle, by gradients.

The decision variable is the whole joint path, T waypoints q_0 .. q_{T-1} (a closed loop, one
period of the circle), and one cost ties together what a motion planner cares about:

    cost = w_track  mean_k |p(q_k) - p_d(t_k)|^2 / r^2         (position on the circle)
         + w_rot    mean_k |so3.log(R(q_k)^T R_d)|^2              (tool held pointing down)
         + w_smooth mean_k |q_{k+1} - 2 q_k + q_{k-1}|^2 / h^2    (joint accelerations)
         + w_mu     mean_k relu(1 - mu(q_k) / mu_safe)^2          (manipulability barrier)

with mu = sqrt(det(J J^T)) Yoshikawa's manipulability of the 6 x 7 body Jacobian
(`jaxkin.manipulability.yoshikawa`), r the radius and h = 2 pi / T. Every term is a function
of `jaxkin.link_pose` and `jaxkin.jacobian`, so `jax.grad` gives the exact gradient of the
whole cost with respect to all 7 T joint values at once. optax Adam takes the steps, and after
each one `optax.projections.projection_box` puts the waypoints back inside the joint limits
(shrunk by a small margin), so limits hold by construction, not by penalty.

The path starts from `jaxkin.solve_ik_path` on the circle's poses: one IK solve per waypoint,
each seeded from the one before (the first from the ready pose), so the start is already on
the circle and on one continuous branch; the optimiser then smooths it and keeps it away from
singularities (``--init ready`` starts instead from the ready pose repeated T times, the tool
motionless, up to 2 r from most of the circle, and the optimiser has to bend it onto the
circle). By default the circle is a horizontal circle of
radius 0.2 m at the height of the ready pose, centred at x = 0.45 m, where the barrier is a
guard that hardly acts (mu stays near its ready-pose value 0.08). To see it work, reach
farther: with ``--center-x 0.5 --radius 0.25`` (out to x = 0.75 m, where the arm straightens)
and ``--small``, the smallest mu along the path is 0.058 with the barrier (mu_safe = 0.06)
and 0.020 with ``--no-barrier``, at the price of more tracking error (33 against 21 mm at
the farthest point; at that size neither run has converged).

Run ``python examples/trajectory_optimization.py`` (well under a minute on a laptop CPU;
``--small`` for a few seconds). It prints the tracking error, the limit violation, the
smallest manipulability along the path and the smoothness, before and after. CPU only.
"""

from __future__ import annotations

import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxkin
from jaxkin.lie import so3

# The Panda's "ready" pose (franka_ros / MoveIt default).
Q_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
LIMIT_MARGIN = 0.05  # rad kept free at every joint limit


def circle_points(center, radius, n):
    """(n, 3) points of the horizontal circle of `radius` around `center` (numpy)."""
    t = np.arange(n) * (2 * math.pi / n)
    return center + radius * np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)


def path_terms(robot, link, Q, p_d, R_d, radius):
    """Per-waypoint tracking errors, manipulability and second differences of a closed path."""
    T = jaxkin.link_pose(robot, Q, link)
    e_pos = T[:, :3, 3] - p_d
    e_rot = so3.log(jnp.swapaxes(T[:, :3, :3], -1, -2) @ R_d)
    mu = jaxkin.manipulability.yoshikawa(jaxkin.jacobian(robot, Q, link, "body"))
    h = 2 * math.pi / Q.shape[0]
    acc = (jnp.roll(Q, -1, axis=0) - 2 * Q + jnp.roll(Q, 1, axis=0)) / (h * h)
    return e_pos / radius, e_rot, mu, acc


def make_cost(robot, link, p_d, R_d, radius, weights, mu_safe):
    w_track, w_rot, w_smooth, w_mu = weights

    def cost(Q):
        e_pos, e_rot, mu, acc = path_terms(robot, link, Q, p_d, R_d, radius)
        barrier = jax.nn.relu(1.0 - mu / mu_safe)
        return (w_track * jnp.mean(jnp.sum(e_pos**2, -1))
                + w_rot * jnp.mean(jnp.sum(e_rot**2, -1))
                + w_smooth * jnp.mean(jnp.sum(acc**2, -1))
                + w_mu * jnp.mean(barrier**2))

    return cost


def optimise(cost, Q0, lower, upper, *, steps, lr):
    """Projected Adam (cosine-decayed step) in one `lax.scan`; returns the path and costs."""
    opt = optax.adam(optax.cosine_decay_schedule(lr, steps, alpha=0.01))

    def step(carry, _):
        Q, state = carry
        value, grad = jax.value_and_grad(cost)(Q)
        updates, state = opt.update(grad, state, Q)
        Q = optax.projections.projection_box(optax.apply_updates(Q, updates), lower, upper)
        return (Q, state), value

    (Q, _), costs = jax.lax.scan(step, (Q0, opt.init(Q0)), None, length=steps)
    return Q, costs


def report(terms, robot, Q, radius):
    """Figures of merit of a path (host floats); `terms` is the jitted `path_terms`."""
    e_pos, e_rot, mu, acc = (np.asarray(x) for x in terms(Q))
    Qn = np.asarray(Q)
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    violation = np.maximum(np.maximum(lower - Qn, Qn - upper), 0.0).max()
    return {
        "max_position_error": float(np.linalg.norm(e_pos, axis=-1).max() * radius),
        "rms_position_error": float(np.sqrt(np.mean(np.sum(e_pos**2, -1))) * radius),
        "max_rotation_error": float(np.linalg.norm(e_rot, axis=-1).max()),
        "limit_violation": float(violation),
        "min_limit_margin": float(np.minimum(Qn - lower, upper - Qn).min()),
        "min_manipulability": float(mu.min()),
        "rms_acceleration": float(np.sqrt(np.mean(np.sum(acc**2, -1)))),
        "max_joint_step": float(np.abs(np.roll(Qn, -1, axis=0) - Qn).max()),
    }


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--waypoints", type=int, default=128, help="T, waypoints per circle")
    parser.add_argument("--steps", type=int, default=3000, help="Adam steps")
    parser.add_argument("--lr", type=float, default=0.02, help="peak step size (rad)")
    parser.add_argument("--radius", type=float, default=0.2, help="circle radius (m)")
    parser.add_argument("--center-x", type=float, default=0.45,
                        help="x of the circle's centre (m); y = 0, z = the ready pose's")
    parser.add_argument("--mu-safe", type=float, default=0.06,
                        help="manipulability below which the barrier acts")
    parser.add_argument("--no-barrier", action="store_true", help="drop the barrier term")
    parser.add_argument("--init", choices=("ik", "ready"), default="ik",
                        help="initial path: IK along the circle (solve_ik_path) or the ready "
                             "pose repeated")
    parser.add_argument("--small", action="store_true", help="32 waypoints, 800 steps")
    args = parser.parse_args(argv)
    if args.small:
        args.waypoints, args.steps = 32, 800
    if args.waypoints < 3 or args.steps < 1:
        parser.error("--waypoints must be at least 3 and --steps positive")

    dtype = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
    robot = jaxkin.robots.panda(dtype=dtype)
    link = jaxkin.robots.end_effector(robot)
    q_ready = jnp.asarray(Q_READY, dtype)
    T_ready = np.asarray(jax.jit(lambda q: jaxkin.link_pose(robot, q, link))(q_ready))
    center = np.array([args.center_x, 0.0, T_ready[2, 3]])  # at the ready pose's height
    p_d = jnp.asarray(circle_points(center, args.radius, args.waypoints), dtype)
    R_d = jnp.asarray(T_ready[:3, :3], dtype)  # hold the ready pose's tool orientation

    weights = (1.0, 1.0, 1e-3, 0.0 if args.no_barrier else 1.0)
    cost = make_cost(robot, link, p_d, R_d, args.radius, weights, args.mu_safe)
    lower = jnp.asarray(np.asarray(robot.lower) + LIMIT_MARGIN, dtype)
    upper = jnp.asarray(np.asarray(robot.upper) - LIMIT_MARGIN, dtype)
    Q0 = jnp.asarray(np.broadcast_to(np.asarray(Q_READY), (args.waypoints, robot.num_joints)),
                     dtype)
    ik_seconds, ik_solved = 0.0, 0
    if args.init == "ik":
        T_d = jnp.asarray(np.broadcast_to(np.eye(4), (args.waypoints, 4, 4)).copy(), dtype)
        T_d = T_d.at[:, :3, :3].set(R_d).at[:, :3, 3].set(p_d)
        t0 = time.perf_counter()
        path = jax.block_until_ready(jaxkin.solve_ik_path(robot, T_d, link, q0=q_ready,
                                                          pos_tol=1e-5, rot_tol=1e-4))
        ik_seconds, ik_solved = time.perf_counter() - t0, int(path.success.sum())
        # Inside the optimiser's box (the limits less the margin), where it starts.
        Q0 = jnp.clip(path.q, lower, upper)

    run = jax.jit(optimise, static_argnames=("cost", "steps", "lr"))
    t0 = time.perf_counter()
    # optax's Adam raises its int32 step count to a float power; allow that promotion even
    # where the caller runs JAX with strict dtype promotion (as jaxkin's test suite does).
    with jax.numpy_dtype_promotion("standard"):
        Q, costs = jax.block_until_ready(run(cost, Q0, lower, upper, steps=args.steps,
                                             lr=args.lr))
    seconds = time.perf_counter() - t0
    terms = jax.jit(lambda Q: path_terms(robot, link, Q, p_d, R_d, args.radius))
    before = report(terms, robot, Q0, args.radius)
    after = report(terms, robot, Q, args.radius)
    costs = np.asarray(costs)

    print(f"Panda trajectory optimisation: {args.waypoints} waypoints, circle r = "
          f"{args.radius} m around {np.round(center, 3)}, {args.steps} projected "
          f"Adam steps ({str(jnp.dtype(dtype))}, {seconds:.1f} s incl. compile)")
    if args.init == "ik":
        print(f"initial path: solve_ik_path, {ik_solved}/{args.waypoints} waypoints solved "
              f"({ik_seconds:.1f} s incl. compile)")
    print(f"barrier: {'off' if args.no_barrier else f'mu_safe = {args.mu_safe}'}; cost "
          f"{costs[0]:.4g} -> {costs[-1]:.4g}")
    rows = [
        ("max position error", "max_position_error", 1e3, "mm"),
        ("RMS position error", "rms_position_error", 1e3, "mm"),
        ("max rotation error", "max_rotation_error", 1.0, "rad"),
        ("limit violation", "limit_violation", 1.0, "rad"),
        ("smallest limit margin", "min_limit_margin", 1.0, "rad"),
        ("min manipulability", "min_manipulability", 1.0, ""),
        ("RMS d2q/ds2 (s: circle phase)", "rms_acceleration", 1.0, "rad/rad^2"),
        ("max joint step between waypoints", "max_joint_step", 1.0, "rad"),
    ]
    print(f"{'':38}{'initial':>12}{'optimised':>12}")
    for label, key, scale, unit in rows:
        print(f"{label:38}{before[key] * scale:12.4g}{after[key] * scale:12.4g} {unit}")
    return {"dtype": str(jnp.dtype(dtype)), "waypoints": args.waypoints, "steps": args.steps,
            "barrier": not args.no_barrier, "mu_safe": args.mu_safe, "initial": before,
            "final_cost": float(costs[-1]), "all_finite": bool(np.isfinite(costs).all()),
            "init": args.init, "ik_solved": ik_solved,
            "seconds": seconds, **after}


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
