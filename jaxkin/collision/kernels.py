"""Signed-distance kernels on component vectors: the one implementation behind
`jaxkin.collision.distance` (its (..., 3)-array functions split the last axis and call these)
and the batched robot queries of `jaxkin.collision.scene`.

A point or vector is a ``Vec`` = (x, y, z) of same-shape (broadcasting) arrays, a rotation a
``Mat`` of rows (`jaxkin.lie.components`), radii and offsets plain arrays. Written this way every
step is an elementwise multiply-add over whole arrays: the scene keeps the batch as the last,
contiguous axis ((pairs, batch) per component), so XLA vectorises over configurations instead
of over a trailing axis of length 3, which it cannot.

Conventions, accuracy and the gradient guards are those of `jaxkin.collision.distance`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxkin.lie import components as C

__all__ = ["norm", "point_segment", "segment_segment_points", "point_box", "sphere_sphere",
           "sphere_capsule", "sphere_box", "capsule_capsule", "sphere_halfspace",
           "capsule_halfspace", "box_halfspace"]


def norm(v) -> jax.Array:
    """|v| with a zero gradient (not NaN) at v = 0."""
    sq = C.dot(v, v)
    zero = sq == 0
    return jnp.where(zero, jnp.zeros_like(sq), jnp.sqrt(jnp.where(zero, jnp.ones_like(sq), sq)))


def divide(num: jax.Array, den: jax.Array, ok: jax.Array) -> jax.Array:
    """num / den where `ok`, else 0, with finite gradients on both branches."""
    return jnp.where(ok, num / jnp.where(ok, den, jnp.ones_like(den)), jnp.zeros_like(num))


def _eps(x: jax.Array) -> float:
    """Threshold on squared lengths below which a segment counts as degenerate."""
    return float(jnp.finfo(x.dtype).eps)


def point_segment(p, a, b):
    """Closest point to p on the segment ab (a itself when a == b)."""
    d = C.vsub(b, a)
    dd = C.dot(d, d)
    t = jnp.clip(divide(C.dot(C.vsub(p, a), d), dd, dd > 0), 0.0, 1.0)
    return C.vadd(a, C.scale(t, d))


def segment_segment_points(a1, b1, a2, b2):
    """Closest points (p1 on a1b1, p2 on a2b2) of two segments (Ericson 5.1.9).

    Zero-length segments are points; parallel segments take p1 at the end a1 side of the
    overlap.
    """
    d1, d2, r = C.vsub(b1, a1), C.vsub(b2, a2), C.vsub(a1, a2)
    a, e, f = C.dot(d1, d1), C.dot(d2, d2), C.dot(d2, r)
    c, bb = C.dot(d1, r), C.dot(d1, d2)
    ok1, ok2 = a > 0, e > 0
    denom = a * e - bb * bb
    general = denom > _eps(a) * a * e
    s = jnp.where(general, jnp.clip(divide(bb * f - c * e, denom, general), 0.0, 1.0), 0.0)
    # With s fixed, t = (b s + f) / e, then clamp t and recompute s.
    t = divide(bb * s + f, e, ok2)
    s_low = jnp.clip(divide(-c, a, ok1), 0.0, 1.0)
    s_high = jnp.clip(divide(bb - c, a, ok1), 0.0, 1.0)
    s = jnp.where(t < 0, s_low, jnp.where(t > 1, s_high, s))
    t = jnp.clip(t, 0.0, 1.0)
    # Degenerate first segment: s = 0 and t from the point a1 onto the second segment.
    t_pt = jnp.clip(divide(f, e, ok2), 0.0, 1.0)
    s = jnp.where(ok1, s, 0.0)
    t = jnp.where(ok1, jnp.where(ok2, t, 0.0), t_pt)
    s = jnp.where(ok1 & ~ok2, s_low, s)
    return C.vadd(a1, C.scale(s, d1)), C.vadd(a2, C.scale(t, d2))


def point_box(p, R, c, h) -> jax.Array:
    """Signed distance from p to the box with axes R (columns), centre c, half extents h."""
    local = C.mat_t_vec(R, C.vsub(p, c))
    q = tuple(jnp.abs(x) - hx for x, hx in zip(local, h, strict=True))
    outside = norm(tuple(jnp.maximum(x, 0.0) for x in q))
    inside = jnp.minimum(jnp.maximum(jnp.maximum(q[0], q[1]), q[2]), 0.0)
    return outside + inside


def sphere_sphere(c1, r1, c2, r2) -> jax.Array:
    return norm(C.vsub(c1, c2)) - (r1 + r2)


def sphere_capsule(c, r, a, b, rc) -> jax.Array:
    return norm(C.vsub(c, point_segment(c, a, b))) - (r + rc)


def sphere_box(c, r, R, cb, h) -> jax.Array:
    return point_box(c, R, cb, h) - r


def capsule_capsule(a1, b1, r1, a2, b2, r2) -> jax.Array:
    p1, p2 = segment_segment_points(a1, b1, a2, b2)
    return norm(C.vsub(p1, p2)) - (r1 + r2)


def sphere_halfspace(c, r, n, d) -> jax.Array:
    return C.dot(n, c) - d - r


def capsule_halfspace(a, b, r, n, d) -> jax.Array:
    return jnp.minimum(C.dot(n, a), C.dot(n, b)) - d - r


def box_halfspace(R, c, h, n, d) -> jax.Array:
    half = sum(jnp.abs(x) * hx for x, hx in zip(C.mat_t_vec(R, n), h, strict=True))
    return C.dot(n, c) - d - half
