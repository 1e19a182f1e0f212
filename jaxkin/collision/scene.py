"""Self- and world-collision distances of a robot, batched over configurations (and scenes).

    geom = collision.from_urdf(robot, "panda.urdf")
    d_self = collision.self_distances(robot, geom, q)              # (..., P)
    d_world = collision.world_distances(robot, geom, q, obstacles)  # (..., N, M)
    collision.in_collision(robot, geom, q, obstacles)               # (...,) bool
    collision.collision_cost(robot, geom, q, obstacles, margin=0.02)  # (...,) smooth

One all-link FK per configuration, then every primitive's world placement in one gather per
kind. Self-collision pairs are a static list grouped by kind pair (sphere-sphere, ...,
box-box): each group is one vectorised kernel over gathered index arrays, so the compiled
program has at most six distance kernels whatever the number of pairs.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision import distance as D
from jaxkin.collision.geometry import KINDS, Geometry
from jaxkin.kinematics.fk import forward_kinematics
from jaxkin.model import cspace
from jaxkin.model.robot import Robot

__all__ = ["Obstacles", "obstacles", "placed", "self_distances", "self_pair_links",
           "world_distances", "min_distance", "in_collision", "collision_cost", "penalty",
           "prune_pairs"]


class Placed(NamedTuple):
    """World placement of every primitive of a geometry for configurations (..., n)."""

    sphere_c: jax.Array  # (..., Ns, 3)
    sphere_r: jax.Array  # (Ns,)
    capsule_a: jax.Array  # (..., Nc, 3)
    capsule_b: jax.Array  # (..., Nc, 3)
    capsule_r: jax.Array  # (Nc,)
    box_R: jax.Array  # (..., Nb, 3, 3)
    box_c: jax.Array  # (..., Nb, 3)
    box_h: jax.Array  # (Nb, 3)


def _apply(T: jax.Array, p: jax.Array) -> jax.Array:
    return jnp.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def placed(robot: Robot, geom: Geometry, q: jax.Array) -> Placed:
    """World placements of all primitives: (..., N_kind, 3) points, rotations for boxes."""
    geom.check(robot)
    q = robot.check_q(q)
    g = geom.astype(q.dtype)
    Ts = forward_kinematics(robot.astype(q.dtype), q)
    take = lambda idx: Ts[..., np.asarray(idx, np.int64), :, :]  # noqa: E731
    Ts_s, Ts_c, Ts_b = take(geom.sphere_link), take(geom.capsule_link), take(geom.box_link)
    T_box = jnp.einsum("...ij,...jk->...ik", Ts_b, g.box_pose)
    return Placed(_apply(Ts_s, g.sphere_center), g.sphere_radius, _apply(Ts_c, g.capsule_a),
                  _apply(Ts_c, g.capsule_b), g.capsule_radius, T_box[..., :3, :3],
                  T_box[..., :3, 3], g.box_half)


def _parts(P: Placed, kind: str, idx) -> tuple:
    """Kernel arguments of one kind, gathered at primitive indices `idx` (None: all)."""
    sel = (lambda x: x) if idx is None else (lambda x: x[..., idx, :])
    selr = (lambda x: x) if idx is None else (lambda x: x[idx])
    if kind == "sphere":
        return sel(P.sphere_c), selr(P.sphere_r)
    if kind == "capsule":
        return sel(P.capsule_a), sel(P.capsule_b), selr(P.capsule_r)
    R = P.box_R if idx is None else P.box_R[..., idx, :, :]
    return R, sel(P.box_c), (P.box_h if idx is None else P.box_h[idx])


_KERNELS = {
    ("sphere", "sphere"): D.sphere_sphere, ("sphere", "capsule"): D.sphere_capsule,
    ("sphere", "box"): D.sphere_box, ("capsule", "capsule"): D.capsule_capsule,
    ("capsule", "box"): D.capsule_box, ("box", "box"): D.box_box,
    ("sphere", "halfspace"): D.sphere_halfspace, ("capsule", "halfspace"): D.capsule_halfspace,
    ("box", "halfspace"): D.box_halfspace,
}


@functools.lru_cache(maxsize=64)
def _self_groups(sphere_link, capsule_link, box_link, pairs):
    """Static groups: [(kind_a, kind_b, idx_a, idx_b, link pairs)] with kind_a <= kind_b."""
    by_link: dict[int, list[tuple[int, int]]] = {}
    for k, links in enumerate((sphere_link, capsule_link, box_link)):
        for n, link in enumerate(links):
            by_link.setdefault(link, []).append((k, n))
    groups: dict[tuple[int, int], list] = {}
    for i, j in pairs:
        for ka, na in by_link.get(i, []):
            for kb, nb in by_link.get(j, []):
                if ka <= kb:
                    groups.setdefault((ka, kb), []).append((na, nb, i, j))
                else:
                    groups.setdefault((kb, ka), []).append((nb, na, i, j))
    out = []
    for (ka, kb), rows in sorted(groups.items()):
        r = np.asarray(rows, np.int64)
        out.append((KINDS[ka], KINDS[kb], r[:, 0], r[:, 1], tuple(map(tuple, r[:, 2:]))))
    return tuple(out)


def _groups(geom: Geometry):
    return _self_groups(geom.sphere_link, geom.capsule_link, geom.box_link, geom.pairs)


def self_pair_links(geom: Geometry) -> tuple[tuple[int, int], ...]:
    """The (link_i, link_j) of each entry of `self_distances`' last axis."""
    return tuple(p for g in _groups(geom) for p in g[4])


