"""The jaxkin command line: robot info, FK, IK, workspace maps, a demo and a benchmark.

  jaxkin info [ROBOT]                          tree, joints, limits, DOF (Grübler)
  jaxkin fk [ROBOT] [--q Q ...] [--link L]     pose of a link
  jaxkin ik [ROBOT] [--target X Y Z QW QX QY QZ] [--link L]
  jaxkin workspace [ROBOT] [--samples N] [--out map.npz] [--plot map.png]
  jaxkin demo [ROBOT]                          batched FK, Jacobians, manipulability, IK
  jaxkin bench [ROBOT] [--batch N ...]         FK / Jacobian / IK throughput
  jaxkin view [ROBOT] [--port P] [--host H]    3D viewer in the browser: sliders, IK gizmo

ROBOT is a bundled name (panda by default; see jaxkin info --list) or a URDF/MJCF path. Every
command prints a human-readable summary, or JSON with --json (errors too). Errors (unknown
robot or link, bad file, wrong number of joint values, bad quaternion, unwritable output
path) print one line and exit with status 2; jaxkin ik exits with 1 when the solver does not
reach the tolerance.

Compiled programs are kept in a per-user cache directory (jaxkin.enable_compilation_cache), so
only the first run of a command on a machine compiles; --no-cache or JAXKIN_NO_CACHE=1 turn
this off. Long steps show progress on stderr when it is a terminal (--quiet: never,
--progress: always).
"""

# Nothing heavy is imported at module level: parsing, --help and --version must not wait for
# JAX. Each command imports what it needs.
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from jaxkin import __version__

_PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".webp", ".tif", ".tiff", ".eps")


class _CommandError(Exception):
    """A user error found by the command line itself (printed as one line, exit 2)."""


def _one_line(message) -> str:
    return " ".join(str(message).split())


def _report_error(command: str | None, message, as_json: bool) -> None:
    """One line on stderr, or a JSON object on stdout with ``--json``."""
    prog = "jaxkin" if command is None else f"jaxkin {command}"
    message = _one_line(message)
    if as_json:
        print(json.dumps({"error": message, "command": command, "exit_status": 2}))
    else:
        print(f"{prog}: error: {message}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (JSON with --json) and exit status 2."""

    json_errors = False  # set by main() from argv before parsing

    def error(self, message: str):  # type: ignore[override]
        command = self.prog.split(" ", 1)[1] if " " in self.prog else None
        _report_error(command, message, _Parser.json_errors)
        self.exit(2)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's layout and appends each option's default to its help."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if "default" in text or default is None or default is False or default == argparse.SUPPRESS:
            return text
        if isinstance(default, list | tuple):
            default = " ".join(str(v) for v in default)
        return f"{text} (default: {default})"


# ---- shared helpers -----------------------------------------------------------------------


def _load_robot(spec: str):
    from pathlib import Path

    from jaxkin import robots

    if spec.endswith((".urdf", ".xml", ".mjcf", ".mjb")) or Path(spec).is_file():
        from jaxkin.model.mjcf import load_robot_file  # MJCF by extension, else URDF

        return load_robot_file(spec)
    return robots.get(spec)


def _link(robot, link: str | None) -> str:
    link = robot.tip_link if link is None else link
    return robot.link_names[robot.link_index(link)]


def _num(x, dtype=None):
    """Numbers for JSON at the resolution of the dtype they were computed in.

    A float32 0.99 is 0.9899999499320984 as a Python float; the shortest decimal that reads
    back as the same float32 is 0.99. Arrays become nested lists; non-finite values None.
    """
    import numpy as np

    a = np.asarray(x) if dtype is None else np.asarray(x, dtype)
    if a.dtype.kind == "f":
        flat = [float(str(v)) if np.isfinite(v) else None for v in a.ravel()]
        if a.ndim == 0:
            return flat[0]
        return np.array(flat, dtype=object).reshape(a.shape).tolist()
    return a.tolist()


def _sec(t: float) -> float:
    """Seconds to 3 significant digits: timings vary more than that between runs."""
    return float(f"{t:.3g}")


def _check_output(path: str | None, option: str, suffixes: tuple[str, ...]) -> None:
    """Fail before computing if an output file cannot be written where asked."""
    if path is None:
        return
    from pathlib import Path

    p = Path(path).expanduser()
    if p.suffix.lower() not in suffixes:
        raise _CommandError(f"{option} {path}: expected a file name ending in "
                            f"{' or '.join(suffixes)}")
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise _CommandError(f"{option} {path}: is a directory")
    if not parent.is_dir():
        raise _CommandError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise _CommandError(f"{option} {path}: directory {parent} is not writable")


def _wrap_continuous(robot, q):
    """Continuous-joint angles wrapped to (-pi, pi]; other coordinates unchanged."""
    import numpy as np

    q = np.asarray(q).copy()
    mask = np.asarray(robot.continuous, bool)
    if mask.any():
        two_pi = 2 * np.pi
        q[mask] = q[mask] - two_pi * np.ceil((q[mask] - np.pi) / two_pi)
    return q


def _timed(fn, *args, repeats: int = 5):
    """Run a jitted function ahead of time: (output, {trace_s, compile_s}, best call seconds).

    trace_s is tracing plus lowering to StableHLO (paid in every process); compile_s is XLA's
    compilation, or the load from the persistent cache when the program is in it.
    """
    import jax

    t0 = time.perf_counter()
    lowered = fn.lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    best = float("inf")
    for _ in range(repeats):
        t3 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t3)
    return out, {"trace_s": _sec(t1 - t0), "compile_s": _sec(t2 - t1)}, best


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


