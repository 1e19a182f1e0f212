"""jaxkin.collision: primitive signed distances against coal, geometry from URDF (placements
against Pinocchio + coal) and MJCF (against MuJoCo's mj_geomDistance), mesh sphere covers
(trimesh), finite gradients at the degenerate cases, robot-level distances and costs."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxkin
from jaxkin import collision as C
from jaxkin.collision import distance as D

coal = pytest.importorskip("coal")
Rot = pytest.importorskip("scipy.spatial.transform").Rotation


def _erd() -> pathlib.Path | None:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    p = pathlib.Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    return p if p.is_dir() else None


ERD = _erd()
needs_erd = pytest.mark.skipif(ERD is None, reason="example-robot-data is not installed")


def _coal_distance(g1, T1, g2, T2) -> float:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    tf = lambda T: coal.Transform3s(np.asarray(T[:3, :3]), np.asarray(T[:3, 3]))  # noqa: E731
    return coal.distance(g1, tf(T1), g2, tf(T2), req, res)


def _pose(R, c) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, c
    return T


# ------------------------------------------------------------------------------------------------
# Primitive pairs against coal
# ------------------------------------------------------------------------------------------------


def _random_scenes(n: int, seed: int, spread: float):
    rng = np.random.default_rng(seed)
    s = {
        "R1": Rot.random(n, random_state=rng).as_matrix(),
        "R2": Rot.random(n, random_state=rng).as_matrix(),
        "c1": rng.normal(size=(n, 3)) * spread, "c2": rng.normal(size=(n, 3)) * spread,
        "h1": rng.uniform(0.03, 0.3, (n, 3)), "h2": rng.uniform(0.03, 0.3, (n, 3)),
        "r1": rng.uniform(0.02, 0.2, n), "r2": rng.uniform(0.02, 0.2, n),
        "L1": rng.uniform(0.05, 0.5, n), "L2": rng.uniform(0.05, 0.5, n),
    }
    nrm = rng.normal(size=(n, 3))
    s["n"] = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    s["d"] = rng.normal(size=n) * 0.2
    for k in "12":
        half = (s["L" + k] / 2)[:, None] * s["R" + k][:, :, 2]
        s["a" + k], s["b" + k] = s["c" + k] - half, s["c" + k] + half
    return s


PAIRS = ("sphere-sphere", "sphere-capsule", "sphere-box", "capsule-capsule", "capsule-box",
         "box-box", "sphere-halfspace", "capsule-halfspace", "box-halfspace")
ROWS = 48  # every scene below has this many rows, so each jitted function compiles once per dtype
SCENE_KEYS = ("R1", "R2", "w1", "w2", "c1", "c2", "h1", "h2", "r1", "r2", "a1", "b1", "a2", "b2",
              "n", "d")


def _kernels(s: dict) -> jax.Array:
    """(ROWS, 9) distances of every pair kind, rotations R exp(w) (w = 0 in the scenes)."""
    R1, R2 = s["R1"] @ jaxkin.so3.exp(s["w1"]), s["R2"] @ jaxkin.so3.exp(s["w2"])
    sph = lambda k: (s["c" + k], s["r" + k])  # noqa: E731
    cap = lambda k: (s["a" + k], s["b" + k], s["r" + k])  # noqa: E731
    box1, box2 = (R1, s["c1"], s["h1"]), (R2, s["c2"], s["h2"])
    hs = (s["n"], s["d"])
    return jnp.stack([
        D.sphere_sphere(*sph("1"), *sph("2")), D.sphere_capsule(*sph("1"), *cap("2")),
        D.sphere_box(*sph("1"), *box2), D.capsule_capsule(*cap("1"), *cap("2")),
        D.capsule_box(*cap("1"), *box2), D.box_box(*box1, *box2),
        D.sphere_halfspace(*sph("1"), *hs), D.capsule_halfspace(*cap("1"), *hs),
        D.box_halfspace(*box1, *hs)], axis=-1)


KERNELS = jax.jit(_kernels)
KERNEL_GRADS = jax.jit(jax.grad(lambda s: jnp.sum(_kernels(s))))


def _as(s: dict, dtype) -> dict:
    return {k: jnp.asarray(s[k], dtype) for k in SCENE_KEYS}


def _coal_shape(kind: str, s, k: str, i: int):
    if kind == "sphere":
        return coal.Sphere(s["r" + k][i]), _pose(s["R" + k][i], s["c" + k][i])
    if kind == "capsule":
        return coal.Capsule(s["r" + k][i], s["L" + k][i]), _pose(s["R" + k][i], s["c" + k][i])
    if kind == "box":
        return coal.Box(*(2 * s["h" + k][i])), _pose(s["R" + k][i], s["c" + k][i])
    return coal.Halfspace(s["n"][i], s["d"][i]), np.eye(4)


@pytest.fixture(scope="module")
def scene():
    s = _random_scenes(ROWS, seed=1, spread=0.12)
    s["w1"] = s["w2"] = np.zeros((ROWS, 3))
    return s


def test_primitive_distances_match_coal(scene):
    """Random relative poses, a good share penetrating for every kind: equal to coal's signed
    distance to 1e-9 m in float64 and 2e-5 m in float32."""
    want = np.array([[_coal_distance(*_coal_shape(kind.split("-")[0], scene, "1", i),
                                     *_coal_shape(kind.split("-")[1], scene, "2", i))
                      for kind in PAIRS] for i in range(ROWS)])
    assert np.all((want < 0).sum(0) >= 4) and np.all((want > 0).sum(0) >= 4)
    np.testing.assert_allclose(np.asarray(KERNELS(_as(scene, jnp.float64))), want, atol=1e-9)
    got = KERNELS(_as(scene, jnp.float32))
    assert got.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(got), want, atol=2e-5)


def test_gradients_match_finite_differences(scene):
    """Per row, the gradient along random directions equals central differences (float64);
    rotations move on SO(3) (R exp(w)), since off it the box's corner and face formulas differ."""
    s = _as(scene, jnp.float64)
    rng = np.random.default_rng(3)
    v = {k: jnp.asarray(rng.normal(size=x.shape) * (k not in ("R1", "R2"))) for k, x in s.items()}
    g = KERNEL_GRADS(s)
    along = sum(jnp.sum((g[k] * v[k]).reshape(ROWS, -1), axis=1) for k in s)
    eps = 1e-6
    plus = KERNELS({k: s[k] + eps * v[k] for k in s}).sum(-1)
    minus = KERNELS({k: s[k] - eps * v[k] for k in s}).sum(-1)
    np.testing.assert_allclose(np.asarray(along), np.asarray((plus - minus) / (2 * eps)),
                               atol=1e-5, rtol=1e-5)


