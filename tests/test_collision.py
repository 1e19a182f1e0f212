"""jaxkin.collision against independent oracles.

* coal (the FCL fork Pinocchio uses), signed distances enabled: every primitive pair in random
  relative poses, apart and penetrating, to 1e-6 m in float64; and the Panda's self and world
  distances shape by shape.
* trimesh: sphere covers of meshes contain every vertex and surface sample and stick out of the
  solid by at most the tolerance.
* IK: every reported success is collision-free by coal on the URDF's own primitive geometry
  (cylinders, spheres) against the obstacle boxes; targets inside an obstacle report failure.
* check_grads (float64) at touching spheres, parallel capsules, and finite gradients at
  coincident centres, degenerate capsules and parallel box edges.
"""

from __future__ import annotations

import json
import pathlib
import re
import sysconfig

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin import collision as C
from jaxkin.collision import distance as D
from jaxkin.model.geometry import read_srdf_disabled_pairs, read_urdf_collisions

coal = pytest.importorskip("coal")
trimesh = pytest.importorskip("trimesh")

PANDA_DIR = pathlib.Path(sysconfig.get_paths()["purelib"]) / \
    "cmeel.prefix/share/example-robot-data/robots/panda_description"
needs_panda = pytest.mark.skipif(not (PANDA_DIR / "urdf/panda.urdf").is_file(),
                                 reason="example-robot-data not installed")


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("JAXKIN_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))


# ---- coal oracle -----------------------------------------------------------------------------

_REQ = coal.DistanceRequest()
_REQ.enable_signed_distance = True


def coal_distance(o1, T1, o2, T2) -> float:
    res = coal.DistanceResult()
    return coal.distance(o1, coal.Transform3s(T1[:3, :3], T1[:3, 3]), o2,
                         coal.Transform3s(T2[:3, :3], T2[:3, 3]), _REQ, res)


def _pose(rng, spread=0.5):
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-spread, spread, 3)
    return T


def _random_shapes(kind, rng, n):
    """n random shapes: (params for jaxkin (list of arrays), coal objects, poses)."""
    poses = np.stack([_pose(rng) for _ in range(n)])
    if kind == "sphere":
        r = rng.uniform(0.05, 0.3, n)
        return [poses[:, :3, 3], r], [coal.Sphere(x) for x in r], poses
    if kind == "capsule":
        r, L = rng.uniform(0.05, 0.3, n), rng.uniform(0.0, 0.8, n)
        half = 0.5 * L[:, None] * poses[:, :3, 2]
        ab = [poses[:, :3, 3] - half, poses[:, :3, 3] + half, r]
        return ab, [coal.Capsule(x, y) for x, y in zip(r, L, strict=True)], poses
    if kind == "box":
        h = rng.uniform(0.05, 0.4, (n, 3))
        return [poses[:, :3, :3], poses[:, :3, 3], h], [coal.Box(*(2 * x)) for x in h], poses
    if kind == "halfspace":
        nrm = poses[:, :3, 2]
        d = rng.uniform(-0.3, 0.3, n)
        # coal's half-space is given in its object frame: use the identity pose there
        objs = [coal.Halfspace(x, y) for x, y in zip(nrm, d, strict=True)]
        return [nrm, d], objs, np.broadcast_to(np.eye(4), (n, 4, 4))
    raise AssertionError(kind)


_PAIRS = {
    ("sphere", "sphere"): D.sphere_sphere,
    ("sphere", "capsule"): D.sphere_capsule,
    ("sphere", "box"): D.sphere_box,
    ("capsule", "capsule"): D.capsule_capsule,
    ("capsule", "box"): D.capsule_box,
    ("box", "box"): D.box_box,
    ("sphere", "halfspace"): D.sphere_halfspace,
    ("capsule", "halfspace"): D.capsule_halfspace,
    ("box", "halfspace"): D.box_halfspace,
}
_JIT = {k: jax.jit(f) for k, f in _PAIRS.items()}


