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
           "segment_segment_parameters", "segment_segment_points", "segment_box_parameter",
           "segment_box", "point_box", "sphere_sphere", "sphere_capsule", "sphere_box",
           "capsule_capsule", "capsule_box", "sphere_halfspace", "capsule_halfspace",
           "box_halfspace"]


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


def _sort(values: list) -> list:
    """Elementwise ascending sort of a short list of same-shape arrays (odd-even transposition:
    n rounds of neighbour compare-and-swap)."""
    v = list(values)
    n = len(v)
    for rnd in range(n):
        for i in range(rnd % 2, n - 1, 2):
            v[i], v[i + 1] = jnp.minimum(v[i], v[i + 1]), jnp.maximum(v[i], v[i + 1])
    return v


def segment_box_parameter(a, b, h) -> jax.Array:
    """s in [0, 1] of the point of segment ab nearest to the box [-h, h] (its own frame).

    f(s) = sum_k max(|a_k + s d_k| - h_k, 0)^2 is convex and quadratic between the (at most six)
    parameters where a coordinate crosses a face plane; on each piece the active faces are
    fixed, so its minimiser is one division, clamped to the piece. The piece with the smallest
    minimum holds the exact minimiser."""
    d = C.vsub(b, a)
    cuts = [jnp.zeros_like(d[0]), jnp.ones_like(d[0])]
    for k in range(3):
        moving = d[k] != 0
        for sign in (-1.0, 1.0):
            cuts.append(jnp.clip(divide(sign * h[k] - a[k], d[k], moving), 0.0, 1.0))
    u = _sort(cuts)
    best = best_s = None
    for lo, hi in zip(u[:-1], u[1:], strict=True):
        mid = 0.5 * (lo + hi)
        num = den = 0.0
        for k in range(3):
            x = a[k] + mid * d[k]
            active = jnp.abs(x) > h[k]
            num = num + jnp.where(active, d[k] * (jnp.sign(x) * h[k] - a[k]), 0.0)
            den = den + jnp.where(active, d[k] * d[k], 0.0)
        s = jnp.where(den > 0, jnp.clip(divide(num, den, den > 0), lo, hi), mid)
        f = sum(jnp.maximum(jnp.abs(a[k] + s * d[k]) - h[k], 0.0) ** 2 for k in range(3))
        if best is None:
            best, best_s = f, s
        else:
            better = f < best
            best, best_s = jnp.where(better, f, best), jnp.where(better, s, best_s)
    return best_s


def _box_offset(p, h):
    """p minus its nearest point of the box [-h, h]: zero inside."""
    return tuple(x - jnp.clip(x, -hx, hx) for x, hx in zip(p, h, strict=True))


@jax.custom_jvp
def segment_box(a, b, h) -> jax.Array:
    """Distance from the segment ab to the box [-h, h] (its own frame), 0 where they meet."""
    return norm(_box_offset(on_segment(a, b, segment_box_parameter(a, b, h)), h))


@segment_box.defjvp
def _segment_box_jvp(primals, tangents):
    # Envelope theorem again: with s and the touched faces held, d|e| = n . dP - sum |n_k| dh_k.
    (a, b, h), (da, db, dh) = primals, tangents
    s = segment_box_parameter(a, b, h)
    dist, n = _direction(_box_offset(on_segment(a, b, s), h))
    tangent = C.dot(n, _mix(da, db, s)) - sum(jnp.abs(nk) * dk for nk, dk in zip(n, dh,
                                                                                  strict=True))
    return dist, tangent


def capsule_box(a, b, r, R, c, h) -> jax.Array:
    """Capsule-box signed distance: the exact segment-box distance when apart, the deepest
    separating-axis overlap (box faces and the capsule axis crossed with them) when the
    segment meets the box; minus the radius."""
    al, bl = C.mat_t_vec(R, C.vsub(a, c)), C.mat_t_vec(R, C.vsub(b, c))  # the box's frame
    d = C.vsub(bl, al)
    mid = C.scale(0.5, C.vadd(al, bl))
    gap = None
    for k in range(3):  # box faces: |mid_k| - |d_k| / 2 - h_k
        g = jnp.abs(mid[k]) - 0.5 * jnp.abs(d[k]) - h[k]
        gap = g if gap is None else jnp.maximum(gap, g)
    unit = (C.UNIT["x"], C.UNIT["y"], C.UNIT["z"])
    for k in range(3):  # d x e_k (perpendicular to d: the segment projects to a point)
        n = C.cross(d, unit[k])
        sq = C.dot(n, n)
        ok = sq > _eps(sq) * C.dot(d, d)
        inv = jnp.where(ok, 1.0 / jnp.sqrt(jnp.where(ok, sq, jnp.ones_like(sq))), 0.0)
        radius = sum(hx * jnp.abs(nx) for hx, nx in zip(h, n, strict=True) if not
                     C.is_const(nx, 0.0))
        g = (jnp.abs(C.dot(n, mid)) - radius) * inv
        gap = jnp.maximum(gap, jnp.where(ok, g, -jnp.inf))
    apart = segment_box(al, bl, h)
    return jnp.where(gap > 0, apart, gap) - r


def sphere_halfspace(c, r, n, d) -> jax.Array:
    return C.dot(n, c) - d - r


def capsule_halfspace(a, b, r, n, d) -> jax.Array:
    return jnp.minimum(C.dot(n, a), C.dot(n, b)) - d - r


def box_halfspace(R, c, h, n, d) -> jax.Array:
    half = sum(jnp.abs(x) * hx for x, hx in zip(C.mat_t_vec(R, n), h, strict=True))
    return C.dot(n, c) - d - half
