"""Batched IK for a pick grid: UR5 top-down grasps, closed-form and numerical side by side.

A bin-picking cell asks the same question thousands of times: can the arm reach this grasp,
and with which joint values? The grasps here are a grid over a table in front of a UR5
(`jaxkin.robots.ur5`, Modern Robotics Example 4.5), tool axis pointing straight down, at a few
yaw angles about the vertical. The whole grid goes through two solvers in one batched call
each:

* `jaxkin.ik.closed_form.analytic_ik`: all 8 closed-form branches of the UR family (shoulder
  left/right x wrist up/down x elbow up/down; Hawkins 2013) and a validity mask;
* `jaxkin.solve_ik`: batched Levenberg-Marquardt from a few seeds per target, which returns
  one solution (whichever branch its seed led to).

It prints the success rate and time of each (compile time apart), checks every answer by FK,
and measures their agreement: a numerical solution agrees when it equals one of the valid
analytic branches (joint angles compared modulo 2 pi). Agreement is the cross-check between two
independent solvers: the closed form has no iterations to go wrong, the numerical one no
case analysis.

Run ``python examples/pick_grid.py`` (``--small`` for a 5 x 5 x 2 grid). CPU only.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin.ik.closed_form import UR_BRANCHES, analytic_ik


def grasp_grid(nx, ny, nyaw, *, x=(0.25, 0.65), y=(-0.35, 0.35), z=0.05, dtype=np.float64):
    """(nx * ny * nyaw, 4, 4) top-down grasps: tool z = -world z, tool x at the given yaw.

    For the UR5 of MR Example 4.5 the end-effector frame's z axis is the last joint axis (the
    approach direction), so a top-down grasp has z_tool = (0, 0, -1).
    """
    xs, ys = np.linspace(*x, nx), np.linspace(*y, ny)
    yaws = np.linspace(0.0, np.pi, nyaw, endpoint=False)
    X, Y, PSI = (a.reshape(-1) for a in np.meshgrid(xs, ys, yaws, indexing="ij"))
    c, s = np.cos(PSI), np.sin(PSI)
    T = np.zeros((X.size, 4, 4))
    T[:, :3, 0] = np.stack([c, s, 0 * c], -1)
    T[:, :3, 1] = np.stack([s, -c, 0 * c], -1)
    T[:, 2, 2] = -1.0
    T[:, :3, 3] = np.stack([X, Y, np.full_like(X, z)], -1)
    T[:, 3, 3] = 1.0
    return T.astype(dtype)


def wrapped(d):
    """Angle differences wrapped to [-pi, pi)."""
    return (d + np.pi) % (2 * np.pi) - np.pi


def pose_errors(fk, q, T):
    """Position (m) and rotation (rad) error of FK(q) against T, broadcast over q's batch."""
    P = np.asarray(fk(q))
    e_pos = np.linalg.norm(P[..., :3, 3] - T[..., :3, 3], axis=-1)
    E = np.swapaxes(P[..., :3, :3], -1, -2) @ T[..., :3, :3]
    # Rotation angle by atan2(|axis part|, cos part): exact near 0, unlike arccos.
    w = np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0],
                  E[..., 1, 0] - E[..., 0, 1]], -1)
    cos = (np.trace(E, axis1=-2, axis2=-1) - 1) / 2
    return e_pos, np.arctan2(np.linalg.norm(w, axis=-1) / 2, cos)