def _self(P: Placed, geom: Geometry, batch) -> jax.Array:
    out = []
    for ka, kb, ia, ib, _ in _groups(geom):
        out.append(_KERNELS[ka, kb](*_parts(P, ka, ia), *_parts(P, kb, ib)))
    if not out:
        return jnp.zeros((*batch, 0), P.sphere_r.dtype)
    return jnp.concatenate([jnp.broadcast_to(d, (*batch, d.shape[-1])) for d in out], -1)


def self_distances(robot: Robot, geom: Geometry, q) -> jax.Array:
    """Signed distances of every primitive pair on the self-collision link pairs.

    Args:
        robot: the robot; geom: its `Geometry` (``geom.pairs`` says which link pairs).
        q: (..., num_joints) configurations.
    Returns:
        (..., P) signed distances in metres (positive apart), dtype of q; entry k is between
        links ``self_pair_links(geom)[k]`` (several entries per link pair when links carry
        several primitives).
    """
    q = robot.check_q(q)
    return _self(placed(robot, geom, q), geom, q.shape[:-1])


# ------------------------------------------------------------------------------------------------
# World obstacles
# ------------------------------------------------------------------------------------------------

_OBS = ("sphere_center", "sphere_radius", "capsule_a", "capsule_b", "capsule_radius",
        "box_pose", "box_half", "halfspace_normal", "halfspace_offset")


@dataclasses.dataclass(frozen=True)
class Obstacles:
    """World obstacles as arrays (build with `obstacles`); leading axes before the obstacle
    axis are scene axes and broadcast against the configurations' batch axes.

    Leaves: sphere_center (..., Ms, 3), sphere_radius (..., Ms); capsule_a, capsule_b
    (..., Mc, 3), capsule_radius (..., Mc); box_pose (..., Mb, 4, 4) T_world_box, box_half
    (..., Mb, 3); halfspace_normal (..., Mh, 3) unit outward normals, halfspace_offset
    (..., Mh): the solid is {x : n.x <= offset}.
    Obstacles are numbered spheres, capsules, boxes, half-spaces (the last axis of
    `world_distances`).
    """

    sphere_center: jax.Array
    sphere_radius: jax.Array
    capsule_a: jax.Array
    capsule_b: jax.Array
    capsule_radius: jax.Array
    box_pose: jax.Array
    box_half: jax.Array
    halfspace_normal: jax.Array
    halfspace_offset: jax.Array

    @property
    def counts(self) -> tuple[int, int, int, int]:
        return (self.sphere_radius.shape[-1], self.capsule_radius.shape[-1],
                self.box_half.shape[-2], self.halfspace_offset.shape[-1])

    @property
    def num_obstacles(self) -> int:
        return sum(self.counts)

    def astype(self, dtype) -> Obstacles:
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)


jax.tree_util.register_dataclass(Obstacles, data_fields=list(_OBS), meta_fields=[])


def _arr(x, tail: tuple[int, ...], name: str, dtype) -> jax.Array:
    x = jnp.asarray(x, dtype=dtype)
    want = len(tail)
    if x.ndim < want or any(t >= 0 and s != t for s, t in zip(x.shape[x.ndim - want:], tail,
                                                                strict=True)):
        shown = ", ".join("M" if t < 0 else str(t) for t in tail)
        raise ValueError(f"obstacles: {name}: expected shape (..., {shown}), got {x.shape}")
    return x


