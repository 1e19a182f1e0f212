"""Moving from the `modern_robotics` package: the book's examples through `jaxkin.mr`, then batched.

`jaxkin.mr` keeps the names, argument order and return conventions of Lynch & Park's
`modern_robotics` library (screw lists as (6, n) matrices with one axis per column, MR's
function names), so porting is an import change:

    import modern_robotics as mr      ->      from jaxkin import mr

This script runs the worked examples from MR's docstrings and the book (chapter 3 exponentials,
Example 4.5 (UR5 forward kinematics), the FKinBody/FKinSpace R-P-helical chain, the
JacobianBody/JacobianSpace 4-joint chain, and IKinBody/IKinSpace when `jaxkin.mr` provides
them) through both libraries side by side and prints the largest difference (float64).

Then it does what the book's library cannot: `thetalist` takes leading batch axes, so 10,000
UR5 configurations go through `mr.FKinSpace` and `mr.JacobianSpace`, and 1,000 targets
through `mr.IKinBody` (guesses 0.05 rad off), in one jitted call each, against a Python loop
over `modern_robotics` (for IK on the first 200, scaled). The last lines show the native jaxkin
route for the same robot (`jaxkin.from_poe` + `jaxkin.link_pose` / `jaxkin.jacobian`), which
is what IK, calibration and the rest of the library take.

Run ``python examples/from_modern_robotics.py`` (``--small`` for 200 configurations, the
IKinBody docstring example only and no batched IK). The `modern_robotics` package is
optional: without it only the jaxkin side runs. CPU only.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin import mr as jmr

try:
    import modern_robotics as mr
except ImportError:  # the comparison needs the package; the jaxkin side runs without it
    mr = None

# ---- The book's examples (MR docstrings; Lynch & Park 2017) --------------------------------

# FKinBody / FKinSpace / IKinBody / IKinSpace docstrings: an R-P-helical chain.
M_RPH = np.array([[-1, 0, 0, 0], [0, 1, 0, 6], [0, 0, -1, 2], [0, 0, 0, 1]], dtype=np.float64)
B_RPH = np.array([[0, 0, -1, 2, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 1, 0, 0, 0.1]]).T
S_RPH = np.array([[0, 0, 1, 4, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, -1, -6, 0, -0.1]]).T
THETA_RPH = np.array([np.pi / 2.0, 3, np.pi])
T_RPH = np.array([[0, 1, 0, -5], [1, 0, 0, 4], [0, 0, -1, 1.6858], [0, 0, 0, 1]], np.float64)
THETA0_RPH = np.array([1.5, 2.5, 3])

# JacobianBody / JacobianSpace docstrings: a 4-joint chain (screw lists used as both).
S_J4 = np.array([[0, 0, 1, 0, 0.2, 0.2], [1, 0, 0, 2, 0, 3], [0, 1, 0, 0, 2, 1],
                 [1, 0, 0, 0.2, 0.3, 0.4]]).T
THETA_J4 = np.array([0.2, 1.1, 0.1, 1.2])

# Example 4.5: the UR5 (also jaxkin.robots.ur5).
W1, W2, L1, L2, H1, H2 = 0.109, 0.082, 0.425, 0.392, 0.089, 0.095
S_UR5 = np.array([
    [0, 0, 1, 0, 0, 0],
    [0, 1, 0, -H1, 0, 0],
    [0, 1, 0, -H1, 0, L1],
    [0, 1, 0, -H1, 0, L1 + L2],
    [0, 0, -1, -W1, L1 + L2, 0],
    [0, 1, 0, H2 - H1, 0, L1 + L2],
], dtype=np.float64).T
M_UR5 = np.array([[-1, 0, 0, L1 + L2], [0, 0, 1, W1 + W2], [0, 1, 0, H1 - H2], [0, 0, 0, 1]],
                 dtype=np.float64)
# The book's check: this puts the end effector at p = (0.095, 0.109, 0.988).
THETA_UR5 = np.array([0, -np.pi / 2, 0, 0, np.pi / 2, 0])

# Chapter 3 (MatrixExp6 / MatrixLog6 / Adjoint docstrings).
SE3MAT = np.array([[0, 0, 0, 0], [0, 0, -1.57079632, 2.35619449],
                   [0, 1.57079632, 0, 2.35619449], [0, 0, 0, 0]])
T_CH3 = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]], dtype=np.float64)


def cases():
    """(name, MR call, jaxkin.mr call) for each book example; both calls return arrays."""
    return [
        ("MatrixExp6 (ch. 3)", lambda m: m.MatrixExp6(SE3MAT)),
        ("MatrixLog6 (ch. 3)", lambda m: m.MatrixLog6(T_CH3)),
        ("Adjoint (ch. 3)", lambda m: m.Adjoint(T_CH3)),
        ("FKinBody, R-P-H chain", lambda m: m.FKinBody(M_RPH, B_RPH, THETA_RPH)),
        ("FKinSpace, R-P-H chain", lambda m: m.FKinSpace(M_RPH, S_RPH, THETA_RPH)),
        ("FKinSpace, UR5 (Ex. 4.5)", lambda m: m.FKinSpace(M_UR5, S_UR5, THETA_UR5)),
        ("JacobianBody, 4 joints", lambda m: m.JacobianBody(S_J4, THETA_J4)),
        ("JacobianSpace, 4 joints", lambda m: m.JacobianSpace(S_J4, THETA_J4)),
    ]


def compare_examples():
    """Run every case through jaxkin.mr (and MR if installed); returns {name: max |diff|}."""
    diffs = {}
    for name, call in cases():
        # Jitted: eagerly, each of the many small operations inside would compile on its own.
        ours = np.asarray(jax.jit(lambda call=call: call(jmr))())
        if mr is None:
            print(f"  {name:28} jaxkin.mr only: shape {ours.shape}")
            continue
        diffs[name] = float(np.abs(ours - np.asarray(call(mr), np.float64)).max())
        print(f"  {name:28} max |jaxkin.mr - modern_robotics| = {diffs[name]:.2e}")
    return diffs


def compare_ik(names=("IKinBody", "IKinSpace")):
    """IKinBody / IKinSpace on the docstring example, if jaxkin.mr has them."""
    out = {}
    for name, screws in (("IKinBody", B_RPH), ("IKinSpace", S_RPH)):
        if name not in names:
            continue
        if not hasattr(jmr, name):
            print(f"  {name:28} not in this version of jaxkin.mr (skipped)")
            continue
        solve = jax.jit(getattr(jmr, name), static_argnums=(4, 5))
        theta, ok = solve(screws, M_RPH, T_RPH, THETA0_RPH, 0.01, 0.001)
        theta = np.asarray(theta)
        fk_name = "FKinBody" if name == "IKinBody" else "FKinSpace"
        T = np.asarray(getattr(jmr, fk_name)(M_RPH, screws, theta))
        err_pos = float(np.linalg.norm(T[:3, 3] - T_RPH[:3, 3]))
        line = f"  {name:28} success {bool(ok)}, |p - p_d| = {err_pos:.1e}"
        record = {"success": bool(ok), "position_error": err_pos, "theta": theta}
        if mr is not None:
            theta_mr, ok_mr = getattr(mr, name)(screws, M_RPH, T_RPH, THETA0_RPH, 0.01, 0.001)
            record["max_theta_diff"] = float(np.abs(theta - theta_mr).max())
            record["mr_success"] = bool(ok_mr)
            T_mr = np.asarray(getattr(mr, fk_name)(M_RPH, screws, theta_mr))
            record["mr_position_error"] = float(np.linalg.norm(T_mr[:3, 3] - T_RPH[:3, 3]))
            line += f"; MR success {bool(ok_mr)}, max |theta - theta_MR| = " \
                    f"{record['max_theta_diff']:.1e}"
        print(line)
        out[name] = record
    return out


def timed(fn, *args, repeat=1):
    """(result, best seconds over `repeat` calls), blocking until JAX results are ready."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return out, best