def test_envelope_rules_forward_mode_and_second_order(scene):
    """The segment kernels' derivative rules (n . dp with the closest-point parameters held):
    forward mode equals reverse mode, and the second derivative along a direction equals
    central differences of the gradient (float64, generic separated rows)."""
    s = _as(scene, jnp.float64)
    rng = np.random.default_rng(5)
    cases = {
        "sphere_sphere": (D.sphere_sphere, ("c1", "r1", "c2", "r2")),
        "sphere_capsule": (D.sphere_capsule, ("c1", "r1", "a2", "b2", "r2")),
        "capsule_capsule": (D.capsule_capsule, ("a1", "b1", "r1", "a2", "b2", "r2")),
    }
    for name, (fn, keys) in cases.items():
        args = tuple(s[k] for k in keys)
        v = tuple(jnp.asarray(rng.normal(size=x.shape)) for x in args)
        total = lambda *a, fn=fn: jnp.sum(fn(*a))  # noqa: E731
        _, fwd = jax.jvp(total, args, v)
        rev = sum(jnp.sum(g * t) for g, t in zip(jax.grad(total, range(len(args)))(*args), v,
                                                    strict=True))
        assert float(fwd) == pytest.approx(float(rev), rel=1e-10, abs=1e-10), name
        hv = jax.jvp(jax.grad(total, range(len(args))), args, v)[1]
        eps = 1e-5
        gp = jax.grad(total, range(len(args)))(*(x + eps * t for x, t in zip(args, v,
                                                                              strict=True)))
        gm = jax.grad(total, range(len(args)))(*(x - eps * t for x, t in zip(args, v,
                                                                              strict=True)))
        for h, a, b in zip(hv, gp, gm, strict=True):
            np.testing.assert_allclose(np.asarray(h), np.asarray((a - b) / (2 * eps)),
                                       atol=1e-5, rtol=1e-4, err_msg=name)


