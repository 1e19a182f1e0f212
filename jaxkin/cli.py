"""The ``jaxkin`` command line: robot info, FK, IK, workspace maps, a demo and a benchmark.

    jaxkin info [ROBOT]                          tree, joints, limits, DOF (Grübler)
    jaxkin fk [ROBOT] [--q Q ...] [--link L]     pose of a link
    jaxkin ik [ROBOT] [--target x y z qw qx qy qz] [--link L]
    jaxkin workspace [ROBOT] [--samples N] [--out map.npz] [--plot map.png]
    jaxkin demo [ROBOT]                          batched FK, Jacobians, manipulability, IK
    jaxkin bench                                 FK / Jacobian / IK throughput on the Panda

ROBOT is a bundled name (``panda`` by default) or a URDF/MJCF (.xml) path. Every command prints a
human-readable summary, or JSON with ``--json``. Errors (unknown robot or link, bad file, wrong
number of joint values, bad quaternion) print one line to stderr and exit with status 2; no
traceback. ``jaxkin ik`` exits with 1 when the solver does not reach the tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (and exit status 2, as argparse does)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


class _CommandError(Exception):
    """A user error found by the command line itself (printed as one line, exit 2)."""


def _load_robot(spec: str):
    from pathlib import Path

    from jaxkin import robots

    if spec.endswith((".urdf", ".xml", ".mjcf", ".mjb")) or Path(spec).is_file():
        from jaxkin.model.mjcf import load_robot_file  # MJCF by extension, else URDF

        return load_robot_file(spec)
    return robots.get(spec)


def _link(robot, link: str | None) -> str:
    from jaxkin import robots

    link = robots.end_effector(robot) if link is None else link
    return robot.link_names[robot.link_index(link)]


def _solve_ik():
    import jaxkin

    solve = getattr(jaxkin, "solve_ik", None)
    if solve is None:
        try:
            from jaxkin.ik import solve_ik as solve
        except ImportError:
            return None
    return solve


def _timed(fn, *args, repeats: int = 5):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return out, first - best, best


def _peak_rss_mb() -> float:
    """Peak resident set size of this process in MB (ru_maxrss is kB on Linux, B on macOS)."""
    try:
        import resource
    except ImportError:  # not on Windows
        return float("nan")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 1e6 if sys.platform == "darwin" else rss / 1e3


def _home(robot):
    """Default configuration: 0 clipped into the limits, the mid-range where 0 is outside."""
    import numpy as np

    lo, hi = np.asarray(robot.lower, np.float64), np.asarray(robot.upper, np.float64)
    q = np.clip(np.zeros(robot.num_joints), lo, hi)
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    return np.where((lo > 0) | (hi < 0), mid, q)


def _ik_target(robot):
    """Default IK target: the mid-range configuration's pose (reachable by construction)."""
    import numpy as np

    lo, hi = np.asarray(robot.lower, np.float64), np.asarray(robot.upper, np.float64)
    return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.3)


def _pose_dict(T) -> dict:
    import jax
    import numpy as np

    from jaxkin.lie import rotations

    quat = np.asarray(jax.jit(rotations.matrix_to_quat)(T[:3, :3]), np.float64)
    T = np.asarray(T, np.float64)
    return {"position": T[:3, 3].tolist(), "quaternion_wxyz": quat.tolist(),
            "matrix": T.tolist()}


def _link_pose(robot, q, link):
    """link_pose of one configuration, jitted (one compile instead of per-op dispatch)."""
    import jax
    import jax.numpy as jnp

    import jaxkin

    fn = jax.jit(jaxkin.link_pose, static_argnames="link")
    return fn(robot, jnp.asarray(q, robot.dtype), link=link)


# ---- info ----------------------------------------------------------------------------------


