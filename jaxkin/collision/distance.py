"""Signed distances between convex primitives: positive apart, negative in penetration.

Every function takes its shapes in one common frame (world coordinates), broadcasts its
leading axes like NumPy, keeps the caller's dtype and is jit-, vmap- and grad-safe:

============  ====================================================================
shape         arguments
============  ====================================================================
sphere        centre ``c`` (..., 3), radius ``r`` (...)
capsule       segment end points ``a``, ``b`` (..., 3), radius ``r`` (...): the set of
              points within ``r`` of the segment ab (a sphere when a == b)
box           rotation ``R`` (..., 3, 3) whose columns are the box axes, centre ``p``
              (..., 3), half extents ``h`` (..., 3)
half-space    unit normal ``n`` (..., 3), offset ``d`` (...): the solid {x : n.x <= d}
              (coal's and FCL's convention)
point         ``x`` (..., 3) (a point cloud is a batch of points)
============  ====================================================================

The signed distance of two convex shapes is their distance when apart and minus their
penetration depth (the shortest translation that separates them) when they overlap, as coal
reports with ``enable_signed_distance``; every pair here computes it exactly (to the
dtype's precision), in penetration as well as apart.

Gradients are finite everywhere, with double ``where`` at the degenerate cases: coincident
centres, points on a segment, degenerate (zero-length) capsules, parallel segments, points
inside a box. Closest-point parameters (on segments) enter with ``stop_gradient``: by the
envelope theorem the first derivatives of a minimum distance are those of the distance between
the fixed closest points, so first derivatives are exact and never go through the ill-
conditioned division of nearly parallel segments; second derivatives omit the motion of the
closest points (a Gauss-Newton-like Hessian). At a genuine kink (coincident sphere centres,
exactly parallel overlapping segments under rotation) the gradient is a finite subgradient.

Layout: the kernels work on structure-of-arrays vectors, a tuple (x, y, z) of arrays, and
rotations as tuples of rows, because XLA on CPU vectorises elementwise arithmetic on separate
component arrays an order of magnitude better than reductions over a trailing axis of
length 3. The public functions take ordinary (..., 3) and (..., 3, 3) arrays and split them;
`jaxkin.collision.queries` calls the ``soa`` kernels directly with components split before
broadcasting.

References:
    C. Ericson, Real-Time Collision Detection (2005): 5.1.2 (point-segment), 5.1.9
    (segment-segment), 4.4 and 5.2.1 (separating axes for boxes).
    S. Gottschalk, M. C. Lin, D. Manocha, "OBBTree", SIGGRAPH 1996 (15 box-box axes).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

__all__ = [
    "mat",
    "soa",
    "vec",
    "box_box",
    "box_halfspace",
    "capsule_box",
    "capsule_capsule",
    "capsule_halfspace",
    "point_box",
    "point_segment",
    "segment_closest_parameter",
    "sphere_box",
    "sphere_capsule",
    "sphere_halfspace",
    "sphere_sphere",
]


# ---- structure-of-arrays vector helpers ------------------------------------------------


def vec(x):
    """(..., 3) array -> (x, y, z) tuple of (...) arrays."""
    return (x[..., 0], x[..., 1], x[..., 2])


def mat(R):
    """(..., 3, 3) array -> tuple of rows, each an (x, y, z) tuple."""
    return tuple((R[..., i, 0], R[..., i, 1], R[..., i, 2]) for i in range(3))


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _col(R, i):
    return (R[0][i], R[1][i], R[2][i])


def _safe_sqrt(sq):
    """sqrt with a zero (not NaN) gradient at 0 (double where on the squared norm)."""
    zero = sq == 0
    return jnp.where(zero, jnp.zeros_like(sq), jnp.sqrt(jnp.where(zero, jnp.ones_like(sq), sq)))


def _norm(a):
    return _safe_sqrt(_dot(a, a))


def _safe_div(num, den):
    """num / den where den > 0, else 0 (double where: finite gradient at den == 0)."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, jnp.ones_like(den)), jnp.zeros_like(num))


def _stop(*vs):
    return jax.lax.stop_gradient(vs)


# ---- kernels (structure of arrays) ---------------------------------------------------------


