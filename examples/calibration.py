"""Kinematic calibration with `jaxkin.calibration`: recover a PUMA 560's DH errors.

The "real" robot is the nominal PUMA 560 (`jaxkin.robots.puma560`, standard DH) with every DH
parameter perturbed (theta offsets and twists by ~0.6 deg, lengths by ~2 mm). It is
"measured" at random configurations, each pose corrupted by Gaussian noise (0.1 mm, 0.1 mrad,
a laser tracker's accuracy). The true poses are built here from the perturbed DH table
directly (``dh_leaves``), independently of the calibration module.

The calibration uses the library's API:

* ``calibration.parameter_map(robot, q_offset=True, placement=False, dh=True)``: the theta
  offsets (``joint<i>.q_offset``) and the d, a, alpha of each joint (``joint<i>.dh.*``);
* ``calibration.identifiability`` on the whitened identification Jacobian reports what no
  pose measurement can separate: d_2 and d_3 slide along the same axis (joints 2 and 3 are
  parallel), so only their sum is observable; its `dependent` parameter (d_2) is dropped
  with ``parameter_map(..., exclude=...)``, leaving 23 identifiable parameters;
* ``calibration.calibrate`` runs Levenberg-Marquardt on the whitened residuals
  W log(T_model^-1 T_measured), W = diag(1/sigma_rot, 1/sigma_pos), and returns the
  parameter covariance (J^T J)^-1, the noise limit each recovered value should meet.

Run ``python examples/calibration.py`` (well under a minute; ``--small`` uses 40 poses). It
prints the unidentifiable combination, nominal, true and recovered parameters, their errors
against the predicted sigma, and the pose error of the nominal and calibrated models on fresh
configurations. CPU only.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin import calibration
from jaxkin.lie import se3

GROUPS = ("theta", "a", "alpha", "d")
UNITS = {"theta": "rad", "a": "m", "alpha": "rad", "d": "m"}
# API parameter name suffix -> DH table row.
_API = {"q_offset": "theta", "dh.a": "a", "dh.alpha": "alpha", "dh.d": "d"}


def table_name(api_name: str, joint_names) -> tuple[str, int, int]:
    """('a_2', row, column) of the DH table for an API name such as 'joint2.dh.a'."""
    joint, rest = api_name.split(".", 1)
    i = list(joint_names).index(joint)
    return f"{_API[rest]}_{i + 1}", GROUPS.index(_API[rest]), i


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

    sigma = (args.sigma_rot, args.sigma_pos)
    t0 = time.perf_counter()
    every = calibration.parameter_map(robot, q_offset=True, placement=False, dh=True)
    J_all = calibration.identification_jacobian(every, robot, q, link, sigma=sigma)
    info = calibration.identifiability(J_all, every)
    print(f"{every.size} DH parameters, rank {info.rank}; unidentifiable combinations:")
    for combo in info.combinations:
        print(f"  {combo}")
    params = calibration.parameter_map(robot, q_offset=True, placement=False, dh=True,
                                       exclude=info.dependent)
    result = calibration.calibrate(params, robot, q, T_measured, link, sigma=sigma,
                                   iterations=args.iters)
    seconds = time.perf_counter() - t0
    cells = [table_name(nm, robot.all_joint_names) for nm in params.names]
    names = [c[0] for c in cells]
    free = (np.array([c[1] for c in cells]), np.array([c[2] for c in cells]))
    x0 = nominal[free]
    x_true = true_table[free]
    x = x0 + result.x  # the dh and offset perturbations are exact increments of the table
    costs = result.costs
    sigma_x = result.std
    err, err0 = x - x_true, x0 - x_true
    z = np.abs(err) / sigma_x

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
          f"(expected ~ {result.dof} at the noise level)")
    ident = result.identifiability
    print(f"identification Jacobian: {len(names)} parameters, rank {ident.rank}, condition "
          f"{ident.condition:.3g} (columns scaled); O1 {ident.observability['O1']:.3g}, "
          f"O4 {ident.observability['O4']:.3g}")
    print(f"{'param':>9} {'nominal':>11} {'true':>11} {'recovered':>11} {'error':>10} "
          f"{'sigma':>9} {'|err|/sigma':>11}")
    for k, name in enumerate(names):
        unit = UNITS[name.split("_")[0]]
        print(f"{name:>9} {x0[k]:11.6f} {x_true[k]:11.6f} {x[k]:11.6f} "
              f"{err[k]:10.2e} {sigma_x[k]:9.2e} {z[k]:11.2f}  {unit}")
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
        "final_cost": float(result.cost),
        "dof_residual": result.dof,
        "condition": float(ident.condition),
        "unidentifiable": list(info.combinations),
        "rms_position_nominal": rms0,
        "rms_position_calibrated": rms1,
        "seconds": seconds,
    }


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