def _degenerate_scene(scene) -> dict:
    """Rows where every kind is degenerate at once: coincident centres and capsules, touching
    pairs, parallel and zero-length capsules, aligned boxes, a face lying on the half-space."""
    s = {k: np.array(x, copy=True) for k, x in scene.items()}
    e = np.eye(3)
    for i in range(ROWS):
        kind = i % 4
        s["R1"][i] = s["R2"][i] = e
        s["h1"][i] = s["h2"][i] = 0.2
        s["r1"][i], s["r2"][i] = 0.1, 0.2
        s["n"][i], s["d"][i] = (0, 0, 1), 0.0
        if kind == 0:  # everything coincident
            s["c1"][i] = s["c2"][i] = s["a1"][i] = s["a2"][i] = 0
            s["b1"][i] = s["b2"][i] = (1, 0, 0)
        elif kind == 1:  # touching spheres and boxes (face to face), box on the plane
            s["c1"][i], s["c2"][i] = (0, 0, 0.2), (0.3, 0, 0.2)
            s["a1"][i], s["b1"][i], s["a2"][i], s["b2"][i] = (0, 0, 0), (1, 0, 0), (0, 0.3, 0), (
                1, 0.3, 0)
        elif kind == 2:  # parallel, overlapping capsules; box corner to corner
            s["c1"][i], s["c2"][i] = (0, 0, 0), (0.4, 0.4, 0.4)
            s["a1"][i], s["b1"][i], s["a2"][i], s["b2"][i] = (0, 0, 0), (1, 0, 0), (0.5, 0.1, 0), (
                1.5, 0.1, 0)
        else:  # zero-length capsules at the centres
            s["c1"][i], s["c2"][i] = (0.1, 0, 0), (0.1, 0, 0)
            s["a1"][i] = s["b1"][i] = (0.1, 0, 0)
            s["a2"][i] = s["b2"][i] = (0.1, 0, 0)
    return s


@pytest.mark.parametrize("dtype", (jnp.float32, jnp.float64))
def test_gradients_finite_at_degenerate_cases(scene, dtype):
    """Touching pairs, coincident centres, parallel/coincident/zero-length capsules, aligned
    boxes: finite values and gradients in both dtypes, closed-form values where known."""
    s = _as(_degenerate_scene(scene), dtype)
    d = np.asarray(KERNELS(s))
    g = KERNEL_GRADS(s)
    assert np.all(np.isfinite(d))
    for k, x in g.items():
        assert x.dtype == dtype and np.all(np.isfinite(np.asarray(x))), k
    t = 1e-6 if dtype == jnp.float32 else 1e-12
    np.testing.assert_allclose(d[0, [0, 3, 5]], [-0.3, -0.3, -0.4], atol=t)  # coincident
    np.testing.assert_allclose(d[1, [0, 5, 8]], [0.0, -0.1, 0.0], atol=t)  # touching
    np.testing.assert_allclose(d[2, [3, 5]], [-0.2, 0.0], atol=t)  # parallel; corners


# ------------------------------------------------------------------------------------------------
# The Panda's collision URDF: placements and distances against Pinocchio + coal
# ------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def panda():
    if ERD is None:
        pytest.skip("example-robot-data is not installed")
    urdf = ERD / "panda_description/urdf/panda_collision.urdf"
    robot = jaxkin.load_urdf(urdf, dtype=jnp.float64)
    geom = C.from_urdf(robot, urdf)
    pruned = C.prune_pairs(robot, geom, samples=300, chunk=300)
    fns = {
        "self": jax.jit(lambda q: C.self_distances(robot, geom, q)),
        "world": jax.jit(lambda q, o: C.world_distances(robot, geom, q, o)),
        "hit": jax.jit(lambda g, q: (C.in_collision(robot, g, q), C.self_distances(robot, g, q))),
        "cost": jax.jit(lambda q: C.collision_cost(robot, geom, q, margin=0.05)),
    }
    fns["pruned"] = pruned
    return robot, geom, urdf, fns


def _pinocchio_geometry(urdf):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(urdf))
    gm = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                               package_dirs=[str(ERD.parent)])
    return pin, model, gm


def _pin_q(robot, model, q):
    """jaxkin q (7 arm + 1 finger) -> Pinocchio's (both fingers, the mimic one copied)."""
    out = np.zeros(model.nq)
    for k, name in enumerate(model.names[1:]):
        src = name if name in robot.joint_names else "panda_finger_joint1"
        out[model.joints[k + 1].idx_q] = q[robot.joint_index(src)]
    return out


def _coal_objects(pin, model, gm, qp):
    """[(link name, coal shape, world pose)], URDF cylinders as capsules (as jaxkin takes them)."""
    data, gd = model.createData(), pin.GeometryData(gm)
    pin.updateGeometryPlacements(model, data, gm, gd, qp)
    out = []
    for k, obj in enumerate(gm.geometryObjects):
        shape = obj.geometry
        if isinstance(shape, coal.Cylinder):
            shape = coal.Capsule(shape.radius, 2 * shape.halfLength)
        out.append((model.frames[obj.parentFrame].name, shape, gd.oMg[k].homogeneous))
    return out


