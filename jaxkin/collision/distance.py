"""Signed distances between convex primitives in the world frame (positive apart, negative in
penetration), batched over any leading axes, jit-able, with finite gradients everywhere.

Primitives, each a few arrays whose leading axes broadcast NumPy-style:

| primitive | arrays | meaning |
|---|---|---|
| sphere | `c (..., 3)`, `r (...)` | centre, radius |
| capsule | `a, b (..., 3)`, `r (...)` | segment end points, radius (a == b is a sphere) |
| box | `R (..., 3, 3)`, `c (..., 3)`, `h (..., 3)` | axes as columns, centre, half extents |
| half-space | `n (..., 3)`, `d (...)` | the solid {x : n.x <= d}, n a unit normal |

The implementation is `jaxkin.collision.kernels` (component vectors); these functions split
the trailing axis of length 3 and call it, except box-box, which is written on arrays here.

Accuracy. Separated pairs get the exact Euclidean distance. Penetrating pairs get minus the
penetration depth (the shortest translation that separates them) exactly for sphere-sphere,
sphere-capsule, capsule-capsule whose axes do not cross, sphere-box (centre inside or not),
capsule-box and box-box (separating-axis theorem over the face normals of the Minkowski
difference), and every pair with a half-space. Two capsules whose axes cross report
-(r1 + r2), which is shallower than their true depth; the sign (colliding or not) is exact.

Gradients. Norms go through `safe_norm` (zero gradient at coincident points) and every division
is guarded with the double-`where` pattern, so touching pairs, coincident centres, parallel or
zero-length segments and parallel box edges give finite values and gradients. Where the closest
points are not unique (coincident centres, parallel capsules) the gradient is one valid choice.
The sphere/capsule pairs and the capsule-box distance when apart differentiate by the envelope
theorem (the gradient of the distance between the closest points, held fixed), which is the
exact derivative and a cheap reverse pass; the segment-box closest point is found exactly on
the convex, piecewise-quadratic squared distance along the segment.

References:
    C. Ericson, Real-Time Collision Detection (2005), 5.1.9 (closest points of two segments) and
    4.4 (separating-axis test for oriented boxes).
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision import kernels as K
from jaxkin.lie._numerics import safe_norm

__all__ = [
    "sphere_sphere",
    "sphere_capsule",
    "sphere_box",
    "capsule_capsule",
    "capsule_box",
    "box_box",
    "sphere_halfspace",
    "capsule_halfspace",
    "box_halfspace",
    "point_box",
    "segment_segment_points",
]


def _vec(x: jax.Array):
    """(..., 3) array -> component vector of (...) arrays."""
    return x[..., 0], x[..., 1], x[..., 2]


def _mat(R: jax.Array):
    """(..., 3, 3) array -> component matrix (rows)."""
    return tuple(_vec(R[..., i, :]) for i in range(3))


def segment_segment_points(a1, b1, a2, b2) -> tuple[jax.Array, jax.Array]:
    """Closest points (p1 on a1b1, p2 on a2b2) of two segments (Ericson 5.1.9).

    Zero-length segments are points; parallel segments take p1 at the end a1 side of the
    overlap. All inputs (..., 3), broadcast; returns two (..., 3) arrays.
    """
    p1, p2 = K.segment_segment_points(_vec(a1), _vec(b1), _vec(a2), _vec(b2))
    return jnp.stack(p1, axis=-1), jnp.stack(p2, axis=-1)


def point_box(p: jax.Array, R: jax.Array, c: jax.Array, h: jax.Array) -> jax.Array:
    """Signed distance from points p (..., 3) to boxes (R (..., 3, 3), c (..., 3), h (..., 3))."""
    return K.point_box(_vec(p), _mat(R), _vec(c), _vec(h))


def sphere_sphere(c1, r1, c2, r2) -> jax.Array:
    """|c1 - c2| - r1 - r2."""
    return K.sphere_sphere(_vec(c1), r1, _vec(c2), r2)


def sphere_capsule(c, r, a, b, rc) -> jax.Array:
    """Distance from the centre to the capsule's segment, minus both radii."""
    return K.sphere_capsule(_vec(c), r, _vec(a), _vec(b), rc)


def sphere_box(c, r, R, cb, h) -> jax.Array:
    """Box signed distance of the centre minus the radius (exact, also when inside)."""
    return K.sphere_box(_vec(c), r, _mat(R), _vec(cb), _vec(h))


