"""Panda end-effector kinematic Hessian on CPU: jaxkin's closed form vs jacfwd(jacobian) and
roboticstoolbox's `hessian0` loop (and Pinocchio's joint Hessian loop when installed).

All libraries read the same URDF (`jaxkin.robots.panda()` exported with `jaxkin.to_urdf`, end
effector ``panda_hand_tcp``) and get the same configurations (uniform within the limits, numpy
seed 0; `robots_for_bench`). What is timed, per batch size B:

* jaxkin closed form, `jaxkin.hessian(robot, q, ee, frame)` (float32, (B, 6, 7, 7)) in the
  ``"world_aligned"`` frame (what `hessian0` computes, rows swapped) and ``"space"``, compiled
  as the call compiles itself (`jaxkin.compiled.OPTIONS`, XLA:CPU's classic emitters), and
  again inside a user's plain `jax.jit`, where XLA's default options apply;
* jaxkin `jax.vmap(jax.jacfwd(jaxkin.jacobian))` in the same frames: the autodiff Hessian a
  JAX user would write, jitted the same way;
* a jitted ``x + 1`` on a float32 array of the output's size (B, 6, 7, 7): the memory floor of
  any function that returns a fresh Hessian batch on this machine (not a peer; see
  benchmarks/README.md on output sizes and page faults);
* roboticstoolbox, a Python loop of ``robot.hessian0(q, end=ee)`` (float64, its ETS C
  extension per call), timed on at most ``--host-cap`` configurations and extrapolated to B;
* Pinocchio (float64), a Python loop of `computeJointJacobians` +
  `computeJointKinematicHessians` + `getJointKinematicHessian(joint 7, LOCAL_WORLD_ALIGNED)`:
  the Hessian of the last joint frame (Pinocchio has no frame Hessian), capped likewise.

jaxkin rows are jitted with compile time measured apart (`_harness.timeit`); every time is a
median over repeats; every library runs on one CPU thread by default (`--threads`). Before
timing, the peers' Hessians at B = 16 are compared with jaxkin's and the largest absolute
difference printed. Nothing is asserted.

Usage::

    python benchmarks/bench_hessian.py             # B = 1, 256, 4096, 65536
    python benchmarks/bench_hessian.py --quick     # B up to 4096, fewer repeats
    python benchmarks/bench_hessian.py --out hess.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)  # for _harness / robots_for_bench when run as a script
sys.path.insert(1, os.path.dirname(_HERE))  # the repo root, when jaxkin is not installed

FULL_BATCHES = (1, 256, 4096, 65536)
QUICK_BATCHES = (1, 256, 4096)
GOAL = 1e6  # configs/s at B = 65536 (issue 16)
UNDER_JIT = "jaxkin closed form, in a user's jax.jit"


def _parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--batches", default=None,
                   help="comma-separated batch sizes (default 1,256,4096,65536)")
    p.add_argument("--quick", action="store_true",
                   help="B up to 4096, at most 5 repeats, small time budget (smoke run)")
    p.add_argument("--repeats", type=int, default=20, help="max timed calls per measurement")
    p.add_argument("--budget", type=float, default=2.0,
                   help="target seconds of timed calls per measurement (default 2)")
    p.add_argument("--host-cap", type=int, default=1024,
                   help="roboticstoolbox / Pinocchio loops: configurations timed per call at "
                        "most (default 1024)")
    p.add_argument("--threads", type=int, default=1,
                   help="CPU threads per library (default 1; 0: library defaults)")
    p.add_argument("--huge-pages", action="store_true",
                   help="after the tables, rerun jaxkin alone in a subprocess whose malloc asks "
                        "for transparent huge pages (GLIBC_TUNABLES=glibc.malloc.hugetlb=1; see "
                        "benchmarks/README.md) and print that table too")
    p.add_argument("--jaxkin-only", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write machine-readable results (JSON) here")
    args = p.parse_args()
    if args.quick:
        args.repeats, args.budget = min(args.repeats, 5), min(args.budget, 0.5)
        args.host_cap = min(args.host_cap, 256)
    if args.batches:
        args.batches = tuple(int(b) for b in args.batches.split(","))
    else:
        args.batches = QUICK_BATCHES if args.quick else FULL_BATCHES
    return args


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def main() -> None:
    args = _parse()
    import robots_for_bench as rb

    threads = rb.configure_threads(args.threads)  # before jax is imported

    import jax
    import jax.numpy as jnp
    import numpy as np
    from _harness import device_info, print_header, print_table, timeit

    import jaxkin
    from jaxkin import compiled

    try:
        import roboticstoolbox as rtb
        from roboticstoolbox.models.URDF.URDFRobot import URDF_file
    except ImportError:  # pragma: no cover - peers are optional
        rtb = None
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover
        pin = None

    meta = {
        "dtype": "float32 (jaxkin); float64 (roboticstoolbox, Pinocchio)",
        "cpu": rb.cpu_model(),
        "load average at start": rb.load_average(),
        "threads": threads,
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", "(unset)"),
        "roboticstoolbox": _version("roboticstoolbox-python"),
        "pinocchio": _version("pin"),
        "batches": ", ".join(str(b) for b in args.batches),
        "repeats": f"median of 3..{args.repeats} (budget {args.budget:g} s per measurement)",
        "host loops": f"timed on min(B, {args.host_cap}) configs per call, extrapolated to B",
        "output memory": rb.huge_pages(),
    }
    if args.jaxkin_only:
        rtb = pin = None
    print_header("bench_hessian: Panda end-effector kinematic Hessian (6, 7, 7), jaxkin closed "
                 "form vs jacfwd(jacobian) / roboticstoolbox hessian0 / Pinocchio (CPU)", meta)

    text = rb.robot_urdf("panda")
    ee = rb.end_effector("panda")
    robot = jaxkin.load_urdf(text, dtype=jnp.float32)
    names = robot.joint_names
    n = robot.num_joints
    Bmax = max(max(args.batches), 16)
    q_all = rb.configurations(robot, Bmax, seed=args.seed)
    q_jk = jnp.asarray(q_all, jnp.float32)

    def closed(frame):
        return lambda q: jaxkin.hessian(robot, q, ee, frame)

    def autodiff(frame):
        return jax.vmap(jax.jacfwd(lambda q: jaxkin.jacobian(robot, q, ee, frame)))

    peers: dict = {}
    if rtb is not None:
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "panda.urdf")
            with open(path, "w") as fh:
                fh.write(text)
            elinks, name, _ = URDF_file(path)
        r = rtb.Robot(elinks, name=name)
        # rtb keeps each URDF joint's name on its child link (no public accessor).
        joints = sorted((lk.jindex, getattr(lk, "_joint_name", None)) for lk in r.links
                        if lk.isjoint)
        rtb_names = [nm for _, nm in joints]
        perm = (rb.permutation(names, rtb_names) if None not in rtb_names
                else np.arange(n))  # same URDF, same joint order
        peers["rtb"] = (r, [np.ascontiguousarray(q[perm]) for q in q_all[:Bmax]], perm)
    if pin is not None:
        model = pin.buildModelFromXML(text)
        data = model.createData()
        jid = model.getJointId("panda_joint7")
        idx_q = [model.idx_qs[model.getJointId(nm)] for nm in names]
        qs = np.zeros((Bmax, model.nq))
        qs[:, idx_q] = q_all
        peers["pin"] = (model, data, jid, list(qs))

    print(f"robot: {robot!r}; end effector {ee!r}")

    # ---- correctness at B = 16 -----------------------------------------------------------------
    Bc = 16
    ref = np.asarray(jax.jit(closed("world_aligned"))(q_jk[:Bc]), np.float64)
    check = [{
        "library": "jacfwd(jacobian) (world_aligned, f32) vs closed form",
        "max abs diff": float(np.abs(np.asarray(jax.jit(autodiff("world_aligned"))(q_jk[:Bc]))
                                     - ref).max()),
    }]
    if "rtb" in peers:
        r, qs, perm = peers["rtb"]
        cols = np.argsort(perm)  # jaxkin coordinate k <- rtb coordinate cols[k]
        H0 = np.stack([r.hessian0(qs[b], end=ee) for b in range(Bc)])  # (B, n, 6, n)
        H0 = np.concatenate([H0[:, :, 3:], H0[:, :, :3]], axis=2)  # rows [w; v]
        H0 = np.moveaxis(H0, 1, -1)[:, :, cols][:, :, :, cols]  # [:, :, i, j] = dJ_i/dq_j
        check.append({"library": "roboticstoolbox hessian0 (f64) vs closed form world_aligned",
                      "max abs diff": float(np.abs(H0 - ref).max())})
    print(f"correctness at B={Bc} (max abs difference of the 6 x {n} x {n} entries; jaxkin in "
          "float32):")
    print_table(check, ["library", "max abs diff"])
    print()

    # ---- timing --------------------------------------------------------------------------------
    planner = rb.RepeatPlanner(args.repeats, args.budget)
    rows: list[dict] = []

    def add(lib, frame, B, r, scale=1.0, compile_s=None, note=None):
        per_call_s = r["median_s"] * scale
        planner.record((lib, frame), B, per_call_s)
        rows.append({"library": lib, "frame": frame, "B": B, "us/call": per_call_s * 1e6,
                     "best us": r["min_s"] * scale * 1e6, "configs/s": B / per_call_s,
                     "compile s": compile_s, "repeats": r["repeats"], "note": note})

    t_start = time.perf_counter()
    for B in args.batches:
        q = jax.device_put(q_jk[:B])
        for frame in ("world_aligned", "space"):
            for lib, fn, opts in (("jaxkin closed form", closed(frame), compiled.OPTIONS),
                                  (UNDER_JIT, closed(frame), None),
                                  ("jacfwd(jacobian)", autodiff(frame), None)):
                r = timeit(fn, q, repeats=planner.repeats((lib, frame), B), warmup=2,
                           compiler_options=opts)
                add(lib, frame, B, r, compile_s=r["compile_s"])
        x = jax.device_put(jnp.zeros((B, 6, n, n), jnp.float32))
        r = timeit(lambda x: x + 1.0, x, repeats=planner.repeats(("floor", "-"), B), warmup=2)
        add("memory floor: x + 1 on (B, 6, 7, 7)", "-", B, r, compile_s=r["compile_s"])
        m = min(B, args.host_cap)
        note = None if m == B else f"timed {m} configs, x{B // m}"
        if "rtb" in peers:
            r_, qs, _ = peers["rtb"]
            sub = qs[:m]

            def rtb_loop(sub=sub, r_=r_):
                for qi in sub:
                    r_.hessian0(qi, end=ee)

            r = rb.time_host(rtb_loop, repeats=planner.repeats(("rtb", "wa"), B), warmup=1)
            add("roboticstoolbox hessian0 (f64, loop)", "world_aligned", B, r, scale=B / m,
                note=note)
        if "pin" in peers:
            model, data, jid, qs = peers["pin"]
            sub = qs[:m]

            def pin_loop(sub=sub, model=model, data=data, jid=jid):
                for qi in sub:
                    pin.computeJointJacobians(model, data, qi)
                    pin.computeJointKinematicHessians(model, data)
                    pin.getJointKinematicHessian(model, data, jid, pin.LOCAL_WORLD_ALIGNED)

            r = rb.time_host(pin_loop, repeats=planner.repeats(("pin", "wa"), B), warmup=1)
            add("pinocchio joint-7 Hessian (f64, loop)", "world_aligned", B, r, scale=B / m,
                note=note)

    closed_us = {(r["frame"], r["B"]): r["us/call"] for r in rows
                 if r["library"] == "jaxkin closed form"}
    for r in rows:
        if r["library"] != "jaxkin closed form":
            frame = "world_aligned" if r["frame"] == "-" else r["frame"]
            r["closed form vs this"] = rb.speedup(closed_us.get((frame, r["B"])), r["us/call"])
    order = {"world_aligned": 0, "space": 1, "-": 2}
    rows.sort(key=lambda r: (r["B"], order[r["frame"]]))
    print("us/call = median time of one batched call of B configs; ratios compare medians "
          "against jaxkin's closed form in the same frame at the same B (the memory floor "
          "against world_aligned)")
    print_table(rows, ["library", "frame", "B", "us/call", "best us", "configs/s", "compile s",
                       "closed form vs this", "note"])
    big = [r for r in rows if r["library"] in ("jaxkin closed form", UNDER_JIT)
           and r["B"] == 65536]
    pages = (", malloc asking for huge pages"
             if rb.HUGE_PAGES in os.environ.get("GLIBC_TUNABLES", "") else "")
    for r in big:
        how = "as called" if r["library"] == "jaxkin closed form" else "in a user's jax.jit"
        print(f"goal (issue 16): >= {GOAL:,.0f} configs/s at B = 65536, {r['frame']} ({how}"
              f"{pages}): {r['configs/s']:,.0f} configs/s "
              f"({'met' if r['configs/s'] >= GOAL else 'not met'})")
    end_load = rb.load_average()
    print(f"\nload average at end: {end_load}; timing took {time.perf_counter() - t_start:.0f} s")
    if args.out:
        out = {"meta": {**device_info(), **meta, "load average at end": end_load},
               "correctness_B16": check, "rows": rows}
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1, default=str)
        print(f"wrote {args.out}")
    if args.huge_pages and not args.jaxkin_only:
        rb.rerun_with_huge_pages(__file__, [
            "--jaxkin-only", "--batches", ",".join(str(b) for b in args.batches),
            "--repeats", str(args.repeats), "--budget", str(args.budget),
            "--threads", str(args.threads)],
            "jaxkin alone, malloc asking for huge pages, same batches")


if __name__ == "__main__":
    main()
