"""Self-collision checking of the Panda on CPU: jaxkin.collision vs a coal loop, side by side.

The robot is example-robot-data's ``panda_collision.urdf`` (26 spheres and 13 cylinders; the
cylinders are capsules for both libraries, so both compute the same distances), with the
self-collision link pairs of `jaxkin.collision.prune_pairs`. For random configurations (uniform
within the limits, numpy seed 0) each row measures:

* ``jaxkin distances``: `self_distances` (all-link FK, then every primitive pair on the pair
  list), jitted, float32 and float64, compile time apart (`_harness.timeit`);
* ``jaxkin in_collision``: the boolean check (same program plus a min);
* ``jaxkin cost+grad``: `collision_cost` and its gradient with respect to q;
* ``coal loop``: Pinocchio's `updateGeometryPlacements` then `coal.distance` for every primitive
  pair of the same list, a Python loop over configurations in float64, timed on at most
  ``--coal-cap`` configurations and extrapolated linearly (stated in the output).

Correctness is checked once before timing (largest difference of the distances from coal).
Nothing is asserted. Throughput is configurations per second.

Usage::

    python benchmarks/bench_collision.py               # B = 1 ... 65536
    python benchmarks/bench_collision.py --quick       # B up to 4096, fewer repeats
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import pathlib
import sys
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)
sys.path.insert(1, os.path.dirname(_HERE))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--coal-cap", type=int, default=200)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    import robots_for_bench as rb

    threads = rb.configure_threads(args.threads)  # before jax is imported
    import jax

    jax.config.update("jax_enable_x64", True)
    import coal
    import jax.numpy as jnp
    import numpy as np
    import pinocchio as pin
    from _harness import print_header, print_table, timeit

    import jaxkin
    from jaxkin import collision as C

    root = pathlib.Path(importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots"))
    urdf = root / "panda_description/urdf/panda_collision.urdf"
    robot64 = jaxkin.load_urdf(urdf, dtype=jnp.float64)
    geom64 = C.prune_pairs(robot64, C.from_urdf(robot64, urdf), samples=1000, chunk=1000)
    n_pairs = len(C.self_pair_links(geom64))
    print_header("bench_collision: Panda self-collision", {
        "primitives": repr(geom64), "primitive pairs": n_pairs, "threads": threads})

    # coal: the same primitives placed by Pinocchio, the same primitive pairs.
    model = pin.buildModelFromUrdf(str(urdf))
    gm = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                               package_dirs=[str(root.parent)])
    shapes = []
    for obj in gm.geometryObjects:
        s = obj.geometry
        if isinstance(s, coal.Cylinder):
            s = coal.Capsule(s.radius, 2 * s.halfLength)
        shapes.append((model.frames[obj.parentFrame].name, s))
    names = set(geom64.pair_names())
    pair_idx = [(a, b) for a in range(len(shapes)) for b in range(len(shapes))
                if (shapes[a][0], shapes[b][0]) in names]
    pdata, gdata = model.createData(), pin.GeometryData(gm)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    res = coal.DistanceResult()

    def to_pin(q):
        out = np.zeros(model.nq)
        for k, name in enumerate(model.names[1:]):
            src = name if name in robot64.joint_names else "panda_finger_joint1"
            out[model.joints[k + 1].idx_q] = q[robot64.joint_index(src)]
        return out

    def coal_min(q):
        pin.updateGeometryPlacements(model, pdata, gm, gdata, to_pin(q))
        best = np.inf
        for a, b in pair_idx:
            res.clear()
            best = min(best, coal.distance(shapes[a][1], gdata.oMg[a], shapes[b][1],
                                           gdata.oMg[b], req, res))
        return best

    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot64.lower), np.asarray(robot64.upper)
    q_check = lo + (hi - lo) * rng.uniform(size=(16, robot64.num_joints))
    ours = np.asarray(C.min_distance(robot64, geom64, jnp.asarray(q_check)))
    theirs = np.array([coal_min(q) for q in q_check])
    print(f"check: max |min distance - coal| over 16 configurations = "
          f"{np.abs(ours - theirs).max():.2e} m\n")

    batches = (1, 16, 256, 4096) if args.quick else (1, 16, 256, 4096, 65536)
    repeats = 5 if args.quick else 20
    rows = []
    for dtype in (jnp.float32, jnp.float64):
        robot, geom = robot64.astype(dtype), geom64.astype(dtype)
        fns = {
            "jaxkin distances": lambda q, r=robot, g=geom: C.self_distances(r, g, q),
            "jaxkin in_collision": lambda q, r=robot, g=geom: C.in_collision(r, g, q),
            "jaxkin cost+grad": lambda q, r=robot, g=geom: jax.value_and_grad(
                lambda x: C.collision_cost(r, g, x).sum())(q),
        }
        for B in batches:
            q = jax.device_put(jnp.asarray(lo + (hi - lo) * rng.uniform(
                size=(B, robot.num_joints)), dtype))
            for name, fn in fns.items():
                t = timeit(fn, q, repeats=repeats)
                rows.append({"library": name, "dtype": jnp.dtype(dtype).name, "B": B,
                             "compile_s": t["compile_s"], "median_s": t["median_s"],
                             "cfg_per_s": B / t["median_s"]})
    for B in batches:
        m = min(B, args.coal_cap)
        qs = lo + (hi - lo) * rng.uniform(size=(m, robot64.num_joints))
        t0 = time.perf_counter()
        for q in qs:
            coal_min(q)
        per = (time.perf_counter() - t0) / m
        rows.append({"library": "coal loop" + (f" (x{B / m:.3g} extrapolated)" if m < B else ""),
                     "dtype": "float64", "B": B, "compile_s": 0.0, "median_s": per * B,
                     "cfg_per_s": 1.0 / per})
    print_table(rows, ["library", "dtype", "B", "compile_s", "median_s", "cfg_per_s"])


if __name__ == "__main__":
    main()