def info(args) -> dict:
    import numpy as np

    from jaxkin import robots
    from jaxkin.model.joints import JOINT_DOF
    from jaxkin.model.mobility import grubler

    robot = _load_robot(args.robot)
    try:
        ee = robots.end_effector(robot)
    except KeyError:
        ee = None
    lo, hi = np.asarray(robot.lower, np.float64), np.asarray(robot.upper, np.float64)
    joints = []
    for j in robot.joints:
        coords = [{"name": robot.joint_names[k],
                   "lower": float(lo[k]) if np.isfinite(lo[k]) else None,
                   "upper": float(hi[k]) if np.isfinite(hi[k]) else None}
                  for k in j.q_index]
        joints.append({
            "name": j.name, "kind": j.kind, "parent": robot.link_names[j.parent],
            "child": robot.link_names[j.child], "axis": j.axis_code or None,
            "mimic": robot.joint_names[j.mimic] if j.mimic >= 0 else None,
            "coordinates": coords,
        })
    freedoms = [0 if j.mimic >= 0 else JOINT_DOF[j.kind] for j in robot.joints]
    dof = grubler(robot.num_links, freedoms)
    return {
        "robot": robot.name,
        "num_links": robot.num_links,
        "num_joints": len(robot.joints),
        "num_coordinates": robot.num_joints,
        "root": robot.root_link,
        "end_effector": ee,
        "links": list(robot.link_names),
        "link_parent": [robot.link_names[p] if p >= 0 else None for p in robot.link_parent],
        "joints": joints,
        "grubler": {"dof": dof, "m": 6, "N": robot.num_links, "J": len(robot.joints),
                    "sum_f": sum(freedoms)},
    }


def _print_info(r: dict) -> None:
    g = r["grubler"]
    print(f"{r['robot']}: {r['num_links']} links, {r['num_joints']} joints, "
          f"{r['num_coordinates']} coordinates; root {r['root']}, "
          f"end effector {r['end_effector'] or '(none registered)'}")
    print(f"DOF by Grübler: m (N - 1 - J) + sum f = {g['m']} ({g['N']} - 1 - {g['J']}) + "
          f"{g['sum_f']} = {g['dof']}")
    by_child = {j["child"]: j for j in r["joints"]}
    children: dict[str, list[str]] = {}
    for name, parent in zip(r["links"], r["link_parent"], strict=True):
        if parent is not None:
            children.setdefault(parent, []).append(name)

    def limits(j):
        if j["mimic"]:
            return f"mimics {j['mimic']}"
        out = []
        for c in j["coordinates"]:
            lo = "-inf" if c["lower"] is None else f"{c['lower']:.4g}"
            hi = "inf" if c["upper"] is None else f"{c['upper']:.4g}"
            out.append(f"[{lo}, {hi}]")
        return " ".join(out)

    def walk(link: str, prefix: str) -> None:
        kids = children.get(link, [])
        for k, child in enumerate(kids):
            last = k == len(kids) - 1
            j = by_child[child]
            axis = f" {j['axis']}" if j["axis"] else ""
            lim = limits(j)
            print(f"{prefix}{'└─' if last else '├─'} {j['name']} ({j['kind']}{axis})"
                  f"{' ' + lim if lim else ''} -> {child}")
            walk(child, prefix + ("   " if last else "│  "))

    print(r["root"])
    walk(r["root"], "")


# ---- fk / ik -------------------------------------------------------------------------------


def fk(args) -> dict:
    import numpy as np

    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    q = _home(robot) if args.q is None else np.asarray(args.q, np.float64)
    if q.shape != (robot.num_joints,):
        raise _CommandError(
            f"--q: expected {robot.num_joints} joint values for {robot.name} "
            f"({', '.join(robot.joint_names)}), got {q.size}")
    T = _link_pose(robot, q, link)
    return {"robot": robot.name, "link": link, "q": q.tolist(), **_pose_dict(T)}


def _print_pose(r: dict) -> None:
    p, w = r["position"], r["quaternion_wxyz"]
    print(f"  position        {p[0]: .6f} {p[1]: .6f} {p[2]: .6f}  m")
    print(f"  quaternion wxyz {w[0]: .6f} {w[1]: .6f} {w[2]: .6f} {w[3]: .6f}")
    print("  T_world_link =")
    for row in r["matrix"]:
        print("    " + " ".join(f"{v: .6f}" for v in row))


def _print_fk(r: dict) -> None:
    print(f"{r['robot']}: pose of {r['link']} at q = "
          f"[{', '.join(f'{v:.4g}' for v in r['q'])}]")
    _print_pose(r)