class soa:  # noqa: N801  (a namespace of kernels)
    """Signed-distance kernels on (x, y, z) tuples; same meaning as the public functions."""

    @staticmethod
    def sphere_sphere(c1, r1, c2, r2):
        return _norm(_sub(c1, c2)) - r1 - r2

    @staticmethod
    def segment_parameter(x, a, b):
        x, a, b = _stop(x, a, b)
        d = _sub(b, a)
        return jnp.clip(_safe_div(_dot(_sub(x, a), d), _dot(d, d)), 0.0, 1.0)

    @staticmethod
    def point_segment(x, a, b):
        t = soa.segment_parameter(x, a, b)
        return _norm(_sub(x, _add(a, _scale(_sub(b, a), t))))

    @staticmethod
    def sphere_capsule(c, r1, a, b, r2):
        return soa.point_segment(c, a, b) - r1 - r2

    @staticmethod
    def segment_segment_parameters(p1, q1, p2, q2):
        p1, q1, p2, q2 = _stop(p1, q1, p2, q2)
        d1, d2, r = _sub(q1, p1), _sub(q2, p2), _sub(p1, p2)
        a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
        c, b = _dot(d1, r), _dot(d1, d2)
        denom = a * e - b * b
        # s = 0 where segment 1 is a point or the two are parallel (_safe_div gives 0).
        s = jnp.clip(_safe_div(b * f - c * e, denom), 0.0, 1.0)
        t = _safe_div(b * s + f, e)
        t_c = jnp.clip(t, 0.0, 1.0)
        # Where t was clamped, recompute s for the clamped t.
        s_c = jnp.clip(_safe_div(b * t_c - c, a), 0.0, 1.0)
        return jnp.where(t == t_c, s, s_c), t_c

    @staticmethod
    def capsule_capsule(a1, b1, r1, a2, b2, r2):
        s, t = soa.segment_segment_parameters(a1, b1, a2, b2)
        x1 = _add(a1, _scale(_sub(b1, a1), s))
        x2 = _add(a2, _scale(_sub(b2, a2), t))
        return _norm(_sub(x1, x2)) - r1 - r2

    @staticmethod
    def to_box(x, R, p):
        """Box-frame coordinates R^T (x - p)."""
        d = _sub(x, p)
        return (_dot(_col(R, 0), d), _dot(_col(R, 1), d), _dot(_col(R, 2), d))

    @staticmethod
    def point_box_local(y, h):
        q = tuple(jnp.abs(y[i]) - h[i] for i in range(3))
        outside = _norm(tuple(jnp.maximum(v, 0.0) for v in q))
        inside = jnp.minimum(jnp.maximum(jnp.maximum(q[0], q[1]), q[2]), 0.0)
        return outside + inside

    @staticmethod
    def sphere_box(c, r, R, p, h):
        return soa.point_box_local(soa.to_box(c, R, p), h) - r

    @staticmethod
    def segment_box_parameter(ya, yb, h):
        """argmin over t in [0, 1] of the (convex) box SDF along the box-frame segment."""
        ya, yb, h = _stop(ya, yb, h)
        d = _sub(yb, ya)
        g = 0.5 * (math.sqrt(5.0) - 1.0)

        def f(t):
            return soa.point_box_local(_add(ya, _scale(d, t)), h)

        shape = jnp.broadcast_shapes(*(v.shape for v in (*ya, *yb, *h)))
        lo = jnp.zeros(shape, ya[0].dtype)
        hi = jnp.ones(shape, ya[0].dtype)

        def body(s):
            i, lo, hi = s
            x1 = hi - g * (hi - lo)
            x2 = lo + g * (hi - lo)
            left = f(x1) < f(x2)
            return i + 1, jnp.where(left, lo, x1), jnp.where(left, x2, hi)

        # a while_loop (not a scan-lowered fori_loop): nothing is differentiated through it
        n = _golden_iterations(lo.dtype)
        _, lo, hi = jax.lax.while_loop(lambda s: s[0] < n, body, (0, lo, hi))
        t = 0.5 * (lo + hi)
        # The minimum of a convex function may sit at an end point: keep the best of three.
        zero, one = jnp.zeros_like(t), jnp.ones_like(t)
        ft, f0, f1 = f(t), f(zero), f(one)
        t = jnp.where(f0 < ft, zero, t)
        return jnp.where(f1 < jnp.minimum(ft, f0), one, t)

    @staticmethod
    def capsule_box(a, b, r, R, p, h):
        ya, yb = soa.to_box(a, R, p), soa.to_box(b, R, p)
        t = soa.segment_box_parameter(ya, yb, h)
        u = _sub(yb, ya)
        apart = soa.point_box_local(_add(ya, _scale(u, t)), h)
        # Penetration depth of the segment: min over the zonotope's face normals of the
        # overlap of the projections (box axes, and box axes crossed with the segment).
        mid = _scale(_add(ya, yb), 0.5)
        depth = None
        for i in range(3):
            o = h[i] + 0.5 * jnp.abs(u[i]) - jnp.abs(mid[i])
            e = tuple(jnp.full_like(u[0], float(i == k)) for k in range(3))
            n, ok = _unit_or_none(_cross(e, u))
            box_half = sum(h[k] * jnp.abs(n[k]) for k in range(3))
            o2 = jnp.where(ok, box_half - jnp.abs(_dot(n, mid)), jnp.inf)
            o = jnp.minimum(o, o2)
            depth = o if depth is None else jnp.minimum(depth, o)
        inside = apart <= 0
        return jnp.where(inside, -jnp.where(inside, depth, 0.0), apart) - r

    @staticmethod
    def box_box(R1, p1, h1, R2, p2, h2):
        gap = _sub(p2, p1)
        axes = []
        for i in range(3):
            axes.append((_col(R1, i), None))
            axes.append((_col(R2, i), None))
        for i in range(3):
            for j in range(3):
                axes.append(_unit_or_none(_cross(_col(R1, i), _col(R2, j))))
        depth, separation, penetrating = None, None, None
        for n, ok in axes:
            half1 = sum(h1[k] * jnp.abs(_dot(n, _col(R1, k))) for k in range(3))
            half2 = sum(h2[k] * jnp.abs(_dot(n, _col(R2, k))) for k in range(3))
            o = half1 + half2 - jnp.abs(_dot(n, gap))
            sep = -o
            if ok is not None:
                o = jnp.where(ok, o, jnp.inf)
                sep = jnp.where(ok, sep, -jnp.inf)
            depth = o if depth is None else jnp.minimum(depth, o)
            separation = sep if separation is None else jnp.maximum(separation, sep)
        penetrating = separation < 0
        apart = jnp.minimum(_edges_to_box(R1, p1, h1, R2, p2, h2),
                            _edges_to_box(R2, p2, h2, R1, p1, h1))
        return jnp.where(penetrating, -jnp.where(penetrating, depth, 0.0),
                         jnp.maximum(apart, 0.0))

    @staticmethod
    def sphere_halfspace(c, r, n, d):
        return _dot(n, c) - d - r

    @staticmethod
    def capsule_halfspace(a, b, r, n, d):
        return jnp.minimum(_dot(n, a), _dot(n, b)) - d - r

    @staticmethod
    def box_halfspace(R, p, h, n, d):
        support = sum(h[k] * jnp.abs(_dot(n, _col(R, k))) for k in range(3))
        return _dot(n, p) - support - d


