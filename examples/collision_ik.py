"""Collision-aware IK: a Panda reaching into a shelf, every solution clear of the boards.

The Panda is read with its primitive collision model (example-robot-data's
``panda_collision.urdf``: spheres and cylinders, the cylinders taken as capsules; the
self-collision pairs its SRDF disables are left out), or, without
example-robot-data, jaxkin's bundled Panda with capsules along its links. In front of it stands
a shelf of oriented boxes (two boards, two side walls and a back wall) above a floor
half-space 0.1 m under the base (the base link's shapes reach 8 cm below its origin).
The targets are a grid of hand poses inside the shelf's compartment, the hand pointing into it.

Every target goes through `jaxkin.collision.solve_ik` in one batched call: Levenberg-Marquardt
on the pose, the smooth collision cost descended in the null space of the task, and success
only when the returned configuration reaches the pose and clears every board, the floor and the
robot itself. The script prints the success rate, the smallest clearance and the worst pose
error of the successes, and (without ``--small``) plots the hand positions reached.

Run ``python examples/collision_ik.py`` (``--small`` for a 2 x 2 grid). CPU only.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin import collision


def panda():
    """(robot, geometry, hand link): the primitive collision model, or capsules on the links."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        urdf = pathlib.Path(dist.locate_file(
            "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/"
            "panda_collision.urdf"))
    except importlib.metadata.PackageNotFoundError:
        urdf = None
    if urdf is not None and urdf.is_file():
        robot = jaxkin.load_urdf(urdf)
        # The SRDF's <disable_collisions>: pairs that never meet, or whose approximate shapes
        # overlap in every configuration.
        srdf = urdf.parents[1] / "srdf" / "panda.srdf"
        geom = collision.from_urdf(robot, urdf, srdf=srdf)
        return robot, geom, "panda_hand"
    robot = jaxkin.robots.panda()
    return robot, collision.from_links(robot, 0.05), robot.tip_link


def _box(x, y, z, hx, hy, hz):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T, (hx, hy, hz)


def shelf(x0: float = 0.55, z0: float = 0.35, depth: float = 0.3, width: float = 0.6,
          height: float = 0.35, t: float = 0.02):
    """Boxes of a shelf compartment whose open face is the plane x = x0, floor at z0."""
    xc = x0 + depth / 2
    boxes = [
        _box(xc, 0, z0 - t / 2, depth / 2, width / 2, t / 2),  # lower board
        _box(xc, 0, z0 + height + t / 2, depth / 2, width / 2, t / 2),  # upper board
        _box(xc, -width / 2 - t / 2, z0 + height / 2, depth / 2, t / 2, height / 2 + t),
        _box(xc, width / 2 + t / 2, z0 + height / 2, depth / 2, t / 2, height / 2 + t),
        _box(x0 + depth + t / 2, 0, z0 + height / 2, t / 2, width / 2, height / 2 + t),
    ]
    return np.stack([b[0] for b in boxes]), np.array([b[1] for b in boxes])


def targets(n: int, x0=0.55, z0=0.35, height=0.35, width=0.6, reach=0.12):
    """(n * n, 4, 4) hand poses in the compartment, the hand's z axis along +x (into it)."""
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # hand z -> world x
    ys = np.linspace(-0.12 * width, 0.12 * width, n)
    zs = np.linspace(z0 + 0.3 * height, z0 + 0.7 * height, n)
    out = []
    for y in ys:
        for z in zs:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, (x0 + reach, y, z)
            out.append(T)
    return np.stack(out)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--small", action="store_true", help="a 2 x 2 grid of targets")
    p.add_argument("--grid", type=int, default=5, help="targets per side (default 5)")
    p.add_argument("--plot", default=None, help="save a figure here (needs matplotlib)")
    args = p.parse_args(argv)
    n = 2 if args.small else args.grid

    robot, geom, hand = panda()
    dtype = robot.dtype
    T_box, half = shelf()
    scene = collision.obstacles(boxes=(T_box, half), halfspaces=([[0.0, 0.0, 1.0]], [-0.1]),
                                dtype=dtype)
    T = jnp.asarray(targets(n), dtype)
    print(f"{robot.name}: {geom}; shelf of {len(half)} boxes; {len(T)} targets")

    solve = lambda: collision.solve_ik(robot, geom, T, hand, obstacles=scene,  # noqa: E731
                                       margin=0.02, key=jax.random.PRNGKey(0))
    t0 = time.perf_counter()
    res, clearance = solve()
    jax.block_until_ready(res.q)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res, clearance = solve()
    jax.block_until_ready(res.q)
    again = time.perf_counter() - t0

    ok = np.asarray(res.success)
    reached = np.asarray(jaxkin.link_pose(robot, res.q, hand))
    pose_err = np.abs(reached - np.asarray(T)).max(axis=(-1, -2))
    summary = {
        "targets": len(T),
        "success": float(ok.mean()),
        "min_clearance_of_successes": float(np.min(np.asarray(clearance)[ok])) if ok.any()
        else float("nan"),
        "max_pose_error_of_successes": float(pose_err[ok].max()) if ok.any() else float("nan"),
        "q": np.asarray(res.q),
        "T_target": np.asarray(T),
        "robot": robot,
        "geometry": geom,
        "hand": hand,
        "first_call_s": first,
        "solve_s": again,
    }
    print(f"success {summary['success']:.0%}; smallest clearance of the successes "
          f"{summary['min_clearance_of_successes'] * 1e3:.1f} mm; worst pose error "
          f"{summary['max_pose_error_of_successes']:.1e}; first call (compiles) {first:.1f} s, "
          f"then {again * 1e3:.0f} ms for {len(T)} targets")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 4))
        pts = np.asarray(T)[:, :3, 3]
        ax.scatter(pts[ok, 1], pts[ok, 2], c="tab:green", label="collision-free solution")
        ax.scatter(pts[~ok, 1], pts[~ok, 2], c="tab:red", marker="x", label="no solution")
        ax.set_xlabel("y (m)")
        ax.set_ylabel("z (m)")
        ax.set_title("Panda hand targets inside the shelf")
        ax.legend()
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"figure: {args.plot}")
    return summary


if __name__ == "__main__":
    main()