def _quat_wxyz(R):
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix, on the host (no compile)."""
    from jaxkin.lie.host import quat_wxyz

    return quat_wxyz(R)


def _pose_dict(T, dtype) -> dict:
    import numpy as np

    T = np.asarray(T)
    return {"position": _num(T[:3, 3], dtype),
            "quaternion_wxyz": _num(_quat_wxyz(T[:3, :3]), dtype),
            "matrix": _num(T, dtype)}


def _link_pose(robot, q, link):
    """link_pose of one configuration, jitted (one compile instead of per-op dispatch)."""
    import jax
    import jax.numpy as jnp

    from jaxkin import link_pose

    fn = jax.jit(link_pose, static_argnames="link")
    return fn(robot, jnp.asarray(q, robot.dtype), link=link)


class _Steps:
    """A progress bar over the named steps of a command (silent unless args.progress)."""

    def __init__(self, args, names: list[str]):
        from jaxkin.progress import progress_bar

        self.bar = progress_bar(len(names), f"jaxkin {args.command}", unit="steps",
                                enabled=args.show_progress)
        self.prefix, self.started = f"jaxkin {args.command}", False

    def step(self, name: str) -> None:
        if self.started:
            self.bar.update(1)
        self.started = True
        self.bar.set_description(f"{self.prefix}: {name}")

    def close(self) -> None:
        if self.started:
            self.bar.update(1)
        self.bar.close()


# ---- info ----------------------------------------------------------------------------------


def info(args) -> dict:
    import numpy as np

    from jaxkin import robots
    from jaxkin.model.cspace import topology as cspace_topology
    from jaxkin.model.joints import JOINT_DOF
    from jaxkin.model.mobility import grubler

    if args.list:
        return {"robots": list(robots.list_robots())}
    robot = _load_robot(args.robot)
    ee = robot.tip_link
    lo, hi = np.asarray(robot.lower, np.float64), np.asarray(robot.upper, np.float64)
    dtype = robot.dtype
    joints = []
    for j in robot.joints:
        coords = [{"name": robot.joint_names[k],
                   "lower": _num(lo[k], dtype) if np.isfinite(lo[k]) else None,
                   "upper": _num(hi[k], dtype) if np.isfinite(hi[k]) else None}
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
        "num_joints": robot.num_joints,
        "joint_names": list(robot.joint_names),
        "num_tree_joints": len(robot.joints),
        "root": robot.root_link,
        "end_effector": ee,
        "links": list(robot.link_names),
        "link_parent": [robot.link_names[p] if p >= 0 else None for p in robot.link_parent],
        "joints": joints,
        "grubler": {"dof": dof, "m": 6, "N": robot.num_links, "J": len(robot.joints),
                    "sum_f": sum(freedoms)},
        "configuration_space": cspace_topology(robot),
    }


def _print_info(r: dict) -> None:
    if "robots" in r:
        print("bundled robots: " + ", ".join(r["robots"]))
        return
    g = r["grubler"]
    fixed = sum(j["kind"] == "fixed" for j in r["joints"])
    mimic = sum(j["mimic"] is not None for j in r["joints"])
    other = [f"{fixed} fixed"] * bool(fixed) + [f"{mimic} mimic"] * bool(mimic)
    print(f"{r['robot']}: {r['num_links']} links, {r['num_joints']} joint coordinates (q), "
          f"{r['num_tree_joints']} joints in the tree"
          f"{' (' + ', '.join(other) + ')' if other else ''}; root {r['root']}, "
          f"end effector {r['end_effector'] or '(none registered)'}")
    print(f"DOF by Grübler: m (N - 1 - J) + sum f = {g['m']} ({g['N']} - 1 - {g['J']}) + "
          f"{g['sum_f']} = {g['dof']}; C-space {r['configuration_space']}")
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
    return {"robot": robot.name, "link": link, "q": q.tolist(), **_pose_dict(T, robot.dtype)}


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

    from jaxkin import solve_ik

    steps = _Steps(args, ["load", "solve", "check"])
    steps.step(f"loading {args.robot}")
    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    if args.target is None:  # computed in the robot's dtype
        T, T_dtype = np.asarray(_link_pose(robot, _ik_target(robot), link)), robot.dtype
    else:  # as given
        T, T_dtype = _target_pose(args.target), np.float64
    steps.step(f"solving IK for {link} (compiles on the first run)")
    t0 = time.perf_counter()
    res = solve_ik(robot, jnp.asarray(T, robot.dtype), link, key=jax.random.PRNGKey(args.seed),
                   restarts=args.restarts, pos_tol=args.pos_tol, rot_tol=args.rot_tol)
    res = jax.block_until_ready(res)
    seconds = time.perf_counter() - t0
    steps.step("checking the solution by FK")
    q = _wrap_continuous(robot, np.asarray(res.q))
    T_q = _link_pose(robot, q, link)
    steps.close()
    dtype = robot.dtype
    return {
        "robot": robot.name, "link": link, "target": _pose_dict(T, T_dtype),
        "q": _num(q, dtype), "joint_names": list(robot.joint_names),
        "success": bool(res.success),
        "status": res.reasons().item(), "reason": res.describe(),
        "target_distance": _num(res.target_distance, dtype), "reach": _num(res.reach, dtype),
        "position_error": _num(res.position_error, dtype),
        "rotation_error": _num(res.rotation_error, dtype),
        "pos_tol": args.pos_tol, "rot_tol": args.rot_tol,
        "iterations": int(res.iterations), "seconds": _sec(seconds),
        "dtype": str(np.dtype(dtype)),
        "pose": _pose_dict(T_q, dtype),
    }


def _print_ik(r: dict) -> None:
    p, w = r["target"]["position"], r["target"]["quaternion_wxyz"]
    print(f"{r['robot']}: IK for {r['link']} -> position [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}],"
          f" quaternion wxyz [{w[0]:.4f}, {w[1]:.4f}, {w[2]:.4f}, {w[3]:.4f}]")
    print(f"  {'converged' if r['success'] else 'NOT converged'} in {r['iterations']} "
          f"iterations ({r['seconds']:.2f} s): position error {r['position_error']:.2e} m, "
          f"rotation error {r['rotation_error']:.2e} rad (tolerances "
          f"{r['pos_tol']:g} m, {r['rot_tol']:g} rad)")
    if not r["success"] or r["status"] != "converged":
        print(f"  {r['reason']}")
    print(f"  q = [{', '.join(f'{v:.6f}' for v in r['q'])}]")


# ---- workspace -----------------------------------------------------------------------------


def workspace(args) -> dict:
    from jaxkin import workspace as ws

    if args.samples < 1:
        raise _CommandError(f"--samples: expected a positive number, got {args.samples}")
    if args.orientations < 0:
        raise _CommandError(f"--orientations: expected 0 or more, got {args.orientations}")
    _check_output(args.out, "--out", (".npz",))
    _check_output(args.plot, "--plot", _PLOT_SUFFIXES)
    if args.plot:  # fail before the sampling, not after it
        from jaxkin.plot import require_matplotlib

        require_matplotlib()
    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    t0 = time.perf_counter()
    rmap = ws.reachability_map(robot, link, samples=args.samples, voxel_size=args.voxel_size,
                               key=args.seed, chunk_size=args.chunk_size,
                               progress=args.show_progress)
    t_map = time.perf_counter() - t0
    t_cap = None
    if args.orientations:
        n_dir = max(1, args.orientations // 4)
        R = ws.orientation_set(n_dir, max(1, args.orientations // n_dir))
        t1 = time.perf_counter()
        rmap = ws.capability_index(robot, rmap, R, key=args.seed, progress=args.show_progress)
        t_cap = time.perf_counter() - t1
    if args.out:
        rmap.save(args.out)
    if args.plot:
        from jaxkin import plot

        plot.reachability_slice(rmap, axis=args.plot_axis, path=args.plot)
    b = ws.boundary(rmap)
    vol = ws.volume(rmap)
    dtype = robot.dtype
    out = {
        "robot": robot.name, "link": link, "samples": rmap.samples, "seed": args.seed,
        "voxel_size_m": rmap.voxel_size, "grid_shape": list(rmap.shape),
        "origin": _num(rmap.origin, dtype),
        "voxels_reached": vol.voxels,
        "volume_m3": {
            "observed": _num(vol.observed_m3, dtype),
            "estimate": _num(vol.estimate_m3, dtype),
            "standard_error": _num(vol.standard_error_m3, dtype),
            "boundary_shell": _num(vol.shell_m3, dtype),
            "method": "reached voxels x voxel volume; estimate adds the Chao1 count of unseen "
                      "voxels (a lower bound); the shell is the boundary layer, the scale of "
                      "the voxelisation error",
        },
        "sampled": "reach, bounds, boundary radii and volumes are estimates from samples: "
                   "they grow towards the true values with --samples",
        "outside_grid": rmap.outside,
        "reach_m": _num(rmap.reach, dtype), "radial_reach_m": _num(rmap.radial_reach, dtype),
        "reach_from": _num(rmap.centre, dtype),
        "lower": _num(rmap.lower, dtype), "upper": _num(rmap.upper, dtype),
        "boundary_radius_m": {"min": _num(b.radius[b.hit].min(), dtype),
                              "max": _num(b.radius[b.hit].max(), dtype),
                              "directions_hit": int(b.hit.sum()),
                              "directions": int(b.hit.size)},
        "manipulability": {"measure": rmap.measure,
                           "max": _num(rmap.manipulability_max.max(), dtype)},
        "seconds": _sec(t_map), "samples_per_s": _sec(rmap.samples / t_map),
        "peak_rss_mb": _sec(_peak_rss_mb()),
        "out": args.out, "plot": args.plot,
    }
    if rmap.capability is not None:
        dex = ws.dexterous_workspace(rmap)
        out["capability"] = {
            "orientations": rmap.num_orientations,
            "mean_over_reached": _num(rmap.capability[rmap.reachable].mean(), dtype),
            "dexterous_voxels": int(dex.sum()),
            "dexterous_radius_m": _num(ws.dexterous_radius(rmap), dtype),
            "seconds": _sec(t_cap),
        }
    return out


def _print_workspace(r: dict) -> None:
    lo, hi, v = r["lower"], r["upper"], r["volume_m3"]
    print(f"{r['robot']}: workspace of {r['link']} from {r['samples']:,} samples "
          f"(seed {r['seed']}) in {r['seconds']:.2f} s "
          f"({r['samples_per_s']:,.0f} samples/s, peak RSS {r['peak_rss_mb']:.0f} MB)")
    print(f"  grid {r['grid_shape']} voxels of {r['voxel_size_m']} m: {r['voxels_reached']:,} "
          f"reached, {r['outside_grid']} samples outside")
    print(f"  volume {v['observed']:.3f} m^3 in reached voxels; at least "
          f"{v['estimate']:.3f} +- {v['standard_error']:.3f} m^3 with the voxels sampling "
          f"missed (Chao1), boundary layer {v['boundary_shell']:.3f} m^3")
    print(f"  reach {r['reach_m']:.4f} m from the first joint at "
          f"{[round(c, 4) for c in r['reach_from']]}, {r['radial_reach_m']:.4f} m from its axis")
    for d in range(3):
        print(f"  {'xyz'[d]} in [{lo[d]: .4f}, {hi[d]: .4f}] m")
    b = r["boundary_radius_m"]
    print(f"  boundary radius {b['min']:.4f} .. {b['max']:.4f} m over {b['directions_hit']} of "
          f"{b['directions']} directions")
    print("  (sampled figures: reach, bounds and volumes grow with --samples)")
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

# IK success is judged on the solver's own errors at these tolerances (bench, plot_bench.py).
_TOLERANCES = ((1e-7, 1e-6), (1e-6, 1e-5), (1e-5, 1e-4), (1e-4, 1e-3), (1e-3, 1e-2),
               (1e-2, 1e-1))


def _ik_batch(robot, link, n: int, seed: int) -> dict | None:
    """Solve n IK problems whose targets are FK poses of random configurations."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxkin import link_pose, solve_ik
    from jaxkin.workspace import sample_configurations

    if n < 1:
        return None
    key = jax.random.PRNGKey(seed + 1)
    T = jax.jit(link_pose, static_argnames="link")(
        robot, sample_configurations(robot, key, n), link=link)
    fn = jax.jit(lambda r, t, k: solve_ik(r, t, link, key=k))
    res, cost, best = _timed(fn, robot, T, jax.random.PRNGKey(seed), repeats=2)
    pe, re = np.asarray(res.position_error), np.asarray(res.rotation_error)
    dtype = robot.dtype
    return {"targets": n, "success_rate": _num(jnp.mean(res.success), dtype),
            "median_iterations": float(np.median(np.asarray(res.iterations))),
            "solves_per_s": _sec(n / best), "seconds": _sec(best), **cost,
            "success_vs_tolerance": [
                {"pos_tol_m": p, "rot_tol_rad": r,
                 "fraction": _num(np.mean((pe <= p) & (re <= r)), dtype)}
                for p, r in _TOLERANCES]}


