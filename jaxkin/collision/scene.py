"""Self- and world-collision distances of a robot, batched over configurations (and scenes).

    geom = collision.from_urdf(robot, "panda.urdf")
    d_self = collision.self_distances(robot, geom, q)              # (..., P)
    d_world = collision.world_distances(robot, geom, q, obstacles)  # (..., N, M)
    collision.in_collision(robot, geom, q, obstacles)               # (...,) bool
    collision.collision_cost(robot, geom, q, obstacles, margin=0.02)  # (...,) smooth

One FK of the links that carry geometry per configuration, then every primitive's world
placement, kept batch-last: each coordinate of each primitive is a contiguous row over the
configurations ((N, 3, B) points), so the distance kernels (`jaxkin.collision.kernels`) are
elementwise multiply-adds vectorised over the batch, not over a trailing axis of length 3.
Self-collision pairs are a static list grouped by kind pair (sphere-sphere, ..., box-box): each
group is one vectorised kernel over rows gathered at static indices, so the compiled program
has at most six distance kernels whatever the number of pairs. Minima and costs reduce over
the leading (pair) axis; only the functions that return distances move the batch to the front.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision import distance as D
from jaxkin.collision import kernels as K
from jaxkin.collision.geometry import KINDS, Geometry
from jaxkin.kinematics import tree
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


class _Columns(NamedTuple):
    """The same placements batch-last: (N, 3, B) points, (N, 3, 3, B) rotations, for a batch
    of B = prod(batch) configurations. Every coordinate of a primitive is then a contiguous row
    of B values, and picking primitives (pairs) copies whole rows."""

    sphere_c: jax.Array
    sphere_r: jax.Array
    capsule_a: jax.Array
    capsule_b: jax.Array
    capsule_r: jax.Array
    box_R: jax.Array
    box_c: jax.Array
    box_h: jax.Array
    batch: tuple[int, ...]


def _columns(robot: Robot, geom: Geometry, q: jax.Array) -> _Columns:
    """Placements of every primitive, batch-last, from one FK of the links with geometry."""
    geom.check(robot)
    robot, qf, batch = tree.prepare(robot, q)
    g = geom.astype(qf.dtype)
    links = geom.links
    column = {link: k for k, link in enumerate(links)}
    if links:
        T = jnp.transpose(tree.transforms(robot, qf, links, rows=3), (1, 2, 3, 0))  # (L,3,4,B)
    else:
        T = jnp.zeros((0, 3, 4, qf.shape[0]), qf.dtype)

    def frames(link_of):  # (N, 3, 4, B) poses of the links the primitives ride on
        return T[np.asarray([column[i] for i in link_of], np.int64)]

    def apply(Tl, p):  # points p (N, 3) in link frames -> (N, 3, B)
        return jnp.stack([sum(Tl[:, k, j] * p[:, j, None] for j in range(3)) + Tl[:, k, 3]
                          for k in range(3)], axis=1)

    Ts, Tc, Tb = frames(geom.sphere_link), frames(geom.capsule_link), frames(geom.box_link)
    Rb = g.box_pose[:, :3, :3]
    box_R = jnp.stack([jnp.stack([sum(Tb[:, i, j] * Rb[:, j, k, None] for j in range(3))
                                  for k in range(3)], axis=1) for i in range(3)], axis=1)
    return _Columns(apply(Ts, g.sphere_center), g.sphere_radius, apply(Tc, g.capsule_a),
                    apply(Tc, g.capsule_b), g.capsule_radius, box_R,
                    apply(Tb, g.box_pose[:, :3, 3]), g.box_half, batch)


def placed(robot: Robot, geom: Geometry, q: jax.Array) -> Placed:
    """World placements of all primitives: (..., N_kind, 3) points, rotations for boxes."""
    P = _columns(robot, geom, q)

    def public(x):  # (N, ..., B) batch-last -> (*batch, N, ...)
        x = jnp.moveaxis(x, -1, 0)  # (B, N, ...)
        return x.reshape(*P.batch, *x.shape[1:])

    return Placed(public(P.sphere_c), P.sphere_r, public(P.capsule_a), public(P.capsule_b),
                  P.capsule_r, public(P.box_R), public(P.box_c), P.box_h)


def _robot_args(P: _Columns, kind: str, lead: int, batch) -> tuple:
    """Kernel arguments of all the robot's primitives of one kind, as component vectors of
    shape (N, *[1] * lead, *batch) (`batch` of prod B, padded with ones); radii and half
    extents get unit axes in their place."""
    tail = (*(1,) * lead, *batch)
    return _kind_args(P, kind, lambda x: tuple(x[:, c].reshape(x.shape[0], *tail)
                                               for c in range(3)),
                      lambda x: x.reshape(-1, *(1,) * len(tail)))


def _kind_args(P: _Columns, kind: str, vec, const) -> tuple:
    """Kernel arguments of one kind: `vec` maps each (N, 3, B) point array to a component
    vector, `const` each (N,) radius or half-extent array."""
    if kind == "sphere":
        return vec(P.sphere_c), const(P.sphere_r)
    if kind == "capsule":
        return vec(P.capsule_a), vec(P.capsule_b), const(P.capsule_r)
    return (tuple(vec(P.box_R[:, i]) for i in range(3)), vec(P.box_c),
            tuple(const(P.box_h[:, k]) for k in range(3)))


_COMPONENT = {
    ("sphere", "sphere"): K.sphere_sphere, ("sphere", "capsule"): K.sphere_capsule,
    ("sphere", "box"): K.sphere_box, ("capsule", "capsule"): K.capsule_capsule,
    ("sphere", "halfspace"): K.sphere_halfspace, ("capsule", "halfspace"): K.capsule_halfspace,
    ("box", "halfspace"): K.box_halfspace, ("capsule", "box"): K.capsule_box,
}
_ARRAY = {("box", "box"): D.box_box}


def _stacked_box(args: tuple) -> tuple:
    """Component box arguments (R rows, c, h) as the (..., 3, 3), (..., 3), (..., 3) arrays of
    `jaxkin.collision.distance.box_box`, the one kernel still written on arrays."""
    vec = lambda v: jnp.stack(jnp.broadcast_arrays(*v), axis=-1)  # noqa: E731
    R, c, h = args
    return jnp.stack([vec(row) for row in R], axis=-2), vec(c), vec(h)


def _distance(ka: str, a: tuple, kb: str, b: tuple) -> jax.Array:
    """Signed distances between primitives of kinds ka and kb (component arguments)."""
    if (ka, kb) not in _COMPONENT and (ka, kb) not in _ARRAY:
        (ka, a), (kb, b) = (kb, b), (ka, a)
    if (ka, kb) in _COMPONENT:
        return _COMPONENT[ka, kb](*a, *b)
    return _ARRAY[ka, kb](*_stacked_box(a), *_stacked_box(b))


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


def _pair_args(P: _Columns, kind: str, idx: np.ndarray) -> tuple:
    """Kernel arguments of the primitives at static indices `idx` of one kind: component
    vectors of (K, B) arrays, radii and half extents (K, 1)."""
    def vec(x):
        rows = x[idx]  # (K, 3, B): whole rows copied
        return rows[:, 0], rows[:, 1], rows[:, 2]

    return _kind_args(P, kind, vec, lambda x: x[idx, None])


def _self_blocks(P: _Columns, geom: Geometry) -> list[jax.Array]:
    """Per kind-pair group, its (K, B) self-collision distances, batch-last."""
    B = P.sphere_c.shape[-1]
    return [jnp.broadcast_to(_distance(ka, _pair_args(P, ka, ia), kb, _pair_args(P, kb, ib)),
                             (len(ia), B)) for ka, kb, ia, ib, _ in _groups(geom)]


def _self(P: _Columns, geom: Geometry) -> jax.Array:
    """(P, B) self-collision distances, batch-last."""
    out = _self_blocks(P, geom)
    return jnp.concatenate(out, 0) if out else jnp.zeros((0, P.sphere_c.shape[-1]),
                                                         P.sphere_r.dtype)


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
    P = _columns(robot, geom, q)
    d = _self(P, geom)
    return jnp.moveaxis(d, 0, -1).reshape(*P.batch, d.shape[0])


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


def _obstacle_args(O: Obstacles, kind: str, ndim: int) -> tuple:
    """Kernel arguments of one obstacle kind, obstacle axis first after a unit axis for the
    robot's primitives: (1, M, *scene) per component, scene axes padded to `ndim` axes."""

    def lead(x):  # (*scene, M) -> (1, M, *[1] * pad, *scene)
        x = jnp.moveaxis(x, -1, 0)
        return x.reshape(1, x.shape[0], *(1,) * (ndim - (x.ndim - 1)), *x.shape[1:])

    vec = lambda x: tuple(lead(x[..., k]) for k in range(3))  # noqa: E731
    if kind == "sphere":
        return vec(O.sphere_center), lead(O.sphere_radius)
    if kind == "capsule":
        return vec(O.capsule_a), vec(O.capsule_b), lead(O.capsule_radius)
    if kind == "box":
        T = O.box_pose
        return (tuple(tuple(lead(T[..., i, j]) for j in range(3)) for i in range(3)),
                vec(T[..., :3, 3]), vec(O.box_half))
    return vec(O.halfspace_normal), lead(O.halfspace_offset)