def capsule_capsule(a1, b1, r1, a2, b2, r2) -> jax.Array:
    """Segment distance minus both radii."""
    return K.capsule_capsule(_vec(a1), _vec(b1), r1, _vec(a2), _vec(b2), r2)


_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))  # (8, 3) box corners
_EDGES = np.array([(i, j) for i in range(8) for j in range(i + 1, 8)
                   if np.sum(_SIGNS[i] != _SIGNS[j]) == 1])  # (12, 2) corner pairs


def _corners(R, c, h) -> jax.Array:
    """(..., 8, 3) corners of boxes."""
    signs = jnp.asarray(_SIGNS, dtype=h.dtype)
    return c[..., None, :] + jnp.einsum("...ij,...kj->...ki", R, signs * h[..., None, :])


def _axis_gaps(axes, ok, centre_gap, radius_a, radius_b) -> jax.Array:
    """Largest separating gap over candidate axes; degenerate axes (ok False) count as -inf."""
    gap = jnp.abs(centre_gap) - radius_a - radius_b
    return jnp.max(jnp.where(ok, gap, -jnp.inf), axis=-1)


def _unit_axes(v: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Normalised candidate axes (..., k, 3) and their validity mask (..., k)."""
    sq = jnp.sum(v * v, axis=-1)
    ok = sq > float(jnp.finfo(v.dtype).eps)
    n = jnp.sqrt(jnp.where(ok, sq, jnp.ones_like(sq)))
    return jnp.where(ok[..., None], v / n[..., None], jnp.zeros_like(v)), ok


def _box_radius(n, R, h) -> jax.Array:
    """Half-width of boxes along axes n (..., k, 3): sum_i h_i |n . R_i|."""
    return jnp.sum(jnp.abs(jnp.einsum("...kj,...ji->...ki", n, R)) * h[..., None, :], axis=-1)


def capsule_box(a, b, r, R, c, h) -> jax.Array:
    """Capsule-box signed distance: exact segment-box distance when apart, separating-axis
    depth when overlapping, minus the radius."""
    return K.capsule_box(_vec(a), _vec(b), r, _mat(R), _vec(c), _vec(h))


def box_box(R1, c1, h1, R2, c2, h2) -> jax.Array:
    """Box-box signed distance: exact distance when apart (corner-box and edge-edge minima),
    separating-axis depth over the 15 axes when overlapping."""
    A, B = jnp.swapaxes(R1, -1, -2), jnp.swapaxes(R2, -1, -2)  # rows are the axes
    cross = jnp.cross(A[..., :, None, :], B[..., None, :, :])
    cross = cross.reshape(*cross.shape[:-3], 9, 3)
    A, B = (jnp.broadcast_to(X, (*cross.shape[:-2], 3, 3)) for X in (A, B))
    n, ok = _unit_axes(jnp.concatenate([A, B, cross], axis=-2))
    ok = ok.at[..., :6].set(True)
    gap = _axis_gaps(n, ok, jnp.einsum("...kj,...j->...k", n, c2 - c1),
                     _box_radius(n, R1, h1), _box_radius(n, R2, h2))
    k1, k2 = _corners(R1, c1, h1), _corners(R2, c2, h2)
    exp = (Ellipsis, None, slice(None))

    def corners_in(k, R, c, h):
        return jnp.min(jnp.maximum(point_box(k, R[..., None, :, :], c[exp], h[exp]), 0.0), -1)

    e1a, e1b = k1[..., _EDGES[:, 0], :], k1[..., _EDGES[:, 1], :]
    e2a, e2b = k2[..., _EDGES[:, 0], :], k2[..., _EDGES[:, 1], :]
    p1, p2 = segment_segment_points(e1a[..., :, None, :], e1b[..., :, None, :],
                                    e2a[..., None, :, :], e2b[..., None, :, :])
    d_edges = jnp.min(safe_norm(p1 - p2).reshape(*p1.shape[:-3], 144), -1)
    apart = jnp.minimum(jnp.minimum(corners_in(k1, R2, c2, h2), corners_in(k2, R1, c1, h1)),
                        d_edges)
    return jnp.where(gap > 0, apart, gap)


def sphere_halfspace(c, r, n, d) -> jax.Array:
    return K.sphere_halfspace(_vec(c), r, _vec(n), d)


def capsule_halfspace(a, b, r, n, d) -> jax.Array:
    return K.capsule_halfspace(_vec(a), _vec(b), r, _vec(n), d)


def box_halfspace(R, c, h, n, d) -> jax.Array:
    return K.box_halfspace(_mat(R), _vec(c), _vec(h), _vec(n), d)