def demo(args) -> dict:
    """FK, Jacobians and manipulability over a batch of random configurations."""
    steps = _Steps(args, ["load", "fk", "fk_ee", "jacobian", "manip", "ik"])
    steps.step(f"loading {args.robot}")
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxkin import forward_kinematics, link_pose
    from jaxkin import workspace as ws
    from jaxkin.kinematics import jacobian as jac
    from jaxkin.kinematics import manipulability as manip

    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    n = args.samples
    if n < 1:
        raise _CommandError(f"--samples: expected a positive number, got {n}")
    q = ws.sample_configurations(robot, jax.random.PRNGKey(args.seed), n)

    fk_all = jax.jit(forward_kinematics)
    fk_ee = jax.jit(lambda r, q: link_pose(r, q, link))
    jac_ee = jax.jit(lambda r, q: jac.jacobian(r, q, link, "world_aligned"))

    @jax.jit
    def manipulability(r, q):
        J = jac.jacobian(r, q, link, "world_aligned")
        m = manip.measures(J, "linear")
        return m.mu3, manip.singular_values(J)[..., -1]

    steps.step(f"FK of all links, {n:,} configurations")
    _, c_all, t_all = _timed(fk_all, robot, q)
    steps.step(f"FK of {link}")
    T, c_ee, t_ee = _timed(fk_ee, robot, q)
    steps.step("Jacobians")
    _, c_j, t_j = _timed(jac_ee, robot, q)
    steps.step("manipulability and SVD")
    (mu3, smin), c_m, t_m = _timed(manipulability, robot, q)
    centre, _ = ws.first_joint_axis(robot, link)
    reach = np.linalg.norm(np.asarray(T[:, :3, 3], np.float64) - centre, axis=-1)
    near = float(jnp.mean(smin < args.singular_tol))
    dtype = robot.dtype
    out = {
        "robot": robot.name,
        "link": link,
        "samples": n,
        "device": str(jax.devices()[0]),
        "dtype": str(q.dtype),
        "fk_all_links": {"configs_per_s": _sec(n / t_all), **c_all},
        "fk_end_effector": {"configs_per_s": _sec(n / t_ee), **c_ee},
        "jacobian": {"configs_per_s": _sec(n / t_j), **c_j},
        "manipulability": {"configs_per_s": _sec(n / t_m), **c_m},
        "reach_m": {"min": _num(reach.min(), dtype), "max": _num(reach.max(), dtype),
                    "from": _num(centre, dtype),
                    "definition": "distance of the link from the first joint that moves it "
                                  "(as jaxkin workspace); sampled, so max is a lower bound"},
        "mu3_linear": {"median": _num(jnp.median(mu3), dtype), "max": _num(mu3.max(), dtype)},
        "fraction_near_singular": _num(near, dtype),
        "singular_tol": args.singular_tol,
    }
    steps.step(f"IK of {args.ik_samples:,} targets")
    ik_stats = _ik_batch(robot, link, args.ik_samples, args.seed)
    steps.close()
    if ik_stats is not None:
        out["ik"] = ik_stats
    for key in ("trace_s", "compile_s"):
        out[f"{key}_total"] = _sec(sum(v[key] for v in out.values()
                                       if isinstance(v, dict) and key in v))
    return out