@pytest.mark.parametrize("pair", list(_PAIRS), ids=lambda p: "-".join(p))
def test_primitive_signed_distances_match_coal(pair):
    rng = np.random.default_rng(abs(hash(pair)) % 2**32)
    n = 60
    A, objs_a, Ta = _random_shapes(pair[0], rng, n)
    B, objs_b, Tb = _random_shapes(pair[1], rng, n)
    ours = np.asarray(_JIT[pair](*(jnp.asarray(x) for x in A), *(jnp.asarray(x) for x in B)))
    ref = np.array([coal_distance(objs_a[i], Ta[i], objs_b[i], Tb[i]) for i in range(n)])
    assert (ref < 0).sum() >= 5 and (ref > 0).sum() >= 5  # both regimes are exercised
    np.testing.assert_allclose(ours, ref, atol=1e-6)


def test_touching_and_contained_cases_match_coal():
    eye = np.eye(4)
    shift = np.eye(4)
    shift[:3, 3] = [0.5, 0.0, 0.0]
    # touching spheres, a sphere inside a box, a capsule through the box's centre
    assert abs(float(D.sphere_sphere(jnp.zeros(3), 0.2, jnp.asarray([0.5, 0, 0]), 0.3))) < 1e-15
    d = float(D.sphere_box(jnp.zeros(3), 0.1, jnp.eye(3), jnp.zeros(3), jnp.asarray([.2, .3, .4])))
    assert abs(d - coal_distance(coal.Sphere(0.1), eye, coal.Box(.4, .6, .8), eye)) < 1e-9
    a, b = jnp.asarray([0, 0, -0.25]), jnp.asarray([0, 0, 0.25])
    d = float(D.capsule_box(a, b, 0.05, jnp.eye(3), jnp.zeros(3), jnp.asarray([.2, .3, .4])))
    assert abs(d - coal_distance(coal.Capsule(0.05, 0.5), eye, coal.Box(.4, .6, .8), eye)) < 1e-9
    # aligned boxes (every edge-edge axis degenerate), apart and overlapping
    for dx in (0.5, 0.3):
        shift[0, 3] = dx
        d = float(D.box_box(jnp.eye(3), jnp.zeros(3), jnp.full(3, 0.2), jnp.eye(3),
                            jnp.asarray([dx, 0.1, 0.0]), jnp.full(3, 0.1)))
        T2 = shift.copy()
        T2[1, 3] = 0.1
        assert abs(d - coal_distance(coal.Box(.4, .4, .4), eye, coal.Box(.2, .2, .2), T2)) < 1e-9


def test_point_cloud_is_balls_around_points():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1, 1, (50, 3))
    c, r = np.array([0.1, 0.2, 0.3]), 0.15
    a, b = np.array([-0.3, 0.0, 0.0]), np.array([0.4, 0.1, 0.0])
    sph = min(coal_distance(coal.Sphere(r), _tr(c), coal.Sphere(0.02), _tr(p)) for p in pts)
    ours = float(jnp.min(D.sphere_sphere(jnp.asarray(c), r, jnp.asarray(pts), 0.02)))
    assert abs(ours - sph) < 1e-9
    ref = min(float(np.linalg.norm(p - (a + np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
                                        * (b - a)))) for p in pts) - r
    assert abs(float(jnp.min(D.sphere_capsule(jnp.asarray(pts), 0.0, jnp.asarray(a),
                                              jnp.asarray(b), r))) - ref) < 1e-12


