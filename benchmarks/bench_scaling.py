"""How jaxkin's cost grows: batch size, number of joints, devices; compile time, memory, float32.

Sections (each prints a Markdown table; the plot has one panel per growth axis):

* ``batch``: FK of all links and the end-effector Jacobian (space frame) of the Panda, and
  `jaxkin.solve_ik` (LM, 2 restarts; smaller batches) for B = 1 ... 1,000,000. Expected: a
  flat dispatch floor (tens of microseconds) for small B, then linear in B.
* ``joints``: generated serial chains of 6 ... 100 revolute joints and trees of 50 ... 200
  links (4 branches), B = 1024, with both FK traversals (`jaxkin.kinematics.fk.TRAVERSALS`):
  compile time and run time. The unrolled loop's compile time grows linearly with the joints
  (one straight-line program); the level scan's stays flat; its run time is that of
  D levels x W lanes, with the scan's per-level overhead.
* ``compile``: jit compile time (trace + lower + XLA) of FK, Jacobian and solve_ik for the
  Panda and the synthetic 31-DOF humanoid of robots_for_bench.
* ``devices``: the same FK on 1, 2 and 4 forced host devices
  (``--xla_force_host_platform_device_count``), the batch sharded with `jaxkin.shard_batch`,
  one subprocess per device count. On a 2-core machine 4 devices cannot beat 2 cores; a
  single device already uses both cores (XLA's intra-op threads) on large batches.
* ``memory``: FK of all links at B = 1,000,000 in float32: XLA's compiled memory analysis
  (arguments, outputs, temporaries) and the peak RSS growth of a fresh subprocess, against the
  output size B x links x 16 x 4 bytes.
* ``accuracy``: FK in float32 vs float64 per bundled robot (4096 configurations within the
  limits): max position error (m) and rotation error (rad, angle of R32^T R64); and
  solve_ik in float32, its result checked in float64.

Usage::

    python benchmarks/bench_scaling.py --quick            # about two minutes
    python benchmarks/bench_scaling.py --plot scaling.png --out scaling.json
    python benchmarks/bench_scaling.py --sections batch,memory

Nothing is asserted. Timings are medians (`_harness.timeit`), compile time excluded and
reported apart; the load average is printed, since on a shared machine it moves the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)
sys.path.insert(1, os.path.dirname(_HERE))

SECTIONS = ("batch", "joints", "compile", "devices", "memory", "accuracy")


def _parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="smaller sizes, fewer repeats")
    p.add_argument("--sections", default=",".join(SECTIONS), help="comma-separated subset")
    p.add_argument("--plot", default="bench_scaling.png", help="PNG path ('' for none)")
    p.add_argument("--out", default="", help="write all rows as JSON here")
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--_child", default="", help=argparse.SUPPRESS)
    return p.parse_args(argv)


# ---- generated robots ------------------------------------------------------------------------


def serial_chain(n: int, seed: int = 0):
    """n revolute joints, axes cycling z, y, x, random offsets up to 20 cm."""
    import numpy as np

    from jaxkin.model.robot import RobotBuilder

    rng = np.random.default_rng(seed)
    b = RobotBuilder(f"chain{n}", root="l0")
    for i in range(n):
        T = np.eye(4)
        T[:3, 3] = rng.uniform(-0.2, 0.2, 3)
        b.add_joint(f"j{i}", "revolute", f"l{i}", f"l{i + 1}", origin=T,
                    axis=np.eye(3)[(2 - i) % 3], lower=-np.pi, upper=np.pi)
    return b.build()


def tree(n_links: int, branches: int = 4, seed: int = 0):
    """`branches` serial branches from the root, n_links links in all (revolute z joints)."""
    import numpy as np

    from jaxkin.model.robot import RobotBuilder

    rng = np.random.default_rng(seed)
    b = RobotBuilder(f"tree{n_links}", root="l0")
    for i in range(1, n_links):
        parent = 0 if i <= branches else i - branches
        T = np.eye(4)
        T[:3, 3] = rng.uniform(-0.2, 0.2, 3)
        b.add_joint(f"j{i}", "revolute", f"l{parent}", f"l{i}", origin=T, axis=(0, 0, 1),
                    lower=-np.pi, upper=np.pi)
    return b.build()


def _q(robot, B: int, dtype, seed: int = 0):
    """B configurations uniform within the limits ([-pi, pi] where unbounded), numpy seed."""
    import jax.numpy as jnp
    import numpy as np

    lo, hi = np.asarray(robot.lower, np.float64), np.asarray(robot.upper, np.float64)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.uniform(lo, hi, size=(B, robot.num_joints)), dtype)


# ---- sections --------------------------------------------------------------------------------


def section_batch(args) -> list[dict]:
    import jax
    import jax.numpy as jnp
    from _harness import print_table, timeit

    import jaxkin

    robot = jaxkin.robots.panda()
    ee = jaxkin.robots.end_effector("panda")
    batches = (1, 10, 100, 1000, 10_000, 100_000) if args.quick else \
        (1, 10, 100, 1000, 10_000, 100_000, 1_000_000)
    ik_batches = (1, 10, 100, 1000) if args.quick else (1, 10, 100, 1000, 10_000)
    ops = {
        "fk (all links)": lambda q: jaxkin.forward_kinematics(robot, q),
        "jacobian (ee)": lambda q: jaxkin.jacobian(robot, q, ee),
    }
    rows = []
    for op, fn in ops.items():
        for B in batches:
            q = jax.device_put(_q(robot, B, jnp.float32))
            s = timeit(fn, q, repeats=max(3, args.repeats if B <= 10_000 else 3), warmup=1)
            rows.append({"op": op, "B": B, "ms": s["median_s"] * 1e3,
                         "ns/config": s["median_s"] / B * 1e9, "compile_s": s["compile_s"]})
    targets_q = _q(robot, max(ik_batches), jnp.float32, seed=1)
    for B in ik_batches:
        T = jax.device_put(jaxkin.link_pose(robot, targets_q[:B], ee))

        def ik(T):
            r = jaxkin.solve_ik(robot, T, ee, key=jax.random.PRNGKey(0), restarts=2)
            return r.q, r.success

        s = timeit(ik, T, repeats=3, warmup=1)
        rows.append({"op": "solve_ik (lm, 2 restarts)", "B": B, "ms": s["median_s"] * 1e3,
                     "ns/config": s["median_s"] / B * 1e9, "compile_s": s["compile_s"]})
    print("\n## Time vs batch size (Panda, float32)\n")
    print_table(rows, ["op", "B", "ms", "ns/config", "compile_s"])
    return rows


def section_joints(args) -> list[dict]:
    import jax
    import jax.numpy as jnp
    from _harness import print_table, timeit

    import jaxkin
    from jaxkin.kinematics import fk as fk_module

    B = 256 if args.quick else 1024
    chains = (6, 30, 100) if args.quick else (6, 12, 24, 48, 72, 100)
    trees = (200,) if args.quick else (50, 100, 200)
    robots = [serial_chain(n) for n in chains] + [tree(n) for n in trees]
    rows = []
    for robot in robots:
        q = jax.device_put(_q(robot, B, jnp.float32))
        ee = robot.link_names[-1]
        auto = fk_module._choose_traversal(robot, list(range(robot.num_links)), "auto")
        for path in ("unrolled", "levels"):
            row = {"robot": robot.name, "joints": robot.num_joints, "links": robot.num_links,
                   "traversal": path + (" (auto)" if path == auto else "")}
            for op, fn in (("fk", lambda q, p=path, r=robot: jaxkin.forward_kinematics(
                               r, q, traversal=p)),
                           ("jac", lambda q, p=path, r=robot, e=ee: jaxkin.jacobian(
                               r, q, e, traversal=p))):
                s = timeit(fn, q, repeats=args.repeats, warmup=1)
                row[f"{op}_compile_s"] = s["compile_s"]
                row[f"{op}_ms"] = s["median_s"] * 1e3
            rows.append(row)
            print(f"  {row}", flush=True)
    print(f"\n## Compile and run time vs joints (B = {B}, float32; "
          f"auto switches at {fk_module.LEVELS_MIN_JOINTS} moving joints)\n")
    print_table(rows, ["robot", "joints", "links", "traversal", "fk_compile_s", "fk_ms",
                       "jac_compile_s", "jac_ms"])
    return rows


def section_compile(args) -> list[dict]:
    import jax
    import jax.numpy as jnp
    from _harness import _fresh_jit, print_table
    from robots_for_bench import humanoid_urdf

    import jaxkin

    rows = []
    for name, robot, ee in (("panda", jaxkin.robots.panda(), "panda_hand_tcp"),
                            ("humanoid (31 DOF)", jaxkin.load_urdf(humanoid_urdf()),
                             "left_palm")):
        q = _q(robot, 1024, jnp.float32)
        T = jaxkin.link_pose(robot, q[:64], ee)
        ops = [("fk", lambda q, r=robot: jaxkin.forward_kinematics(r, q), q),
               ("jacobian", lambda q, r=robot, e=ee: jaxkin.jacobian(r, q, e), q)]
        ops.append(("solve_ik", lambda T, r=robot, e=ee: jaxkin.solve_ik(
            r, T, e, key=jax.random.PRNGKey(0)).q, T))
        for op, fn, x in ops:
            t0 = time.perf_counter()
            _fresh_jit(fn).lower(x).compile()
            rows.append({"robot": name, "op": op, "compile_s": time.perf_counter() - t0})
    print("\n## jit compile time (trace + lower + compile, float32)\n")
    print_table(rows, ["robot", "op", "compile_s"])
    return rows


_DEVICE_CHILD = r"""
import json, sys, time
sys.path.insert(0, {here!r}); sys.path.insert(1, {root!r})
import jax, jax.numpy as jnp
import jaxkin
from jaxkin import distributed
from _harness import timeit
import numpy as np
robot = jaxkin.robots.panda()
ee = jaxkin.robots.end_effector("panda")
mesh = distributed.batch_mesh()
out = []
for B in {batches}:
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (B, robot.num_joints))
    q = distributed.shard_batch(jnp.asarray(q, jnp.float32), mesh)
    for op, fn in (("fk (all links)", lambda q: jaxkin.forward_kinematics(robot, q)),
                   ("jacobian (ee)", lambda q: jaxkin.jacobian(robot, q, ee))):
        s = timeit(fn, q, repeats={repeats}, warmup=1)
        out.append({{"op": op, "B": B, "devices": jax.device_count(),
                     "ms": s["median_s"] * 1e3}})