def batched(n, seed, ik=True):
    """N UR5 configurations: one jitted jaxkin.mr call vs a Python loop over modern_robotics."""
    rng = np.random.default_rng(seed)
    thetas = rng.uniform(-np.pi, np.pi, size=(n, 6))
    fk = jax.jit(lambda th: jmr.FKinSpace(M_UR5, S_UR5, th))
    jac = jax.jit(lambda th: jmr.JacobianSpace(S_UR5, th))
    th = jnp.asarray(thetas)
    figures = {"n": n}
    for label, f in (("FKinSpace", fk), ("JacobianSpace", jac)):
        _, first = timed(f, th)  # compile + first run
        out, t_jax = timed(f, th, repeat=5)
        figures[f"{label}_jaxkin_s"] = t_jax
        figures[f"{label}_compile_s"] = first - t_jax
        line = (f"  {label:14} jaxkin.mr, (N, 6) in one call: {t_jax * 1e3:8.2f} ms "
                f"({t_jax / n * 1e9:7.0f} ns each; compile {first - t_jax:.2f} s)")
        if mr is not None:
            ref_fn = mr.FKinSpace if label == "FKinSpace" else mr.JacobianSpace
            args = (M_UR5, S_UR5) if label == "FKinSpace" else (S_UR5,)
            t0 = time.perf_counter()
            ref = np.stack([ref_fn(*args, t) for t in thetas])
            t_mr = time.perf_counter() - t0
            figures[f"{label}_mr_s"] = t_mr
            figures[f"{label}_max_diff"] = float(np.abs(np.asarray(out) - ref).max())
            line += (f"\n  {'':14} modern_robotics, Python loop:   {t_mr * 1e3:8.2f} ms "
                     f"({t_mr / n * 1e9:7.0f} ns each) -> {t_mr / t_jax:.0f}x; "
                     f"max |diff| = {figures[f'{label}_max_diff']:.1e}")
        print(line)

    if ik and hasattr(jmr, "IKinBody"):
        ik_figures(figures, thetas, fk(th), rng)

    # The native route: a Robot from the same screws, then the library's own functions.
    robot = jaxkin.from_poe(S_UR5.T, M_UR5, dtype=th.dtype)
    ee = robot.link_names[-1]
    native = jax.jit(lambda q: (jaxkin.link_pose(robot, q, ee),
                                jaxkin.jacobian(robot, q, ee, "space")))
    _, first = timed(native, th)
    (T_native, J_native), t_native = timed(native, th, repeat=5)
    figures["native_seconds"] = t_native
    figures["native_fk_max_diff"] = float(np.abs(np.asarray(T_native - fk(th))).max())
    figures["native_jacobian_max_diff"] = float(np.abs(np.asarray(J_native - jac(th))).max())
    print(f"  jaxkin.from_poe(S.T, M): link_pose and jacobian(\"space\") together "
          f"{t_native * 1e3:.2f} ms (compile {first - t_native:.2f} s); max |diff| vs "
          f"jaxkin.mr {figures['native_fk_max_diff']:.1e} / "
          f"{figures['native_jacobian_max_diff']:.1e}")
    return figures