def _print_demo(r: dict) -> None:
    print(f"jaxkin demo: {r['robot']} -> {r['link']}, {r['samples']:,} random configurations "
          f"within limits ({r['dtype']} on {r['device']})")
    for key, label in (("fk_all_links", "FK, all links"), ("fk_end_effector", "FK, end effector"),
                       ("jacobian", "Jacobian (world-aligned)"),
                       ("manipulability", "Jacobian + manipulability + SVD")):
        v = r[key]
        print(f"  {label:34s} {v['configs_per_s'] / 1e6:8.2f} M configs/s"
              f"   (trace {v['trace_s']:.2f} s, compile {v['compile_s']:.2f} s)")
    c = r["reach_m"]["from"]
    print(f"  reach from the first joint at [{c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}]: "
          f"{r['reach_m']['min']:.3f} .. {r['reach_m']['max']:.3f} m (sampled)")
    print(f"  Yoshikawa mu3 (linear): median {r['mu3_linear']['median']:.4f}, "
          f"max {r['mu3_linear']['max']:.4f}")
    print(f"  near singular (sigma_min < {r['singular_tol']}): "
          f"{100 * r['fraction_near_singular']:.2f}% of configurations")
    if "ik" in r:
        v = r["ik"]
        print(f"  IK, {v['targets']:,} reachable random targets: "
              f"{100 * v['success_rate']:.1f}% solved in {v['seconds']:.3f} s "
              f"({v['solves_per_s']:,.0f} solves/s, median {v['median_iterations']:.0f} "
              f"iterations; trace {v['trace_s']:.2f} s, compile {v['compile_s']:.2f} s)")
    print(f"  in all: tracing {r['trace_s_total']:.2f} s, compiling {r['compile_s_total']:.2f} s"
          " (compiled programs are cached between runs; tracing is not)")