_OBSTACLE_KINDS = ("sphere", "capsule", "box", "halfspace")


def _scene_shape(O: Obstacles) -> tuple[int, ...]:
    leaves = (O.sphere_radius, O.capsule_radius, O.box_half[..., 0], O.halfspace_offset)
    return tuple(np.broadcast_shapes(*(x.shape[:-1] for x in leaves)))


def _world_blocks(P: _Columns, geom: Geometry, O: Obstacles):
    """Per robot kind, the (n_kind, M_kind, *full) distance blocks to each obstacle kind
    (batch-last), and full = the broadcast of the configurations' and the scenes' batch
    shapes."""
    try:
        full = tuple(np.broadcast_shapes(P.batch, _scene_shape(O)))
    except ValueError:
        raise ValueError(f"obstacles: scene axes {_scene_shape(O)} do not broadcast against "
                         f"the configurations' batch shape {P.batch}") from None
    ndim = len(full)
    qb = (*(1,) * (ndim - len(P.batch)), *P.batch)
    n_robot = (len(geom.sphere_link), len(geom.capsule_link), len(geom.box_link))
    rows = []
    for ka, na in zip(KINDS, n_robot, strict=True):
        if na == 0:
            continue
        a = _robot_args(P, ka, 1, qb)
        rows.append([jnp.broadcast_to(_distance(ka, a, kb, _obstacle_args(O, kb, ndim)),
                                      (na, nb, *full))
                     for kb, nb in zip(_OBSTACLE_KINDS, O.counts, strict=True) if nb])
    return [r for r in rows if r], full


