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

Two more tables, float32:

* self-collision plus 64 world spheres (seed 1, radius 5 cm, centres uniform in a 1.6 x 1.6 x
  1.2 m box around the base), the issue's scene: jaxkin's check and cost+grad;
* PyRoki's own collision model (``pyroki.collision.RobotCollision.from_urdf``: one capsule
  per link fitted by PyRoki, its active link pairs without the links that carry no
  geometry, which PyRoki models as points) with the same 64 spheres, computed by
  PyRoki and by jaxkin on the very same capsules and pairs (a `Geometry` built from PyRoki's
  capsules; the largest difference of the distances is printed): min distance, and the
  summed `jaxkin.collision.penalty` of all distances with its gradient, one program each.

``--ik`` adds collision-aware IK in the shelf of ``examples/collision_ik.py`` for a 32 x 32
grid of targets (1,024): success, first call (compiles) and a second call.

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
    p.add_argument("--ik", action="store_true", help="also time collision-aware IK (minutes)")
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
    world_and_pyroki(robot64, geom64, urdf, batches, repeats, timeit, print_table)
    if args.ik:
        shelf_ik()


def world_spheres(dtype):
    import numpy as np

    from jaxkin import collision as C

    rng = np.random.default_rng(1)
    centres = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2], size=(64, 3))
    return centres, np.full(64, 0.05), C.obstacles(spheres=(centres, np.full(64, 0.05)),
                                                   dtype=dtype)


def pyroki_geometry(robot, urdf):
    """PyRoki's capsule model of the URDF, and the same capsules and pairs as a jaxkin Geometry."""
    import jax.numpy as jnp
    import numpy as np
    import pyroki
    import yourdfpy

    from jaxkin import collision as C

    u = yourdfpy.URDF.load(str(urdf))
    pk_robot = pyroki.Robot.from_urdf(u)
    pk_coll = pyroki.collision.RobotCollision.from_urdf(u)
    # Links without collision geometry get zero capsules (points at their origins) in PyRoki's
    # model; leave their pairs out, as jaxkin has no primitives there.
    empty = [n for n, r, h in zip(pk_coll.link_names, np.asarray(pk_coll.coll.radius),
                                  np.asarray(pk_coll.coll.height), strict=True) if r == h == 0]
    pk_coll = pyroki.collision.RobotCollision.from_urdf(
        u, user_ignore_pairs=tuple((e, n) for e in empty for n in pk_coll.link_names))
    cap = pk_coll.coll
    R = np.asarray(cap.pose.rotation().as_matrix())
    centre = np.asarray(cap.pose.translation())
    half = 0.5 * np.asarray(cap.height)[:, None] * R[:, :, 2]
    links = [robot.link_names.index(n) for n in pk_coll.link_names]
    pairs = sorted({tuple(sorted((links[i], links[j])))
                    for i, j in zip(pk_coll.active_idx_i, pk_coll.active_idx_j, strict=True)})
    e3, e = np.zeros((0, 3)), np.zeros(0)
    geom = C.Geometry(sphere_center=jnp.asarray(e3), sphere_radius=jnp.asarray(e),
                      capsule_a=jnp.asarray(centre - half), capsule_b=jnp.asarray(centre + half),
                      capsule_radius=jnp.asarray(np.asarray(cap.radius)),
                      box_pose=jnp.zeros((0, 4, 4)), box_half=jnp.asarray(e3),
                      link_names=tuple(robot.link_names), sphere_link=(),
                      capsule_link=tuple(links), box_link=(), pairs=tuple(pairs))
    order = [robot.joint_index(n) for n in pk_robot.joints.actuated_names]
    return pk_robot, pk_coll, geom, order