# ---- bench ---------------------------------------------------------------------------------


def bench(args) -> dict:
    """FK, Jacobian and IK throughput at a few batch sizes (a short version of benchmarks/)."""
    for option, sizes in (("--batch", args.batch), ("--ik-batch", args.ik_batch)):
        if any(n < 0 for n in sizes) or option == "--batch" and any(n < 1 for n in sizes):
            raise _CommandError(f"{option}: expected positive batch sizes, got {sizes}")
    _check_output(args.out, "--out", (".json",))
    n_steps = 3 * len(args.batch) + sum(1 for n in args.ik_batch if n > 0)
    steps = _Steps(args, ["load"] + ["step"] * n_steps)
    steps.step(f"loading {args.robot}")
    import jax

    from jaxkin import forward_kinematics, link_pose
    from jaxkin.kinematics import jacobian as jac
    from jaxkin.workspace import sample_configurations

    robot = _load_robot(args.robot)
    link = _link(robot, args.link)
    programs = (
        ("fk_all_links", jax.jit(forward_kinematics)),
        ("fk_end_effector", jax.jit(lambda r, q: link_pose(r, q, link))),
        ("jacobian", jax.jit(lambda r, q: jac.jacobian(r, q, link, "world_aligned"))),
    )
    rows = []
    for n in args.batch:
        q = sample_configurations(robot, jax.random.PRNGKey(args.seed), n)
        for name, fn in programs:
            steps.step(f"{name}, batch {n:,}")
            _, cost, t = _timed(fn, robot, q, repeats=args.repeats)
            rows.append({"name": name, "batch": n, "seconds": _sec(t), "per_s": _sec(n / t),
                         **cost})
    for n in args.ik_batch:
        if n < 1:
            continue
        steps.step(f"IK, batch {n:,}")
        s = _ik_batch(robot, link, n, args.seed) or {}
        rows.append({"name": "ik", "batch": n, "seconds": s["seconds"],
                     "per_s": s["solves_per_s"], "trace_s": s["trace_s"],
                     "compile_s": s["compile_s"],
                     "success_rate": s["success_rate"],
                     "success_vs_tolerance": s["success_vs_tolerance"]})
    steps.close()
    out = {"robot": robot.name, "link": link, "device": str(jax.devices()[0]),
           "dtype": str(robot.dtype), "jax": jax.__version__, "jaxkin": __version__,
           "repeats": args.repeats, "results": rows}
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
    return out