def _world(P: _Columns, geom: Geometry, O: Obstacles) -> jax.Array:
    """(N, M, *full) distances of every robot primitive to every obstacle, batch-last."""
    rows, full = _world_blocks(P, geom, O)
    if not rows:
        return jnp.zeros((geom.num_primitives, O.num_obstacles, *full), P.sphere_r.dtype)
    return jnp.concatenate([jnp.concatenate(cols, 1) for cols in rows], 0)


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
    P = _columns(robot, geom, q)
    return jnp.moveaxis(_world(P, geom, obstacles.astype(q.dtype)), (0, 1), (-2, -1))


def _reduce(robot, geom, q, obstacles, self_collision: bool, reduce, combine) -> jax.Array:
    """combine over the distance blocks of reduce(block, pair axes), or None without any
    block: one kernel and its reduction per block, which XLA fuses, instead of materialising
    and concatenating every distance first."""
    if obstacles is None and not self_collision:
        raise ValueError("nothing to check: self_collision=False and no obstacles")
    q = robot.check_q(q)
    P = _columns(robot, geom, q)
    blocks, full = [], P.batch
    if obstacles is not None:
        rows, full = _world_blocks(P, geom, obstacles.astype(q.dtype))
        blocks += [b for cols in rows for b in cols]
    if self_collision:
        pad = (1,) * (len(full) - len(P.batch))
        blocks += [d.reshape(d.shape[0], *pad, *P.batch) for d in _self_blocks(P, geom)]
    out = None
    for x in blocks:
        r = jnp.broadcast_to(reduce(x, tuple(range(x.ndim - len(full)))), full)
        out = r if out is None else combine(out, r)
    return out