@needs_erd
def test_panda_self_distances_match_coal(panda):
    """Per link pair, the smallest primitive distance equals coal's over the same primitives
    placed by Pinocchio (cylinders as the capsules jaxkin uses)."""
    robot, geom, urdf, fns = panda
    pin, model, gm = _pinocchio_geometry(urdf)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    qs = lo + (hi - lo) * rng.uniform(size=(3, robot.num_joints))
    d = np.asarray(fns["self"](jnp.asarray(qs)))
    links = C.self_pair_links(geom)
    for q, dq in zip(qs, d, strict=True):
        objs = _coal_objects(pin, model, gm, _pin_q(robot, model, q))
        for i, j in sorted(set(links)):
            ni, nj = geom.link_names[i], geom.link_names[j]
            want = min(_coal_distance(s1, T1, s2, T2) for l1, s1, T1 in objs if l1 == ni
                       for l2, s2, T2 in objs if l2 == nj)
            got = min(x for x, p in zip(dq, links, strict=True) if p == (i, j))
            assert got == pytest.approx(want, abs=1e-9), (ni, nj)


@needs_erd
def test_panda_world_distances_match_coal(panda):
    """Sphere, box and half-space obstacles; batched over configurations and scenes."""
    robot, geom, urdf, fns = panda
    pin, model, gm = _pinocchio_geometry(urdf)
    T_box = _pose(Rot.from_euler("xyz", [0.3, -0.2, 0.5]).as_matrix(), [0.5, 0.1, 0.4])
    obs = C.obstacles(spheres=([[0.3, 0.0, 0.6], [0.0, 0.4, 0.3]], [0.1, 0.05]),
                      capsules=([[0.4, -0.3, 0.0]], [[0.4, -0.3, 0.8]], [0.05]),
                      boxes=([T_box], [[0.1, 0.2, 0.05]]), halfspaces=([[0, 0, 1]], [0.05]),
                      dtype=jnp.float64)
    shapes = [(coal.Sphere(0.1), _pose(np.eye(3), [0.3, 0.0, 0.6])),
              (coal.Sphere(0.05), _pose(np.eye(3), [0.0, 0.4, 0.3])),
              (coal.Capsule(0.05, 0.8), _pose(np.eye(3), [0.4, -0.3, 0.4])),
              (coal.Box(0.2, 0.4, 0.1), T_box), (coal.Halfspace(np.array([0., 0, 1]), 0.05),
                                                 np.eye(4))]
    q = np.array([0.3, 0.4, -0.2, -1.8, 0.1, 1.9, 0.5, 0.02])
    # Two scenes (the second shifted) against three configurations: a (3, 2) batch.
    shift = jnp.asarray([0.0, 1.0])
    scenes = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), obs)
    scenes = dataclasses.replace(scenes, sphere_center=scenes.sphere_center
                                 + shift[:, None, None])
    qb = jnp.broadcast_to(jnp.asarray(q), (3, 1, robot.num_joints))
    db = np.asarray(fns["world"](qb, scenes))
    assert db.shape == (3, 2, geom.num_primitives, 5)
    d = db[2, 0]
    np.testing.assert_allclose(db[:, 1, :, 2:], db[:, 0, :, 2:], atol=1e-12)
    assert np.all(db[0, 1, :, :2] != db[0, 0, :, :2])
    objs = _coal_objects(pin, model, gm, _pin_q(robot, model, q))
    # Match primitives by link and by value: per link and obstacle, the minimum.
    plinks = geom.primitive_links
    for link in set(plinks):
        name = geom.link_names[link]
        for m, (s2, T2) in enumerate(shapes):
            want = min(_coal_distance(s1, T1, s2, T2) for l1, s1, T1 in objs if l1 == name)
            got = min(d[k, m] for k in range(len(plinks)) if plinks[k] == link)
            assert got == pytest.approx(want, abs=1e-9), (name, m)