def obstacles(*, spheres=None, capsules=None, boxes=None, halfspaces=None, points=None,
              point_radius: float = 0.0, dtype=jnp.float32) -> Obstacles:
    """World obstacles from plain arrays (every argument optional).

    Args:
        spheres: (centres (..., M, 3), radii (..., M)).
        capsules: (a (..., M, 3), b (..., M, 3), radii (..., M)) segment ends and radii.
        boxes: (T_world_box (..., M, 4, 4), half_extents (..., M, 3)).
        halfspaces: (normals (..., M, 3), offsets (..., M)): solids {x : n.x <= offset}; the
            normals are normalised here.
        points: (..., M, 3) a point cloud, treated as spheres of `point_radius`.
        dtype: float dtype of the leaves.
    Raises:
        ValueError: an array of the wrong trailing shape (naming it).
    """
    e3, e = jnp.zeros((0, 3), dtype), jnp.zeros((0,), dtype)
    sc, sr = (e3, e) if spheres is None else (_arr(spheres[0], (-1, 3), "sphere centres", dtype),
                                              _arr(spheres[1], (-1,), "sphere radii", dtype))
    if points is not None:
        p = _arr(points, (-1, 3), "points", dtype)
        pr = jnp.full(p.shape[:-1], point_radius, dtype)
        if spheres is None:
            sc, sr = p, pr
        else:
            batch = jnp.broadcast_shapes(sc.shape[:-2], p.shape[:-2])
            sc = jnp.concatenate([jnp.broadcast_to(sc, (*batch, *sc.shape[-2:])),
                                  jnp.broadcast_to(p, (*batch, *p.shape[-2:]))], -2)
            sr = jnp.concatenate([jnp.broadcast_to(sr, (*batch, sr.shape[-1])),
                                  jnp.broadcast_to(pr, (*batch, pr.shape[-1]))], -1)
    ca, cb, cr = (e3, e3, e) if capsules is None else (
        _arr(capsules[0], (-1, 3), "capsule a", dtype),
        _arr(capsules[1], (-1, 3), "capsule b", dtype),
        _arr(capsules[2], (-1,), "capsule radii", dtype))
    bp, bh = (jnp.zeros((0, 4, 4), dtype), e3) if boxes is None else (
        _arr(boxes[0], (-1, 4, 4), "box poses", dtype),
        _arr(boxes[1], (-1, 3), "box half extents", dtype))
    hn, hd = (e3, e) if halfspaces is None else (
        _arr(halfspaces[0], (-1, 3), "half-space normals", dtype),
        _arr(halfspaces[1], (-1,), "half-space offsets", dtype))
    if halfspaces is not None:
        hn = hn / jnp.linalg.norm(hn, axis=-1, keepdims=True)
    return Obstacles(sc, sr, ca, cb, cr, bp, bh, hn, hd)


def _obstacle_parts(O: Obstacles, kind: str) -> tuple:
    """Kernel arguments of one obstacle kind with an axis for the robot primitives."""
    x = lambda a: a[..., None, :, :]  # noqa: E731  (..., 1, M, 3)
    s = lambda a: a[..., None, :]  # noqa: E731    (..., 1, M)
    if kind == "sphere":
        return x(O.sphere_center), s(O.sphere_radius)
    if kind == "capsule":
        return x(O.capsule_a), x(O.capsule_b), s(O.capsule_radius)
    if kind == "box":
        return O.box_pose[..., None, :, :3, :3], x(O.box_pose[..., :3, 3]), x(O.box_half)
    return x(O.halfspace_normal), s(O.halfspace_offset)


def _robot_parts(P: Placed, kind: str) -> tuple:
    """Kernel arguments of one robot kind with an axis for the obstacles."""
    if kind == "sphere":
        return P.sphere_c[..., None, :], P.sphere_r[:, None]
    if kind == "capsule":
        return P.capsule_a[..., None, :], P.capsule_b[..., None, :], P.capsule_r[:, None]
    return P.box_R[..., None, :, :], P.box_c[..., None, :], P.box_h[:, None, :]


def _world(P: Placed, geom: Geometry, O: Obstacles, batch) -> jax.Array:
    n_robot = (len(geom.sphere_link), len(geom.capsule_link), len(geom.box_link))
    obs_kinds = ("sphere", "capsule", "box", "halfspace")
    rows = []
    for ka, na in zip(KINDS, n_robot, strict=True):
        if na == 0:
            continue
        cols = []
        for kb, nb in zip(obs_kinds, O.counts, strict=True):
            if nb == 0:
                continue
            key = (ka, kb) if (ka, kb) in _KERNELS else (kb, ka)
            a, b = _robot_parts(P, ka), _obstacle_parts(O, kb)
            d = _KERNELS[key](*a, *b) if key == (ka, kb) else _KERNELS[key](*b, *a)
            cols.append(d)
        if cols:
            full = jnp.broadcast_shapes(*(c.shape[:-1] for c in cols))
            rows.append(jnp.concatenate([jnp.broadcast_to(c, (*full, c.shape[-1]))
                                         for c in cols], -1))
    if not rows:
        return jnp.zeros((*batch, geom.num_primitives, O.num_obstacles), P.sphere_r.dtype)
    full = jnp.broadcast_shapes(*(r.shape[:-2] for r in rows))
    return jnp.concatenate([jnp.broadcast_to(r, (*full, *r.shape[-2:])) for r in rows], -2)


