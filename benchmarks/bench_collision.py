"""Panda collision checking: jaxkin vs PyRoki vs coal, B = 1 ... 65536 configurations.

Scene: example-robot-data's Panda URDF, its collision meshes as jaxkin sphere covers
(`--tolerance`, default 2 cm), self-collision on the pairs left by its SRDF and sampling, and
64 world spheres (radius 5 cm) around the arm. Per batch size:

* ``check``: `jaxkin.collision.in_collision` (self + world), configurations per second;
* ``grad``: value and gradient of `collision_cost` summed over the batch, configurations/s;
* PyRoki (``almond-pyroki``, its own geometry: one capsule per link fitted to the meshes) on the
  same configurations and world spheres: self + world distances, and their gradient;
* coal: a Python loop over the same sphere geometry (FCL-style objects updated per
  configuration), at small B only.

Compile time is reported apart (first call minus steady state). Prints the machine load
(``os.getloadavg``); on a shared machine the figures scale with it. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import sysconfig
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin import collision as C

PANDA = Path(sysconfig.get_paths()["purelib"]) / \
    "cmeel.prefix/share/example-robot-data/robots/panda_description"


def _time(fn, *args, repeats=5):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    run = float(np.median(ts))
    return run, max(first - run, 0.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerance", type=float, default=0.02)
    ap.add_argument("--max-batch", type=int, default=65536)
    ap.add_argument("--coal-batch", type=int, default=64)
    args = ap.parse_args(argv)

    urdf, srdf = PANDA / "urdf/panda.urdf", PANDA / "srdf/panda.srdf"
    robot = jaxkin.load_urdf(urdf, dtype=jnp.float32)
    geom = C.from_urdf(robot, urdf, srdf=srdf, mesh_tolerance=args.tolerance)
    rng = np.random.default_rng(0)
    centres = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2], (64, 3))
    world = C.Obstacles.create(spheres=(centres, np.full(64, 0.05)), dtype=jnp.float32)
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}, float32; {geom}")
    print(f"load average at start: {os.getloadavg()}")

    check = jax.jit(lambda q: C.in_collision(robot, geom, q, world))
    grad = jax.jit(jax.value_and_grad(
        lambda q: jnp.sum(C.collision_cost(robot, geom, q, world, margin=0.02))))

    peers = {}
    try:
        import pyroki as pk
        import yourdfpy

        pr = pk.Robot.from_urdf(yourdfpy.URDF.load(str(urdf)))
        pc = pk.collision.RobotCollision.from_urdf(yourdfpy.URDF.load(str(urdf)))
        ws = pk.collision.Sphere.from_center_and_radius(jnp.asarray(centres, jnp.float32),
                                                        jnp.full(64, 0.05, jnp.float32))

        def pk_dist(q):
            s = pc.compute_self_collision_distance(pr, q)
            w = pc.compute_world_collision_distance(pr, q, ws)
            return jnp.minimum(jnp.min(s, -1), jnp.min(w, (-2, -1)))

        peers["pyroki check"] = jax.jit(lambda q: pk_dist(q) < 0)
        peers["pyroki grad"] = jax.jit(jax.value_and_grad(lambda q: jnp.sum(pk_dist(q))))
        n_pk = pr.joints.num_actuated_joints
    except Exception as e:  # noqa: BLE001  (a peer that is missing or fails is reported)
        print(f"PyRoki skipped: {e!r}")
        n_pk = None

    rows = []
    B = 1
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    while B <= args.max_batch:
        q = jnp.asarray(lo + rng.uniform(size=(B, robot.num_joints)) * (hi - lo), jnp.float32)
        t_c, c_c = _time(check, q)
        t_g, c_g = _time(grad, q)
        row = {"B": B, "check cfg/s": B / t_c, "grad cfg/s": B / t_g,
               "compile check s": c_c, "compile grad s": c_g}
        if n_pk is not None:
            qp = q[:, :n_pk]
            tp, _ = _time(peers["pyroki check"], qp)
            tpg, _ = _time(peers["pyroki grad"], qp)
            row["pyroki check cfg/s"], row["pyroki grad cfg/s"] = B / tp, B / tpg
        if B <= args.coal_batch:
            row["coal cfg/s"] = B / _coal_loop(robot, geom, np.asarray(q), centres)
        rows.append(row)
        print("  ".join(f"{k}={v:,.3g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in row.items()), flush=True)
        B *= 4
    print("ratios at the largest batch:")
    last = rows[-1]
    for k in ("pyroki check cfg/s", "pyroki grad cfg/s"):
        if k in last:
            ours = last["check cfg/s" if "check" in k else "grad cfg/s"]
            print(f"  jaxkin / {k.split(' cfg')[0]}: {ours / last[k]:.2f}x")
    small = [r for r in rows if "coal cfg/s" in r][-1]
    print(f"  jaxkin check / coal loop at B={small['B']}: "
          f"{small['check cfg/s'] / small['coal cfg/s']:.1f}x")
    print(f"goals (this CPU): check >= 2M cfg/s: {last['check cfg/s'] >= 2e6}; "
          f"grad >= 0.5M cfg/s: {last['grad cfg/s'] >= 5e5}")
    print(f"load average at end: {os.getloadavg()}")
    return rows


def _coal_loop(robot, geom, qs, centres) -> float:
    """Seconds for coal to check every configuration (self pairs + 64 spheres), in Python."""
    import coal

    req = coal.CollisionRequest()
    T = np.asarray(jaxkin.forward_kinematics(robot, jnp.asarray(qs)), np.float64)
    spheres = [(li, coal.Sphere(float(r)), np.asarray(c, np.float64))
               for li, r, c in zip(geom.sphere_link, np.asarray(geom.sphere_radius),
                                   np.asarray(geom.sphere_center), strict=True)]
    world = [coal.CollisionObject(coal.Sphere(0.05), coal.Transform3s(np.eye(3), c))
             for c in centres]
    objs = [coal.CollisionObject(s, coal.Transform3s()) for _, s, _ in spheres]
    pairs = set(geom.pairs)
    t0 = time.perf_counter()
    for b in range(len(qs)):
        for o, (li, _, c) in zip(objs, spheres, strict=True):
            R = T[b, li, :3, :3]
            o.setTransform(coal.Transform3s(R, R @ c + T[b, li, :3, 3]))
        hit = False
        for i, (li, _, _) in enumerate(spheres):
            for w in world:
                res = coal.CollisionResult()
                if coal.collide(objs[i], w, req, res):
                    hit = True
            for j in range(i + 1, len(spheres)):
                if (min(li, spheres[j][0]), max(li, spheres[j][0])) in pairs:
                    res = coal.CollisionResult()
                    hit |= bool(coal.collide(objs[i], objs[j], req, res))
        del hit
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