def _golden_iterations(dtype) -> int:
    """Golden-section steps that shrink [0, 1] below the dtype's eps."""
    return int(math.ceil(math.log(float(jnp.finfo(dtype).eps)) / math.log(0.618))) + 2


def _unit_or_none(v):
    """(v / |v|, valid): valid False where |v|^2 is below a dtype threshold (degenerate axis)."""
    sq = _dot(v, v)
    ok = sq > jnp.finfo(sq.dtype).eps ** 2
    n = jnp.sqrt(jnp.where(ok, sq, jnp.ones_like(sq)))
    return _scale(v, 1.0 / n), ok


def _box_edges(R, p, h):
    """The 12 edges of boxes as segments, stacked on a new last axis of every component."""
    starts, ends = [], []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        for sj in (-1.0, 1.0):
            for sk in (-1.0, 1.0):
                corner = _add(_scale(_col(R, j), sj * h[j]), _scale(_col(R, k), sk * h[k]))
                half = _scale(_col(R, i), h[i])
                starts.append(_sub(_add(p, corner), half))
                ends.append(_add(_add(p, corner), half))
    stack = lambda vs: tuple(jnp.stack(jnp.broadcast_arrays(*(v[c] for v in vs)), -1)  # noqa: E731
                             for c in range(3))
    return stack(starts), stack(ends)