def _tr(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


# ---- gradients at degenerate cases ----------------------------------------------------------


def _finite_grads(f, *args):
    for g in jax.grad(f, argnums=tuple(range(len(args))))(*args):
        assert np.all(np.isfinite(np.asarray(g)))


def test_gradients_at_degenerate_cases():
    pen = C.smooth_penalty
    m = 0.05
    # touching spheres: the cost is smooth there (inside the margin)
    c2 = jnp.asarray([0.5, 0.0, 0.0])
    # (the penalty's second derivative jumps at d = 0: a small step keeps the central
    # difference's error below the tolerance)
    check_grads(lambda c: pen(D.sphere_sphere(jnp.zeros(3), 0.2, c, 0.3), m), (c2,), order=1,
                modes=("fwd", "rev"), eps=1e-7)
    # parallel, overlapping capsules: smooth under translation
    a1, b1 = jnp.asarray([0.0, 0, 0]), jnp.asarray([1.0, 0, 0])
    off = jnp.asarray([0.2, 0.1, 0.02])

    def caps(o):
        return pen(D.capsule_capsule(a1, b1, 0.05, a1 + o, b1 + o, 0.03), m)

    check_grads(caps, (off,), order=1, modes=("fwd", "rev"))
    # coincident centres, a point on a segment, degenerate capsule, parallel box edges:
    # kinks where a subgradient is the answer; it must be finite.
    _finite_grads(lambda c, r: pen(D.sphere_sphere(c, r, jnp.zeros(3), 0.1), m), jnp.zeros(3),
                  jnp.asarray(0.1))
    _finite_grads(lambda x: pen(D.sphere_capsule(x, 0.1, a1, b1, 0.1), m), jnp.asarray([.5, 0, 0]))
    _finite_grads(lambda a: pen(D.capsule_capsule(a, a, 0.1, a1, b1, 0.1), m), jnp.zeros(3))
    _finite_grads(lambda a, b: pen(D.capsule_capsule(a, b, 0.05, a1, b1, 0.03), m), a1, b1)
    _finite_grads(lambda p: pen(D.box_box(jnp.eye(3), jnp.zeros(3), jnp.full(3, .2), jnp.eye(3),
                                          p, jnp.full(3, .1)), m), jnp.asarray([0.3, 0.0, 0.0]))
    _finite_grads(lambda p: pen(D.capsule_box(a1, b1, 0.05, jnp.eye(3), p, jnp.full(3, .1)), m),
                  jnp.asarray([0.5, 0.0, 0.0]))
    _finite_grads(lambda c: pen(D.sphere_box(c, 0.05, jnp.eye(3), jnp.zeros(3), jnp.full(3, .1)),
                                m), jnp.zeros(3))
    # elsewhere (generic poses) first derivatives agree with finite differences
    check_grads(lambda p: pen(D.capsule_box(a1, b1, 0.05, jnp.eye(3), p, jnp.full(3, .1)), 0.3),
                (jnp.asarray([0.4, 0.17, 0.05]),), order=1, modes=("rev",))


def test_smooth_penalty_pieces():
    d = jnp.asarray([-0.1, 0.0, 0.01, 0.05, 0.2])
    np.testing.assert_allclose(C.smooth_penalty(d, 0.05),
                               [0.125, 0.025, 0.5 * 0.04**2 / 0.05, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(C.smooth_penalty(d, 0.0), [0.1, 0, 0, 0, 0], atol=1e-15)


# ---- meshes -> spheres ----------------------------------------------------------------------


def _check_cover(mesh, spheres, tol):
    c, r = spheres[:, :3], spheres[:, 3]
    pts = np.concatenate([mesh.vertices, trimesh.sample.sample_surface(mesh, 2000, seed=1)[0]])
    gap = np.min(np.linalg.norm(pts[:, None] - c[None], axis=-1) - r[None], axis=1)
    assert gap.max() <= tol + 1e-9, "a surface point is farther than tol from every sphere"
    # every vertex is inside a sphere outright
    gv = np.min(np.linalg.norm(mesh.vertices[:, None] - c[None], axis=-1) - r[None], axis=1)
    assert gv.max() <= 1e-9
    # tightness: centre inside (or on) the solid, radius <= depth + tol
    depth = trimesh.proximity.signed_distance(mesh, c)  # positive inside
    assert depth.min() >= -1e-9
    assert np.all(r <= depth + tol + 1e-9)


@pytest.mark.parametrize("make", ["box", "capsule", "cylinder", "icosphere"])
def test_mesh_spheres_cover_within_tolerance(make):
    mesh = {"box": lambda: trimesh.creation.box((0.3, 0.1, 0.05)),
            "capsule": lambda: trimesh.creation.capsule(0.2, 0.05),
            "cylinder": lambda: trimesh.creation.cylinder(0.06, 0.25),
            "icosphere": lambda: trimesh.creation.icosphere(2, 0.1)}[make]()
    tol = 0.01
    s = C.mesh_spheres(mesh, tol)
    assert 1 <= len(s) < 400
    _check_cover(mesh, s, tol)


@needs_panda
def test_panda_mesh_sphere_cover_and_cache(tmp_path):
    from jaxkin.collision import spheres as S

    path = PANDA_DIR / "meshes/collision/link4.stl"
    s = S.mesh_file_spheres(path, 0.02)
    _check_cover(trimesh.load(str(path), force="mesh"), s, 0.02)
    entries = list(S.cache_dir().glob("*.json"))
    assert entries and np.allclose(S.mesh_file_spheres(path, 0.02), s)


# ---- reading geometry -----------------------------------------------------------------------

URDF = """<robot name="two">
  <link name="base">
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><box size="0.2 0.2 0.2"/></geometry>
    </collision>
  </link>
  <link name="arm">
    <collision><origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.5"/></geometry></collision>
    <collision><origin xyz="0.5 0 0"/><geometry><sphere radius="0.06"/></geometry></collision>
  </link>
  <link name="tip"><collision><geometry><capsule radius="0.02" length="0.1"/></geometry>
    </collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
</robot>"""


def _robot(urdf=URDF):
    # yourdfpy (behind load_urdf) rejects <capsule>; the kinematics do not depend on it
    return jaxkin.load_urdf(re.sub(r"<capsule[^>]*/>", '<sphere radius="0.02"/>', urdf),
                            dtype=jnp.float64)


def test_urdf_records_geometry_and_errors():
    recs = read_urdf_collisions(URDF)
    assert [(r.link, r.kind) for r in recs] == [("base", "box"), ("arm", "cylinder"),
                                                ("arm", "sphere"), ("tip", "capsule")]
    robot = _robot()
    g = C.from_urdf(robot, URDF, pairs="all")
    assert (len(g.sphere_link), len(g.capsule_link), len(g.box_link)) == (1, 2, 1)
    # the cylinder became a capsule along the arm's x axis, from 0 to 0.5
    a, b = np.asarray(g.capsule_a[0]), np.asarray(g.capsule_b[0])
    np.testing.assert_allclose(sorted([a[0], b[0]]), [0.0, 0.5], atol=1e-12)
    # adjacent pairs are gone; base-tip stays
    assert g.pair_names == (("base", "tip"),)
    bad = URDF.replace('<sphere radius="0.06"/>', '<sphere radius="-1"/>')
    with pytest.raises(ValueError, match="sizes must be positive"):
        read_urdf_collisions(bad)
    bare = re.sub(r"<collision>.*?</collision>", "", URDF, flags=re.S)
    with pytest.raises(C.NoCollisionGeometryError, match="capsules_from_links"):
        C.from_urdf(robot, bare)
    caps = C.capsules_from_links(robot, 0.03)
    assert len(caps.capsule_link) == 2 and len(caps.sphere_link) == 1  # tip is a leaf


def test_sphere_files_json_and_yaml(tmp_path):
    robot = _robot()
    data = {"arm": [[0.1, 0, 0, 0.05], [0.3, 0, 0, 0.05]], "tip": [[0, 0, 0, 0.02]]}
    (tmp_path / "s.json").write_text(json.dumps(data))
    yaml = pytest.importorskip("yaml")
    (tmp_path / "s.yml").write_text(yaml.safe_dump({"collision_spheres": {
        k: [{"center": v[:3], "radius": v[3]} for v in rows] for k, rows in data.items()}}))
    for f in ("s.json", "s.yml"):
        g = C.sphere_geometry(robot, tmp_path / f)
        np.testing.assert_allclose(g.spheres_of("arm"), data["arm"])
    with pytest.raises(KeyError, match="unknown link"):
        C.sphere_geometry(robot, {"nope": [[0, 0, 0, 1.0]]})


# ---- Panda: self and world distances against coal -------------------------------------------


@pytest.fixture(scope="module")
def panda():
    robot = jaxkin.load_urdf(PANDA_DIR / "urdf/panda.urdf", dtype=jnp.float64)
    return robot, PANDA_DIR / "urdf/panda.urdf", PANDA_DIR / "srdf/panda.srdf"


def _coal_shapes(robot, geom, q):
    """World coal objects and poses for every shape of the geometry at one q."""
    T = np.asarray(jaxkin.forward_kinematics(robot, jnp.asarray(q)))
    out = []
    for k, li in enumerate(geom.sphere_link):
        out.append((li, coal.Sphere(float(geom.sphere_radius[k])),
                    T[li] @ _tr(np.asarray(geom.sphere_center[k]))))
    for k, li in enumerate(geom.box_link):
        out.append((li, coal.Box(*(2 * np.asarray(geom.box_half[k]))),
                    T[li] @ np.asarray(geom.box_pose[k])))
    return out


@needs_panda
def test_panda_self_and_world_distances_match_coal(panda):
    robot, urdf, srdf = panda
    geom = C.from_urdf(robot, urdf, srdf=srdf, mesh_tolerance=0.03, pairs="all")
    disabled = {tuple(sorted(p)) for p in read_srdf_disabled_pairs(srdf)}
    assert not any(tuple(sorted(p)) in disabled for p in geom.pair_names)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    qs = lo + rng.uniform(size=(3, robot.num_joints)) * (hi - lo)
    obs = C.Obstacles.create(spheres=(rng.uniform(-0.6, 0.6, (4, 3)), np.full(4, 0.1)),
                             boxes=(np.stack([_pose(rng, 0.4) for _ in range(2)]),
                                    np.full((2, 3), 0.08)),
                             halfspaces=(np.array([[0.0, 0.0, 1.0]]), np.array([0.05])),
                             dtype=jnp.float64)
    sd = np.asarray(C.self_distances(robot, geom, jnp.asarray(qs)))
    wd = np.asarray(C.world_distances(robot, geom, jnp.asarray(qs), obs))
    links = geom.links
    for b, q in enumerate(qs):
        shapes = _coal_shapes(robot, geom, q)
        for p, (i, j) in enumerate(geom.pairs):
            ref = min(coal_distance(o1, T1, o2, T2) for l1, o1, T1 in shapes if l1 == i
                      for l2, o2, T2 in shapes if l2 == j)
            assert abs(sd[b, p] - ref) < 1e-6
        world = [(coal.Sphere(0.1), _tr(c)) for c in np.asarray(obs.sphere_center)]
        world += [(coal.Box(0.16, 0.16, 0.16), np.asarray(T)) for T in obs.box_pose]
        world += [(coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.05), np.eye(4))]
        for r, li in enumerate(links):
            for o, (obj, To) in enumerate(world):
                ref = min(coal_distance(o1, T1, obj, To) for l1, o1, T1 in shapes if l1 == li)
                assert abs(wd[b, r, o] - ref) < 1e-6


@needs_panda
def test_pair_selection_by_sampling(panda):
    robot, urdf, srdf = panda
    geom = C.from_urdf(robot, urdf, mesh_tolerance=0.03, pairs="all")
    sel = C.self_collision_pairs(robot, geom, samples=400, key=1)
    reasons = set(sel.disabled.values())
    assert "adjacent" in reasons and "never" in reasons
    assert sel.disabled[("panda_link0", "panda_link1")] == "adjacent"
    assert sel.disabled[("panda_link7", "panda_hand")] == "adjacent"  # link8 has no shapes
    for pair in sel.pairs:
        assert 0 < sel.collision_fraction[pair] < 1
    for pair, why in sel.disabled.items():
        if why == "never":
            assert sel.collision_fraction[pair] == 0.0
        if why == "always":
            assert sel.collision_fraction[pair] == 1.0


def test_always_colliding_pair_is_dropped():
    robot = _robot()
    # base-tip: the tip sphere rides inside a huge base sphere -> always in collision
    g = C.sphere_geometry(robot, {"base": [[0, 0, 0, 5.0]], "arm": [[0, 0, 0, 0.01]],
                                  "tip": [[0, 0, 0, 0.01]]})
    sel = C.self_collision_pairs(robot, g, samples=200)
    assert sel.disabled[("base", "tip")] == "always" and sel.pairs == ()


# ---- batching, scenes, checks, costs, gradients ---------------------------------------------


def test_scene_batching_cost_and_radius_gradient():
    robot = _robot()
    g = C.from_urdf(robot, URDF, pairs="all")
    rng = np.random.default_rng(2)
    q = jnp.asarray(rng.uniform(-2, 2, (3, 5, 2)))
    centres = rng.uniform(-0.6, 0.6, (3, 1, 6, 3))
    obs = C.Obstacles.create(spheres=(centres, np.full((3, 1, 6), 0.1)),
                             halfspaces=(np.broadcast_to([0.0, 0, 1], (3, 1, 1, 3)),
                                         np.zeros((3, 1, 1))),
                             points=rng.uniform(-1, 1, (3, 1, 20, 3)), dtype=jnp.float64)
    wd = C.world_distances(robot, g, q, obs)
    assert wd.shape == (3, 5, 3, 6 + 1 + 1)
    for s in range(3):
        one = C.Obstacles.create(spheres=(centres[s, 0], np.full(6, 0.1)),
                                 halfspaces=(np.array([[0.0, 0, 1]]), np.zeros(1)),
                                 points=np.asarray(obs.points[s, 0]), dtype=jnp.float64)
        np.testing.assert_allclose(wd[s], C.world_distances(robot, g, q[s], one), atol=1e-12)
    clear = C.clearance(robot, g, q, obs)
    ref = jnp.minimum(jnp.min(wd, axis=(-2, -1)), jnp.min(C.self_distances(robot, g, q), -1))
    np.testing.assert_allclose(clear, ref, atol=1e-12)
    np.testing.assert_array_equal(C.in_collision(robot, g, q, obs), ref < 0)
    cost = C.collision_cost(robot, g, q, obs, margin=0.05)
    assert np.all((np.asarray(cost) == 0) == (np.asarray(clear) >= 0.05))
    # gradient with respect to a radius (a geometry leaf) against central differences; the
    # geometry without its box keeps the compile of the reverse pass short
    g = C.from_records(robot, [r for r in read_urdf_collisions(URDF) if r.kind != "box"])
    q0 = q[0, 0]

    def f(r):
        return C.collision_cost(robot, g.replace(sphere_radius=r), q0, one, margin=0.5)

    r0 = g.sphere_radius
    gr = jax.grad(f)(r0)
    eps = 1e-6
    step = jnp.zeros_like(r0).at[0].set(eps)
    fd = (f(r0 + step) - f(r0 - step)) / (2 * eps)
    np.testing.assert_allclose(gr[0], fd, rtol=1e-5, atol=1e-8)
    gq = jax.grad(lambda x: C.collision_cost(robot, g, x, obs, margin=0.1).sum())(q)
    assert np.all(np.isfinite(np.asarray(gq))) and np.any(np.asarray(gq) != 0)
    with pytest.raises(ValueError, match="geometry was built for robot"):
        C.self_distances(jaxkin.robots.panda(dtype=jnp.float64), g, jnp.zeros(7))


def test_workspace_counts_only_collision_free_samples():
    robot = _robot()
    g = C.from_urdf(robot, URDF, pairs="all")
    floor = C.Obstacles.create(halfspaces=(np.array([[0.0, 0, 1]]), np.array([-0.05])),
                               dtype=jnp.float64)
    keep = C.collision_free(g, floor, self_collision=False)
    full = jaxkin.workspace.reachability_map(robot, "tip", samples=3000, key=3, voxel_size=0.1)
    free = jaxkin.workspace.reachability_map(robot, "tip", samples=3000, key=3, voxel_size=0.1,
                                             bounds=(full.origin, full.origin + 0.1 * np.array(
                                                 full.counts.shape)), valid=keep)
    q = jaxkin.workspace.sample_configurations(robot, 3, 3000)
    n_free = int(jnp.sum(~C.in_collision(robot, g, q, floor, self_collision=False)))
    assert 0 < n_free < 3000
    assert int(free.counts.sum()) + free.outside == n_free


# ---- collision-aware IK ---------------------------------------------------------------------


@needs_panda
def test_collision_free_ik_successes_are_free_by_coal():
    urdf = PANDA_DIR / "urdf/panda_collision.urdf"
    robot = jaxkin.load_urdf(urdf, dtype=jnp.float64)
    geom = C.from_urdf(robot, urdf, pairs="sample", samples=2000)
    shelf_T = np.stack([_tr([0.55, 0.0, 0.25]), _tr([0.55, 0.0, 0.75])])
    shelf_h = np.array([[0.15, 0.4, 0.02], [0.15, 0.4, 0.02]])
    obs = C.Obstacles.create(boxes=(shelf_T, shelf_h), dtype=jnp.float64)
    ee = "panda_hand_tcp" if "panda_hand_tcp" in robot.link_names else "panda_hand"
    # reachable targets from random configurations, plus two inside the lower shelf board
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    qs = lo + rng.uniform(size=(6, robot.num_joints)) * (hi - lo)
    T = np.asarray(jaxkin.link_pose(robot, jnp.asarray(qs), ee))
    inside = T[:2].copy()
    inside[:, :3, 3] = [[0.55, 0.1, 0.25], [0.5, -0.1, 0.25]]
    targets = jnp.asarray(np.concatenate([T, inside]))
    res = C.solve_ik_collision_free(robot, geom, targets, ee, obstacles=obs, margin=0.005,
                                    rounds=2, restarts=2, key=jax.random.PRNGKey(1))
    ok = np.asarray(res.success)
    assert not ok[-2:].any(), "targets inside an obstacle must fail"
    assert ok[:-2].sum() >= 1
    # oracle: the URDF's own cylinders and spheres (not our capsules) against the boxes
    recs = read_urdf_collisions(urdf)
    for b in np.flatnonzero(ok):
        Tl = np.asarray(jaxkin.forward_kinematics(robot, res.q[b]))
        for rec in recs:
            if rec.link not in robot.link_names:
                continue
            Tw = Tl[robot.link_index(rec.link)] @ rec.origin
            obj = coal.Sphere(rec.params["radius"]) if rec.kind == "sphere" else \
                coal.Cylinder(rec.params["radius"], rec.params["length"])
            for Tb, h in zip(shelf_T, shelf_h, strict=True):
                assert coal_distance(obj, Tw, coal.Box(*(2 * h)), Tb) >= 0.005 - 1e-6
        assert float(res.position_error[b]) <= 1e-5


# ---- README ---------------------------------------------------------------------------------


def test_readme_collision_snippet_runs():
    readme = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.findall(r"```python\n(.*?)```", readme, re.S)
    blocks = [b for b in code if "from jaxkin import collision" in b]
    assert blocks, "README has no collision snippet"
    namespace: dict = {}
    exec(compile("import jax, jax.numpy as jnp\nimport jaxkin\n", "README.md", "exec"), namespace)
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    assert namespace["hit"].shape == (1024,)