CHUNK_PAIRS = 1 << 21
"""Distances per pass of `min_distance` and `in_collision`: a batch whose
pairs x configurations exceed it runs as a loop over chunks of configurations (a power of two
from 256 to 4,096), whose distance blocks then stay in cache. Measured in one pass, float32:
Panda self-collision 335k configurations/s at B = 4,096 and 187k at 65,536; with 64 world
spheres as well, 120k at B = 256 and 20k at 65,536."""


def _chunk(geom: Geometry, obstacles, self_collision: bool) -> int:
    pairs = (len(self_pair_links(geom)) if self_collision else 0) + (
        geom.num_primitives * obstacles.num_obstacles if obstacles is not None else 0)
    return int(np.clip(2 ** int(np.log2(max(CHUNK_PAIRS // max(pairs, 1), 1))), 256, 4096))


def _in_chunks(fn, robot: Robot, q, obstacles, chunk: int) -> jax.Array:
    """fn(q) -> (...,) over chunks of `chunk` configurations when the batch is larger and
    nothing else carries the batch (no per-element base, no scene axes)."""
    q = robot.check_q(q)
    batch = tuple(q.shape[:-1])
    B = int(np.prod(batch, dtype=np.int64))
    base = robot.T_world_base
    if (B <= chunk or (base is not None and base.ndim > 2)
            or (obstacles is not None and _scene_shape(obstacles))):
        return fn(q)
    n, k = q.shape[-1], -(-B // chunk)
    flat = q.reshape(B, n)
    if k * chunk > B:  # pad with copies of the first configuration, dropped below
        flat = jnp.concatenate([flat, jnp.broadcast_to(flat[:1], (k * chunk - B, n))])
    out = jax.lax.map(fn, flat.reshape(k, chunk, n))
    return out.reshape(k * chunk)[:B].reshape(batch)


def _batch(robot: Robot, q, obstacles) -> tuple[int, ...]:
    """The result's batch shape when nothing is checked (no pairs, no obstacles)."""
    batch = robot.check_q(q).shape[:-1]
    return tuple(np.broadcast_shapes(batch, _scene_shape(obstacles))) if obstacles is not None \
        else tuple(batch)


def min_distance(robot: Robot, geom: Geometry, q, obstacles: Obstacles | None = None, *,
                 self_collision: bool = True) -> jax.Array:
    """(...,) the smallest signed distance over self pairs and obstacles (the clearance);
    +inf when nothing is checked for some configuration."""
    def run(q):
        out = _reduce(robot, geom, q, obstacles, self_collision,
                      lambda d, axes: jnp.min(d, axis=axes, initial=jnp.inf), jnp.minimum)
        return out if out is not None else jnp.full(_batch(robot, q, obstacles), jnp.inf,
                                                    robot.check_q(q).dtype)

    return _in_chunks(run, robot, q, obstacles, _chunk(geom, obstacles, self_collision))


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
    def run(q):
        out = _reduce(robot, geom, q, obstacles, self_collision,
                      lambda d, axes: jnp.sum(penalty(d, margin), axis=axes), jnp.add)
        return out if out is not None else jnp.zeros(_batch(robot, q, obstacles),
                                                     robot.check_q(q).dtype)

    # In one pass, not in chunks: jit(value_and_grad) of the chunked sum returned a wrong
    # value (411.88 for 411.90, Panda, B = 600, chunks of 256) under XLA_FLAGS
    # --xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false (either alone,
    # or neither, was exact), so the differentiable entry point does not loop.
    return run(q)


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