def timed(fn, repeat=3):
    """(result, first-call seconds, best of `repeat` later calls) with JAX results blocked on."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return out, first, best


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, default=20, help="grid points along x")
    parser.add_argument("--ny", type=int, default=20, help="grid points along y")
    parser.add_argument("--nyaw", type=int, default=4, help="yaw angles per point")
    parser.add_argument("--restarts", type=int, default=4, help="numerical IK seeds per target")
    parser.add_argument("--agree-tol", type=float, default=1e-4,
                        help="largest joint difference (rad) counted as the same solution")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--small", action="store_true", help="a 5 x 5 x 2 grid")
    args = parser.parse_args(argv)
    if args.small:
        args.nx, args.ny, args.nyaw = 5, 5, 2
    if min(args.nx, args.ny, args.nyaw, args.restarts) < 1:
        parser.error("--nx, --ny, --nyaw and --restarts must be positive")

    dtype = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
    robot = jaxkin.robots.ur5(dtype=dtype)
    link = jaxkin.robots.end_effector(robot)
    T = grasp_grid(args.nx, args.ny, args.nyaw, dtype=np.dtype(dtype))
    n = T.shape[0]
    targets = jnp.asarray(T)

    analytic = jax.jit(lambda T: analytic_ik(robot, T, link))
    sol, a_first, a_time = timed(lambda: analytic(targets))
    key = jax.random.PRNGKey(args.seed)
    res, n_first, n_time = timed(
        lambda: jaxkin.solve_ik(robot, targets, link, key=key, restarts=args.restarts))

    fk = jax.jit(lambda q: jaxkin.link_pose(robot, q, link))
    q_a, valid = np.asarray(sol.q), np.asarray(sol.valid)  # (n, 8, 6), (n, 8)
    q_n, ok = np.asarray(res.q), np.asarray(res.success)  # (n, 6), (n,)

    # Every valid closed-form branch and every successful numerical answer, checked by FK.
    e_pos_a, e_rot_a = pose_errors(fk, q_a, T[:, None])
    e_pos_n, e_rot_n = pose_errors(fk, q_n, T)
    a_reach = valid.any(axis=1)
    branch_err = np.where(valid, np.maximum(e_pos_a, e_rot_a), 0.0).max() if valid.any() else 0.0
    num_err = np.where(ok, np.maximum(e_pos_n, e_rot_n), 0.0).max() if ok.any() else 0.0

    # Agreement: the numerical answer equals one of the valid branches (mod 2 pi).
    dist = np.abs(wrapped(q_n[:, None, :] - q_a)).max(axis=-1)  # (n, 8)
    dist = np.where(valid, dist, np.inf)
    nearest = dist.min(axis=1)
    agree = ok & (nearest < args.agree_tol)
    branch_hits = np.bincount(dist.argmin(axis=1)[agree], minlength=len(UR_BRANCHES))

    summary = {
        "dtype": str(jnp.dtype(dtype)),
        "targets": n,
        "analytic_reachable": float(a_reach.mean()),
        "analytic_mean_branches": float(valid.sum(axis=1).mean()),
        "analytic_max_pose_error": float(branch_err),
        "analytic_seconds": a_time,
        "analytic_compile_seconds": a_first - a_time,
        "numerical_success": float(ok.mean()),
        "numerical_max_pose_error": float(num_err),
        "numerical_mean_iterations": float(np.asarray(res.iterations).mean()),
        "numerical_seconds": n_time,
        "numerical_compile_seconds": n_first - n_time,
        "numerical_success_where_unreachable": int((ok & ~a_reach).sum()),
        "agreement": float(agree.sum() / max(int(ok.sum()), 1)),
        "max_disagreement": float(np.where(ok & a_reach, nearest, 0.0).max()),
        "branch_hits": {b: int(h) for b, h in zip(UR_BRANCHES, branch_hits, strict=True)},
    }
    print(f"UR5 pick grid: {args.nx} x {args.ny} positions x {args.nyaw} yaws = {n} top-down "
          f"grasps at z = 0.05 m ({summary['dtype']})")
    print(f"{'':26}{'reachable':>10}{'time':>12}{'per target':>12}{'compile':>10}"
          f"{'max FK err':>12}")
    print(f"{'analytic (8 branches)':26}{summary['analytic_reachable']:10.1%}"
          f"{a_time * 1e3:10.2f} ms{a_time / n * 1e6:9.2f} us{a_first - a_time:8.2f} s"
          f"{branch_err:12.1e}")
    print(f"{f'solve_ik (LM, {args.restarts} seeds)':26}{summary['numerical_success']:10.1%}"
          f"{n_time * 1e3:10.2f} ms{n_time / n * 1e6:9.2f} us{n_first - n_time:8.2f} s"
          f"{num_err:12.1e}")
    print(f"valid analytic branches per target: {summary['analytic_mean_branches']:.2f} of 8; "
          f"numerical mean iterations {summary['numerical_mean_iterations']:.1f}")
    print(f"agreement: {summary['agreement']:.1%} of the numerical solutions equal an analytic "
          f"branch (largest gap {summary['max_disagreement']:.1e} rad)")
    print("branches the numerical solver landed on: "
          + ", ".join(f"{b} {h}" for b, h in summary["branch_hits"].items() if h))
    return summary


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
