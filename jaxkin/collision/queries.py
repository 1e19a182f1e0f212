"""Batched collision queries on a robot's geometry: distances, checks and a smooth cost.

    d = self_distances(robot, geom, q)                    # (..., P) per self-collision pair
    D = world_distances(robot, geom, q, obstacles)        # (..., L, O) per link and obstacle
    hit = in_collision(robot, geom, q, obstacles)         # (...) bool
    c = collision_cost(robot, geom, q, obstacles, margin=0.02)  # (...) smooth, >= 0

Distances are signed (positive apart, negative in penetration; `jaxkin.collision.distance`)
and measured between the shapes of `RobotGeometry` placed by forward kinematics
(`jaxkin.link_poses`) and the `Obstacles` in the world frame. ``q`` has any leading axes; the
obstacles' scene axes broadcast against them. Everything is jit-able and differentiable with
respect to q, the robot's parameters, the geometry's and the obstacles' leaves.

`collision_cost` sums `smooth_penalty` over every pair of shapes (every point of a cloud
counts as a ball), the piecewise cost of CHOMP (Ratliff et al. 2009): 0 beyond the margin,
quadratic inside it, linear in penetration, continuous with its first derivative.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision.distance import soa as S
from jaxkin.collision.geometry import KINDS, RobotGeometry
from jaxkin.collision.world import Obstacles
from jaxkin.kinematics.fk import link_poses
from jaxkin.model.robot import Robot

__all__ = [
    "Placed",
    "clearance",
    "collision_cost",
    "collision_free",
    "in_collision",
    "place",
    "self_distances",
    "self_shape_pairs",
    "smooth_penalty",
    "world_distances",
]


class Placed(NamedTuple):
    """Robot shapes in the world frame for a batch of configurations (see `place`).

    Vectors are (x, y, z) tuples of (..., N) arrays and rotations tuples of rows (the layout
    of `jaxkin.collision.distance.soa`); radii and half extents carry no batch axes.
    sphere: (centre, radius (Ns,)); capsule: (a, b, radius (Nc,)); box: (R, p, half).
    """

    sphere: tuple
    capsule: tuple
    box: tuple
    batch: tuple


def place(robot: Robot, geom: RobotGeometry, q) -> Placed:
    """Robot shapes in the world frame at configurations q (..., num_joints)."""
    geom.check(robot)
    q = robot.check_q(q)
    links = geom.links
    if not links:
        raise ValueError(f"geometry of {geom.robot_name!r} has no shapes")
    Ts = link_poses(robot, q, links)  # (..., L, 4, 4)
    g = geom.astype(Ts.dtype) if geom.dtype != Ts.dtype else geom
    slot = {li: k for k, li in enumerate(links)}
    batch = Ts.shape[:-3]

    # Per link: its pose components (..., 1) broadcast against its shapes' local data (n,),
    # concatenated over links (cheaper on CPU than gathering a pose per shape).
    comps = {li: (tuple(tuple(Ts[..., k, i, j, None] for j in range(3)) for i in range(3)),
                  tuple(Ts[..., k, i, 3, None] for i in range(3))) for li, k in slot.items()}

    def runs(shape_link):
        out, start = [], 0
        for k in range(1, len(shape_link) + 1):
            if k == len(shape_link) or shape_link[k] != shape_link[start]:
                out.append((shape_link[start], start, k))
                start = k
        return out

    def move_points(shape_link, x):  # x: (N, 3) link-frame points -> world components
        parts = []
        for li, a, b in runs(shape_link):
            R, p = comps[li]
            parts.append(tuple(R[i][0] * x[a:b, 0] + R[i][1] * x[a:b, 1] + R[i][2] * x[a:b, 2]
                               + p[i] for i in range(3)))
        return tuple(jnp.concatenate([q[i] for q in parts], -1)
                     for i in range(3))

    def rotate(shape_link, Rb):  # Rb: (N, 3, 3) link-frame rotations -> world rows
        parts = []
        for li, a, b in runs(shape_link):
            R, _ = comps[li]
            parts.append(tuple(tuple(sum(R[i][k] * Rb[a:b, k, j] for k in range(3))
                                     for j in range(3)) for i in range(3)))
        return tuple(tuple(jnp.concatenate([q[i][j] for q in parts], -1)
                           for j in range(3)) for i in range(3))

    empty = tuple(jnp.zeros((*batch, 0), Ts.dtype) for _ in range(3))
    sphere = (empty, g.sphere_radius)
    capsule = (empty, empty, g.capsule_radius)
    box = ((empty, empty, empty), empty, tuple(g.box_half[:, k] for k in range(3)))
    if g.sphere_link:
        sphere = (move_points(g.sphere_link, g.sphere_center), g.sphere_radius)
    if g.capsule_link:
        capsule = (move_points(g.capsule_link, g.capsule_a),
                   move_points(g.capsule_link, g.capsule_b), g.capsule_radius)
    if g.box_link:
        box = (rotate(g.box_link, g.box_pose[:, :3, :3]),
               move_points(g.box_link, g.box_pose[:, :3, 3]),
               tuple(g.box_half[:, k] for k in range(3)))
    return Placed(sphere, capsule, box, batch)


def _shapes(P: Placed) -> dict:
    return {"sphere": P.sphere, "capsule": P.capsule, "box": P.box}


def _index(x, sl):
    """Index the shape axis (last) of every array in a nested tuple."""
    if isinstance(x, tuple):
        return tuple(_index(v, sl) for v in x)
    return x[(Ellipsis, *sl)]


# ---- self collision ------------------------------------------------------------------------


@functools.lru_cache(maxsize=256)
def _self_plan(links_by_kind: tuple[tuple[int, ...], ...], pairs: tuple[tuple[int, int], ...]):
    """Blocks of shape pairs: [(pair id, k1, (s1, e1), k2, (s2, e2))] with k1 <= k2 in KINDS.

    Shapes of one kind are sorted by link, so a link's shapes of a kind are one slice.
    """
    ranges = {}
    for k, links in zip(KINDS, links_by_kind, strict=True):
        for s, li in enumerate(links):
            lo, _ = ranges.get((k, li), (s, s))
            ranges[(k, li)] = (lo, s + 1)
    plan = []
    for pid, (l1, l2) in enumerate(pairs):
        for a, k1 in enumerate(KINDS):
            for k2 in KINDS[a:]:
                combos = [(l1, l2)] if k1 == k2 else [(l1, l2), (l2, l1)]
                for x, y in combos:
                    if (k1, x) in ranges and (k2, y) in ranges:
                        plan.append((pid, k1, ranges[(k1, x)], k2, ranges[(k2, y)]))
    return tuple(plan)


def _kind_pair_distance(k1, k2, A, B):
    """Distances between shapes A (kind k1) and B (kind k2), each a tuple of components."""
    if (k1, k2) == ("sphere", "sphere"):
        return S.sphere_sphere(*A, *B)
    if (k1, k2) == ("sphere", "capsule"):
        return S.sphere_capsule(*A, *B)
    if (k1, k2) == ("sphere", "box"):
        return S.sphere_box(*A, *B)
    if (k1, k2) == ("capsule", "capsule"):
        return S.capsule_capsule(*A, *B)
    if (k1, k2) == ("capsule", "box"):
        return S.capsule_box(*A, *B)
    if (k1, k2) == ("box", "box"):
        return S.box_box(*A, *B)
    raise AssertionError((k1, k2))


def _plan(geom: RobotGeometry):
    return _self_plan((geom.sphere_link, geom.capsule_link, geom.box_link), geom.pairs)


def _self_blocks(geom: RobotGeometry, P: Placed):
    """[(pair id, distances (..., n1, n2))] for every block of `_self_plan`."""
    shapes = _shapes(P)
    out = []
    for pid, k1, (s1, e1), k2, (s2, e2) in _plan(geom):
        A = _index(shapes[k1], (slice(s1, e1), None))
        B = _index(shapes[k2], (None, slice(s2, e2)))
        out.append((pid, _kind_pair_distance(k1, k2, A, B)))
    return out


def self_shape_pairs(geom: RobotGeometry) -> list[tuple[str, int, str, int, int]]:
    """The shape pairs behind ``self_distances(..., reduce="shape")``, in its column order.

    Returns:
        Rows (kind1, index1, kind2, index2, pair): shape indices within their kind and the
        index of their link pair in ``geom.pairs``.
    """
    return [(k1, u, k2, v, pid) for pid, k1, (s1, e1), k2, (s2, e2) in _plan(geom)
            for u in range(s1, e1) for v in range(s2, e2)]


@functools.partial(jax.jit, static_argnames=("reduce",))
def self_distances(robot: Robot, geom: RobotGeometry, q, *, reduce: str = "link") -> jax.Array:
    """Signed distances between the link pairs of ``geom.pairs``.

    Args:
        robot: the robot the geometry belongs to.
        geom: its geometry; ``geom.pairs`` lists the checked link pairs
            (`jaxkin.collision.self_collision_pairs`).
        q: (..., num_joints) configurations.
        reduce: "link" (the minimum over the shapes of each pair of links) or "shape"
            (every pair of shapes, columns as `self_shape_pairs`).
    Returns:
        (..., P) for reduce="link", (..., K) for reduce="shape"; dtype of q.
    """
    if reduce not in ("link", "shape"):
        raise ValueError(f"reduce: expected 'link' or 'shape', got {reduce!r}")
    P = place(robot, geom, q)
    dtype = P.sphere[1].dtype
    blocks = _self_blocks(geom, P)
    if reduce == "shape":
        if not blocks:
            return jnp.zeros((*P.batch, 0), dtype)
        return jnp.concatenate([jnp.broadcast_to(d, (*P.batch, *d.shape[-2:])).reshape(
            *P.batch, -1) for _, d in blocks], axis=-1)
    per = [jnp.full(P.batch, jnp.inf, dtype) for _ in geom.pairs]
    for pid, d in blocks:
        per[pid] = jnp.minimum(per[pid], jnp.min(d, axis=(-2, -1)))
    if not per:
        return jnp.zeros((*P.batch, 0), dtype)
    return jnp.stack(per, axis=-1)


# ---- world ---------------------------------------------------------------------------------


def _obstacle_shapes(obs: Obstacles) -> dict:
    """Obstacle groups as components with a leading robot-shape axis: (*S, 1, O)."""
    c = obs.counts

    def v(x):  # (*S, O, 3) -> components (*S, 1, O)
        return tuple(x[..., None, :, i] for i in range(3))

    out = {}
    if c["sphere"]:
        out["sphere"] = (v(obs.sphere_center), obs.sphere_radius[..., None, :])
    if c["capsule"]:
        out["capsule"] = (v(obs.capsule_a), v(obs.capsule_b), obs.capsule_radius[..., None, :])
    if c["box"]:
        R = tuple(tuple(obs.box_pose[..., None, :, i, j] for j in range(3)) for i in range(3))
        out["box"] = (R, v(obs.box_pose[..., :3, 3]), v(obs.box_half))
    if c["halfspace"]:
        out["halfspace"] = (v(obs.halfspace_normal), obs.halfspace_offset[..., None, :])
    if c["points"]:
        out["points"] = (v(obs.points), obs.point_radius[..., None, None])
    return out


def _world_block(kr, R, ko, O):
    """Distances (..., N_kr, O_ko) between robot shapes of kind kr and obstacles of kind ko."""
    if ko in ("sphere", "points"):  # points: balls of the cloud's radius
        if kr == "sphere":
            return S.sphere_sphere(*R, *O)
        if kr == "capsule":
            return S.sphere_capsule(*O, *R)
        return S.sphere_box(*O, *R)
    if ko == "capsule":
        if kr == "sphere":
            return S.sphere_capsule(*R, *O)
        if kr == "capsule":
            return S.capsule_capsule(*R, *O)
        return S.capsule_box(*O, *R)
    if ko == "box":
        if kr == "sphere":
            return S.sphere_box(*R, *O)
        if kr == "capsule":
            return S.capsule_box(*R, *O)
        return S.box_box(*R, *O)
    if ko == "halfspace":
        if kr == "sphere":
            return S.sphere_halfspace(*R, *O)
        if kr == "capsule":
            return S.capsule_halfspace(*R, *O)
        return S.box_halfspace(*R, *O)
    raise AssertionError(ko)


def _world_blocks(geom: RobotGeometry, P: Placed, obs: Obstacles):
    """{(robot kind, obstacle kind): distances (..., N_kr, O_ko or Np)}."""
    robot = _shapes(P)
    counts = {"sphere": len(geom.sphere_link), "capsule": len(geom.capsule_link),
              "box": len(geom.box_link)}
    world = _obstacle_shapes(obs)
    return {(kr, ko): _world_block(kr, _index(robot[kr], (slice(None), None)), ko, O)
            for kr in KINDS if counts[kr] for ko, O in world.items()}


def _cast(obstacles, dtype):
    if obstacles is None or obstacles.sphere_radius.dtype == dtype:
        return obstacles
    return obstacles.astype(dtype)


@functools.partial(jax.jit, static_argnames=("reduce",))
def world_distances(robot: Robot, geom: RobotGeometry, q, obstacles: Obstacles, *,
                    reduce: str = "link") -> jax.Array:
    """Signed distances between the robot's links and each obstacle.

    Args:
        robot, geom: the robot and its geometry.
        q: (..., num_joints) configurations.
        obstacles: the world (scene axes broadcast against q's batch axes).
        reduce: "link" (minimum over each link's shapes; rows follow ``geom.links``) or
            "shape" (rows: every robot shape, spheres then capsules then boxes).
    Returns:
        (..., L, O) or (..., N, O) with O = ``obstacles.num_obstacles`` columns in the order
        of ``obstacles.names`` (a point cloud is one column: its nearest point).
    """
    if reduce not in ("link", "shape"):
        raise ValueError(f"reduce: expected 'link' or 'shape', got {reduce!r}")
    P = place(robot, geom, q)
    dtype = P.sphere[1].dtype
    obstacles = _cast(obstacles, dtype)
    blocks = _world_blocks(geom, P, obstacles)
    batch = jnp.broadcast_shapes(P.batch, obstacles.sphere_center.shape[:-2])
    rows = []
    for kr, n in (("sphere", len(geom.sphere_link)), ("capsule", len(geom.capsule_link)),
                  ("box", len(geom.box_link))):
        if not n:
            continue
        cols = []
        for ko in ("sphere", "capsule", "box", "halfspace", "points"):
            if (kr, ko) in blocks:
                b = blocks[(kr, ko)]
                if ko == "points":
                    b = jnp.min(b, axis=-1, keepdims=True)
                cols.append(jnp.broadcast_to(b, (*batch, n, b.shape[-1])))
        rows.append(jnp.concatenate(cols, -1) if cols else jnp.zeros((*batch, n, 0), dtype))
    d = jnp.concatenate(rows, axis=-2)
    if reduce == "shape":
        return d
    slot = {li: k for k, li in enumerate(geom.links)}
    ids = np.asarray([slot[li] for li in geom.shape_link], np.int32)
    m = jax.ops.segment_min(jnp.moveaxis(d, -2, 0), jnp.asarray(ids),
                            num_segments=len(geom.links), indices_are_sorted=False)
    return jnp.moveaxis(m, 0, -2)


# ---- checks and costs ----------------------------------------------------------------------


def _all_blocks(robot, geom, q, obstacles, self_collision):
    """Every distance block [(array (..., n1, n2), is_self)] and the batch shape."""
    P = place(robot, geom, q)
    dtype = P.sphere[1].dtype
    obstacles = _cast(obstacles, dtype)
    blocks = []
    if self_collision and geom.pairs:
        blocks += [(d, True) for _, d in _self_blocks(geom, P)]
    batch = P.batch
    if obstacles is not None:
        blocks += [(d, False) for d in _world_blocks(geom, P, obstacles).values()]
        batch = jnp.broadcast_shapes(batch, obstacles.sphere_center.shape[:-2])
    return blocks, batch, dtype


@functools.partial(jax.jit, static_argnames=("self_collision",))
def clearance(robot: Robot, geom: RobotGeometry, q, obstacles: Obstacles | None = None, *,
              self_collision: bool = True) -> jax.Array:
    """The smallest signed distance over every checked pair (self and world); shape (...).

    +inf where nothing is checked.
    """
    blocks, batch, dtype = _all_blocks(robot, geom, q, obstacles, self_collision)
    out = jnp.full(batch, jnp.inf, dtype)
    for d, _ in blocks:
        if d.size:
            out = jnp.minimum(out, jnp.min(d, axis=(-2, -1)))
    return out


@functools.partial(jax.jit, static_argnames=("self_collision",))
def in_collision(robot: Robot, geom: RobotGeometry, q, obstacles: Obstacles | None = None, *,
                 self_collision: bool = True, margin=0.0) -> jax.Array:
    """True where some checked pair is closer than `margin` (penetrating, for 0); shape (...)."""
    return clearance(robot, geom, q, obstacles, self_collision=self_collision) < margin


def smooth_penalty(d, margin) -> jax.Array:
    """CHOMP's obstacle cost of a signed distance d with activation distance `margin` >= 0.

    0 for d >= m; (m - d)^2 / (2 m) for 0 <= d < m; m / 2 - d for d < 0 (continuous with a
    continuous first derivative; for m = 0 it is max(-d, 0)).

    References:
        N. Ratliff, M. Zucker, J. A. Bagnell, S. Srinivasa, "CHOMP", ICRA 2009, eq. (13).
    """
    d = jnp.asarray(d)
    m = jnp.asarray(margin, d.dtype)
    pos = m > 0
    m_safe = jnp.where(pos, m, jnp.ones_like(m))
    quad = 0.5 * (m - d) ** 2 / m_safe  # finite everywhere; selected on [0, m) only
    return jnp.where(d < 0, 0.5 * m - d, jnp.where(d < m, quad, jnp.zeros_like(d)))


@functools.partial(jax.jit, static_argnames=("self_collision",))
def collision_cost(robot: Robot, geom: RobotGeometry, q, obstacles: Obstacles | None = None, *,
                   margin=0.02, self_collision: bool = True, self_weight=1.0,
                   world_weight=1.0) -> jax.Array:
    """Sum of `smooth_penalty` over every checked pair of shapes; shape (...), >= 0.

    Zero exactly when every pair is at least `margin` apart; differentiable (C^1) in q and in
    every leaf, so it can be added to any loss (IK, trajectory optimisation, calibration).

    Args:
        robot, geom, q, obstacles: as for `clearance`.
        margin: activation distance in metres.
        self_collision: include ``geom.pairs``.
        self_weight, world_weight: multipliers of the two sums.
    """
    blocks, batch, dtype = _all_blocks(robot, geom, q, obstacles, self_collision)
    total = jnp.zeros(batch, dtype)
    for d, is_self in blocks:
        w = jnp.asarray(self_weight if is_self else world_weight, dtype)
        total = total + w * jnp.sum(smooth_penalty(d, margin), axis=(-2, -1))
    return total


class collision_free:  # noqa: N801  (used like a function: valid=collision_free(geom, obs))
    """A validity test ``valid(robot, q) -> (...) bool`` for sample filters.

    ``jaxkin.workspace.reachability_map(robot, valid=collision_free(geom, obstacles))`` counts
    only configurations whose clearance is at least `margin`. The object hashes by identity
    (jit treats it as static): build it once and reuse it.
    """

    def __init__(self, geom: RobotGeometry, obstacles: Obstacles | None = None, *,
                 margin: float = 0.0, self_collision: bool = True):
        self.geom, self.obstacles = geom, obstacles
        self.margin, self.self_collision = float(margin), bool(self_collision)

    def __call__(self, robot: Robot, q) -> jax.Array:
        return ~in_collision(robot, self.geom, q, self.obstacles,
                             self_collision=self.self_collision, margin=self.margin)
