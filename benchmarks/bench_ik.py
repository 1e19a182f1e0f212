"""IK benchmark: jaxkin against roboticstoolbox, Pinocchio, pytorch_kinematics and MR.

Protocol (issue 5): targets are FK of 1,024 configurations drawn uniformly within the joint
limits (seed 0) for the Panda (7 DOF, link panda_hand_tcp) and the UR5 (6 DOF); initial
guesses are uniform within the limits (seed 1). Success is judged by an independent FK of the
returned q in float64: Pinocchio on the robot's exported URDF for jaxkin, Pinocchio and
pytorch_kinematics (all three solve the same URDF); roboticstoolbox solves its own DH models
of the same arms (`rtb.models.DH.Panda`/`UR5`) and is judged by their `fkine`. Strict:
position < 1e-6 m, rotation < 1e-5 rad and q within limits; loose: 1e-4 m / 1e-3 rad.

Reported per solver: success (strict, strict-within-limits, loose), whole-batch wall time,
median/p95 time per target (the batch time divided evenly for batched solvers), and compile
time apart. "single seed" rows are TRAC-IK-style: one guess per target, no restarts. A line
per robot gives jaxkin's per-target latency at B = 1 (float32 defaults, 63 targets solved one
call each, after the single-target program's first call, which is reported apart).

    python benchmarks/bench_ik.py            # full protocol (a few minutes with peers)
    python benchmarks/bench_ik.py --quick    # 128 targets, jaxkin and roboticstoolbox only
    python benchmarks/bench_ik.py --robots erd   # every 6/7-DOF arm of example-robot-data

The example-robot-data rows (`ERD_ARMS`) are jaxkin alone (float32, float64 and a single seed),
loaded with `jaxkin.load_urdf` from the files as shipped and judged by Pinocchio's FK of the
same files, with 1,024 targets each (128 with --quick); one table is printed per arm as it
finishes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _harness import device_info, print_table

STRICT = (1e-6, 1e-5)
LOOSE = (1e-4, 1e-3)


def rot_angle(R):
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(c)


def judge(T_got, T_want, q, lower, upper):
    pos = np.linalg.norm(T_got[..., :3, 3] - T_want[..., :3, 3], axis=-1)
    rot = rot_angle(np.swapaxes(T_got[..., :3, :3], -1, -2) @ T_want[..., :3, :3])
    inside = np.all((q >= lower - 1e-9) & (q <= upper + 1e-9), axis=-1)
    ok = np.isfinite(pos) & np.isfinite(rot)
    out = {}
    for name, (pt, rt) in (("strict", STRICT), ("loose", LOOSE)):
        hit = ok & (pos < pt) & (rot < rt)
        out[name] = float(hit.mean())
        out[name + "_in_limits"] = float((hit & inside).mean())
    return out


class PinFK:
    """Float64 Pinocchio FK of one frame, on the URDF that jaxkin exports."""

    def __init__(self, robot, link):
        import pinocchio as pin

        from jaxkin.model.urdf import to_urdf

        self.pin = pin
        self.urdf = to_urdf(robot)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(link)
        # jaxkin's q order -> Pinocchio's (revolute joints only for these arms).
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.perm = [robot.joint_names.index(n) for n in names]

    def q_pin(self, q):
        return np.asarray(q, np.float64)[..., self.perm]

    def __call__(self, q):
        q = np.asarray(q, np.float64)
        out = np.empty((*q.shape[:-1], 4, 4))
        for i, qi in enumerate(q.reshape(-1, q.shape[-1])):
            self.pin.framesForwardKinematics(self.model, self.data, self.q_pin(qi))
            out.reshape(-1, 4, 4)[i] = self.data.oMf[self.frame].homogeneous
        return out


ERD_ARMS = {
    # name: (URDF inside example-robot-data's robots/ folder, end-effector link)
    "erd:ur3": ("ur_description/urdf/ur3_robot.urdf", "ee_link"),
    "erd:ur5": ("ur_description/urdf/ur5_robot.urdf", "ee_link"),
    "erd:ur10": ("ur_description/urdf/ur10_robot.urdf", "ee_link"),
    "erd:panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "erd:kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "erd:xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "erd:z1": ("z1_description/urdf/z1.urdf", "gripperStator"),
    "erd:talos_left_arm": ("talos_data/robots/talos_left_arm.urdf", "wrist_left_ft_tool_link"),
}
"""The 6- and 7-DOF arms of example-robot-data (issue 12's sweep). Their gripper coordinates
(Panda, Z1, TALOS) do not move the end effector; the solver leaves them at their seeds."""


def erd_path(name):
    import importlib.metadata
    import pathlib

    dist = importlib.metadata.distribution("example-robot-data")
    root = pathlib.Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    return root / ERD_ARMS[name][0]


class FileFK(PinFK):
    """Float64 Pinocchio FK of one frame, on the original URDF file (not jaxkin's export).

    Coordinates are matched by joint name; Pinocchio's (cos, sin) pair of a continuous joint
    is filled from the angle, and joints jaxkin does not have as coordinates (a mimic
    finger) are left at 0, which does not move the frame measured.
    """

    def __init__(self, path, robot, link):
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromUrdf(str(path))
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(link, pin.BODY)  # the link, not its joint
        self.slots = []  # (index into jaxkin's q or -1, idx_q, nq)
        for i in range(1, self.model.njoints):
            j, nm = self.model.joints[i], self.model.names[i]
            k = robot.joint_names.index(nm) if nm in robot.joint_names else -1
            self.slots.append((k, j.idx_q, j.nq))

    def q_pin(self, q):
        out = self.pin.neutral(self.model)
        for k, iq, nq in self.slots:
            if k >= 0:
                out[iq:iq + nq] = [np.cos(q[k]), np.sin(q[k])] if nq == 2 else q[k]
        return out



def problem(name, n):
    import jax
    import jax.numpy as jnp

    import jaxkin

    if name in ERD_ARMS:
        path = erd_path(name)
        robot = jaxkin.load_urdf(str(path), dtype=jnp.float64)
        link = ERD_ARMS[name][1]
    else:
        robot = jaxkin.robots.get(name, dtype=jnp.float64)
        link = "panda_hand_tcp" if name == "panda" else jaxkin.robots.end_effector(robot)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    lo_s, hi_s = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    q_true = np.asarray(jax.random.uniform(jax.random.PRNGKey(0), (n, len(lo)), jnp.float64,
                                           lo_s, hi_s))
    q_guess = np.asarray(jax.random.uniform(jax.random.PRNGKey(1), (n, len(lo)), jnp.float64,
                                            lo_s, hi_s))
    fk = FileFK(path, robot, link) if name in ERD_ARMS else PinFK(robot, link)
    return robot, link, q_true, q_guess, fk(q_true), fk, lo, hi


def run_jaxkin(rows, name, robot, link, targets, q_guess, fk, lo, hi, dtype, label, **kw):
    import jax
    import jax.numpy as jnp

    import jaxkin

    T = jnp.asarray(targets, dtype)
    r = robot.astype(dtype)
    q0 = None if "q0" not in kw else jnp.asarray(kw.pop("q0"), dtype)
    t0 = time.perf_counter()
    res = jax.block_until_ready(jaxkin.solve_ik(r, T, link, key=jax.random.PRNGKey(2), q0=q0,
                                                **kw))
    first = time.perf_counter() - t0
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        res = jax.block_until_ready(jaxkin.solve_ik(r, T, link, key=jax.random.PRNGKey(2),
                                                    q0=q0, **kw))
        times.append(time.perf_counter() - t0)
    wall = float(np.median(times))
    q = np.asarray(res.q, np.float64)
    # Limits as the solver holds them (float32 rounding of a limit is not a violation).
    lo_d, hi_d = np.asarray(lo, dtype).astype(np.float64), np.asarray(hi, dtype).astype(np.float64)
    row = {"robot": name, "solver": label, "dtype": str(jnp.dtype(dtype)),
           **judge(fk(q), targets, q, lo_d, hi_d),
           "batch_s": wall, "per_target_ms_med": 1e3 * wall / len(q),
           "per_target_ms_p95": 1e3 * wall / len(q), "compile_s": first - wall,
           "iters_max": int(np.max(np.asarray(res.iterations)))}
    rows.append(row)


def run_latency(name, robot, link, targets, dtype, count=64):
    """Per-target latency of `solve_ik` defaults at B = 1 (one target per call, after the
    single-target program's compile), printed as one line."""
    import jax
    import jax.numpy as jnp

    import jaxkin

    r = robot.astype(dtype)
    T = jnp.asarray(targets[:count], dtype)
    t0 = time.perf_counter()
    jax.block_until_ready(jaxkin.solve_ik(r, T[0], link))
    first = time.perf_counter() - t0
    times, ok = [], 0
    for i in range(1, len(T)):
        t0 = time.perf_counter()
        res = jax.block_until_ready(jaxkin.solve_ik(r, T[i], link))
        times.append(time.perf_counter() - t0)
        ok += bool(res.success)
    print(f"{name}: B=1 latency, jaxkin solve_ik defaults, {jnp.dtype(dtype)}: median "
          f"{1e3 * np.median(times):.2f} ms, p95 {1e3 * np.percentile(times, 95):.2f} ms over "
          f"{len(times)} targets ({ok} reported solved); first call {first:.1f} s")


def run_rtb(rows, name, q_true, q_guess, restarts):
    import roboticstoolbox as rtb

    model = rtb.models.DH.Panda() if name == "panda" else rtb.models.DH.UR5()
    lo, hi = model.qlim[0], model.qlim[1]
    ets = model.ets()  # the C++ solvers live on the ETS
    q_true = np.clip(q_true, lo, hi)
    targets = np.stack([ets.eval(q) for q in q_true])
    q_guess = np.clip(q_guess, lo, hi)
    qs, per = [], []
    t_all = time.perf_counter()
    for T, g in zip(targets, q_guess, strict=True):
        t0 = time.perf_counter()
        if restarts:
            sol = ets.ik_LM(T, q0=g, ilimit=30, slimit=100, tol=1e-12, joint_limits=True)
        else:
            sol = ets.ik_LM(T, q0=g, ilimit=100, slimit=1, tol=1e-12, joint_limits=True)
        per.append(time.perf_counter() - t0)
        qs.append(sol.q)
    wall = time.perf_counter() - t_all
    q = np.stack(qs)
    T_got = np.stack([model.fkine(qi).A for qi in q])  # the Python FK, apart from the solver
    rows.append({"robot": name, "solver": "rtb ik_LM " + ("100 searches" if restarts
                                                          else "single seed"),
                 "dtype": "float64", **judge(T_got, targets, q, lo, hi), "batch_s": wall,
                 "per_target_ms_med": 1e3 * float(np.median(per)),
                 "per_target_ms_p95": 1e3 * float(np.percentile(per, 95)), "compile_s": 0.0,
                 "iters_max": -1})


def run_pin_clik(rows, name, targets, q_guess, fk, lo, hi, n):
    """Pinocchio's documented CLIK loop (damped pseudo-inverse on log6), no limits."""
    pin = fk.pin
    model, data, frame = fk.model, fk.data, fk.frame
    qs, per = [], []
    t_all = time.perf_counter()
    for T, g in zip(targets[:n], q_guess[:n], strict=True):
        t0 = time.perf_counter()
        oMdes = pin.SE3(T[:3, :3], T[:3, 3])
        q = fk.q_pin(g)
        for _ in range(1000):
            pin.framesForwardKinematics(model, data, q)
            iMd = data.oMf[frame].actInv(oMdes)
            err = pin.log(iMd).vector
            if np.linalg.norm(err) < 1e-7:
                break
            J = pin.computeFrameJacobian(model, data, q, frame)  # LOCAL frame
            J = -pin.Jlog6(iMd.inverse()) @ J
            v = -J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(6), err)
            q = pin.integrate(model, q, v * 0.5)
        per.append(time.perf_counter() - t0)
        back = np.empty_like(q)
        back[fk.perm] = q
        qs.append(back)
    wall = time.perf_counter() - t_all
    q = np.stack(qs)
    rows.append({"robot": name, "solver": f"pinocchio CLIK ({n} targets)", "dtype": "float64",
                 **judge(fk(q), targets[:n], q, lo, hi), "batch_s": wall * len(targets) / n,
                 "per_target_ms_med": 1e3 * float(np.median(per)),
                 "per_target_ms_p95": 1e3 * float(np.percentile(per, 95)), "compile_s": 0.0,
                 "iters_max": -1})


def run_pk(rows, name, link, targets, fk, lo, hi):
    import pytorch_kinematics as pk
    import torch

    torch.set_num_threads(2)
    chain = pk.build_serial_chain_from_urdf(fk.urdf.encode(), link).to(dtype=torch.float64)
    lim = torch.tensor(np.stack([lo, hi], -1), dtype=torch.float64)
    ik = pk.PseudoInverseIK(chain, max_iterations=100, num_retries=10, joint_limits=lim,
                            early_stopping_any_converged=True, lr=0.2)
    goal = pk.Transform3d(matrix=torch.tensor(targets, dtype=torch.float64))
    t0 = time.perf_counter()
    sol = ik.solve(goal)
    wall = time.perf_counter() - t0
    # Best retry per target by its own error, then judged independently.
    err = (sol.err_pos + sol.err_rot).detach().numpy()
    best = np.argmin(err, axis=-1)
    q_all = sol.solutions.detach().numpy()
    q = q_all[np.arange(len(best)), best]
    order = [chain.get_joint_parameter_names().index(j) for j in fk.model.names[1:]]
    q_ours = np.empty_like(q)
    q_ours[:, fk.perm] = q[:, order]
    rows.append({"robot": name, "solver": "pytorch_kinematics PseudoInverseIK 10 retries",
                 "dtype": "float64", **judge(fk(q_ours), targets, q_ours, lo, hi),
                 "batch_s": wall, "per_target_ms_med": 1e3 * wall / len(q),
                 "per_target_ms_p95": 1e3 * wall / len(q), "compile_s": 0.0, "iters_max": -1})


def run_mr(rows, name, robot, link, targets, q_guess, fk, lo, hi, n):
    import modern_robotics as mr

    import jaxkin

    B_rows, M = jaxkin.to_poe(robot, link, body=True)
    B, M = np.asarray(B_rows).T, np.asarray(M)
    qs, per = [], []
    t_all = time.perf_counter()
    for T, g in zip(targets[:n], q_guess[:n], strict=True):
        t0 = time.perf_counter()
        q, _ = mr.IKinBody(B, M, T, g, 1e-6, 1e-7)
        per.append(time.perf_counter() - t0)
        qs.append(q)
    wall = time.perf_counter() - t_all
    q = np.stack(qs)
    rows.append({"robot": name, "solver": f"modern_robotics IKinBody ({n} targets)",
                 "dtype": "float64", **judge(fk(q), targets[:n], q, lo, hi),
                 "batch_s": wall * len(targets) / n,
                 "per_target_ms_med": 1e3 * float(np.median(per)),
                 "per_target_ms_p95": 1e3 * float(np.percentile(per, 95)), "compile_s": 0.0,
                 "iters_max": -1})


COLUMNS = ["robot", "solver", "dtype", "strict", "strict_in_limits", "loose", "loose_in_limits",
           "batch_s", "per_target_ms_med", "per_target_ms_p95", "compile_s", "iters_max"]


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--robots", default="panda,ur5",
                    help="comma-separated: bundled robots (panda, ur5, ...), example-robot-data "
                         f"arms ({', '.join(ERD_ARMS)}), or 'erd' for all of those arms")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--emitters", action="store_true",
                    help="also time jaxkin's defaults compiled with XLA's default emitters "
                         "(jaxkin.compiled.use_options(False)) beside its own choice")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    n = 128 if args.quick else 1024
    print(device_info())
    rows: list[dict] = []
    names = []
    for name in args.robots.split(","):
        names += list(ERD_ARMS) if name == "erd" else [name]
    for name in names:
        robot, link, q_true, q_guess, targets, fk, lo, hi = problem(name, n)
        for dtype in ("float32", "float64"):
            run_jaxkin(rows, name, robot, link, targets, q_guess, fk, lo, hi, dtype,
                       "jaxkin solve_ik (defaults)")
        run_latency(name, robot, link, targets, "float32")
        if args.emitters:
            from jaxkin import compiled

            compiled.use_options(False)
            for dtype in ("float32", "float64"):
                run_jaxkin(rows, name, robot, link, targets, q_guess, fk, lo, hi, dtype,
                           "jaxkin defaults, XLA default emitters")
            compiled.use_options(True)
        run_jaxkin(rows, name, robot, link, targets, q_guess, fk, lo, hi, "float64",
                   "jaxkin single seed", q0=q_guess, restarts=1, seed_pool=0,
                   attempt_iters=100)
        if args.no_peers or name in ERD_ARMS:
            print_table([r for r in rows if r["robot"] == name], COLUMNS)
            continue
        peers = [("rtb", run_rtb, (rows, name, q_true, q_guess, True)),
                 ("rtb", run_rtb, (rows, name, q_true, q_guess, False)),
                 ("pinocchio", run_pin_clik, (rows, name, targets, q_guess, fk, lo, hi,
                                              min(n, 256)))]
        if not args.quick:
            peers += [("pytorch_kinematics", run_pk, (rows, name, link, targets, fk, lo, hi)),
                      ("modern_robotics", run_mr, (rows, name, robot, link, targets, q_guess,
                                                   fk, lo, hi, 128))]
        for label, fn, fn_args in peers:
            try:
                fn(*fn_args)
            except Exception as e:  # a missing or broken peer is reported, not fatal
                print(f"[{label} skipped: {type(e).__name__}: {e}]")
    print_table(rows, COLUMNS)
    by = {(r["robot"], r["solver"], r["dtype"]): r for r in rows}
    for name in names:
        ours = by.get((name, "jaxkin solve_ik (defaults)", "float64"))
        peer = by.get((name, "rtb ik_LM 100 searches", "float64"))
        if ours and peer:
            print(f"{name}: rtb ik_LM (100 searches) batch time / jaxkin = "
                  f"{peer['batch_s'] / ours['batch_s']:.2f}")
    return rows


if __name__ == "__main__":
    main()
