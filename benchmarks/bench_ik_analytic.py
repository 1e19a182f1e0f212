"""Closed-form IK throughput (all solutions per target): jaxkin vs py-opw-kinematics.

What is timed, per batch size B (float32 unless ``--dtype float64``, jitted, compile time
measured apart with `_harness.timeit`; targets are FK poses of uniform random
configurations, numpy seed 0):

* ``ur5``: `jaxkin.ik.closed_form.analytic_ik(jaxkin.robots.ur5(), T)`: 8 solutions, base/tool
  frames of MR Example 4.5's model mapped onto the UR DH solver, joint limits applied;
* ``puma560``: `analytic_ik(jaxkin.robots.puma560(), T)`: 8 solutions (OPW special case);
* ``opw_kr6``: `opw_ik(KUKA_KR6_R700_SIXX, T)`: 8 solutions, no limits;
* ``iiwa14``: `analytic_ik(jaxkin.robots.iiwa14(), T, arm_angle=0.0)`: the 7-DOF SRS closed
  form, 8 solutions at one arm angle per target, joint limits applied;
* peer ``py-opw-kinematics`` (Rust rs-opw-kinematics behind a Python wrapper, float64, on the
  same KR 6 R700 sixx parameters, checked to give the same FK): ``reach`` (all 8 branches,
  plus per-branch margins and Jacobian conditioning it always computes, all cores) and
  ``batch_inverse`` (one solution per pose), B >= 1024 only. Skipped when not installed
  (``pip install py-opw-kinematics``; it needs scipy >= 1.16 for ``RigidTransform``).

Rates are targets per second (``targets_s``; each target yields all its solutions). ``cpu_ms``
is the process CPU time per call (all threads, median), which a loaded machine inflates much
less than the wall time: on an idle machine wall ~ cpu_ms / threads used. Nothing is asserted.
The machine is often shared: the script prints ``os.getloadavg()`` with the table.

Usage::

    python benchmarks/bench_ik_analytic.py            # B = 1, 1024, 65536
    python benchmarks/bench_ik_analytic.py --quick    # fewer repeats, B = 1, 1024
    python benchmarks/bench_ik_analytic.py --dtype float64

`run(quick)` returns the rows as dicts for benchmarks/bench_ik.py.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)  # for _harness when run as a script
sys.path.insert(1, os.path.dirname(_HERE))  # the repo root, when jaxkin is not installed

FULL_BATCHES = (1, 1024, 65536)
QUICK_BATCHES = (1, 1024)
COLUMNS = ["solver", "impl", "B", "dtype", "n_sol", "compile_s", "median_ms", "targets_s",
           "cpu_ms"]  # fmt: skip


def _targets(fk, n: int, lo, hi, dtype):
    import jax.numpy as jnp
    import numpy as np

    q = np.random.default_rng(0).uniform(lo, hi, size=(n, np.size(lo) if np.ndim(lo) else 6))
    return jnp.asarray(np.asarray(fk(jnp.asarray(q))), dtype=dtype)


def _peer_rows(batches, repeats: int) -> list[dict]:
    """py-opw-kinematics on the KR 6 R700 sixx (float64, host code)."""
    try:
        from py_opw_kinematics import KinematicModel, Robot
        from scipy.spatial.transform import RigidTransform
    except ImportError:
        return []
    import numpy as np

    import jaxkin
    from jaxkin.ik.closed_form import KUKA_KR6_R700_SIXX as P

    model = KinematicModel(
        a1=P.a1, a2=P.a2, b=P.b, c1=P.c1, c2=P.c2, c3=P.c3, c4=P.c4,
        offsets=tuple(P.offsets), flip_axes=tuple(s < 0 for s in P.sign_corrections),
    )  # fmt: skip
    robot = Robot(model, degrees=False)
    opw_robot = _opw_robot(P)
    rows = []
    for B in batches:
        if B < 1024:
            continue
        q = np.random.default_rng(0).uniform(-1.5, 1.5, size=(B, 6))
        T = np.asarray(jaxkin.link_pose(opw_robot, q, "flange"), np.float64)
        poses = RigidTransform.from_matrix(T)
        for name, fn in (
            ("reach (8 branches)", lambda p=poses: robot.reach(p, threads=0)),
            ("batch_inverse (1 sol)", lambda p=poses: robot.batch_inverse(p)),
        ):
            fn()
            med, cpu = _wall_and_cpu(fn, repeats)
            rows.append({"solver": "opw_kr6", "impl": f"py-opw-kinematics {name}", "B": B,
                         "dtype": "float64", "n_sol": 8 if "reach" in name else 1,
                         "compile_s": None, "median_ms": med * 1e3, "targets_s": B / med,
                         "cpu_ms": cpu * 1e3})  # fmt: skip
    return rows


def _wall_and_cpu(fn, repeats: int) -> tuple[float, float]:
    """Median wall and process-CPU seconds per call of `fn` (which must block)."""
    import numpy as np

    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def _opw_robot(P):
    """The OPW arm of `P` as a RobotBuilder chain (as in tests/test_ik_analytic.py)."""
    import numpy as np

    import jaxkin

    def tr(x=0.0, y=0.0, z=0.0):
        T = np.eye(4)
        T[:3, 3] = (x, y, z)
        return T

    axes = [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]
    origins = [tr(), tr(P.a1, P.b, P.c1), tr(z=P.c2), tr(P.a2, 0, P.c3), tr(), tr()]
    b = jaxkin.RobotBuilder("opw", root="base")
    parent = "base"
    for i in range(6):
        s = P.sign_corrections[i]
        b.add_joint(f"j{i + 1}", "revolute", parent, f"l{i + 1}", origin=origins[i],
                    axis=np.asarray(axes[i], float) * s, offset=-P.offsets[i] * s)  # fmt: skip
        parent = f"l{i + 1}"
    b.add_joint("flange", "fixed", parent, "flange", origin=tr(z=P.c4))
    return b.build()


def run(quick: bool = False, batches=None, dtype: str = "float32") -> list[dict]:
    """Benchmark rows (dicts with `COLUMNS`) for UR5, PUMA 560, the KR 6 R700 sixx and the
    iiwa 14 (SRS, one arm angle)."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from _harness import timeit

    import jaxkin
    from jaxkin.ik import closed_form as A

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    dt = jnp.dtype(dtype)
    batches = batches or (QUICK_BATCHES if quick else FULL_BATCHES)
    repeats = 5 if quick else 20
    rows = []
    ur5, puma, iiwa = jaxkin.robots.ur5(), jaxkin.robots.puma560(), jaxkin.robots.iiwa14()
    opw = _opw_robot(A.KUKA_KR6_R700_SIXX)
    cases = [
        ("ur5", lambda T: A.analytic_ik(ur5, T),
         jax.jit(lambda q: jaxkin.link_pose(ur5, q, "ee")), ur5),
        ("puma560", lambda T: A.analytic_ik(puma, T),
         jax.jit(lambda q: jaxkin.link_pose(puma, q, "link6")), puma),
        ("opw_kr6", lambda T: A.opw_ik(A.KUKA_KR6_R700_SIXX, T),
         jax.jit(lambda q: jaxkin.link_pose(opw, q, "flange")), None),
        ("iiwa14", lambda T: A.analytic_ik(iiwa, T, arm_angle=0.0),
         jax.jit(lambda q: jaxkin.link_pose(iiwa, q, "iiwa_link_7")), iiwa),
    ]  # fmt: skip
    for name, solve, fk, robot in cases:
        if robot is not None:
            lo = np.maximum(np.asarray(robot.lower), -np.pi)
            hi = np.minimum(np.asarray(robot.upper), np.pi)
        else:
            lo, hi = -1.5, 1.5
        for B in batches:
            T = _targets(fk, B, lo, hi, dt)
            stats = timeit(solve, T, repeats=repeats, warmup=2)
            jitted = jax.jit(solve)
            sol = jax.block_until_ready(jitted(T))
            _, cpu = _wall_and_cpu(lambda f=jitted, T=T: jax.block_until_ready(f(T)), repeats)
            rows.append({
                "solver": name, "impl": "jaxkin", "B": B, "dtype": dtype,
                "n_sol": int(sol.q.shape[-2]), "compile_s": stats["compile_s"],
                "median_ms": stats["median_s"] * 1e3, "targets_s": B / stats["median_s"],
                "cpu_ms": cpu * 1e3, "valid_frac": float(np.mean(np.asarray(sol.valid))),
            })  # fmt: skip
    rows += _peer_rows(batches, repeats)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="B = 1, 1024; 5 repeats")
    p.add_argument("--batches", default=None, help="comma-separated batch sizes")
    p.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    args = p.parse_args()
    batches = tuple(int(b) for b in args.batches.split(",")) if args.batches else None
    from _harness import print_header, print_table

    print_header(
        "Closed-form IK, all solutions per target (jaxkin.ik.closed_form)",
        {"loadavg": " ".join(f"{x:.2f}" for x in os.getloadavg())},
    )
    rows = run(args.quick, batches, args.dtype)
    print_table(rows, COLUMNS + ["valid_frac"])
    print(f"\nloadavg after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
