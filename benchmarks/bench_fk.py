"""Forward kinematics on CPU: jaxkin vs Pinocchio, pytorch_kinematics and PyRoki, side by side.

Every library reads the same URDF text (`robots_for_bench`: Panda and UR5 exported from
`jaxkin.robots` with `jaxkin.to_urdf`, and a synthetic 31-DOF humanoid) and gets the same
random configurations (uniform within the limits, numpy seed 0, permuted to each library's
joint order by name). Two operations per robot:

* ``ee pose``: the end-effector pose only. jaxkin `link_pose` (traces the ancestors of the
  link only); Pinocchio `forwardKinematics` + `updateFramePlacement` of that frame;
  pytorch_kinematics `build_serial_chain_from_urdf(...).forward_kinematics(th)` (end_only);
  PyRoki has no single-link FK, so its row is `forward_kinematics` (all links) indexed at the
  end effector inside the jitted function.
* ``all links``: world poses of every URDF link. jaxkin `forward_kinematics` ->
  (B, n_links, 4, 4); Pinocchio `framesForwardKinematics` (joints and all frames, left in
  `pin.Data`, not copied out); pytorch_kinematics `chain.forward_kinematics(th)` (a dict of
  `Transform3d`, what users call) and `chain.forward_kinematics_tensor(th)` (the
  (n_frames, B, 4, 4) tensor underneath); PyRoki `Robot.forward_kinematics` -> (B, n_links, 7)
  wxyz_xyz, with its default `fori_loop` and with ``unroll_fk=True``.

How each library runs: jaxkin and PyRoki are jitted (the robot closed over as constants),
compile time measured apart with ``jit(f).lower(q).compile()`` and reported, each timed call
ending in `block_until_ready` (`_harness.timeit`); pytorch_kinematics runs eagerly on the CPU
in float32 under `torch.inference_mode()`; Pinocchio is a Python loop over configurations in
float64 (its Python bindings are double precision), timed on at most ``--pin-cap`` configurations
per call and extrapolated linearly to B (stated in the output). Every library is limited to one CPU
thread by default (`--threads`; see benchmarks/README.md for why). Every number is the median
over repeats (repeats adapt to a time budget per measurement, at least 3).

Correctness is checked once per library at B = 16 before timing: the largest absolute
difference of the end-effector pose (and of all common links) from jaxkin, printed, so a
mis-mapped joint order would show up as an O(1) difference. Nothing is asserted.

Usage::

    python benchmarks/bench_fk.py                         # B = 1 ... 65536, all robots
    python benchmarks/bench_fk.py --quick                 # B up to 4096, fewer repeats
    python benchmarks/bench_fk.py --robots panda,humanoid --out fk.json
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

FULL_BATCHES = (1, 16, 256, 4096, 65536, 262144, 1048576)
QUICK_BATCHES = (1, 16, 256, 4096)


def _parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--robots",
        default="panda,ur5,humanoid",
        help="comma-separated subset of panda,ur5,humanoid",
    )
    p.add_argument(
        "--batches", default=None, help="comma-separated batch sizes (default 1,16,256,4096,65536)"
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
    p.add_argument(
        "--peer-max-batch",
        type=int,
        default=65536,
        help="largest B timed for the peers (jaxkin runs every B; default 65536)",
    )
    p.add_argument(
        "--both-cores",
        action="store_true",
        help="after the one-thread tables, rerun jaxkin alone with XLA's default threads in a "
        "subprocess and print that table too",
    )
    p.add_argument(
        "--huge-pages",
        action="store_true",
        help="after the one-thread tables, rerun jaxkin alone in a subprocess whose malloc "
        "asks for transparent huge pages (GLIBC_TUNABLES=glibc.malloc.hugetlb=1; see "
        "benchmarks/README.md) and print that table too",
    )
    p.add_argument("--jaxkin-only", action="store_true", help=argparse.SUPPRESS)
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
    args.robots = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    return args


def main() -> None:
    args = _parse()
    import robots_for_bench as rb

    threads = rb.configure_threads(args.threads)  # before jax / torch are imported

    import jax
    import jax.numpy as jnp
    import numpy as np
    from _harness import device_info, print_header, print_table, timeit

    import jaxkin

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
        import jaxlie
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
        "output memory": rb.huge_pages(),
    }
    print_header(
        "bench_fk: forward kinematics, jaxkin vs Pinocchio / pytorch_kinematics / PyRoki (CPU)",
        meta,
    )

    results: dict = {"meta": {**device_info(), **meta}, "robots": {}}
    for rname in args.robots:
        results["robots"][rname] = _bench_robot(
            rname,
            args,
            jax,
            jnp,
            np,
            dtype,
            rb,
            jaxkin,
            pin,
            pk,
            torch,
            pyroki,
            jaxlie if pyroki else None,
            yourdfpy if pyroki else None,
            timeit,
            print_table,
        )
    end_load = rb.load_average()
    print(f"load average at end: {end_load}")
    results["meta"]["load average at end"] = end_load
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1, default=str)
        print(f"wrote {args.out}")
    same = ["--jaxkin-only", "--robots", ",".join(args.robots),
            "--batches", ",".join(str(b) for b in args.batches),
            "--repeats", str(args.repeats), "--budget", str(args.budget),
            *(["--user-jit"] if args.user_jit else [])]
    if args.huge_pages and not args.jaxkin_only:
        rb.rerun_with_huge_pages(__file__, ["--threads", str(args.threads), *same],
                                 "jaxkin alone, malloc asking for huge pages, same batches")
    if args.both_cores and not args.jaxkin_only:
        import subprocess

        cmd = [sys.executable, os.path.abspath(__file__), "--threads", "0", *same]
        print("=== jaxkin with XLA's default threads (both cores), same batches ===", flush=True)
        subprocess.run(cmd, check=True)


def _bench_robot(
    rname,
    args,
    jax,
    jnp,
    np,
    dtype,
    rb,
    jaxkin,
    pin,
    pk,
    torch,
    pyroki,
    jaxlie,
    yourdfpy,
    timeit,
    print_table,
) -> dict:
    text = rb.robot_urdf(rname)
    ee = rb.end_effector(rname)

    # ---- load the same URDF into every library (setup time reported, not part of the ratio)
    setup: dict[str, float] = {}
    t0 = time.perf_counter()
    robot = jaxkin.load_urdf(text, dtype=dtype)
    setup["jaxkin"] = time.perf_counter() - t0
    names = robot.joint_names
    ee_index = robot.link_index(ee)
    Bmax = max(max(args.batches), 16)
    q_all = rb.configurations(robot, Bmax, seed=args.seed)  # float64, jaxkin order

    peers: dict = {}
    if args.jaxkin_only:
        pin = pk = pyroki = None
    if pin is not None:
        t0 = time.perf_counter()
        model = pin.buildModelFromXML(text)
        data = model.createData()
        setup["pinocchio"] = time.perf_counter() - t0
        pin_names = [model.names[i] for i in range(1, model.njoints)]
        idx_q = [model.joints[i].idx_q for i in range(1, model.njoints)]
        perm = rb.permutation(names, pin_names)
        q_pin = np.zeros((Bmax, model.nq))
        q_pin[:, idx_q] = q_all[:, perm]
        peers["pin"] = (model, data, list(q_pin), model.getFrameId(ee, pin.BODY))
    if pk is not None:
        t0 = time.perf_counter()
        chain = pk.build_chain_from_urdf(text).to(dtype=torch.float32, device="cpu")
        setup["pytorch_kinematics"] = time.perf_counter() - t0
        serial = pk.build_serial_chain_from_urdf(text, ee).to(dtype=torch.float32, device="cpu")
        th = torch.tensor(
            q_all[:, rb.permutation(names, chain.get_joint_parameter_names())], dtype=torch.float32
        )
        # The serial chain takes only the coordinates that move the end effector.
        chain_names = [names[i] for i in robot.chain_coordinates(ee)]
        sub = rb.permutation(chain_names, serial.get_joint_parameter_names())
        cols = np.asarray(robot.chain_coordinates(ee))[sub]
        th_serial = torch.tensor(q_all[:, cols], dtype=torch.float32)
        peers["pk"] = (chain, serial, th, th_serial)
    if pyroki is not None:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            # "overflow encountered in cast": URDF velocity limits of 1.8e308 (what to_urdf
            # writes for "unknown") become inf in float32; irrelevant to FK.
            warnings.simplefilter("ignore", RuntimeWarning)
            urdf = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False)
            pr = pyroki.Robot.from_urdf(urdf)
        setup["pyroki"] = time.perf_counter() - t0
        q_pr = jnp.asarray(q_all[:, rb.permutation(names, pr.joints.actuated_names)], dtype)
        peers["pyroki"] = (pr, q_pr, pr.links.names.index(ee))
    q_jk = jnp.asarray(q_all, dtype)

    print(f"=== {rname}: {robot!r}; end effector {ee!r} ===")
    print("setup (URDF -> model), s: " + ", ".join(f"{k} {v:.3f}" for k, v in setup.items()))

    # ---- correctness at B = 16 ------------------------------------------------------------
    Bc = 16
    T_all = np.asarray(
        jax.jit(lambda q: jaxkin.forward_kinematics(robot, q))(q_jk[:Bc]), np.float64
    )
    T_ee = np.asarray(jax.jit(lambda q: jaxkin.link_pose(robot, q, ee))(q_jk[:Bc]), np.float64)
    links = robot.link_names
    check = [
        {
            "library": "jaxkin link_pose vs forward_kinematics",
            "ee max abs diff": float(np.abs(T_ee - T_all[:, ee_index]).max()),
            "all-links max abs diff": None,
            "links compared": 1,
        }
    ]
    if "pin" in peers:
        model, data, qs, fid = peers["pin"]
        ee_err, all_err, n = 0.0, 0.0, 0
        for b in range(Bc):
            pin.framesForwardKinematics(model, data, qs[b])
            ee_err = max(ee_err, np.abs(data.oMf[fid].homogeneous - T_ee[b]).max())
            for i, link in enumerate(links):
                if model.existFrame(link, pin.BODY):
                    M = data.oMf[model.getFrameId(link, pin.BODY)].homogeneous
                    all_err = max(all_err, np.abs(M - T_all[b, i]).max())
                    n += b == 0
        check.append(
            {
                "library": "pinocchio (f64)",
                "ee max abs diff": ee_err,
                "all-links max abs diff": all_err,
                "links compared": n,
            }
        )
    if "pk" in peers:
        chain, serial, th, th_serial = peers["pk"]
        with torch.inference_mode():
            out = chain.forward_kinematics(th[:Bc])
            ee_s = serial.forward_kinematics(th_serial[:Bc]).get_matrix().numpy()
        common = [(i, link) for i, link in enumerate(links) if link in out]
        all_err = max(
            np.abs(out[link].get_matrix().numpy() - T_all[:, i]).max() for i, link in common
        )
        check.append(
            {
                "library": "pytorch_kinematics",
                "ee max abs diff": float(np.abs(out[ee].get_matrix().numpy() - T_ee).max()),
                "all-links max abs diff": float(all_err),
                "links compared": len(common),
            }
        )
        check.append(
            {
                "library": "pytorch_kinematics serial chain",
                "ee max abs diff": float(np.abs(ee_s - T_ee).max()),
                "all-links max abs diff": None,
                "links compared": 1,
            }
        )
    if "pyroki" in peers:
        pr, q_pr, pr_ee = peers["pyroki"]
        P = np.asarray(jaxlie.SE3(pr.forward_kinematics(q_pr[:Bc])).as_matrix(), np.float64)
        common = [
            (i, pr.links.names.index(link))
            for i, link in enumerate(links)
            if link in pr.links.names
        ]
        all_err = max(np.abs(P[:, k] - T_all[:, i]).max() for i, k in common)
        check.append(
            {
                "library": "pyroki",
                "ee max abs diff": float(np.abs(P[:, pr_ee] - T_ee).max()),
                "all-links max abs diff": float(all_err),
                "links compared": len(common),
            }
        )
    print(
        f"correctness at B={Bc} (max |T_peer - T_jaxkin| over the 4x4 entries; float32 "
        "rounding is ~1e-6, a mis-mapped joint would be O(1)):"
    )
    print_table(check, ["library", "ee max abs diff", "all-links max abs diff", "links compared"])
    print()

    # ---- timing ------------------------------------------------------------------------------
    timer = rb.RepeatPlanner(args.repeats, args.budget)
    rows: list[dict] = []

    def add(lib, op, B, r, scale=1.0, compile_s=None, note=None):
        per_call_s = r["median_s"] * scale
        timer.record((lib, op), B, per_call_s)
        rows.append(
            {
                "library": lib,
                "op": op,
                "B": B,
                "us/call": per_call_s * 1e6,
                "best us": r["min_s"] * scale * 1e6,
                "configs/s": B / per_call_s,
                "compile s": compile_s,
                "repeats": r["repeats"],
                "note": note,
            }
        )

    from jaxkin import compiled

    def jax_case(lib, op, fn, q, B):
        # jaxkin as called: its programs compile with jaxkin.compiled.OPTIONS, which a
        # plain wrapping jit would replace by XLA's defaults (--user-jit times that).
        mine = lib.startswith("jaxkin") and not args.user_jit
        r = timeit(fn, q, repeats=timer.repeats((lib, op), B), warmup=2,
                   compiler_options=compiled.OPTIONS if mine else None)
        add(lib, op, B, r, compile_s=r["compile_s"])

    def host_case(lib, op, fn, B, scale=1.0, note=None):
        r = rb.time_host(fn, repeats=timer.repeats((lib, op), B), warmup=1 if B > 4096 else 2)
        add(lib, op, B, r, scale=scale, note=note)

    # Each case: (library, op, make) with make(B) -> ("jax", fn, q) or ("host", fn, scale, note).
    cases: list = [
        (
            "jaxkin",
            "ee pose",
            lambda B: ("jax", lambda q: jaxkin.link_pose(robot, q, ee), q_jk[:B]),
        ),
        (
            "jaxkin",
            "all links",
            lambda B: ("jax", lambda q: jaxkin.forward_kinematics(robot, q), q_jk[:B]),
        ),
    ]
    if "pyroki" in peers:
        pr, q_pr, pr_ee = peers["pyroki"]
        cases += [
            (
                "pyroki",
                "ee pose",
                lambda B: ("jax", lambda q: pr.forward_kinematics(q)[..., pr_ee, :], q_pr[:B]),
            ),
            ("pyroki", "all links", lambda B: ("jax", pr.forward_kinematics, q_pr[:B])),
            (
                "pyroki unroll_fk",
                "all links",
                lambda B: ("jax", lambda q: pr.forward_kinematics(q, unroll_fk=True), q_pr[:B]),
            ),
        ]
    if "pk" in peers:
        chain, serial, th, th_serial = peers["pk"]

        def torch_call(f, t):
            def call():
                with torch.inference_mode():
                    return f(t)

            return call

        cases += [
            (
                "pytorch_kinematics",
                "ee pose",
                lambda B: (
                    "host",
                    torch_call(serial.forward_kinematics, th_serial[:B].contiguous()),
                    1.0,
                    None,
                ),
            ),
            (
                "pytorch_kinematics",
                "all links",
                lambda B: (
                    "host",
                    torch_call(chain.forward_kinematics, th[:B].contiguous()),
                    1.0,
                    None,
                ),
            ),
            (
                "pytorch_kinematics tensor",
                "all links",
                lambda B: (
                    "host",
                    torch_call(chain.forward_kinematics_tensor, th[:B].contiguous()),
                    1.0,
                    None,
                ),
            ),
        ]
    if "pin" in peers:
        model, data, qs, fid = peers["pin"]

        def pin_ee(sub):
            for qi in sub:
                pin.forwardKinematics(model, data, qi)
                pin.updateFramePlacement(model, data, fid)

        def pin_all(sub):
            for qi in sub:
                pin.framesForwardKinematics(model, data, qi)

        def pin_case(loop):
            def make(B):
                m = min(B, args.pin_cap)
                note = None if m == B else f"timed {m} configs, x{B // m}"
                sub = qs[:m]
                return "host", lambda: loop(sub), B / m, note

            return make

        cases += [
            ("pinocchio (f64, loop)", "ee pose", pin_case(pin_ee)),
            ("pinocchio (f64, loop)", "all links", pin_case(pin_all)),
        ]

    for B in args.batches:
        for lib, op, make in cases:
            if lib != "jaxkin" and B > args.peer_max_batch:
                continue
            spec = make(B)
            if spec[0] == "jax":
                _, fn, q = spec
                jax_case(lib, op, fn, jax.device_put(q), B)
            else:
                _, fn, scale, note = spec
                host_case(lib, op, fn, B, scale, note)

    # ---- ratios against jaxkin on the same op and B --------------------------------------------
    ref = {(r["op"], r["B"]): r["us/call"] for r in rows if r["library"] == "jaxkin"}
    for r in rows:
        if r["library"] != "jaxkin":
            r["jaxkin vs peer"] = rb.speedup(ref.get((r["op"], r["B"])), r["us/call"])
    order = {"ee pose": 0, "all links": 1}
    rows.sort(key=lambda r: (order[r["op"]], r["B"]))
    print(
        f"--- {rname}: us/call = median time of one batched call of B configs (best us: "
        "fastest repeat), configs/s = B / median; 'jaxkin vs peer' compares the medians of "
        "the same op at the same B ---"
    )
    print_table(
        rows,
        [
            "library",
            "op",
            "B",
            "us/call",
            "best us",
            "configs/s",
            "compile s",
            "jaxkin vs peer",
            "note",
        ],
    )
    print()
    roof = _roofline(jax, jnp, np, jaxkin, robot, ee, q_jk, rows, timeit, print_table,
                     max(args.batches))
    return {
        "roofline": roof,
        "urdf_links": robot.num_links,
        "num_joints": robot.num_joints,
        "end_effector": ee,
        "setup_s": setup,
        "correctness_B16": check,
        "rows": rows,
    }


def _roofline(jax, jnp, np, jaxkin, robot, ee, q_jk, rows, timeit, print_table, B):
    """What bounds each jaxkin op at the largest B, from its compiled program and this machine.

    * bytes written per configuration: the output of the op;
    * write-only kernel: a program that writes an output of the same shape and dtype from q and
      does nothing else (a broadcast and one multiply), timed in the same run: the memory
      bound of writing that output (fresh output buffers included, as for the op itself);
    * fusions and ops: kernels XLA emits for the op's program (each one pass over its data);
      temp bytes: XLA's buffer assignment (`memory_analysis`) per configuration.
    """
    q = jax.device_put(q_jk[:B])
    ops = {"ee pose": lambda q: jaxkin.link_pose(robot, q, ee),
           "all links": lambda q: jaxkin.forward_kinematics(robot, q)}
    out_rows = []
    for op, fn in ops.items():
        compiled = jax.jit(fn).lower(q).compile()
        hlo = compiled.as_text()
        shape = jax.eval_shape(fn, q)
        per_cfg = shape.size * np.dtype(shape.dtype).itemsize / B
        mem = compiled.memory_analysis()
        temp = getattr(mem, "temp_size_in_bytes", None) if mem is not None else None

        def write_only(q, shape=shape):
            lead = q[:, :1].reshape((B,) + (1,) * (len(shape.shape) - 1))
            return jnp.broadcast_to(lead, shape.shape) * 2.0

        w = timeit(write_only, q, repeats=10)
        got = [r for r in rows if r["library"] == "jaxkin" and r["op"] == op and r["B"] == B]
        cfg_s = got[0]["configs/s"] if got else None
        bound = B / w["median_s"]
        out_rows.append({
            "op": op, "B": B, "bytes out/cfg": per_cfg,
            "temp bytes/cfg": None if temp is None else temp / B,
            "fusions": hlo.count(" fusion("), "HLO ops": hlo.count(" = "),
            "jaxkin configs/s": cfg_s, "write-only configs/s": bound,
            "fraction of write bound": None if cfg_s is None else cfg_s / bound,
        })
    print(f"--- roofline at B={B} (float32, one run): the op against a write-only kernel "
          "with the same output ---")
    print_table(out_rows, ["op", "B", "bytes out/cfg", "temp bytes/cfg", "fusions", "HLO ops",
                           "jaxkin configs/s", "write-only configs/s",
                           "fraction of write bound"])
    print()
    return out_rows


if __name__ == "__main__":
    main()