def _print_bench(r: dict) -> None:
    print(f"jaxkin bench: {r['robot']} -> {r['link']} ({r['dtype']} on {r['device']}); "
          f"best of {r['repeats']} repeats, compile excluded")
    for v in r["results"]:
        extra = f", {100 * v['success_rate']:.1f}% solved" if "success_rate" in v else ""
        print(f"  {v['name']:18s} batch {v['batch']:>7,}  {v['seconds'] * 1e3:9.3f} ms  "
              f"{v['per_s']:14,.0f} /s   (compile {v['compile_s']:.2f} s{extra})")


# ---- view ----------------------------------------------------------------------------------


def view(args) -> None:
    """Serve the viewer until interrupted (Ctrl-C); the URL is printed as soon as it is up."""
    from jaxkin.viewer import view as serve

    def announce(viewer) -> None:
        if args.json:
            print(json.dumps({"robot": viewer.robot.name, "url": viewer.url,
                              "link": viewer.link}), flush=True)
        else:
            print(f"jaxkin view: {viewer.robot.name} at {viewer.url} (gizmo on "
                  f"{viewer.link}; Ctrl-C to stop)", flush=True)

    robot = args.robot
    if not (robot.endswith((".urdf", ".xml", ".mjcf", ".mjb")) or os.path.isfile(robot)):
        robot = _load_robot(robot)  # a bundled name: unknown ones fail here, in one line
    serve(robot, port=args.port, host=args.host, link=args.link, on_ready=announce)


