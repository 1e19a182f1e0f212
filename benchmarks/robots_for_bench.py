"""Shared setup of `bench_fk.py` and `bench_jacobian.py`: robot URDFs, configurations, timers.

Every library in the benchmarks reads the same URDF text, so they all compute the same model:

* ``panda``: `jaxkin.robots.panda()` (arm + Franka Hand frames) exported with `jaxkin.to_urdf`;
  end effector ``panda_hand_tcp`` (`jaxkin.robots.end_effector("panda")`).
* ``ur5``: `jaxkin.robots.ur5()` (Modern Robotics Example 4.5) exported likewise; end
  effector ``ee``.
* ``humanoid``: a **synthetic** fixed-base humanoid written here (`humanoid_urdf`), not a
  real robot's description: 31 revolute joints (2 legs x 6, waist 3, 2 arms x 7, neck 2) and
  9 fixed frames (pelvis and torso IMUs, foot soles, toes, palms, a head camera in the optical
  convention), 41 links. Its topology follows the Unitree G1 (29/23-DOF class humanoids: hip
  pitch-roll-yaw, knee, ankle pitch-roll; waist yaw-roll-pitch; shoulder pitch-roll-yaw, elbow,
  wrist roll-pitch-yaw), with link lengths of a ~1.3 m robot chosen by hand, a few rotated
  joint origins (tilted shoulder and hip mounts) and axis-aligned joint axes, as in most
  humanoid URDFs. No meshes, no inertials: only kinematics matter here. End effector
  ``left_palm``.

Configurations are uniform within the joint limits, drawn once with
``numpy.random.default_rng(seed)`` (seed 0) in jaxkin's ``robot.joint_names`` order for the
largest batch; a batch of B uses the first B rows. Each peer gets the same numbers permuted to
its own joint order (`permutation`).

The timers here complement `_harness.timeit` (which times jitted JAX functions) for host
libraries: `time_host` times any Python callable (PyTorch, Pinocchio loops) with the same
statistic (median over repeats, warm-up calls untimed).
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

_HERE = os.path.dirname(os.path.abspath(__file__))
if os.path.dirname(_HERE) not in sys.path:
    sys.path.insert(1, os.path.dirname(_HERE))  # the repo root, when jaxkin is not installed

ROBOTS = ("panda", "ur5", "humanoid")
"""Robot names accepted by `--robots` in the benchmarks."""

END_EFFECTOR = {"panda": "panda_hand_tcp", "ur5": "ee", "humanoid": "left_palm"}
"""End-effector link per benchmark robot (panda/ur5: `jaxkin.robots.end_effector`)."""


# ---- the synthetic humanoid ------------------------------------------------------------------


def _joint_xml(
    name,
    jtype,
    parent,
    child,
    xyz=(0.0, 0.0, 0.0),
    rpy=(0.0, 0.0, 0.0),
    axis=None,
    lower=None,
    upper=None,
    effort=None,
    velocity=None,
) -> str:
    lines = [
        f'  <joint name="{name}" type="{jtype}">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        '    <origin xyz="{}" rpy="{}"/>'.format(
            " ".join(f"{v:.6g}" for v in xyz), " ".join(f"{v:.6g}" for v in rpy)
        ),
    ]
    if axis is not None:
        lines.append('    <axis xyz="{}"/>'.format(" ".join(f"{v:g}" for v in axis)))
    if jtype == "revolute":
        lines.append(
            f'    <limit lower="{lower:.6g}" upper="{upper:.6g}" '
            f'effort="{effort:g}" velocity="{velocity:g}"/>'
        )
    lines.append("  </joint>")
    return "\n".join(lines)


_X, _Y, _Z = (1, 0, 0), (0, 1, 0), (0, 0, 1)


def humanoid_urdf() -> str:
    """URDF text of the synthetic 31-DOF humanoid described in the module docstring.

    Fixed base at the pelvis (a floating base would add 6 coordinates that none of the FK
    timings depend on). Joint limits are symmetric-plausible values in radians, mirrored
    between the left (``s = +1``) and right (``s = -1``) sides where the motion is lateral.
    """
    links: list[str] = ["pelvis"]
    joints: list[str] = []

    def rev(
        name,
        parent,
        child,
        xyz,
        axis,
        lower,
        upper,
        rpy=(0.0, 0.0, 0.0),
        effort=88.0,
        velocity=32.0,
    ):
        links.append(child)
        joints.append(
            _joint_xml(
                name, "revolute", parent, child, xyz, rpy, axis, lower, upper, effort, velocity
            )
        )

    def fixed(name, parent, child, xyz, rpy=(0.0, 0.0, 0.0)):
        links.append(child)
        joints.append(_joint_xml(name, "fixed", parent, child, xyz, rpy))

    fixed("pelvis_imu_joint", "pelvis", "pelvis_imu", (-0.04, 0.0, -0.08))
    for side, s in (("left", 1.0), ("right", -1.0)):
        p = side + "_"
        # Leg: hip pitch-roll-yaw, knee, ankle pitch-roll; thigh and shank 0.30 m.
        rev(
            p + "hip_pitch_joint",
            "pelvis",
            p + "hip_pitch_link",
            (0.0, 0.0645 * s, -0.1027),
            _Y,
            -2.53,
            2.88,
            rpy=(0.0, -0.20, 0.0),
            effort=139.0,
            velocity=20.0,
        )
        roll_lo, roll_hi = (-0.52, 2.97) if s > 0 else (-2.97, 0.52)
        rev(
            p + "hip_roll_joint",
            p + "hip_pitch_link",
            p + "hip_roll_link",
            (0.0, 0.052 * s, -0.030),
            _X,
            roll_lo,
            roll_hi,
            rpy=(0.0, 0.20, 0.0),
            effort=139.0,
            velocity=20.0,
        )
        rev(
            p + "hip_yaw_joint",
            p + "hip_roll_link",
            p + "hip_yaw_link",
            (0.025, 0.0, -0.124),
            _Z,
            -2.75,
            2.75,
        )
        rev(
            p + "knee_joint",
            p + "hip_yaw_link",
            p + "knee_link",
            (-0.02, 0.002 * s, -0.176),
            _Y,
            -0.087,
            2.88,
            effort=139.0,
            velocity=20.0,
        )
        rev(
            p + "ankle_pitch_joint",
            p + "knee_link",
            p + "ankle_pitch_link",
            (0.0, 0.0, -0.30),
            _Y,
            -0.87,
            0.52,
            effort=50.0,
            velocity=37.0,
        )
        rev(
            p + "ankle_roll_joint",
            p + "ankle_pitch_link",
            p + "ankle_roll_link",
            (0.0, 0.0, -0.017),
            _X,
            -0.26,
            0.26,
            effort=50.0,
            velocity=37.0,
        )
        fixed(p + "foot_sole_joint", p + "ankle_roll_link", p + "foot_sole", (0.035, 0.0, -0.03))
        fixed(p + "toe_joint", p + "ankle_roll_link", p + "toe", (0.13, 0.0, -0.03))
    # Waist yaw-roll-pitch up to the torso.
    rev("waist_yaw_joint", "pelvis", "waist_yaw_link", (0.0, 0.0, 0.0), _Z, -2.62, 2.62)
    rev(
        "waist_roll_joint",
        "waist_yaw_link",
        "waist_roll_link",
        (-0.004, 0.0, 0.044),
        _X,
        -0.52,
        0.52,
        effort=50.0,
        velocity=37.0,
    )
    rev(
        "waist_pitch_joint",
        "waist_roll_link",
        "torso_link",
        (0.0, 0.0, 0.0),
        _Y,
        -0.52,
        0.52,
        effort=50.0,
        velocity=37.0,
    )
    fixed("torso_imu_joint", "torso_link", "torso_imu", (-0.03, 0.0, 0.15))
    for side, s in (("left", 1.0), ("right", -1.0)):
        p = side + "_"
        # Arm: shoulder pitch-roll-yaw (mount tilted 16 deg about x), elbow, wrist roll-pitch-yaw.
        rev(
            p + "shoulder_pitch_joint",
            "torso_link",
            p + "shoulder_pitch_link",
            (0.004, 0.10 * s, 0.24),
            _Y,
            -3.09,
            2.67,
            rpy=(0.279 * s, 0.0, 0.0),
            effort=25.0,
            velocity=37.0,
        )
        sr_lo, sr_hi = (-1.59, 2.25) if s > 0 else (-2.25, 1.59)
        rev(
            p + "shoulder_roll_joint",
            p + "shoulder_pitch_link",
            p + "shoulder_roll_link",
            (0.0, 0.038 * s, -0.014),
            _X,
            sr_lo,
            sr_hi,
            rpy=(-0.279 * s, 0.0, 0.0),
            effort=25.0,
            velocity=37.0,
        )
        rev(
            p + "shoulder_yaw_joint",
            p + "shoulder_roll_link",
            p + "shoulder_yaw_link",
            (0.0, 0.006 * s, -0.103),
            _Z,
            -2.62,
            2.62,
            effort=25.0,
            velocity=37.0,
        )
        rev(
            p + "elbow_joint",
            p + "shoulder_yaw_link",
            p + "elbow_link",
            (0.016, 0.0, -0.084),
            _Y,
            -1.05,
            2.09,
            effort=25.0,
            velocity=37.0,
        )
        rev(
            p + "wrist_roll_joint",
            p + "elbow_link",
            p + "wrist_roll_link",
            (0.100, 0.002 * s, -0.010),
            _X,
            -1.97,
            1.97,
            effort=25.0,
            velocity=37.0,
        )
        rev(
            p + "wrist_pitch_joint",
            p + "wrist_roll_link",
            p + "wrist_pitch_link",
            (0.038, 0.0, 0.0),
            _Y,
            -1.61,
            1.61,
            effort=5.0,
            velocity=22.0,
        )
        rev(
            p + "wrist_yaw_joint",
            p + "wrist_pitch_link",
            p + "wrist_yaw_link",
            (0.046, 0.0, 0.0),
            _Z,
            -1.61,
            1.61,
            effort=5.0,
            velocity=22.0,
        )
        fixed(p + "palm_joint", p + "wrist_yaw_link", p + "palm", (0.0415, 0.003 * s, 0.0))
    # Neck yaw-pitch and a camera in the optical convention (z forward, x right, y down).
    rev(
        "neck_yaw_joint",
        "torso_link",
        "neck_yaw_link",
        (0.0, 0.0, 0.40),
        _Z,
        -1.5,
        1.5,
        effort=5.0,
        velocity=10.0,
    )
    rev(
        "neck_pitch_joint",
        "neck_yaw_link",
        "head_link",
        (0.0, 0.0, 0.05),
        _Y,
        -0.6,
        0.8,
        effort=5.0,
        velocity=10.0,
    )
    fixed(
        "head_camera_joint",
        "head_link",
        "head_camera",
        (0.08, 0.0, 0.05),
        rpy=(-math.pi / 2, 0.0, -math.pi / 2),
    )

    body = [f'  <link name="{name}"/>' for name in links] + joints
    return (
        '<?xml version="1.0"?>\n<robot name="synthetic_humanoid_31dof">\n'
        + "\n".join(body)
        + "\n</robot>\n"
    )


# ---- URDFs and configurations ---------------------------------------------------------------


def robot_urdf(name: str) -> str:
    """URDF text of benchmark robot `name` (one of `ROBOTS`)."""
    import jaxkin

    if name == "panda":
        return jaxkin.to_urdf(jaxkin.robots.panda())
    if name == "ur5":
        return jaxkin.to_urdf(jaxkin.robots.ur5())
    if name == "humanoid":
        return humanoid_urdf()
    raise KeyError(f"unknown benchmark robot {name!r}; expected one of {ROBOTS}")


def end_effector(name: str) -> str:
    """End-effector link of benchmark robot `name` (panda/ur5 from `jaxkin.robots`)."""
    if name in ("panda", "ur5"):
        import jaxkin

        return jaxkin.robots.end_effector(name)
    return END_EFFECTOR[name]


def configurations(robot, n: int, seed: int = 0) -> np.ndarray:
    """(n, robot.num_joints) float64 configurations uniform within the limits, jaxkin order.

    Drawn with ``numpy.random.default_rng(seed)``; the first B rows are the batch of size B.
    """
    lo = np.asarray(robot.lower, dtype=np.float64)
    hi = np.asarray(robot.upper, dtype=np.float64)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"robot {robot.name!r} has unbounded joints; give finite limits")
    rng = np.random.default_rng(seed)
    return rng.uniform(lo, hi, size=(n, robot.num_joints))


def permutation(ours: Sequence[str], theirs: Sequence[str]) -> np.ndarray:
    """Index array `perm` with ``q_theirs = q_ours[..., perm]`` (names matched exactly).

    Raises:
        ValueError: if the two name sets differ (a mis-mapped or missing joint).
    """
    if sorted(ours) != sorted(theirs):
        raise ValueError(
            f"joint names differ: only ours {sorted(set(ours) - set(theirs))}, "
            f"only theirs {sorted(set(theirs) - set(ours))}"
        )
    pos = {n: i for i, n in enumerate(ours)}
    return np.array([pos[n] for n in theirs], dtype=np.int64)


# ---- timing host (non-JAX) callables --------------------------------------------------------


def time_host(fn: Callable[[], Any], repeats: int = 20, warmup: int = 2) -> dict[str, float]:
    """Median wall time of ``fn()`` over `repeats` calls after `warmup` untimed calls.

    For libraries that run eagerly on the host (PyTorch on CPU, Pinocchio): the call returns
    once the work is done, so no synchronisation is needed.
    """
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return {
        "median_s": statistics.median(times),
        "min_s": min(times),
        "p95_s": float(np.percentile(times, 95)),
        "repeats": repeats,
    }


def adaptive_repeats(
    estimate_s: float | None, max_repeats: int, budget_s: float, min_repeats: int = 3
) -> int:
    """Repeats so that one measurement takes about `budget_s`, within [min, max]."""
    if estimate_s is None or estimate_s <= 0:
        return max_repeats
    return int(max(min_repeats, min(max_repeats, budget_s // estimate_s)))


class RepeatPlanner:
    """Chooses repeats per (library, op) from its time per configuration at the last B.

    The first (smallest) batch of a series gets `max_repeats`; later ones get as many as fit
    in `budget_s`, assuming time grows linearly in B (at least `min_repeats`).
    """

    def __init__(self, max_repeats: int, budget_s: float, min_repeats: int = 3) -> None:
        self.max_repeats, self.budget_s, self.min_repeats = max_repeats, budget_s, min_repeats
        self.per_config: dict[Any, float] = {}

    def repeats(self, key: Any, B: int) -> int:
        est = self.per_config.get(key)
        return adaptive_repeats(
            None if est is None else est * B, self.max_repeats, self.budget_s, self.min_repeats
        )

    def record(self, key: Any, B: int, per_call_s: float) -> None:
        self.per_config[key] = per_call_s / B


# ---- environment ------------------------------------------------------------------------------


def configure_threads(n: int) -> str:
    """Limit every library to `n` CPU threads (0: leave their defaults). Call before importing
    jax or torch.

    Sets ``OMP_NUM_THREADS``/``MKL_NUM_THREADS`` (PyTorch's intra-op pool) and, for ``n == 1``,
    adds ``--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1`` to
    ``XLA_FLAGS``. Pinocchio's loop is single-threaded anyway. On a shared or small machine
    this matters: with 2 threads on a 2-CPU host under load, PyTorch's CPU kernels were seen
    to run 10-100x slower than with 1 (threads spinning for cores other processes hold).

    Returns:
        A one-line description for the report.
    """
    if n <= 0:
        return "library defaults"
    os.environ["OMP_NUM_THREADS"] = str(n)
    os.environ["MKL_NUM_THREADS"] = str(n)
    if n == 1:
        flags = os.environ.get("XLA_FLAGS", "")
        extra = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        if extra not in flags:
            os.environ["XLA_FLAGS"] = (flags + " " + extra).strip()
    try:
        import torch

        torch.set_num_threads(n)
    except ImportError:  # pragma: no cover
        pass
    return f"{n} (torch.set_num_threads, OMP_NUM_THREADS" + (", XLA_FLAGS)" if n == 1 else ")")


HUGE_PAGES = "glibc.malloc.hugetlb=1"
"""The glibc tunable that makes malloc ask for transparent huge pages (madvise) on the large
blocks it maps, which is where XLA:CPU puts a big output."""


def huge_pages() -> str:
    """One line on how fresh output memory is faulted in: the kernel's transparent-huge-page
    mode and whether this process's malloc asks for huge pages (`HUGE_PAGES`)."""
    try:
        with open("/sys/kernel/mm/transparent_hugepage/enabled") as f:
            thp = f.read().split("[")[1].split("]")[0]
    except (OSError, IndexError):
        thp = "unknown"
    asked = HUGE_PAGES in os.environ.get("GLIBC_TUNABLES", "")
    return (f"THP mode '{thp}'; GLIBC_TUNABLES={HUGE_PAGES} " + ("set" if asked else "not set")
            + (" (4 KiB pages: every fresh output pays a page fault per 4 KiB)"
               if thp == "madvise" and not asked else ""))


def rerun_with_huge_pages(script: str, argv: Sequence[str], title: str) -> None:
    """Run `script` again in a subprocess whose malloc asks for transparent huge pages.

    On Linux with THP in "madvise" mode (this machine), a batched call's output larger than
    glibc's mmap threshold (32 MiB at most) is a fresh mapping each call, faulted in 4 KiB at
    a time; with ``GLIBC_TUNABLES=glibc.malloc.hugetlb=1`` (glibc >= 2.35) malloc madvises
    those mappings and the kernel faults them in 2 MiB pages. Nothing in jaxkin changes; this
    is a setting a user makes for their process.
    """
    env = dict(os.environ)
    tun = env.get("GLIBC_TUNABLES", "")
    env["GLIBC_TUNABLES"] = f"{tun}:{HUGE_PAGES}" if tun else HUGE_PAGES
    print(f"=== {title} (GLIBC_TUNABLES={env['GLIBC_TUNABLES']}) ===", flush=True)
    subprocess.run([sys.executable, os.path.abspath(script), *argv], env=env, check=True)


def cpu_model() -> str:
    """CPU model name from lscpu (falls back to platform.processor())."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except Exception:  # pragma: no cover - informational only
        pass
    return platform.processor() or "unknown"


def load_average() -> str:
    """The 1/5/15-minute load average (as `uptime` prints it) and the CPU count."""
    try:
        a, b, c = os.getloadavg()
        return f"{a:.2f}, {b:.2f}, {c:.2f} (on {os.cpu_count()} CPUs)"
    except OSError:  # pragma: no cover
        return "unknown"


def versions() -> dict[str, str]:
    """Installed versions of the peers (``not installed`` where missing)."""
    from importlib import metadata

    out = {}
    for label, dist in (
        ("torch", "torch"),
        ("pytorch_kinematics", "pytorch-kinematics"),
        ("pyroki", "almond-pyroki"),
        ("pinocchio", "pin"),
        ("jaxlie", "jaxlie"),
        ("yourdfpy", "yourdfpy"),
    ):
        try:
            out[label] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[label] = "not installed"
    return out


def speedup(jaxkin_s: float | None, peer_s: float | None) -> str | None:
    """'jaxkin is Nx faster' / 'jaxkin is Nx slower' from two per-call times."""
    if jaxkin_s is None or peer_s is None or jaxkin_s <= 0 or peer_s <= 0:
        return None
    r = peer_s / jaxkin_s
    if r >= 1.0:
        return f"{r:.3g}x faster"
    return f"{1.0 / r:.3g}x slower"
