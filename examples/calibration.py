"""Kinematic calibration: recover a PUMA 560's DH errors from noisy pose measurements.

A `Robot`'s geometry is made of float leaves, so FK is differentiable with respect to the
model itself. For a standard-DH arm built by `jaxkin.from_dh`, joint i's theta offset is the
leaf ``q_offset[i]`` and its fixed part ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` is ``T_joint_child[i]``
(`jaxkin.model.dh`); this example rebuilds those two leaves from a vector of DH parameters
with ``robot.replace(...)`` and differentiates FK with respect to them with `jax.jacfwd`.

The "real" robot is the nominal PUMA 560 (`jaxkin.robots.puma560`) with every DH parameter
perturbed (theta offsets and twists by ~0.6 deg, lengths by ~2 mm). It is "measured" at
random configurations, each pose corrupted by Gaussian noise (0.1 mm, 0.1 mrad, a laser
tracker's accuracy). Levenberg-Marquardt on the weighted residuals

    r_k(p) = W se3.log(T_model(q_k; p)^-1 T_measured_k),   W = diag(1/sigma_rot, 1/sigma_pos)

starts from the nominal table and recovers the perturbations. One parameter is dropped
because no pose measurement can tell them apart: d_2 (joints 2 and 3 are parallel, so d_2 and
d_3 slide along the same axis and only their sum is observable; d_3 absorbs it); the script
prints the singular values of the identification Jacobian to show that the remaining 23 are
identifiable. With unit-variance weighted residuals the parameter covariance is (J^T J)^-1,
so the printed sigma is the noise limit each recovered value should meet.

Run ``python examples/calibration.py`` (well under a minute; ``--small`` uses 40 poses). It prints
nominal, true and recovered parameters, their errors against the predicted sigma, and the
pose error of the nominal and calibrated models on fresh configurations. CPU only.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin.lie import se3

GROUPS = ("theta", "a", "alpha", "d")
UNITS = {"theta": "rad", "a": "m", "alpha": "rad", "d": "m"}
# Parameters a pose measurement cannot separate from others (see the module docstring).
UNIDENTIFIABLE = (("d", 1),)  # d_2 (0-based joint 1)


def dh_leaves(params, robot):
    """`robot` with its q_offset and T_joint_child rebuilt from (4, n) DH rows.

    params rows: theta offsets, a, alpha, d (standard convention, revolute joints):
    T_joint_child = Tz(d) Tx(a) Rx(alpha), q_offset = theta.
    """
    theta, a, alpha, d = params
    c, s = jnp.cos(alpha), jnp.sin(alpha)
    zero, one = jnp.zeros_like(a), jnp.ones_like(a)
    rows = [
        [one, zero, zero, a],
        [zero, c, -s, zero],
        [zero, s, c, d],
        [zero, zero, zero, one],
    ]
    post = jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)
    return robot.replace(q_offset=theta, T_joint_child=post)


class Model:
    """The free-parameter vector <-> DH table map and the weighted pose residuals."""

    def __init__(self, robot, nominal, free, link, sigma_rot, sigma_pos):
        self.robot, self.nominal, self.free, self.link = robot, nominal, free, link
        dtype = nominal.dtype
        self.W = jnp.concatenate([jnp.full((3,), 1.0 / sigma_rot, dtype),
                                  jnp.full((3,), 1.0 / sigma_pos, dtype)])

    def table(self, x):
        return self.nominal.at[self.free].set(x)

    def poses(self, x, q):
        return jaxkin.link_pose(dh_leaves(self.table(x), self.robot), q, self.link)

    def residuals_and_jacobian(self, x, q, T_measured):
        """Weighted residuals and their Gauss-Newton Jacobian.

        Perturbing parameter j moves each pose by the body twist xi_j = vee(T^-1 dT/dx_j), and
        the residual log(exp(-xi_j dx_j) exp(r)) by -Jl^-1(r) xi_j dx_j, with Jl the left
        Jacobian of SE(3); at the noise level (r ~ 1e-4) Jl = I to within 1e-4, so -xi_j is
        used, the usual linearisation in calibration. `jax.jacfwd` of the poses alone compiles
        several times faster than that of the log residuals.
        """
        T, dT = self.poses(x, q), jax.jacfwd(self.poses)(x, q)  # (N, 4, 4), (N, 4, 4, P)
        X = jnp.einsum("nji,njkp->nikp", T[:, :3, :3], dT[:, :3, :, :])  # R^T dR | R^T dp
        xi = jnp.stack([X[:, 2, 1], X[:, 0, 2], X[:, 1, 0],
                        X[:, 0, 3], X[:, 1, 3], X[:, 2, 3]], axis=1)  # (N, 6, P)
        err = se3.log(se3.compose(se3.inverse(T), T_measured))
        J = -(xi * self.W[:, None]).reshape(-1, x.shape[0])
        return (err * self.W).reshape(-1), J


def levenberg_marquardt(model, x0, q, T_measured, *, iters, damping=1e-3):
    """Plain LM on the stacked residuals; returns x, the final J and the cost per iteration.

    The residuals and their Jacobian (one jitted call) come from JAX; the small normal
    equations are solved on the host in float64.
    """
    r_and_J = jax.jit(lambda x: model.residuals_and_jacobian(x, q, T_measured))
    dtype = model.nominal.dtype  # the robot's dtype (x0 is host float64)

    def evaluate(x):
        r, J = r_and_J(jnp.asarray(x, dtype))
        return np.asarray(r, np.float64), np.asarray(J, np.float64)

    x, lam = np.asarray(x0, np.float64), damping
    r, J = evaluate(x)
    costs = [float(r @ r)]
    for _ in range(iters):
        A, g = J.T @ J, J.T @ r
        step = np.linalg.solve(A + lam * np.diag(np.diag(A)), -g)
        r_new, J_new = evaluate(x + step)
        if float(r_new @ r_new) < costs[-1]:
            x, r, J, lam = x + step, r_new, J_new, lam * 0.3
        else:
            lam = lam * 10.0
        costs.append(float(r @ r))
        if abs(costs[-2] - costs[-1]) <= 1e-12 * costs[-1]:
            break
    return x, J, costs


def perturb(rng, nominal, scale_angle, scale_length):
    """Nominal (4, n) table plus Gaussian errors (angles for theta/alpha, lengths for a/d)."""
    scale = np.array([scale_angle, scale_length, scale_angle, scale_length])
    return nominal + scale[:, None] * rng.normal(size=nominal.shape)


def noise_twists(rng, n, sigma_rot, sigma_pos):
    """(n, 6) body-frame noise twists: rotation std sigma_rot, translation std sigma_pos."""
    return np.array([sigma_rot] * 3 + [sigma_pos] * 3) * rng.normal(size=(n, 6))


def position_errors(T, T_ref):
    """RMS and largest position error over a batch of poses."""
    e_pos = np.linalg.norm(np.asarray(T[:, :3, 3] - T_ref[:, :3, 3]), axis=-1)
    return float(np.sqrt(np.mean(e_pos**2))), float(e_pos.max())


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200, help="measured configurations")
    parser.add_argument("--sigma-pos", type=float, default=1e-4, help="position noise (m)")
    parser.add_argument("--sigma-rot", type=float, default=1e-4, help="rotation noise (rad)")
    parser.add_argument("--error-angle", type=float, default=0.01,
                        help="std of the true theta/alpha errors (rad)")
    parser.add_argument("--error-length", type=float, default=0.002,
                        help="std of the true a/d errors (m)")
    parser.add_argument("--iters", type=int, default=20, help="LM iterations at most")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--small", action="store_true", help="40 poses")
    args = parser.parse_args(argv)
    if args.small:
        args.poses = 40
    if args.poses < 5:
        parser.error("--poses: need at least 5 poses (6 residuals each) for 23 parameters")

    dtype = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
    robot = jaxkin.robots.puma560(dtype=dtype)
    link = jaxkin.robots.end_effector(robot)
    n = robot.num_joints
    # The nominal table, as in jaxkin.robots.puma560 (standard DH, all revolute).
    nominal = np.array([
        (0.0,) * 6,
        (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
        (np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0),
        (0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0),
    ])
    rebuilt = dh_leaves(nominal, robot)  # numpy in, numpy-backed leaves out
    if not (np.allclose(rebuilt.T_joint_child, robot.T_joint_child, atol=1e-6)
            and np.allclose(rebuilt.q_offset, robot.q_offset, atol=1e-6)):
        raise RuntimeError("the DH table above no longer matches jaxkin.robots.puma560")

    skip = {g * n + i for g, i in ((GROUPS.index(name), i) for name, i in UNIDENTIFIABLE)}
    free_flat = np.array([k for k in range(4 * n) if k not in skip])
    free = (free_flat // n, free_flat % n)
    names = [f"{GROUPS[g]}_{i + 1}" for g, i in zip(*free, strict=True)]

    rng = np.random.default_rng(args.seed)
    true_table = perturb(rng, nominal, args.error_angle, args.error_length)
    true_table[GROUPS.index("d"), 1] = nominal[GROUPS.index("d"), 1]  # d_2 stays nominal
    # Jitted: run eagerly, FK's many small operations would each compile on first use.
    @jax.jit
    def measure(table, q, xi):
        """FK of the DH table at q, times exp(xi) (xi = 0: exact poses)."""
        T = jaxkin.link_pose(dh_leaves(jnp.asarray(table, dtype), robot), q, link)
        return se3.compose(T, se3.exp(xi))

    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)

    def sample(count):
        return jnp.asarray(lower + rng.uniform(size=(count, n)) * (upper - lower), dtype)

    q = sample(args.poses)
    xi = jnp.asarray(noise_twists(rng, args.poses, args.sigma_rot, args.sigma_pos), dtype)
    T_measured = measure(true_table, q, xi)

    model = Model(robot, jnp.asarray(nominal, dtype), free, link, args.sigma_rot, args.sigma_pos)
    x0 = nominal[free]
    t0 = time.perf_counter()
    x, J, costs = levenberg_marquardt(model, x0, q, T_measured, iters=args.iters)
    seconds = time.perf_counter() - t0

    x_true = true_table[free]
    sv = np.linalg.svd(J, compute_uv=False)
    sigma = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))  # noise limit: covariance (J^T J)^-1
    err, err0 = x - x_true, x0 - x_true
    z = np.abs(err) / sigma

    q_val = sample(500)
    zero = jnp.zeros((500, 6), dtype)
    T_val = measure(true_table, q_val, zero)
    rms0, max0 = position_errors(measure(nominal, q_val, zero), T_val)
    calibrated = nominal.copy()
    calibrated[free] = x
    rms1, max1 = position_errors(measure(calibrated, q_val, zero), T_val)

    print(f"PUMA 560 DH calibration from {args.poses} poses "
          f"(noise {args.sigma_pos * 1e3:.2g} mm, {args.sigma_rot * 1e3:.2g} mrad; "
          f"{str(jnp.dtype(dtype))}, {seconds:.2f} s incl. compile)")
    print(f"LM: cost {costs[0]:.4g} -> {costs[-1]:.4g} in {len(costs) - 1} iterations "
          f"(expected ~ {6 * args.poses - len(names)} at the noise level)")
    print(f"identification Jacobian: {len(names)} parameters, singular values "
          f"{sv.max():.3g} .. {sv.min():.3g} (condition {sv.max() / sv.min():.3g})")
    print(f"{'param':>9} {'nominal':>11} {'true':>11} {'recovered':>11} {'error':>10} "
          f"{'sigma':>9} {'|err|/sigma':>11}")
    for k, name in enumerate(names):
        unit = UNITS[name.split("_")[0]]
        print(f"{name:>9} {x0[k]:11.6f} {x_true[k]:11.6f} {x[k]:11.6f} "
              f"{err[k]:10.2e} {sigma[k]:9.2e} {z[k]:11.2f}  {unit}")
    print("held-out pose error (500 configurations), position RMS / max:")
    print(f"  nominal model     {rms0 * 1e3:8.3f} / {max0 * 1e3:8.3f} mm")
    print(f"  calibrated model  {rms1 * 1e3:8.3f} / {max1 * 1e3:8.3f} mm")

    return {
        "dtype": str(jnp.dtype(dtype)),
        "poses": args.poses,
        "names": names,
        "max_initial_error": float(np.abs(err0).max()),
        "max_abs_error_angle": float(max(abs(e) for e, nm in zip(err, names, strict=True)
                                         if UNITS[nm.split("_")[0]] == "rad")),
        "max_abs_error_length": float(max(abs(e) for e, nm in zip(err, names, strict=True)
                                          if UNITS[nm.split("_")[0]] == "m")),
        "max_error_over_sigma": float(z.max()),
        "final_cost": costs[-1],
        "dof_residual": 6 * args.poses - len(names),
        "condition": float(sv.max() / sv.min()),
        "rms_position_nominal": rms0,
        "rms_position_calibrated": rms1,
        "seconds": seconds,
    }


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