# ---- entry point ---------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    doc = __doc__.splitlines()
    parser = _Parser(prog="jaxkin", description=doc[0], formatter_class=_Formatter,
                     epilog="\n".join(doc[2:]))
    parser.add_argument("--version", action="version", version=f"jaxkin {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("robot", nargs="?", default="panda",
                        help="bundled robot name or URDF path (default: panda)")
    common.add_argument("--json", action="store_true",
                        help="machine-readable output on stdout, errors included")
    common.add_argument("--quiet", action="store_true", help="no progress bars")
    common.add_argument("--progress", action="store_true",
                        help="progress bars on stderr even when it is not a terminal")
    common.add_argument("--no-cache", action="store_true",
                        help="do not use the compilation cache (also: JAXKIN_NO_CACHE=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, parents=[common], help=text, description=text,
                              formatter_class=_Formatter)

    p = command("info", "links, joints, limits and DOF of a robot")
    p.add_argument("--list", action="store_true", help="list the bundled robots and exit")

    p = command("fk", "pose of a link at a configuration")
    p.add_argument("--q", type=float, nargs="+", default=None, metavar="Q",
                   help="joint values in robot.joint_names order (default: 0 within limits)")
    p.add_argument("--link", default=None, help="link (default: the robot's end effector)")

    p = command("ik", "joint values that reach a pose")
    p.add_argument("--target", type=float, nargs=7, default=None,
                   metavar=("X", "Y", "Z", "QW", "QX", "QY", "QZ"),
                   help="target position (m) and unit quaternion [w x y z] in the world frame "
                        "(default: the pose at the middle of the joint ranges)")
    p.add_argument("--link", default=None, help="link (default: the robot's end effector)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the restarts")
    p.add_argument("--restarts", type=int, default=8,
                   help="seeds per target, tried in order until one converges")
    p.add_argument("--pos-tol", type=float, default=1e-6, help="position tolerance, metres")
    p.add_argument("--rot-tol", type=float, default=1e-5, help="rotation tolerance, radians")

    p = command("workspace", "reachability map by sampling (optionally capability by IK)")
    p.add_argument("--link", default=None, help="link (default: the robot's end effector)")
    p.add_argument("--samples", type=int, default=200_000, help="configurations to sample")
    p.add_argument("--voxel-size", type=float, default=0.05, help="voxel edge, metres")
    p.add_argument("--chunk-size", type=int, default=65_536, help="samples per jitted chunk")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--orientations", type=int, default=0,
                   help="capability index over about this many orientations per voxel "
                        "(batched IK; 0 = off)")
    p.add_argument("--out", default=None, help="write the map to this .npz file")
    p.add_argument("--plot", default=None,
                   help="write a slice of the map, coloured by capability (with "
                        "--orientations) or by manipulability, to this image (.png, .pdf, "
                        ".svg); needs matplotlib: pip install 'jaxkin[plot]'")
    p.add_argument("--plot-axis", choices=("x", "y", "z"), default="z",
                   help="the slice is normal to this axis")

    p = command("demo", "batched FK, Jacobians, manipulability and IK on a robot")
    p.add_argument("--link", default=None, help="link (default: the robot's end effector)")
    p.add_argument("--samples", type=int, default=100_000, help="random configurations")
    p.add_argument("--ik-samples", type=int, default=1_000, help="IK targets (0: skip IK)")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--singular-tol", type=float, default=1e-2,
                   help="a configuration is near-singular if sigma_min(J) is below this")

    p = command("bench", "FK / Jacobian / IK throughput of a robot at a few batch sizes")
    p.add_argument("--link", default=None, help="link (default: the robot's end effector)")
    p.add_argument("--batch", type=int, nargs="+", default=[4096],
                   help="FK and Jacobian batch sizes")
    p.add_argument("--ik-batch", type=int, nargs="+", default=[256],
                   help="IK batch sizes (0: skip IK)")
    p.add_argument("--repeats", type=int, default=10, help="timed calls; the best is reported")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--out", default=None,
                   help="also write the JSON to this .json file (benchmarks/plot_bench.py "
                        "draws it)")

    p = command("view", "serve a 3D viewer of the robot in the browser (joint sliders, a "
                        "live IK gizmo, overlays); needs pip install 'jaxkin[viewer]'")
    p.add_argument("--link", default=None,
                   help="link the gizmo moves (default: the robot's end effector)")
    p.add_argument("--port", type=int, default=8080, help="TCP port of the page")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to listen on (0.0.0.0: every interface)")
    return parser