def _target_pose(values):
    import numpy as np

    v = np.asarray(values, np.float64)
    if not np.all(np.isfinite(v)):
        raise _CommandError(f"--target: non-finite value in {v.tolist()}")
    quat = v[3:]
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise _CommandError(
            f"--target: the quaternion [qw qx qy qz] must have unit norm, got norm {norm:.6g}")
    w, x, y, z = quat / norm
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, v[:3]
    return T


def ik(args) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    solve = _solve_ik()
    if solve is None:
        raise _CommandError("this jaxkin has no solve_ik (jaxkin.ik is missing)")
    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    if args.target is None:
        T = np.asarray(_link_pose(robot, _ik_target(robot), link), np.float64)
    else:
        T = _target_pose(args.target)
    t0 = time.perf_counter()
    res = solve(robot, jnp.asarray(T, robot.dtype), link, key=jax.random.PRNGKey(args.seed),
                restarts=args.restarts, pos_tol=args.pos_tol, rot_tol=args.rot_tol)
    res = jax.block_until_ready(res)
    seconds = time.perf_counter() - t0
    q = np.asarray(res.q, np.float64)
    T_q = _link_pose(robot, q, link)
    return {
        "robot": robot.name, "link": link, "target": _pose_dict(T),
        "q": q.tolist(), "success": bool(res.success),
        "position_error": float(res.position_error),
        "rotation_error": float(res.rotation_error),
        "iterations": int(res.iterations), "seconds": seconds,
        "pose": _pose_dict(T_q),
    }


def _print_ik(r: dict) -> None:
    p, w = r["target"]["position"], r["target"]["quaternion_wxyz"]
    print(f"{r['robot']}: IK for {r['link']} -> position [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}],"
          f" quaternion wxyz [{w[0]:.4f}, {w[1]:.4f}, {w[2]:.4f}, {w[3]:.4f}]")
    print(f"  {'converged' if r['success'] else 'NOT converged'} in {r['iterations']} "
          f"iterations ({r['seconds']:.2f} s incl. compile): position error "
          f"{r['position_error']:.2e} m, rotation error {r['rotation_error']:.2e} rad")
    print(f"  q = [{', '.join(f'{v:.6f}' for v in r['q'])}]")


# ---- workspace -----------------------------------------------------------------------------