def world_and_pyroki(robot64, geom64, urdf, batches, repeats, timeit, print_table) -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxkin import collision as C

    dtype = jnp.float32
    robot, geom = robot64.astype(dtype), geom64.astype(dtype)
    centres, radii, scene = world_spheres(dtype)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    rng = np.random.default_rng(2)
    margin = 0.02
    rows = []
    for B in batches:
        q = jax.device_put(jnp.asarray(lo + (hi - lo) * rng.uniform(size=(B, robot.num_joints)),
                                       dtype))
        fns = {
            "jaxkin in_collision": lambda q: C.in_collision(robot, geom, q, scene),
            "jaxkin cost+grad": lambda q: jax.value_and_grad(
                lambda x: C.collision_cost(robot, geom, x, scene, margin=margin).sum())(q),
        }
        for name, fn in fns.items():
            t = timeit(fn, q, repeats=repeats)
            rows.append({"library": name, "B": B, "compile_s": t["compile_s"],
                         "median_s": t["median_s"], "cfg_per_s": B / t["median_s"]})
    print(f"\nself-collision + 64 world spheres, float32 ({geom}):")
    print_table(rows, ["library", "B", "compile_s", "median_s", "cfg_per_s"])

    try:
        import pyroki  # noqa: F401
    except ImportError:
        print("\nPyRoki is not installed (pip install almond-pyroki): its rows are left out")
        return
    import pyroki

    pk_robot, pk_coll, pk_geom, order = pyroki_geometry(robot, urdf)
    pk_geom = pk_geom.astype(dtype)
    world = pyroki.collision.Sphere.from_center_and_radius(jnp.asarray(centres, dtype),
                                                           jnp.asarray(radii, dtype))

    def pk_all(cfg):  # (B, 8) -> (B, pairs + 13 * 64); world distances per configuration
        d_self = pk_coll.compute_self_collision_distance(pk_robot, cfg)  # (vmapped, as PyRoki's
        d_world = jax.vmap(  # batch axes would pair configurations with obstacles)
            lambda c: pk_coll.compute_world_collision_distance(pk_robot, c, world))(cfg)
        return jnp.concatenate([d_self, d_world.reshape(*d_world.shape[:-2], -1)], -1)

    def jk_all(q):
        return jnp.concatenate([C.self_distances(robot, pk_geom, q),
                                C.world_distances(robot, pk_geom, q, scene).reshape(
                                    *q.shape[:-1], -1)], -1)

    q = jnp.asarray(lo + (hi - lo) * rng.uniform(size=(64, robot.num_joints)), dtype)
    cfg = q[:, np.asarray(order)]
    theirs, ours = np.sort(np.asarray(jax.jit(pk_all)(cfg))), np.sort(np.asarray(
        jax.jit(jk_all)(q)))
    print(f"\nPyRoki's capsule model ({len(pk_coll.active_idx_i)} link pairs, "
          f"{len(pk_geom.capsule_link)} capsules) + 64 world spheres, float32; largest "
          f"difference of the sorted distances, jaxkin vs PyRoki, over 64 configurations: "
          f"{np.abs(ours - theirs).max():.2e} m")
    rows = []
    for B in batches:
        q = jax.device_put(jnp.asarray(lo + (hi - lo) * rng.uniform(size=(B, robot.num_joints)),
                                       dtype))
        cfg = jax.device_put(q[:, np.asarray(order)])
        fns = {
            "jaxkin min distance": (lambda q: C.min_distance(robot, pk_geom, q, scene), q),
            "pyroki min distance": (lambda c: jnp.min(pk_all(c), -1), cfg),
            "jaxkin cost+grad": (lambda q: jax.value_and_grad(lambda x: C.collision_cost(
                robot, pk_geom, x, scene, margin=margin).sum())(q), q),
            "pyroki cost+grad": (lambda c: jax.value_and_grad(lambda x: C.penalty(
                pk_all(x), margin).sum())(c), cfg),
        }
        for name, (fn, arg) in fns.items():
            t = timeit(fn, arg, repeats=repeats)
            rows.append({"library": name, "B": B, "compile_s": t["compile_s"],
                         "median_s": t["median_s"], "cfg_per_s": B / t["median_s"]})
    by = {(r["library"], r["B"]): r["cfg_per_s"] for r in rows}
    for r in rows:
        peer = r["library"].replace("jaxkin", "pyroki")
        r["x_pyroki"] = (f"{r['cfg_per_s'] / by[peer, r['B']]:.1f}x"
                         if r["library"].startswith("jaxkin") else "")
    print_table(rows, ["library", "B", "compile_s", "median_s", "cfg_per_s", "x_pyroki"])


def shelf_ik() -> None:
    """examples/collision_ik.py's shelf for 1,024 targets."""
    sys.path.insert(0, os.path.join(os.path.dirname(_HERE), "examples"))
    import collision_ik

    print("\ncollision-aware IK, examples/collision_ik.py --grid 32 (1,024 targets):")
    out = collision_ik.main(["--grid", "32"])
    print(f"success {out['success']:.1%}, first call {out['first_call_s']:.1f} s, "
          f"second call {out['solve_s']:.2f} s")


if __name__ == "__main__":
    main()