def _edges_to_box(R1, p1, h1, R2, p2, h2):
    """Smallest distance of the 12 edges of box 1 to box 2 (golden section along each)."""
    a, b = _box_edges(R1, p1, h1)
    e = lambda v: v[..., None]  # noqa: E731  broadcast box 2 over the edge axis
    R2e = tuple(tuple(e(x) for x in row) for row in R2)
    p2e, h2e = tuple(e(x) for x in p2), tuple(e(x) for x in h2)
    ya, yb = soa.to_box(a, R2e, p2e), soa.to_box(b, R2e, p2e)
    t = soa.segment_box_parameter(ya, yb, h2e)
    return jnp.min(soa.point_box_local(_add(ya, _scale(_sub(yb, ya), t)), h2e), axis=-1)


# ---- public functions on (..., 3) arrays ---------------------------------------------------


def sphere_sphere(c1, r1, c2, r2):
    """|c1 - c2| - r1 - r2; shape (...). Finite (zero) gradient of |.| at coincident centres."""
    return soa.sphere_sphere(vec(c1), r1, vec(c2), r2)


def segment_closest_parameter(x, a, b):
    """t in [0, 1] with a + t (b - a) the point of segment ab closest to x; shape (...).

    0 for a zero-length segment. Carries no gradient (see the module docstring).
    """
    return soa.segment_parameter(vec(x), vec(a), vec(b))


def point_segment(x, a, b):
    """Distance from points x to segments ab (..., 3) -> (...)."""
    return soa.point_segment(vec(x), vec(a), vec(b))


def sphere_capsule(c, r1, a, b, r2):
    """Signed distance between a sphere (c, r1) and a capsule (a, b, r2); shape (...)."""
    return soa.sphere_capsule(vec(c), r1, vec(a), vec(b), r2)


def capsule_capsule(a1, b1, r1, a2, b2, r2):
    """Signed distance between capsules (a1, b1, r1) and (a2, b2, r2); shape (...).

    Closest points of the segments by Ericson 5.1.9 (parallel segments take s = 0, then the
    best t, then the best s for it). Exact in penetration too: two segments have no interior
    in 3-D, so the penetration depth of the capsules is r1 + r2 minus the segment distance.
    """
    return soa.capsule_capsule(vec(a1), vec(b1), r1, vec(a2), vec(b2), r2)


def point_box(x, R, p, h):
    """Signed distance from points x (..., 3) to boxes (R, p, h); negative inside."""
    return soa.point_box_local(soa.to_box(vec(x), mat(R), vec(p)), vec(h))


def sphere_box(c, r, R, p, h):
    """Signed distance between spheres (c, r) and boxes (R, p, h); shape (...)."""
    return soa.sphere_box(vec(c), r, mat(R), vec(p), vec(h))


def capsule_box(a, b, r, R, p, h):
    """Signed distance between capsules (a, b, r) and boxes (R, p, h); shape (...), exact.

    Apart: the distance of the segment to the box, minimising the box's (convex) signed
    distance along the segment by golden-section search to the dtype's precision. In
    penetration: the separating-axis test on the Minkowski sum of the box and the segment (a
    zonotope with face normals along the box axes and the box axes crossed with the segment),
    which gives the segment's penetration depth exactly. The capsule radius is subtracted.
    """
    return soa.capsule_box(vec(a), vec(b), r, mat(R), vec(p), vec(h))


def box_box(R1, p1, h1, R2, p2, h2):
    """Signed distance between boxes (R1, p1, h1) and (R2, p2, h2); shape (...), exact.

    In penetration: the separating-axis test over the 3 + 3 face normals and the 9 edge-edge
    cross products (Gottschalk et al. 1996; degenerate cross products of parallel edges are
    skipped): minus the smallest overlap, the penetration depth. Apart: some closest pair of
    points of two disjoint boxes has one point on an edge of either box (vertex-face, edge-edge
    and the boundary of a face-face contact all qualify), so the distance is the smallest
    distance of the 24 edges to the other box (24 segment-box searches).
    """
    return soa.box_box(mat(R1), vec(p1), vec(h1), mat(R2), vec(p2), vec(h2))


def sphere_halfspace(c, r, n, d):
    """Signed distance of spheres to half-spaces {x : n.x <= d}; shape (...)."""
    return soa.sphere_halfspace(vec(c), r, vec(n), d)


def capsule_halfspace(a, b, r, n, d):
    """Signed distance of capsules to half-spaces: min(n.a, n.b) - d - r."""
    return soa.capsule_halfspace(vec(a), vec(b), r, vec(n), d)


def box_halfspace(R, p, h, n, d):
    """Signed distance of boxes to half-spaces: n.p - sum_i h_i |n.R_i| - d."""
    return soa.box_halfspace(mat(R), vec(p), vec(h), vec(n), d)
