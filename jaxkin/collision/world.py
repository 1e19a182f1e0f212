"""`Obstacles`: the world's collision shapes (a pytree), batched over scenes if wanted.

Five kinds, each a group of arrays in the world frame (metres):

===========  ========================================================================
kind         leaves
===========  ========================================================================
spheres      ``sphere_center`` (*S, Ns, 3), ``sphere_radius`` (*S, Ns)
capsules     ``capsule_a``, ``capsule_b`` (*S, Nc, 3), ``capsule_radius`` (*S, Nc)
boxes        ``box_pose`` (*S, Nb, 4, 4) T_world_box, ``box_half`` (*S, Nb, 3)
half-spaces  ``halfspace_normal`` (*S, Nh, 3) unit, ``halfspace_offset`` (*S, Nh):
             the solid {x : n.x <= offset} (a floor at height z0: n = (0, 0, 1), z0)
point cloud  ``points`` (*S, Np, 3) and ``point_radius`` (*S,): one obstacle, the union
             of balls of that radius (0: bare points) around the points
===========  ========================================================================

The scene axes ``*S`` (none for one scene) broadcast against the configuration batch axes of
``q`` in every query, NumPy-style: obstacles of shape (S, 1, ...) with q of shape (S, B, n)
check B configurations in each of S scenes. Every scene must have the same number of shapes
per kind: pad with far-away spheres (or points far from the robot).

Obstacles are numbered spheres, capsules, boxes, half-spaces, then the cloud (if any):
`world_distances` reports one column per obstacle in that order (`Obstacles.names`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Obstacles"]

_LEAVES = ("sphere_center", "sphere_radius", "capsule_a", "capsule_b", "capsule_radius",
           "box_pose", "box_half", "halfspace_normal", "halfspace_offset", "points",
           "point_radius")


def _as(x, dtype, trailing: tuple[int, ...], what: str):
    a = jnp.asarray(x, dtype=dtype)
    n = len(trailing)
    if a.ndim < n or tuple(a.shape[a.ndim - n:]) != trailing:
        want = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        raise ValueError(f"{what}: expected shape {want}, got {tuple(a.shape)}")
    return a


@dataclasses.dataclass(frozen=True)
class Obstacles:
    """World obstacles; build with `Obstacles.create` (see the module docstring)."""

    has_points: bool
    sphere_center: jax.Array
    sphere_radius: jax.Array
    capsule_a: jax.Array
    capsule_b: jax.Array
    capsule_radius: jax.Array
    box_pose: jax.Array
    box_half: jax.Array
    halfspace_normal: jax.Array
    halfspace_offset: jax.Array
    points: jax.Array
    point_radius: jax.Array

    @staticmethod
    def create(*, spheres=None, capsules=None, boxes=None, halfspaces=None, points=None,
               point_radius=0.0, dtype=None) -> Obstacles:
        """Obstacles from arrays (any group may be omitted).

        Args:
            spheres: (centres (*S, Ns, 3), radii (*S, Ns)), or an (*S, Ns, 4) array of
                [x, y, z, r] rows.
            capsules: (a (*S, Nc, 3), b (*S, Nc, 3), radii (*S, Nc)).
            boxes: (poses (*S, Nb, 4, 4) T_world_box, half extents (*S, Nb, 3)).
            halfspaces: (normals (*S, Nh, 3), offsets (*S, Nh)); normals are normalised.
            points: (*S, Np, 3) point cloud (one obstacle).
            point_radius: radius of the balls around the points (scalar or (*S,)).
            dtype: float dtype (default: JAX's default float).
        Raises:
            ValueError: wrong shapes (naming the group), negative radii or half extents when
                concrete, zero normals.
        """
        dtype = jnp.result_type(float) if dtype is None else dtype
        if spheres is None:
            sc, sr = np.zeros((0, 3)), np.zeros((0,))
        elif isinstance(spheres, tuple | list) and len(spheres) == 2:
            sc, sr = spheres
        else:
            rows = _as(spheres, dtype, (4,), "spheres")
            sc, sr = rows[..., :3], rows[..., 3]
        sc = _as(sc, dtype, (3,), "spheres: centres")
        sr = jnp.broadcast_to(jnp.asarray(sr, dtype), sc.shape[:-1])
        ca, cb, cr = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)) if capsules is None \
            else capsules
        ca = _as(ca, dtype, (3,), "capsules: a")
        cb = _as(cb, dtype, (3,), "capsules: b")
        cr = jnp.broadcast_to(jnp.asarray(cr, dtype), ca.shape[:-1])
        bp, bh = (np.zeros((0, 4, 4)), np.zeros((0, 3))) if boxes is None else boxes
        bp = _as(bp, dtype, (4, 4), "boxes: poses")
        bh = _as(bh, dtype, (3,), "boxes: half extents")
        hn, ho = (np.zeros((0, 3)), np.zeros(0)) if halfspaces is None else halfspaces
        hn = _as(hn, dtype, (3,), "halfspaces: normals")
        ho = jnp.broadcast_to(jnp.asarray(ho, dtype), hn.shape[:-1])
        pts = np.zeros((0, 3)) if points is None else points
        pts = _as(pts, dtype, (3,), "points")
        pr = jnp.asarray(point_radius, dtype)
        for name, v in (("sphere radii", sr), ("capsule radii", cr), ("box half extents", bh),
                        ("point_radius", pr)):
            if not isinstance(v, jax.core.Tracer) and v.size and bool(jnp.any(v < 0)):
                raise ValueError(f"obstacles: {name} must be >= 0")
        if not isinstance(hn, jax.core.Tracer) and hn.size:
            norm = jnp.sqrt(jnp.sum(hn * hn, axis=-1, keepdims=True))
            if bool(jnp.any(norm == 0)):
                raise ValueError("halfspaces: normals must be non-zero")
            hn = hn / norm
        return Obstacles(points is not None, sc, sr, ca, cb, cr, bp, bh, hn, ho, pts, pr)

    # ---- sizes and names --------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        return {"sphere": self.sphere_center.shape[-2], "capsule": self.capsule_a.shape[-2],
                "box": self.box_pose.shape[-3], "halfspace": self.halfspace_normal.shape[-2],
                "points": int(self.has_points)}

    @property
    def num_obstacles(self) -> int:
        return sum(self.counts.values())

    @property
    def names(self) -> tuple[str, ...]:
        """Column labels of `world_distances`: "sphere 0", ..., "points"."""
        out = []
        for kind, n in self.counts.items():
            out += [kind] if kind == "points" and n else [f"{kind} {i}" for i in range(n)]
        return tuple(out)

    def astype(self, dtype) -> Obstacles:
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=dtype), self)

    def __repr__(self) -> str:
        parts = ", ".join(f"{n} {k}" for k, n in self.counts.items() if n)
        return f"Obstacles({parts or 'empty'}; dtype={self.sphere_radius.dtype})"


jax.tree_util.register_dataclass(Obstacles, data_fields=list(_LEAVES), meta_fields=["has_points"])
