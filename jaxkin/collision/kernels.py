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

__all__ = ["norm", "divide", "segment_parameter", "point_segment", "on_segment",
           "segment_segment_parameters", "segment_segment_points", "point_box", "sphere_sphere",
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


def segment_parameter(p, a, b) -> jax.Array:
    """t in [0, 1] of the point of segment ab closest to p (0 when a == b)."""
    d = C.vsub(b, a)
    dd = C.dot(d, d)
    return jnp.clip(divide(C.dot(C.vsub(p, a), d), dd, dd > 0), 0.0, 1.0)


def point_segment(p, a, b):
    """Closest point to p on the segment ab (a itself when a == b)."""
    return on_segment(a, b, segment_parameter(p, a, b))


def on_segment(a, b, s):
    """a + s (b - a)."""
    return C.vadd(a, C.scale(s, C.vsub(b, a)))


def segment_segment_parameters(a1, b1, a2, b2) -> tuple[jax.Array, jax.Array]:
    """(s, t) in [0, 1]^2 of the closest points a1 + s (b1 - a1), a2 + t (b2 - a2) of two
    segments (Ericson 5.1.9). Zero-length segments are points; parallel segments take the
    point at the end a1 side of the overlap."""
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
    return s, t


def segment_segment_points(a1, b1, a2, b2):
    """Closest points (p1 on a1b1, p2 on a2b2) of two segments (`segment_segment_parameters`)."""
    s, t = segment_segment_parameters(a1, b1, a2, b2)
    return on_segment(a1, b1, s), on_segment(a2, b2, t)


def point_box(p, R, c, h) -> jax.Array:
    """Signed distance from p to the box with axes R (columns), centre c, half extents h."""
    local = C.mat_t_vec(R, C.vsub(p, c))
    q = tuple(jnp.abs(x) - hx for x, hx in zip(local, h, strict=True))
    outside = norm(tuple(jnp.maximum(x, 0.0) for x in q))
    inside = jnp.minimum(jnp.maximum(jnp.maximum(q[0], q[1]), q[2]), 0.0)
    return outside + inside


# The distance between closest points is a minimum over the segment parameters, so (envelope
# theorem) its derivative is that of |p1 - p2| with the parameters held fixed: n . (dp1 - dp2)
# for the unit direction n = (p1 - p2) / |p1 - p2| (0 where the points coincide). The rules
# below say so directly: the reverse pass is then a few products per input instead of the
# transpose of every clamp and branch of the closest-point search. They are differentiable
# functions of the primal inputs, so second derivatives stay exact.


def _mix(da, db, s):
    """(1 - s) da + s db: the tangent of a + s (b - a) with s held fixed."""
    return tuple(x + s * (y - x) for x, y in zip(da, db, strict=True))


def _direction(v):
    """(|v|, v / |v|), the direction 0 (with finite derivatives) at v = 0."""
    dist = norm(v)
    ok = dist > 0
    return dist, tuple(divide(x, dist, ok) for x in v)


@jax.custom_jvp
def sphere_sphere(c1, r1, c2, r2) -> jax.Array:
    return norm(C.vsub(c1, c2)) - (r1 + r2)


@sphere_sphere.defjvp
def _sphere_sphere_jvp(primals, tangents):
    c1, r1, c2, r2 = primals
    dc1, dr1, dc2, dr2 = tangents
    dist, n = _direction(C.vsub(c1, c2))
    return dist - (r1 + r2), C.dot(n, C.vsub(dc1, dc2)) - (dr1 + dr2)


@jax.custom_jvp
def sphere_capsule(c, r, a, b, rc) -> jax.Array:
    return norm(C.vsub(c, point_segment(c, a, b))) - (r + rc)


@sphere_capsule.defjvp
def _sphere_capsule_jvp(primals, tangents):
    c, r, a, b, rc = primals
    dc, dr, da, db, drc = tangents
    t = segment_parameter(c, a, b)
    dist, n = _direction(C.vsub(c, on_segment(a, b, t)))
    return dist - (r + rc), C.dot(n, C.vsub(dc, _mix(da, db, t))) - (dr + drc)


def sphere_box(c, r, R, cb, h) -> jax.Array:
    return point_box(c, R, cb, h) - r


@jax.custom_jvp
def capsule_capsule(a1, b1, r1, a2, b2, r2) -> jax.Array:
    p1, p2 = segment_segment_points(a1, b1, a2, b2)
    return norm(C.vsub(p1, p2)) - (r1 + r2)


@capsule_capsule.defjvp
def _capsule_capsule_jvp(primals, tangents):
    a1, b1, r1, a2, b2, r2 = primals
    da1, db1, dr1, da2, db2, dr2 = tangents
    s, t = segment_segment_parameters(a1, b1, a2, b2)
    dist, n = _direction(C.vsub(on_segment(a1, b1, s), on_segment(a2, b2, t)))
    tangent = C.dot(n, C.vsub(_mix(da1, db1, s), _mix(da2, db2, t))) - (dr1 + dr2)
    return dist - (r1 + r2), tangent


def sphere_halfspace(c, r, n, d) -> jax.Array:
    return C.dot(n, c) - d - r


def capsule_halfspace(a, b, r, n, d) -> jax.Array:
    return jnp.minimum(C.dot(n, a), C.dot(n, b)) - d - r


def box_halfspace(R, c, h, n, d) -> jax.Array:
    half = sum(jnp.abs(x) * hx for x, hx in zip(C.mat_t_vec(R, n), h, strict=True))
    return C.dot(n, c) - d - half