def world_distances(robot: Robot, geom: Geometry, q, obstacles: Obstacles) -> jax.Array:
    """Signed distances between every robot primitive and every obstacle.

    Args:
        robot, geom: the robot and its `Geometry`.
        q: (..., num_joints) configurations.
        obstacles: `Obstacles`; scene axes broadcast against q's batch axes.
    Returns:
        (..., N, M) signed distances (N = ``geom.num_primitives``, M = ``num_obstacles``),
        dtype of q.
    """
    q = robot.check_q(q)
    return _world(placed(robot, geom, q), geom, obstacles.astype(q.dtype), q.shape[:-1])


def _all(robot, geom, q, obstacles, self_collision: bool) -> jax.Array:
    """(..., K) every distance asked for, flattened."""
    q = robot.check_q(q)
    P = placed(robot, geom, q)
    parts = []
    if self_collision:
        parts.append(_self(P, geom, q.shape[:-1]))
    if obstacles is not None:
        w = _world(P, geom, obstacles.astype(q.dtype), q.shape[:-1])
        parts.append(w.reshape(*w.shape[:-2], -1))
    if not parts:
        raise ValueError("nothing to check: self_collision=False and no obstacles")
    batch = jnp.broadcast_shapes(*(p.shape[:-1] for p in parts))
    return jnp.concatenate([jnp.broadcast_to(p, (*batch, p.shape[-1])) for p in parts], -1)


def min_distance(robot: Robot, geom: Geometry, q, obstacles: Obstacles | None = None, *,
                 self_collision: bool = True) -> jax.Array:
    """(...,) the smallest signed distance over self pairs and obstacles (the clearance);
    +inf when nothing is checked for some configuration."""
    d = _all(robot, geom, q, obstacles, self_collision)
    return jnp.min(d, axis=-1, initial=jnp.inf)


def in_collision(robot: Robot, geom: Geometry, q, obstacles: Obstacles | None = None, *,
                 self_collision: bool = True, margin: float = 0.0) -> jax.Array:
    """(...,) bool: some distance is below `margin` (0: touching or penetrating)."""
    return min_distance(robot, geom, q, obstacles, self_collision=self_collision) < margin


def penalty(d: jax.Array, margin: float) -> jax.Array:
    """Smooth hinge on signed distances: 0 beyond `margin`, (margin - d)^2 / (2 margin) within
    it, and margin/2 - d in penetration (continuous slope, so gradients stay bounded)."""
    m = jnp.asarray(margin, d.dtype)
    quad = 0.5 * (m - d) ** 2 / m
    return jnp.where(d >= m, jnp.zeros_like(d), jnp.where(d > 0, quad, 0.5 * m - d))


def collision_cost(robot: Robot, geom: Geometry, q, obstacles: Obstacles | None = None, *,
                   margin: float = 0.02, self_collision: bool = True) -> jax.Array:
    """(...,) sum of `penalty(d, margin)` over every self pair and obstacle distance: zero when
    every clearance is at least `margin`, smooth (C1) everywhere, usable in any loss."""
    if not margin > 0:
        raise ValueError(f"margin: expected a positive distance in metres, got {margin}")
    return jnp.sum(penalty(_all(robot, geom, q, obstacles, self_collision), margin), -1)


# ------------------------------------------------------------------------------------------------
# Pruning the self-collision pairs by sampling
# ------------------------------------------------------------------------------------------------


def prune_pairs(robot: Robot, geom: Geometry, *, samples: int = 2000, seed: int = 0,
                always: float = 0.95, chunk: int = 500) -> Geometry:
    """Drop link pairs that random configurations show to be always or never in collision.

    As MoveIt's setup assistant: `samples` configurations uniform over the configuration
    space (`jaxkin.cspace.sample`: within the limits, circles on (-pi, pi], spherical joints
    from the Haar measure, unlimited linear coordinates within ±pi m); a pair colliding in at
    least `always` of them is dropped (it cannot be avoided, so checking it only blocks every
    solution), as is a pair that never collides.

    Returns:
        The geometry with the remaining pairs.
    """
    qs = cspace.sample(robot, jax.random.PRNGKey(seed), (samples,), unbounded_range=np.pi)
    links = self_pair_links(geom)
    pairs = sorted(set(links))
    col = np.asarray([pairs.index(p) for p in links], np.int64)
    hits = np.zeros(len(pairs))
    fn = jax.jit(lambda q: self_distances(robot, geom, q))
    for start in range(0, samples, chunk):
        d = np.asarray(fn(qs[start:start + chunk]))
        hits += [np.sum(np.min(d[:, col == k], axis=1) < 0) for k in range(len(pairs))]
    keep = [p for p, h in zip(pairs, hits, strict=True) if 0 < h < always * samples]
    return dataclasses.replace(geom, pairs=tuple(keep))
