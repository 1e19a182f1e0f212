"""A Panda reaching into a shelf: collision-free IK for a grid of targets, plotted.

The shelf is five boxes (two boards, a back wall, two sides); the targets are a grid of hand
poses pointing into the lower compartment, plus targets inside the lower board (which must
fail). The Panda's geometry is example-robot-data's primitive collision model (cylinders as
capsules, spheres); `jaxkin.collision.solve_ik_collision_free` solves, measures clearance on
the returned configurations and re-solves the failures. With ``--out`` the solved arms are
drawn with matplotlib (optional).

    python examples/collision_ik.py            # 5 x 5 grid
    python examples/collision_ik.py --small    # 2 x 2 grid (the test)
"""

from __future__ import annotations

import argparse
import sysconfig
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin import collision as C

URDF = Path(sysconfig.get_paths()["purelib"]) / \
    "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda_collision.urdf"
EE = "panda_hand"


def shelf():
    """(poses (5, 4, 4), half extents (5, 3)) of the shelf boxes."""
    boxes = [((0.75, 0.0, 0.30), (0.15, 0.40, 0.01)),   # lower board
             ((0.75, 0.0, 0.78), (0.15, 0.40, 0.01)),   # upper board
             ((0.91, 0.0, 0.54), (0.01, 0.40, 0.25)),   # back wall
             ((0.75, 0.41, 0.54), (0.15, 0.01, 0.25)),  # sides
             ((0.75, -0.41, 0.54), (0.15, 0.01, 0.25))]
    T = np.stack([np.eye(4)] * len(boxes))
    T[:, :3, 3] = [c for c, _ in boxes]
    return T, np.asarray([h for _, h in boxes])


def targets(n: int):
    """n x n hand poses pointing +x into the lower compartment, then 2 inside the board."""
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # hand z along +x
    ys, zs = np.linspace(-0.15, 0.15, n), np.linspace(0.45, 0.6, n)
    T = []
    for y in ys:
        for z in zs:
            M = np.eye(4)
            M[:3, :3], M[:3, 3] = R, (0.62, y, z)
            T.append(M)
    for y in (-0.1, 0.1):
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, (0.7, y, 0.30)
        T.append(M)
    return np.stack(T), len(T) - 2


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true", help="2 x 2 grid (for the test)")
    ap.add_argument("--grid", type=int, default=5)
    ap.add_argument("--margin", type=float, default=0.01, help="required clearance (m)")
    ap.add_argument("--out", type=Path, default=None, help="PNG of the solutions")
    args = ap.parse_args(argv)
    n = 2 if args.small else args.grid
    if n < 1:
        ap.error("--grid must be >= 1")
    dtype = jnp.result_type(float)
    robot = jaxkin.load_urdf(URDF, dtype=dtype)
    geom = C.from_urdf(robot, URDF, samples=2000)
    box_T, box_h = shelf()
    world = C.Obstacles.create(boxes=(box_T, box_h),
                               halfspaces=(np.array([[0.0, 0.0, 1.0]]), np.array([-0.01])),
                               dtype=dtype)
    T, n_reach = targets(n)
    t0 = time.perf_counter()
    res = C.solve_ik_collision_free(robot, geom, jnp.asarray(T, dtype), EE, obstacles=world,
                                    margin=args.margin, key=jax.random.PRNGKey(0),
                                    rounds=3 if args.small else 4)
    jax.block_until_ready(res.q)
    wall = time.perf_counter() - t0
    ok = np.asarray(res.success)
    clear = np.asarray(res.clearance)
    print(f"{geom}")
    print(f"{n * n} shelf targets: {ok[:n_reach].sum()} collision-free solutions "
          f"(min clearance of those {clear[:n_reach][ok[:n_reach]].min() if ok.any() else 0:.3f}"
          f" m); {ok[n_reach:].sum()} of 2 targets inside the board 'solved'; "
          f"{res.rounds} rounds, {wall:.1f} s with compilation")
    if args.out is not None:
        _plot(robot, np.asarray(res.q)[ok], box_T, box_h, T[:, :3, 3], ok, args.out)
        print(f"wrote {args.out}")
    return {
        "n_targets": n * n,
        "solved": int(ok[:n_reach].sum()),
        "inside_solved": int(ok[n_reach:].sum()),
        "clearance": clear,
        "success": ok,
        "q": np.asarray(res.q),
        "position_error": np.asarray(res.position_error),
        "margin": args.margin,
        "robot": robot,
        "geom": geom,
        "world": world,
    }


def _plot(robot, qs, box_T, box_h, points, ok, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    for T, h in zip(box_T, box_h, strict=True):
        c = T[:3, 3]
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        P = c + corners * h
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(corners[i] != corners[j]) == 1:
                    ax.plot(*P[[i, j]].T, color="0.5", lw=0.8)
    for q in qs:
        p = np.asarray(jaxkin.forward_kinematics(robot, jnp.asarray(q)))[:, :3, 3]
        chain = [robot.link_index(n) for n in robot.link_names if "finger" not in n]
        ax.plot(*p[chain].T, color="tab:blue", lw=1.0, alpha=0.6)
    ax.scatter(*points[ok].T, color="tab:green", s=12, label="solved")
    ax.scatter(*points[~ok].T, color="tab:red", s=12, label="failed")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.legend()
    fig.savefig(out, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