def workspace(args) -> dict:
    from jaxkin import workspace as ws

    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    if args.samples < 1:
        raise _CommandError(f"--samples: expected a positive number, got {args.samples}")
    if args.plot:  # fail before the sampling, not after it
        from jaxkin.plot import require_matplotlib

        require_matplotlib()
    progress = not args.json and sys.stderr.isatty()
    t0 = time.perf_counter()
    rmap = ws.reachability_map(robot, link, samples=args.samples, voxel_size=args.voxel_size,
                               key=args.seed, chunk_size=args.chunk_size, progress=progress)
    t_map = time.perf_counter() - t0
    t_cap = None
    if args.orientations:
        n_dir = max(1, args.orientations // 4)
        R = ws.orientation_set(n_dir, max(1, args.orientations // n_dir))
        t1 = time.perf_counter()
        rmap = ws.capability_index(robot, rmap, R, key=args.seed, progress=progress)
        t_cap = time.perf_counter() - t1
    if args.out:
        rmap.save(args.out)
    if args.plot:
        from jaxkin import plot

        quantity = "capability" if rmap.capability is not None else "counts"
        plot.reachability_slice(rmap, axis=args.plot_axis, quantity=quantity, path=args.plot)
    b = ws.boundary(rmap)
    out = {
        "robot": robot.name, "link": link, "samples": rmap.samples, "seed": args.seed,
        "voxel_size": rmap.voxel_size, "grid_shape": list(rmap.shape),
        "origin": rmap.origin.tolist(),
        "voxels_reached": int(rmap.reachable.sum()),
        "volume_m3": float(rmap.reachable.sum() * rmap.voxel_size**3),
        "outside_grid": rmap.outside,
        "reach_m": rmap.reach, "radial_reach_m": rmap.radial_reach,
        "centre": rmap.centre.tolist(),
        "lower": rmap.lower.tolist(), "upper": rmap.upper.tolist(),
        "boundary_radius_m": {"min": float(b.radius[b.hit].min()),
                              "max": float(b.radius[b.hit].max()),
                              "directions_hit": int(b.hit.sum()),
                              "directions": int(b.hit.size)},
        "manipulability_max": float(rmap.manipulability_max.max()),
        "seconds": t_map, "samples_per_s": rmap.samples / t_map,
        "peak_rss_mb": _peak_rss_mb(),
        "out": args.out, "plot": args.plot,
    }
    if rmap.capability is not None:
        dex = ws.dexterous_workspace(rmap)
        out["capability"] = {
            "orientations": rmap.num_orientations,
            "mean_over_reached": float(rmap.capability[rmap.reachable].mean()),
            "dexterous_voxels": int(dex.sum()),
            "dexterous_radius_m": ws.dexterous_radius(rmap),
            "seconds": t_cap,
        }
    return out


def _print_workspace(r: dict) -> None:
    lo, hi = r["lower"], r["upper"]
    print(f"{r['robot']}: workspace of {r['link']} from {r['samples']:,} samples "
          f"(seed {r['seed']}) in {r['seconds']:.2f} s incl. compile "
          f"({r['samples_per_s']:,.0f} samples/s, peak RSS {r['peak_rss_mb']:.0f} MB)")
    print(f"  grid {r['grid_shape']} voxels of {r['voxel_size']} m: {r['voxels_reached']:,} "
          f"reached ({r['volume_m3']:.3f} m^3), {r['outside_grid']} samples outside")
    print(f"  reach {r['reach_m']:.4f} m from {[round(c, 4) for c in r['centre']]}, "
          f"{r['radial_reach_m']:.4f} m from the first joint axis")
    for d in range(3):
        print(f"  {'xyz'[d]} in [{lo[d]: .4f}, {hi[d]: .4f}] m")
    b = r["boundary_radius_m"]
    print(f"  boundary radius {b['min']:.4f} .. {b['max']:.4f} m over {b['directions_hit']} of "
          f"{b['directions']} directions")
    if "capability" in r:
        c = r["capability"]
        print(f"  capability over {c['orientations']} orientations: mean "
              f"{c['mean_over_reached']:.3f}, {c['dexterous_voxels']} dexterous voxels, "
              f"dexterous radius {c['dexterous_radius_m']:.4f} m ({c['seconds']:.1f} s)")
    if r["out"]:
        print(f"  map written to {r['out']}")
    if r["plot"]:
        print(f"  plot written to {r['plot']}")


# ---- demo ----------------------------------------------------------------------------------


def _ik_batch(robot, link, n: int, seed: int) -> dict | None:
    """Solve n IK problems whose targets are FK poses of random configurations."""
    import jax
    import jax.numpy as jnp

    import jaxkin
    from jaxkin.workspace import sample_configurations

    solve = _solve_ik()
    if solve is None or n < 1:
        return None
    key = jax.random.PRNGKey(seed + 1)
    T = jaxkin.link_pose(robot, sample_configurations(robot, key, n), link)
    fn = jax.jit(lambda r, t, k: solve(r, t, link, key=k))
    res, compile_s, best = _timed(fn, robot, T, jax.random.PRNGKey(seed), repeats=2)
    return {"targets": n, "success_rate": float(jnp.mean(res.success)),
            "median_iterations": float(jnp.median(res.iterations)),
            "solves_per_s": n / best, "seconds": best, "compile_s": compile_s}


def demo(args) -> dict:
    """FK, Jacobians and manipulability over a batch of random configurations."""
    import jax
    import jax.numpy as jnp

    import jaxkin
    from jaxkin import robots
    from jaxkin.kinematics import jacobian as jac
    from jaxkin.kinematics import manipulability as manip

    robot = _load_robot(args.robot)
    link = args.link or robots.end_effector(robot)
    n = args.samples
    key = jax.random.PRNGKey(args.seed)
    lo = jnp.where(jnp.isfinite(robot.lower), robot.lower, -jnp.pi)
    hi = jnp.where(jnp.isfinite(robot.upper), robot.upper, jnp.pi)
    q = jax.random.uniform(key, (n, robot.num_joints), robot.dtype, lo, hi)

    fk_all = jax.jit(jaxkin.forward_kinematics)
    fk_ee = jax.jit(lambda r, q: jaxkin.link_pose(r, q, link))
    jac_ee = jax.jit(lambda r, q: jac.jacobian(r, q, link, "world_aligned"))

    @jax.jit
    def manipulability(r, q):
        J = jac.jacobian(r, q, link, "world_aligned")
        m = manip.measures(J, "linear")
        return m.mu3, manip.singular_values(J)[..., -1]

    X, c_all, t_all = _timed(fk_all, robot, q)
    T, c_ee, t_ee = _timed(fk_ee, robot, q)
    J, c_j, t_j = _timed(jac_ee, robot, q)
    (mu3, smin), c_m, t_m = _timed(manipulability, robot, q)
    reach = jnp.linalg.norm(T[:, :3, 3] - X[:, 0, :3, 3], axis=-1)
    near = float(jnp.mean(smin < args.singular_tol))
    out = {
        "robot": robot.name,
        "link": link,
        "samples": n,
        "device": str(jax.devices()[0]),
        "dtype": str(q.dtype),
        "fk_all_links": {"configs_per_s": n / t_all, "compile_s": c_all},
        "fk_end_effector": {"configs_per_s": n / t_ee, "compile_s": c_ee},
        "jacobian": {"configs_per_s": n / t_j, "compile_s": c_j},
        "manipulability": {"configs_per_s": n / t_m, "compile_s": c_m},
        "reach_m": {"min": float(reach.min()), "max": float(reach.max())},
        "mu3_linear": {"median": float(jnp.median(mu3)), "max": float(mu3.max())},
        "fraction_near_singular": near,
        "singular_tol": args.singular_tol,
    }
    ik_stats = _ik_batch(robot, link, args.ik_samples, args.seed)
    if ik_stats is not None:
        out["ik"] = ik_stats
    return out


def _print_demo(r: dict) -> None:
    print(f"jaxkin demo: {r['robot']} -> {r['link']}, {r['samples']:,} random configurations "
          f"within limits ({r['dtype']} on {r['device']})")
    for key, label in (("fk_all_links", "FK, all links"), ("fk_end_effector", "FK, end effector"),
                       ("jacobian", "Jacobian (world-aligned)"),
                       ("manipulability", "Jacobian + manipulability + SVD")):
        v = r[key]
        print(f"  {label:34s} {v['configs_per_s'] / 1e6:8.2f} M configs/s"
              f"   (compile {v['compile_s']:.2f} s)")
    print(f"  reach from base: {r['reach_m']['min']:.3f} .. {r['reach_m']['max']:.3f} m")
    print(f"  Yoshikawa mu3 (linear): median {r['mu3_linear']['median']:.4f}, "
          f"max {r['mu3_linear']['max']:.4f}")
    print(f"  near singular (sigma_min < {r['singular_tol']}): "
          f"{100 * r['fraction_near_singular']:.2f}% of configurations")
    if "ik" in r:
        v = r["ik"]
        print(f"  IK, {v['targets']:,} reachable random targets: "
              f"{100 * v['success_rate']:.1f}% solved in {v['seconds']:.3f} s "
              f"({v['solves_per_s']:,.0f} solves/s, median {v['median_iterations']:.0f} "
              f"iterations; compile {v['compile_s']:.2f} s)")


# ---- bench ---------------------------------------------------------------------------------


def bench(args) -> dict:
    """FK, Jacobian and IK throughput at one batch size (a short version of benchmarks/)."""
    import jax

    import jaxkin
    from jaxkin.kinematics import jacobian as jac
    from jaxkin.workspace import sample_configurations

    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    n = args.batch
    if n < 1:
        raise _CommandError(f"--batch: expected a positive batch size, got {n}")
    q = sample_configurations(robot, jax.random.PRNGKey(args.seed), n)
    rows = {}
    for name, fn in (
        ("fk_all_links", jax.jit(jaxkin.forward_kinematics)),
        ("fk_end_effector", jax.jit(lambda r, q: jaxkin.link_pose(r, q, link))),
        ("jacobian", jax.jit(lambda r, q: jac.jacobian(r, q, link, "world_aligned"))),
    ):
        _, c, t = _timed(fn, robot, q, repeats=args.repeats)
        rows[name] = {"batch": n, "seconds": t, "per_s": n / t, "compile_s": c}
    ik_stats = _ik_batch(robot, link, args.ik_batch, args.seed)
    if ik_stats is not None:
        rows["ik"] = {"batch": ik_stats["targets"], "seconds": ik_stats["seconds"],
                      "per_s": ik_stats["solves_per_s"], "compile_s": ik_stats["compile_s"],
                      "success_rate": ik_stats["success_rate"]}
    return {"robot": robot.name, "link": link, "device": str(jax.devices()[0]),
            "dtype": str(q.dtype), "results": rows}


def _print_bench(r: dict) -> None:
    print(f"jaxkin bench: {r['robot']} -> {r['link']} ({r['dtype']} on {r['device']}); "
          f"best of repeats, compile excluded")
    for name, v in r["results"].items():
        extra = f", {100 * v['success_rate']:.1f}% solved" if "success_rate" in v else ""
        print(f"  {name:18s} batch {v['batch']:>7,}  {v['seconds'] * 1e3:9.3f} ms  "
              f"{v['per_s']:14,.0f} /s   (compile {v['compile_s']:.2f} s{extra})")


# ---- entry point ---------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxkin", description=__doc__.splitlines()[0],
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     epilog="\n".join(__doc__.splitlines()[2:]))
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("robot", nargs="?", default="panda",
                        help="bundled robot name or URDF path (default: panda)")
    common.add_argument("--json", action="store_true", help="machine-readable output")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("info", parents=[common], help="links, joints, limits and DOF of a robot")

    p = sub.add_parser("fk", parents=[common], help="pose of a link at a configuration")
    p.add_argument("--q", type=float, nargs="+", default=None, metavar="Q",
                   help="joint values in robot.joint_names order (default: 0 within limits)")
    p.add_argument("--link", default=None, help="link (default: the end effector)")

    p = sub.add_parser("ik", parents=[common], help="joint values that reach a pose")
    p.add_argument("--target", type=float, nargs=7, default=None,
                   metavar=("X", "Y", "Z", "QW", "QX", "QY", "QZ"),
                   help="target position (m) and unit quaternion [w x y z] in the world frame "
                        "(default: the pose at the middle of the joint ranges)")
    p.add_argument("--link", default=None, help="link (default: the end effector)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--restarts", type=int, default=8)
    p.add_argument("--pos-tol", type=float, default=1e-6, help="metres")
    p.add_argument("--rot-tol", type=float, default=1e-5, help="radians")

    p = sub.add_parser("workspace", parents=[common],
                       help="reachability map by sampling (optionally capability by IK)")
    p.add_argument("--link", default=None, help="link (default: the end effector)")
    p.add_argument("--samples", type=int, default=200_000)
    p.add_argument("--voxel-size", type=float, default=0.05, help="metres")
    p.add_argument("--chunk-size", type=int, default=65_536)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--orientations", type=int, default=0,
                   help="capability index over about this many orientations (IK; default off)")
    p.add_argument("--out", default=None, help="write the map to this .npz file")
    p.add_argument("--plot", default=None, help="write a heat-map slice to this PNG")
    p.add_argument("--plot-axis", choices=("x", "y", "z"), default="z")

    p = sub.add_parser("demo", parents=[common],
                       help="batched FK, Jacobians, manipulability and IK on a robot")
    p.add_argument("--link", default=None, help="end-effector link (default: the robot's)")
    p.add_argument("--samples", type=int, default=100_000)
    p.add_argument("--ik-samples", type=int, default=1_000, help="IK targets (0: skip IK)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--singular-tol", type=float, default=1e-2)

    p = sub.add_parser("bench", parents=[common], help="FK / Jacobian / IK throughput")
    p.add_argument("--link", default=None, help="link (default: the end effector)")
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--ik-batch", type=int, default=256, help="IK targets (0: skip IK)")
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    return parser


_COMMANDS = {
    "info": (info, _print_info),
    "fk": (fk, _print_fk),
    "ik": (ik, _print_ik),
    "workspace": (workspace, _print_workspace),
    "demo": (demo, _print_demo),
    "bench": (bench, _print_bench),
}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    run, show = _COMMANDS[args.command]
    try:
        result = run(args)
    except (_CommandError, KeyError, ValueError, OSError, ImportError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        msg = " ".join(str(msg).split())  # one line
        print(f"jaxkin {args.command}: error: {msg}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        show(result)
    if args.command == "ik" and not result["success"]:
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
