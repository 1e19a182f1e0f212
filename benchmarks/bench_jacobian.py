"""Panda end-effector Jacobian on CPU: jaxkin vs Pinocchio, pytorch_kinematics and PyRoki.

All libraries read the same URDF (`jaxkin.robots.panda()` exported with `jaxkin.to_urdf`,
end effector ``panda_hand_tcp``) and get the same configurations (uniform within the limits,
numpy seed 0; `robots_for_bench`). What is timed, per batch size B:

* jaxkin closed form, `jaxkin.jacobian(robot, q, ee, frame)` with frame ``"space"`` (MR's J_s)
  and ``"world_aligned"`` (angular velocity and end-effector origin velocity in world axes);
* jaxkin autodiff, `jaxkin.jacobian_autodiff` in both frames (forward mode through FK);
* Pinocchio, a Python loop over configurations in float64 of
  `computeFrameJacobian(model, data, q, frame_id, rf)` with ``rf = WORLD`` (the space Jacobian,
  rows [v; w]) and ``LOCAL_WORLD_ALIGNED`` (rows [v_o; w]); it runs its own forward pass over
  the chain each call. Timed on at most ``--pin-cap`` configurations, extrapolated to B;
* pytorch_kinematics, `serial_chain.jacobian(th)` (rows [v_o; w], world aligned), eager
  float32 on the CPU under `torch.inference_mode()`;
* PyRoki, ``vmap(jacfwd(f))`` with f the end-effector entry of `Robot.forward_kinematics`
  (wxyz_xyz), turned into the geometric Jacobian [w; v_o] inside the same jitted function
  (w_k = 2 vec(dq_k conj(q)), v_k = dp_k): what a PyRoki user writes to get a Jacobian.

jaxkin and PyRoki are jitted with compile time measured apart (`_harness.timeit`); all times
are medians over repeats. Every library is limited to one CPU thread by default (`--threads`;
see benchmarks/README.md for why). Before timing, every library's Jacobian at B = 16 is
compared with jaxkin's in the same frame (rows reordered to [w; v], columns to jaxkin's joint
order) and the largest absolute difference printed. Nothing is asserted.

Usage::

    python benchmarks/bench_jacobian.py            # B = 1, 256, 4096, 65536
    python benchmarks/bench_jacobian.py --quick    # B up to 4096, fewer repeats
    python benchmarks/bench_jacobian.py --out jac.json
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import time
import warnings

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)  # for _harness / robots_for_bench when run as a script
sys.path.insert(1, os.path.dirname(_HERE))  # the repo root, when jaxkin is not installed

FULL_BATCHES = (1, 256, 4096, 65536)
QUICK_BATCHES = (1, 256, 4096)


def _parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--batches", default=None, help="comma-separated batch sizes (default 1,256,4096,65536)"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="B up to 4096, at most 5 repeats, small time budget (smoke run)",
    )
    p.add_argument("--repeats", type=int, default=20, help="max timed calls per measurement")
    p.add_argument(
        "--budget",
        type=float,
        default=2.0,
        help="target seconds of timed calls per measurement (default 2)",
    )
    p.add_argument(
        "--pin-cap",
        type=int,
        default=4096,
        help="Pinocchio: configurations timed per call at most (default 4096)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="CPU threads per library (default 1, as Pinocchio's loop; 0: defaults)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write machine-readable results (JSON) here")
    p.add_argument("--user-jit", action="store_true",
                   help="time jaxkin inside a plain jax.jit (XLA's default options) instead of "
                        "as its entry points compile themselves when called "
                        "(jaxkin.compiled.OPTIONS)")
    args = p.parse_args()
    if args.quick:
        args.repeats, args.budget = min(args.repeats, 5), min(args.budget, 0.5)
        args.pin_cap = min(args.pin_cap, 1024)
    if args.batches:
        args.batches = tuple(int(b) for b in args.batches.split(","))
    else:
        args.batches = QUICK_BATCHES if args.quick else FULL_BATCHES
    return args


def _swap(J):
    """Rows [a; b] -> [b; a] of a (..., 6, n) Jacobian (linear-first <-> angular-first)."""
    import numpy as np

    return np.concatenate([J[..., 3:, :], J[..., :3, :]], axis=-2)


def main() -> None:
    args = _parse()
    import robots_for_bench as rb

    threads = rb.configure_threads(args.threads)  # before jax / torch are imported

    import jax
    import jax.numpy as jnp
    import numpy as np
    from _harness import device_info, print_header, print_table, timeit

    import jaxkin
    from jaxkin import compiled

    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - peers are optional
        pin = None
    try:
        import pytorch_kinematics as pk
        import torch
    except ImportError:  # pragma: no cover
        pk = torch = None
    try:
        import pyroki
        import yourdfpy
    except ImportError:  # pragma: no cover
        pyroki = None

    dtype = jnp.float32
    vers = rb.versions()
    meta = {
        "dtype": "float32 (jaxkin, PyRoki, pytorch_kinematics); float64 (Pinocchio)",
        "cpu": rb.cpu_model(),
        "load average at start": rb.load_average(),
        "threads": threads,
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", "(unset)"),
        "jaxkin compiled": ("inside a plain jax.jit (XLA's default options)" if args.user_jit
                            else "as called (jaxkin.compiled.OPTIONS)"),
        "torch": vers["torch"] + (f", {torch.get_num_threads()} threads" if torch else ""),
        "pytorch_kinematics": vers["pytorch_kinematics"],
        "pyroki": vers["pyroki"],
        "pinocchio": vers["pinocchio"],
        "batches": ", ".join(str(b) for b in args.batches),
        "repeats": f"median of 3..{args.repeats} (budget {args.budget:g} s per measurement)",
        "pinocchio loop": f"timed on min(B, {args.pin_cap}) configs per call, extrapolated to B",
    }
    print_header(
        "bench_jacobian: Panda end-effector Jacobian, jaxkin vs Pinocchio / "
        "pytorch_kinematics / PyRoki (CPU)",
        meta,
    )

    text = rb.robot_urdf("panda")
    ee = rb.end_effector("panda")
    robot = jaxkin.load_urdf(text, dtype=dtype)
    names = robot.joint_names
    n = robot.num_joints
    Bmax = max(max(args.batches), 16)
    q_all = rb.configurations(robot, Bmax, seed=args.seed)
    q_jk = jnp.asarray(q_all, dtype)

    peers: dict = {}
    if pin is not None:
        model = pin.buildModelFromXML(text)
        data = model.createData()
        pin_names = [model.names[i] for i in range(1, model.njoints)]
        perm = rb.permutation(names, pin_names)
        idx_q = [model.joints[i].idx_q for i in range(1, model.njoints)]
        idx_v = [model.joints[i].idx_v for i in range(1, model.njoints)]
        q_pin = np.zeros((Bmax, model.nq))
        q_pin[:, idx_q] = q_all[:, perm]
        # jaxkin column k <- pinocchio column idx_v of the joint named names[k]
        cols = np.empty(n, dtype=np.int64)
        cols[perm] = idx_v
        peers["pin"] = (model, data, list(q_pin), model.getFrameId(ee, pin.BODY), cols)
    if pk is not None:
        serial = pk.build_serial_chain_from_urdf(text, ee).to(dtype=torch.float32, device="cpu")
        perm = rb.permutation(names, serial.get_joint_parameter_names())
        th = torch.tensor(q_all[:, perm], dtype=torch.float32)
        cols = np.argsort(perm)  # jaxkin column k <- pk column cols[k]
        peers["pk"] = (serial, th, cols)
    if pyroki is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # float32 cast of 1.8e308 limits
            pr = pyroki.Robot.from_urdf(yourdfpy.URDF.load(io.StringIO(text), load_meshes=False))
        perm = rb.permutation(names, pr.joints.actuated_names)
        q_pr = jnp.asarray(q_all[:, perm], dtype)
        pr_ee = pr.links.names.index(ee)

        def pr_single(q):
            return pr.forward_kinematics(q)[pr_ee]  # (7,) wxyz_xyz

        def pyroki_jacobian(qb):
            """(B, 6, n) [w; v_o] world-aligned Jacobian from jacfwd of PyRoki's FK."""
            pose = jax.vmap(pr_single)(qb)  # (B, 7)
            d = jax.vmap(jax.jacfwd(pr_single))(qb)  # (B, 7, n)
            qw, qv = pose[:, 0, None, None], pose[:, 1:4, None]  # (B, 1, 1), (B, 3, 1)
            dw, dv = d[:, 0:1, :], d[:, 1:4, :]  # (B, 1, n), (B, 3, n)
            # vec(dq conj(q)) = q_w dq_v - dq_w q_v - dq_v x q_v
            cross = jnp.cross(jnp.swapaxes(dv, 1, 2), jnp.swapaxes(qv, 1, 2)).swapaxes(1, 2)
            w = 2.0 * (qw * dv - dw * qv - cross)
            return jnp.concatenate([w, d[:, 4:7, :]], axis=1)

        cols = np.argsort(perm)
        peers["pyroki"] = (pyroki_jacobian, q_pr, cols)

    print(f"robot: {robot!r}; end effector {ee!r}")

    # ---- correctness at B = 16 -----------------------------------------------------------------
    Bc = 16
    ref = {
        f: np.asarray(
            jax.jit(lambda q, f=f: jaxkin.jacobian(robot, q, ee, f))(q_jk[:Bc]), np.float64
        )
        for f in ("space", "body", "world_aligned")
    }
    check = []
    for f in ("space", "world_aligned"):
        J = jax.jit(lambda q, f=f: jaxkin.jacobian_autodiff(robot, q, ee, f))(q_jk[:Bc])
        check.append(
            {
                "library": f"jaxkin autodiff ({f}) vs closed form",
                "max abs diff": float(np.abs(np.asarray(J) - ref[f]).max()),
            }
        )
    if "pin" in peers:
        model, data, qs, fid, cols = peers["pin"]
        for rf, f in ((pin.WORLD, "space"), (pin.LOCAL, "body"),
                      (pin.LOCAL_WORLD_ALIGNED, "world_aligned")):
            J = np.stack([pin.computeFrameJacobian(model, data, qs[b], fid, rf) for b in range(Bc)])
            J = _swap(J)[..., cols]
            check.append(
                {
                    "library": f"pinocchio {rf} (f64) vs jaxkin {f}",
                    "max abs diff": float(np.abs(J - ref[f]).max()),
                }
            )
    if "pk" in peers:
        serial, th, cols = peers["pk"]
        with torch.inference_mode():
            J = serial.jacobian(th[:Bc]).numpy()
        err = np.abs(_swap(J)[..., cols] - ref["world_aligned"]).max()
        check.append(
            {"library": "pytorch_kinematics vs jaxkin world_aligned", "max abs diff": float(err)}
        )
    if "pyroki" in peers:
        fn, q_pr, cols = peers["pyroki"]
        J = np.asarray(jax.jit(fn)(q_pr[:Bc]))[..., cols]
        check.append(
            {
                "library": "pyroki jacfwd vs jaxkin world_aligned",
                "max abs diff": float(np.abs(J - ref["world_aligned"]).max()),
            }
        )
    print(
        f"correctness at B={Bc} (max abs difference of the 6 x {n} Jacobian entries, rows "
        "[w; v], columns in jaxkin's joint order):"
    )
    print_table(check, ["library", "max abs diff"])
    print()

    # ---- timing --------------------------------------------------------------------------------
    planner = rb.RepeatPlanner(args.repeats, args.budget)
    rows: list[dict] = []

    def add(lib, frame, B, r, scale=1.0, compile_s=None, note=None):
        per_call_s = r["median_s"] * scale
        planner.record((lib, frame), B, per_call_s)
        rows.append(
            {
                "library": lib,
                "frame": frame,
                "B": B,
                "us/call": per_call_s * 1e6,
                "best us": r["min_s"] * scale * 1e6,
                "configs/s": B / per_call_s,
                "compile s": compile_s,
                "repeats": r["repeats"],
                "note": note,
            }
        )

    def jax_case(lib, frame, fn, q, B):
        # jaxkin as called: its programs compile with jaxkin.compiled.OPTIONS, which a
        # plain wrapping jit would replace by XLA's defaults (--user-jit times that).
        mine = lib.startswith("jaxkin") and not args.user_jit
        r = timeit(fn, q, repeats=planner.repeats((lib, frame), B), warmup=2,
                   compiler_options=compiled.OPTIONS if mine else None)
        add(lib, frame, B, r, compile_s=r["compile_s"])

    def host_case(lib, frame, fn, B, scale=1.0, note=None):
        r = rb.time_host(fn, repeats=planner.repeats((lib, frame), B), warmup=1 if B > 4096 else 2)
        add(lib, frame, B, r, scale=scale, note=note)

    # Each case: (library, frame, make) with make(B) -> ("jax", fn, q) or
    # ("host", fn, scale, note).
    cases: list = []
    for f in ("space", "body", "world_aligned"):
        cases += [
            (
                "jaxkin closed form",
                f,
                lambda B, f=f: ("jax", lambda q: jaxkin.jacobian(robot, q, ee, f), q_jk[:B]),
            ),
            (
                "jaxkin autodiff",
                f,
                lambda B, f=f: (
                    "jax",
                    lambda q: jaxkin.jacobian_autodiff(robot, q, ee, f),
                    q_jk[:B],
                ),
            ),
        ]
    if "pyroki" in peers:
        pr_fn, q_pr, _ = peers["pyroki"]
        cases.append(("pyroki jacfwd", "world_aligned", lambda B: ("jax", pr_fn, q_pr[:B])))
    if "pk" in peers:
        serial, th, _ = peers["pk"]

        def pk_make(B):
            tb = th[:B].contiguous()

            def call():
                with torch.inference_mode():
                    return serial.jacobian(tb)

            return "host", call, 1.0, None

        cases.append(("pytorch_kinematics", "world_aligned", pk_make))
    if "pin" in peers:
        model, data, qs, fid, _ = peers["pin"]

        def pin_case(rf):
            def make(B):
                m = min(B, args.pin_cap)
                sub = qs[:m]
                note = None if m == B else f"timed {m} configs, x{B // m}"

                def loop():
                    for qi in sub:
                        pin.computeFrameJacobian(model, data, qi, fid, rf)

                return "host", loop, B / m, note

            return make

        cases += [
            (f"pinocchio {rf} (f64, loop)", f, pin_case(rf))
            for rf, f in ((pin.WORLD, "space"), (pin.LOCAL, "body"),
                          (pin.LOCAL_WORLD_ALIGNED, "world_aligned"))
        ]

    t_start = time.perf_counter()
    for B in args.batches:
        for lib, frame, make in cases:
            spec = make(B)
            if spec[0] == "jax":
                _, fn, q = spec
                jax_case(lib, frame, fn, jax.device_put(q), B)
            else:
                _, fn, scale, note = spec
                host_case(lib, frame, fn, B, scale, note)

    closed = {
        (r["frame"], r["B"]): r["us/call"] for r in rows if r["library"] == "jaxkin closed form"
    }
    for r in rows:
        if r["library"] != "jaxkin closed form":
            r["jaxkin closed form vs this"] = rb.speedup(
                closed.get((r["frame"], r["B"])), r["us/call"]
            )
    order = {"space": 0, "body": 1, "world_aligned": 2}
    rows.sort(key=lambda r: (order[r["frame"]], r["B"]))
    print(
        "us/call = median time of one batched call of B configs (best us: fastest repeat); "
        "ratios compare medians against jaxkin's closed form in the same frame at the same B "
        "(PyRoki and pytorch_kinematics give world-aligned Jacobians)"
    )
    print_table(
        rows,
        [
            "library",
            "frame",
            "B",
            "us/call",
            "best us",
            "configs/s",
            "compile s",
            "jaxkin closed form vs this",
            "note",
        ],
    )
    end_load = rb.load_average()
    print(f"\nload average at end: {end_load}; timing took {time.perf_counter() - t_start:.0f} s")
    if args.out:
        out = {
            "meta": {**device_info(), **meta, "load average at end": end_load},
            "correctness_B16": check,
            "rows": rows,
        }
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1, default=str)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