_COMMANDS = {
    "info": (info, _print_info),
    "fk": (fk, _print_fk),
    "ik": (ik, _print_ik),
    "workspace": (workspace, _print_workspace),
    "demo": (demo, _print_demo),
    "bench": (bench, _print_bench),
    "view": (view, None),
}


def _use_cache(args) -> None:
    """The persistent compilation cache, unless turned off; a failure only warns."""
    from jaxkin.cache import DISABLE_ENV

    if args.no_cache or os.environ.get(DISABLE_ENV, "").strip().lower() in ("1", "true", "yes"):
        return
    from jaxkin.cache import enable_compilation_cache

    try:
        enable_compilation_cache()
    except OSError as e:
        print(f"jaxkin: warning: no compilation cache ({_one_line(e)})", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _parser()
    if not argv:
        parser.print_help()
        return 0
    _Parser.json_errors = "--json" in argv
    args = parser.parse_args(argv)
    if args.command is None:  # options but no command, e.g. `jaxkin --json`
        parser.error("a command is required (info, fk, ik, workspace, demo, bench, view)")
    args.show_progress = args.progress or (not args.quiet and sys.stderr.isatty())
    run, show = _COMMANDS[args.command]
    try:
        if args.command != "info":
            _use_cache(args)
        result = run(args)
    except (_CommandError, KeyError, ValueError, OSError, ImportError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        _report_error(args.command, msg, args.json)
        return 2
    if args.command == "view":  # served until interrupted; it printed its URL itself
        return 0
    try:
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            show(result)
        sys.stdout.flush()
    except BrokenPipeError:  # `jaxkin info | head`: the reader has gone, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    if args.command == "ik" and not result["success"]:
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