def ik_figures(figures, thetas, T, rng, n_max=1000, mr_max=200):
    """Batched IKinBody on up to n_max UR5 targets, guesses 0.05 rad off; MR on mr_max."""
    n = min(thetas.shape[0], n_max)
    thetas, T = thetas[:n], T[:n]
    B_UR5 = np.asarray(jmr.Adjoint(np.linalg.inv(M_UR5))) @ S_UR5  # B_i = Ad_{M^-1} S_i
    guess = thetas + 0.05 * rng.standard_normal(thetas.shape)
    ik = jax.jit(lambda T, th0: jmr.IKinBody(B_UR5, M_UR5, T, th0, 1e-6, 1e-6))
    th0 = jnp.asarray(guess)
    _, first = timed(ik, T, th0)
    (sol, ok), t_jax = timed(ik, T, th0, repeat=3)
    sol, ok = np.asarray(sol), np.asarray(ok)
    figures["IKinBody_n"] = n
    figures["IKinBody_success"] = float(ok.mean())
    figures["IKinBody_jaxkin_s"] = t_jax
    line = (f"  {'IKinBody':14} jaxkin.mr, {n} targets in one call: {t_jax * 1e3:8.2f} ms "
            f"({t_jax / n * 1e6:7.1f} us each; compile {first - t_jax:.2f} s); success "
            f"{ok.mean():.1%}")
    if mr is not None:
        k = min(n, mr_max)
        T_host = np.asarray(T)
        t0 = time.perf_counter()
        ref = [mr.IKinBody(B_UR5, M_UR5, T_host[i], guess[i], 1e-6, 1e-6) for i in range(k)]
        t_mr = (time.perf_counter() - t0) / k * n
        diff = np.abs(sol[:k] - np.stack([r[0] for r in ref])).max(axis=-1)
        same = diff < 1e-6
        figures["IKinBody_same_iterate"] = float(same.mean())
        figures["IKinBody_success_agrees"] = bool((ok[:k] == np.array([r[1] for r in ref])).all())
        line += (f"\n  {'':14} modern_robotics, Python loop on {k} (scaled to {n}): "
                 f"{t_mr * 1e3:8.2f} ms -> {t_mr / t_jax:.0f}x; same success flags: "
                 f"{figures['IKinBody_success_agrees']}; same answer (1e-6) on "
                 f"{same.mean():.1%}; median |theta diff| {np.median(diff):.1e}")
        if not same.all():
            line += (f"\n  {'':14} (the others start near a singularity, where rounding sends "
                     f"the two Newton iterations to different solutions)")
    print(line)


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000, help="batched configurations")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--small", action="store_true",
                        help="200 configurations, IKinBody only for the docstring example, "
                             "no batched IK (their compiles dominate)")
    args = parser.parse_args(argv)
    if args.small:
        args.n = 200
    if args.n < 1:
        parser.error("--n must be positive")
    if not jax.config.read("jax_enable_x64"):
        print("note: x64 is off, so jaxkin computes in float32 (differences ~1e-6)")

    print("Book examples, jaxkin.mr vs modern_robotics "
          f"({'not installed: jaxkin side only' if mr is None else 'float64'}):")
    diffs = compare_examples()
    ik = compare_ik(("IKinBody",) if args.small else ("IKinBody", "IKinSpace"))
    print(f"Batched over {args.n} UR5 configurations:")
    figures = batched(args.n, args.seed, ik=not args.small)
    return {"have_modern_robotics": mr is not None, "example_diffs": diffs, "ik": ik,
            **figures}


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