BOX_ARM = """<robot name="box_arm">
  <link name="base"><collision><origin xyz="0 0 0.05"/><geometry><box size="0.3 0.2 0.1"/>
    </geometry></collision></link>
  <link name="upper">
    <collision><origin xyz="0.2 0 0" rpy="0.3 0.1 0"/><geometry><box size="0.4 0.08 0.06"/>
      </geometry></collision>
    <collision><origin xyz="0.2 0.05 0" rpy="0 1.5708 0"/><geometry>
      <cylinder radius="0.03" length="0.3"/></geometry></collision></link>
  <link name="fore">
    <collision><origin xyz="0.15 0 0" rpy="0 0 0.4"/><geometry><box size="0.3 0.05 0.05"/>
      </geometry></collision>
    <collision><origin xyz="0.3 0 0"/><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.12" rpy="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""


def test_box_robot_against_coal(tmp_path):
    """Robot-side boxes (box-box, capsule-box and sphere-box self pairs; boxes and capsules
    against box, capsule and half-space obstacles) equal coal's distances where the shapes are
    apart and share its sign where they overlap, at random configurations placed by Pinocchio."""
    pin = pytest.importorskip("pinocchio")
    urdf = tmp_path / "box_arm.urdf"
    urdf.write_text(BOX_ARM)
    robot = jaxkin.load_urdf(urdf, dtype=jnp.float64)
    geom = C.from_urdf(robot, urdf).with_pairs([("base", "upper"), ("base", "fore"),
                                                ("upper", "fore")])
    assert len(geom.box_link) == 3 and len(geom.capsule_link) == 1
    T_box = _pose(Rot.from_euler("xyz", [0.4, 0.2, -0.3]).as_matrix(), [0.35, 0.1, 0.3])
    obs = C.obstacles(boxes=([T_box], [[0.08, 0.1, 0.05]]),
                      capsules=([[0.1, -0.3, 0.2]], [[0.3, 0.3, 0.4]], [0.04]),
                      halfspaces=([[0.0, 0.0, 1.0]], [0.02]), dtype=jnp.float64)
    axis = np.array([0.2, 0.6, 0.2]) / np.linalg.norm([0.2, 0.6, 0.2])
    cap_T = _pose(Rot.align_vectors([axis], [[0, 0, 1]])[0].as_matrix(), [0.2, 0.0, 0.3])
    obstacles = [(coal.Capsule(0.04, float(np.linalg.norm([0.2, 0.6, 0.2]))), cap_T),
                 (coal.Box(0.16, 0.2, 0.1), T_box),
                 (coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.02), np.eye(4))]
    model = pin.buildModelFromUrdf(str(urdf))
    gm = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION)
    rng = np.random.default_rng(3)
    qs = rng.uniform(-2.5, 2.5, size=(6, 2))
    fn = jax.jit(lambda q: (C.self_distances(robot, geom, q),
                            C.world_distances(robot, geom, q, obs)))
    d_self, d_world = map(np.asarray, fn(jnp.asarray(qs)))
    links, plinks = C.self_pair_links(geom), geom.primitive_links

    def check(got, want, what):
        if want > 1e-9:
            assert got == pytest.approx(want, abs=1e-9), what
        else:
            assert got <= 1e-9, what

    for q, ds, dw in zip(qs, d_self, d_world, strict=True):
        objs = _coal_objects(pin, model, gm, q)
        for i, j in sorted(set(links)):
            ni, nj = geom.link_names[i], geom.link_names[j]
            want = min(_coal_distance(s1, T1, s2, T2) for l1, s1, T1 in objs if l1 == ni
                       for l2, s2, T2 in objs if l2 == nj)
            check(min(x for x, p in zip(ds, links, strict=True) if p == (i, j)), want,
                  (ni, nj))
        for link in set(plinks):
            name = geom.link_names[link]
            for m, (s2, T2) in enumerate(obstacles):
                want = min(_coal_distance(s1, T1, s2, T2) for l1, s1, T1 in objs if l1 == name)
                got = min(dw[k, m] for k in range(len(plinks)) if plinks[k] == link)
                check(got, want, (name, m))


@needs_erd
def test_panda_pairs_cost_and_collision(panda):
    """Pair lists (SRDF, pruning), in_collision against the distances, a smooth cost with
    finite-difference gradients, and the float32 path."""
    robot, geom, urdf, fns = panda
    srdf = ERD / "panda_description/srdf/panda.srdf"
    g_srdf = C.from_urdf(robot, urdf, srdf=srdf)
    disabled = {tuple(sorted(p)) for p in C.read_srdf(srdf)}
    assert not disabled & {tuple(sorted(p)) for p in g_srdf.pair_names()}
    assert set(g_srdf.pairs) < set(geom.pairs)
    adjacent = ("panda_link3", "panda_link4")
    assert adjacent not in geom.pair_names() and ("panda_link0", "panda_link7") in \
        geom.pair_names()
    pruned = fns["pruned"]
    assert set(pruned.pairs) <= set(geom.pairs) and 0 < len(pruned.pairs) < len(geom.pairs)
    q_home = jnp.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.02])
    q_folded = jnp.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.02])  # forearm on the arm
    qs = jnp.stack([q_home, q_folded])
    # link1 and link3's shapes overlap in every configuration: pruning drops the pair, after
    # which the home configuration is free and the folded one is not.
    assert float(fns["self"](q_home).min()) < 0
    assert ("panda_link1", "panda_link3") not in pruned.pair_names()
    hit, d = fns["hit"](pruned, qs)
    np.testing.assert_array_equal(np.asarray(hit), np.asarray(d).min(-1) < 0)
    assert not bool(hit[0]) and bool(hit[1])
    c = fns["cost"](qs)
    assert c.shape == (2,) and float(c[1]) > 0
    check_grads(lambda q: fns["cost"](q), (q_folded + 0.01,), order=1, modes=("rev",),
                atol=1e-5, rtol=1e-5)


@needs_erd
def test_large_batches_run_in_chunks(panda, monkeypatch):
    """A batch past the chunk size (here forced to 256, with a ragged last chunk) gives the
    same clearances and collision flags as the distances computed in one pass."""
    from jaxkin.collision import scene

    robot, geom, urdf, fns = panda
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    q = jnp.asarray(lo + (hi - lo) * rng.uniform(size=(3, 200, robot.num_joints)))
    d = np.asarray(fns["self"](q)).min(-1)
    monkeypatch.setattr(scene, "CHUNK_PAIRS", 1)
    assert scene._chunk(geom, None, True) == 256
    got = jax.jit(lambda x: (C.min_distance(robot, geom, x), C.in_collision(robot, geom, x)))(q)
    np.testing.assert_allclose(np.asarray(got[0]), d, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(got[1]), d < 0)


def test_penalty_is_c1():
    d = jnp.linspace(-0.1, 0.1, 2001, dtype=jnp.float64)
    p = C.penalty(d, 0.05)
    dp = jax.jit(jax.vmap(jax.grad(lambda x: C.penalty(x, 0.05))))(d)
    assert float(p[-1]) == 0.0 and np.all(np.diff(np.asarray(p)) <= 0)
    assert np.max(np.abs(np.diff(np.asarray(dp)))) < 1e-2


# ------------------------------------------------------------------------------------------------
# Meshes and MJCF
# ------------------------------------------------------------------------------------------------


@needs_erd
def test_mesh_cover_within_tolerance():
    """Every vertex of the Panda's link-7 collision mesh lies in the union of the spheres, and
    no sphere sticks out of the mesh by more than the tolerance (trimesh's signed distance)."""
    trimesh = pytest.importorskip("trimesh")
    path = ERD / "panda_description/meshes/collision/link7.stl"
    v, f = C.mesh.load_mesh(path)
    tol = 0.02
    c, r = C.cover_mesh(v, f, tol)
    assert 0 < len(r) < 64
    inside = np.min(np.linalg.norm(v[:, None] - c[None], axis=-1) - r[None], axis=1)
    assert inside.max() <= 1e-12
    rng = np.random.default_rng(0)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts = (c[:, None] + r[:, None, None] * u[None]).reshape(-1, 3)
    depth = trimesh.proximity.signed_distance(trimesh.Trimesh(v, f), pts)  # > 0 inside
    assert depth.min() >= -tol - 1e-9


@needs_erd
def test_panda_mesh_urdf_geometry():
    """The mesh URDF loads as spheres on every link with a mesh (coarse tolerance)."""
    urdf = ERD / "panda_description/urdf/panda.urdf"
    robot = jaxkin.load_urdf(urdf)
    geom = C.from_urdf(robot, urdf, mesh_tolerance=0.04)
    assert len(geom.capsule_link) == 0 and len(geom.box_link) == 8  # the fingers' pads
    assert {geom.link_names[i] for i in geom.links} >= {f"panda_link{k}" for k in range(8)}


MJCF = """
<mujoco>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <body name="b1" pos="0 0 0.5">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom name="s" type="sphere" size="0.1" pos="0.1 0 0"/>
      <geom name="c" type="capsule" size="0.05 0.2" pos="0 0.2 0" euler="0.3 0.2 0"/>
      <body name="b2" pos="0.5 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <geom name="b" type="box" size="0.1 0.05 0.2" euler="0 0.4 0.1"/>
        <geom name="y" type="cylinder" size="0.05 0.1" pos="0 0 0.3"/>
        <geom name="e" type="ellipsoid" size="0.05 0.15 0.08" pos="0.2 0 0" euler="0.5 0 0"/>
        <geom name="v" type="sphere" size="0.3" contype="0" conaffinity="0"/>
      </body>
    </body>
    <geom name="probe" type="sphere" size="0.05" pos="0.45 0.35 0.6"/>
  </worldbody>
</mujoco>
"""


def test_mjcf_geoms_against_mujoco():
    """Exact kinds equal mj_geomDistance to a probe sphere; cylinder and ellipsoid are covered
    conservatively (distance <= MuJoCo's); the visual-only and world geoms are left out."""
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjModel.from_xml_string(MJCF)
    robot = jaxkin.load_mjcf(m, dtype=jnp.float64)
    geom = C.from_mjcf(robot, m)
    assert geom.num_primitives == 5  # s, c, b, y (capsule), e (capsule)
    q = np.array([0.4, -0.3])
    data = mujoco.MjData(m)
    data.qpos[:] = q
    mujoco.mj_forward(m, data)
    probe = m.geom("probe").id
    obs = C.obstacles(spheres=([[0.45, 0.35, 0.6]], [0.05]), dtype=jnp.float64)
    d = np.asarray(jax.jit(C.world_distances)(robot, geom, jnp.asarray(q), obs))[:, 0]
    kinds = geom.primitive_kinds
    fromto = np.zeros(6)
    want = {n: mujoco.mj_geomDistance(m, data, m.geom(n).id, probe, 10.0, fromto)
            for n in "scbye"}
    order = {"sphere": ["s"], "capsule": ["c", "y", "e"], "box": ["b"]}
    got = {}
    for kind, names in order.items():
        vals = [d[k] for k in range(len(kinds)) if kinds[k] == kind]
        got.update(zip(names, vals, strict=True))
    for n in "scb":
        assert got[n] == pytest.approx(want[n], abs=1e-6), n
    for n in "ye":
        assert got[n] <= want[n] + 1e-9, n


def test_from_links_and_errors():
    robot = jaxkin.robots.ur5()
    geom = C.from_links(robot, 0.04)
    assert len(geom.capsule_link) == len(robot.joints)
    d = jax.jit(C.self_distances)(robot, geom, jnp.zeros((2, 6)))
    assert d.shape == (2, len(C.self_pair_links(geom)))
    with pytest.raises(ValueError, match="another robot"):
        C.self_distances(jaxkin.robots.panda(), geom, jnp.zeros(7))
    with pytest.raises(ValueError, match="box poses"):
        C.obstacles(boxes=(np.eye(3)[None], np.ones((1, 3))))
    with pytest.raises(ValueError, match="no collision geometry"):
        C.from_spheres(robot, {})
    with pytest.raises(ValueError, match="closest"):
        C.from_spheres(robot, {"nope": [(0, 0, 0, 0.1)]})


# ------------------------------------------------------------------------------------------------
# Collision-aware IK
# ------------------------------------------------------------------------------------------------


@needs_erd
def test_collision_aware_ik(panda):
    """q_ref reaches target 0 exactly but its forearm is in an obstacle: the collision-aware
    solve reaches the same target (FK) with every checked pair apart (coal on Pinocchio's
    placements). Target 1 lies inside a second obstacle: reported as failure."""
    robot, _, urdf, fns = panda
    geom = fns["pruned"]
    q_ref = jnp.array([0.2, 0.3, 0.0, -1.8, 0.0, 2.0, 0.6, 0.02])
    q_back = q_ref.at[0].set(-2.5)
    T = jaxkin.link_pose(robot, jnp.stack([q_ref, q_back]), "panda_hand")
    Ts = jaxkin.forward_kinematics(robot, q_ref)
    above_elbow = Ts[robot.link_index("panda_link4"), :3, 3] + jnp.array([0.0, 0.0, 0.1])
    hand_back = T[1, :3, 3]
    scene = C.obstacles(spheres=(jnp.stack([above_elbow, hand_back]), jnp.full(2, 0.05)),
                        dtype=jnp.float64)
    assert float(C.min_distance(robot, geom, q_ref, scene)) < 0  # the seed collides
    res, clearance = C.solve_ik(robot, geom, T, "panda_hand", obstacles=scene,
                                q0=jnp.stack([q_ref, q_back]), margin=0.02)
    assert bool(res.success[0]) and not bool(res.success[1])
    T_got = np.asarray(jaxkin.link_pose(robot, res.q[0], "panda_hand"))
    np.testing.assert_allclose(T_got, np.asarray(T[0]), atol=1e-5)
    assert float(clearance[0]) >= 0 and float(clearance[1]) < 0
    # coal on the same primitives, placed by Pinocchio at the returned configuration
    pin, model, gm = _pinocchio_geometry(urdf)
    objs = _coal_objects(pin, model, gm, _pin_q(robot, model, np.asarray(res.q[0])))
    ball = (coal.Sphere(0.05), _pose(np.eye(3), np.asarray(above_elbow)))
    assert min(_coal_distance(s1, T1, *ball) for _, s1, T1 in objs) >= 0
    names = set(geom.pair_names())
    pairs = [_coal_distance(s1, T1, s2, T2) for l1, s1, T1 in objs for l2, s2, T2 in objs
             if (l1, l2) in names]
    assert len(pairs) > 10 and min(pairs) >= 0


@needs_erd
def test_batched_nullspace_cost_matches_the_vmapped_form(panda):
    """solve_ik calls collision.ik_cost (marked batched) on whole (N, n) batches; its values
    and gradients equal those of the same cost vmapped over single configurations."""
    from jaxkin.ik.solve import _secondary

    robot, geom, urdf, fns = panda
    cost = C.ik_cost(fns["pruned"], margin=0.05)
    assert cost.batched
    links = (robot.link_index("panda_hand"),)
    batched = _secondary(cost, robot, links)
    vmapped = _secondary(lambda r, q1: cost(r, q1), robot, links)
    rng = np.random.default_rng(6)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    q = jnp.asarray(lo + (hi - lo) * rng.uniform(size=(5, robot.num_joints)))
    # Jitted, as solve_ik runs them (op by op, the four took ~28 s of dispatch alone).
    batched, vmapped = (tuple(map(jax.jit, fs)) for fs in (batched, vmapped))
    for a, b in zip(batched, vmapped, strict=True):
        np.testing.assert_allclose(np.asarray(a(q)), np.asarray(b(q)), rtol=1e-12, atol=1e-14)
    assert float(np.abs(np.asarray(batched[1](q))).max()) > 0


def test_collision_free_reachability_map():
    """A UR5 (capsules along its links) over a floor at z = -0.05: the collision-free map counts
    exactly the samples whose capsule end points all clear the floor by their radius (closed
    form from FK), and no reached voxel lies below the floor."""
    robot = jaxkin.robots.ur5()
    geom = C.from_links(robot, 0.04)
    floor = C.obstacles(halfspaces=([[0.0, 0.0, 1.0]], [-0.05]))
    free = C.collision_free(geom, floor, self_collision=False)
    n = 2048
    rmap = jaxkin.workspace.reachability_map(robot, samples=n, chunk_size=n, voxel_size=0.1,
                                             bounds=((-1, -1, -1), (1, 1, 1)), admissible=free)
    q = jaxkin.workspace.sample_configurations(robot, jax.random.PRNGKey(0), n)
    Ts = np.asarray(jaxkin.forward_kinematics(robot, q))
    ends = [Ts[:, j.parent, :3, 3] for j in robot.joints] + [
        np.einsum("bij,j->bi", Ts[:, j.parent, :3, :3], np.asarray(robot.T_parent_joint[k, :3, 3]))
        + Ts[:, j.parent, :3, 3] for k, j in enumerate(robot.joints)]
    want = np.all(np.stack(ends)[..., 2] - 0.04 >= -0.05, axis=0)
    assert 0 < want.sum() < n
    assert int(np.sum(rmap.counts)) + int(rmap.outside) == int(want.sum())


@needs_erd
def test_ur5_mesh_spheres_bracket_coal_mesh_distances():
    """UR5 with its collision meshes: per link pair, the distance between the sphere covers is
    at most coal's mesh-mesh distance (the spheres cover the meshes) and at least that minus
    twice the tolerance plus the hull slack (they stick out by at most the tolerance)."""
    pin = pytest.importorskip("pinocchio")
    urdf = ERD / "ur_description/urdf/ur5_robot.urdf"
    robot = jaxkin.load_urdf(urdf, dtype=jnp.float64)
    tol = 0.05
    geom = C.from_urdf(robot, urdf, mesh_tolerance=tol)
    model = pin.buildModelFromUrdf(str(urdf))
    gm = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                               package_dirs=[str(ERD.parent.parent)])
    rng = np.random.default_rng(1)
    qs = rng.uniform(-np.pi, np.pi, (3, robot.num_joints))
    d = np.asarray(jax.jit(C.self_distances)(robot, geom, jnp.asarray(qs)))
    links = C.self_pair_links(geom)
    checked = 0
    for q, dq in zip(qs, d, strict=True):
        qp = np.zeros(model.nq)
        for k, name in enumerate(model.names[1:]):
            qp[model.joints[k + 1].idx_q] = q[robot.joint_index(name)]
        objs = _coal_objects(pin, model, gm, qp)
        for i, j in sorted(set(links)):
            ni, nj = geom.link_names[i], geom.link_names[j]
            want = min(_coal_distance(s1, T1, s2, T2) for l1, s1, T1 in objs if l1 == ni
                       for l2, s2, T2 in objs if l2 == nj)
            got = min(x for x, p in zip(dq, links, strict=True) if p == (i, j))
            if want > 0:  # coal's mesh-mesh distance is unsigned in penetration
                assert got <= want + 1e-9 and got >= want - 2 * tol - 0.02, (ni, nj, got, want)
                checked += 1
    assert checked > 20