print("JSON " + json.dumps(out))
"""


def section_devices(args) -> list[dict]:
    from _harness import print_table

    batches = (4096, 65536) if args.quick else (4096, 65536, 262144)
    rows = []
    for n in (1, 2, 4):
        env = dict(os.environ)
        env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + \
            f" --xla_force_host_platform_device_count={n}"
        env["JAX_PLATFORMS"] = "cpu"
        code = _DEVICE_CHILD.format(here=_HERE, root=os.path.dirname(_HERE),
                                    batches=batches, repeats=args.repeats)
        proc = subprocess.run([sys.executable, "-c", code], env=env, text=True,
                              capture_output=True, timeout=1800)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("JSON ")]
        if not lines:
            print(f"devices={n} failed:\n{proc.stderr[-2000:]}")
            continue
        rows += json.loads(lines[-1][5:])
    base = {(r["op"], r["B"]): r["ms"] for r in rows if r["devices"] == 1}
    for r in rows:
        r["speedup"] = base.get((r["op"], r["B"]), float("nan")) / r["ms"]
    rows.sort(key=lambda r: (r["op"], r["B"], r["devices"]))
    print(f"\n## Time vs devices (Panda, float32, forced host devices on {os.cpu_count()} "
          "CPUs)\n")
    print_table(rows, ["op", "B", "devices", "ms", "speedup"])
    return rows


_MEMORY_CHILD = r"""
import json, resource, sys
sys.path.insert(0, {here!r}); sys.path.insert(1, {root!r})
import jax, jax.numpy as jnp, numpy as np
import jaxkin
from robots_for_bench import humanoid_urdf
robot = {robot}
B = {B}
q = jax.device_put(jnp.zeros((B, robot.num_joints), jnp.float32))
fn = jax.jit(lambda q: jaxkin.forward_kinematics(robot, q))
c = fn.lower(q).compile()
m = c.memory_analysis()
# Peak RSS growth over the first call (compilation done): output, temporaries, allocator.
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
T = jax.block_until_ready(c(q))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print("JSON " + json.dumps({{
    "robot": robot.name, "links": robot.num_links, "B": B,
    "output_MB": T.nbytes / 1e6,
    "xla_argument_MB": m.argument_size_in_bytes / 1e6,
    "xla_output_MB": m.output_size_in_bytes / 1e6,
    "xla_temp_MB": m.temp_size_in_bytes / 1e6,
    "rss_growth_MB": (peak - base) / 1e6,
}}))
"""


def section_memory(args) -> list[dict]:
    from _harness import print_table

    B = 100_000 if args.quick else 1_000_000
    rows = []
    for robot in ("jaxkin.robots.panda()", "jaxkin.load_urdf(humanoid_urdf())"):
        code = _MEMORY_CHILD.format(here=_HERE, root=os.path.dirname(_HERE), robot=robot, B=B)
        proc = subprocess.run([sys.executable, "-c", code], text=True, capture_output=True,
                              timeout=1800)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("JSON ")]
        if not lines:
            print(f"memory child failed:\n{proc.stderr[-2000:]}")
            continue
        r = json.loads(lines[-1][5:])
        r["(out+temp)/out"] = (r["xla_output_MB"] + r["xla_temp_MB"]) / r["output_MB"]
        r["rss/out"] = r["rss_growth_MB"] / r["output_MB"]
        rows.append(r)
    print(f"\n## Peak memory of FK (all links, float32, B = {B:,})\n")
    print_table(rows, ["robot", "links", "B", "output_MB", "xla_output_MB", "xla_temp_MB",
                       "(out+temp)/out", "rss_growth_MB", "rss/out"])
    return rows


def section_accuracy(args) -> list[dict]:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from _harness import print_table

    import jaxkin

    jax.config.update("jax_enable_x64", True)
    N = 512 if args.quick else 4096
    rows = []
    for name in jaxkin.robots.list_robots():
        robot = jaxkin.robots.get(name)
        q64 = _q(robot, N, jnp.float64, seed=2)
        T64 = np.asarray(jax.jit(jaxkin.forward_kinematics)(robot, q64))
        T32 = np.asarray(jax.jit(jaxkin.forward_kinematics)(robot, q64.astype(jnp.float32)),
                         np.float64)
        pos = np.linalg.norm(T32[..., :3, 3] - T64[..., :3, 3], axis=-1)
        Rrel = np.einsum("...ji,...jk->...ik", T32[..., :3, :3], T64[..., :3, :3])
        cos = np.clip((np.trace(Rrel, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
        sin = np.linalg.norm(Rrel - np.swapaxes(Rrel, -1, -2), axis=(-2, -1)) / (2 * np.sqrt(2))
        ang = np.arctan2(sin, cos)
        reach = np.max(np.linalg.norm(T64[..., :3, 3], axis=-1))
        rows.append({"robot": name, "links": robot.num_links, "reach_m": reach,
                     "fk_pos_err_max_m": pos.max(), "fk_pos_err_median_m": np.median(pos),
                     "fk_rot_err_max_rad": ang.max()})
    ik_rows = []
    for name in ("panda", "ur5"):
        robot = jaxkin.robots.get(name)
        ee = jaxkin.robots.end_effector(name)
        M = 64 if args.quick else 256
        q = _q(robot, M, jnp.float64, seed=3)
        T = jaxkin.link_pose(robot, q, ee)
        for dtype in (jnp.float64, jnp.float32):
            robot_d = robot.astype(dtype)
            r = jax.jit(lambda T, rb=robot_d, e=ee: jaxkin.solve_ik(
                rb, T, e, key=jax.random.PRNGKey(0)))(T.astype(dtype))
            # Errors of the returned q, evaluated in float64.
            Tq = np.asarray(jaxkin.link_pose(robot, jnp.asarray(r.q, jnp.float64), ee))
            pos = np.linalg.norm(Tq[..., :3, 3] - np.asarray(T)[..., :3, 3], axis=-1)
            ok = np.asarray(r.success)
            ik_rows.append({"robot": name, "dtype": jnp.dtype(dtype).name,
                            "success": ok.mean(),
                            "pos_err_max_m (successes)": pos[ok].max() if ok.any() else None,
                            "reported_pos_err_max": float(np.max(np.asarray(
                                r.position_error)[ok])) if ok.any() else None})
    print(f"\n## float32 vs float64 FK error ({N} configurations within the limits)\n")
    print_table(rows, ["robot", "links", "reach_m", "fk_pos_err_max_m", "fk_pos_err_median_m",
                       "fk_rot_err_max_rad"])
    if ik_rows:
        print("\n## solve_ik in float32 vs float64 (default tolerances), checked in float64\n")
        print_table(ik_rows, ["robot", "dtype", "success", "pos_err_max_m (successes)",
                              "reported_pos_err_max"])
    return rows + ik_rows


# ---- plot ------------------------------------------------------------------------------------


def plot(results: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    ax = axes[0]
    for op in sorted({r["op"] for r in results.get("batch", [])}):
        rs = [r for r in results["batch"] if r["op"] == op]
        ax.loglog([r["B"] for r in rs], [r["ms"] for r in rs], "o-", label=op)
    if results.get("batch"):
        Bs = sorted({r["B"] for r in results["batch"]})
        ref = [r for r in results["batch"] if r["op"].startswith("fk")][-1]
        ax.loglog(Bs, [ref["ms"] * b / ref["B"] for b in Bs], "k:", lw=1, label="linear")
    ax.set(xlabel="batch size B", ylabel="ms per call", title="Panda: time vs batch")
    ax.legend(fontsize=8)

    ax = axes[1]
    for kind, marker in (("chain", "o"), ("tree", "s")):
        for traversal, ls in (("unrolled", "-"), ("levels", "--")):
            rs = [r for r in results.get("joints", [])
                  if r["robot"].startswith(kind) and r["traversal"].startswith(traversal)]
            if rs:
                ax.plot([r["joints"] for r in rs], [r["fk_compile_s"] for r in rs],
                        marker + ls, label=f"{kind} {traversal}: FK compile s")
                ax.plot([r["joints"] for r in rs], [r["fk_ms"] / 10 for r in rs],
                        marker + ls, alpha=0.5, label=f"{kind} {traversal}: FK run (10 ms)")
    ax.set(xlabel="joints", ylabel="compile s  |  run time / 10 ms",
           title="FK vs joints (B = 1024)")
    ax.legend(fontsize=7)

    ax = axes[2]
    for key in sorted({(r["op"], r["B"]) for r in results.get("devices", [])}):
        rs = [r for r in results["devices"] if (r["op"], r["B"]) == key]
        ax.plot([r["devices"] for r in rs], [r["ms"] for r in rs], "o-",
                label=f"{key[0]}, B={key[1]:,}")
    ax.set(xlabel="forced host devices", ylabel="ms per call", xticks=[1, 2, 4],
           title=f"time vs devices ({os.cpu_count()} CPUs)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"\nplot written to {path}")


def main(argv=None) -> dict:
    args = _parse(argv)
    chosen = [s.strip() for s in args.sections.split(",") if s.strip()]
    for s in chosen:
        if s not in SECTIONS:
            raise SystemExit(f"--sections: unknown section {s!r}; choose from {SECTIONS}")
    from _harness import print_header
    from robots_for_bench import cpu_model, load_average

    print_header("jaxkin scaling benchmark" + (" (quick)" if args.quick else ""),
                 {"cpu": cpu_model(), "load average (start)": load_average()})
    results: dict = {}
    for s in chosen:
        t0 = time.perf_counter()
        results[s] = globals()[f"section_{s}"](args)
        print(f"({s}: {time.perf_counter() - t0:.0f} s, load {load_average()})", flush=True)
    if args.plot:
        plot(results, args.plot)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1, default=float)
    return results


if __name__ == "__main__":
    main()
