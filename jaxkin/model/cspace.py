"""The configuration space of a robot (MR 2.3): its topology, and moving around in it.

q is a flat vector of coordinates, but C is not always a flat space. Each joint kind of the
joint table (`jaxkin.model.joints.KINDS`) contributes a factor:

=======================  =======================  =========================================
coordinate               factor of C              how it moves
=======================  =======================  =========================================
bounded (limits)         closed interval I        q2 - q1
angle, no limits         circle S^1               (q2 - q1) wrapped to (-pi, pi]
linear, no limits        line R                   q2 - q1
spherical rx, ry, rz     SO(3)                    log(exp(r1)^T exp(r2)) (body frame)
free x, y, z / r         R^3 x SO(3)              translation as lines, r as SO(3)
=======================  =======================  =========================================

An angle is a coordinate whose joint-table kind takes its (cos, sin): revolute, continuous,
helical, rolling, the angle of cylindrical and planar joints, both angles of universal joints.
It wraps only where both of its limits are infinite (continuous joints always).

`difference` is the tangent vector from q1 to q2 (a vector of length num_joints whose
spherical entries are a body-frame rotation vector), `integrate` its inverse, and
`interpolate`, `distance`, `normalize` and `sample` follow from them. Everything is batched
over leading axes, differentiable and jit-able; `topology` is computed on the host.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.lie import so3
from jaxkin.lie._numerics import PI, safe_sqrt, small_angle_threshold, wrap_angle
from jaxkin.model.joints import KINDS
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots

__all__ = ["topology", "wrapping", "normalize", "difference", "integrate", "interpolate",
           "distance", "sample"]


@functools.lru_cache(maxsize=256)
def _layout(joints) -> tuple[np.ndarray, tuple[tuple[int, int, int], ...]]:
    """(angle mask over q, index triples of the SO(3) rotation vectors) from the joints."""
    n = 1 + max((i for j in joints for i in j.q_index), default=-1)
    angle = np.zeros(n, bool)
    rotations = []
    for j in joints:
        if not j.q_index:
            continue
        if j.kind == "spherical":
            rotations.append(tuple(j.q_index))
        elif j.kind == "free":
            rotations.append(tuple(j.q_index[3:]))
        else:
            for a in KINDS[j.kind].angles:
                angle[j.q_index[a]] = True
    return angle, tuple(rotations)


def _masks(robot: Robot):
    angle, rotations = _layout(robot.joints)
    angle = np.pad(angle, (0, robot.num_joints - angle.size))
    on_group = np.zeros(robot.num_joints, bool)
    for r in rotations:
        on_group[list(r)] = True
    return angle, on_group, rotations


def wrapping(robot: Robot) -> jax.Array:
    """(num_joints,) bool: the coordinates that are circles S^1 (angles without limits)."""
    angle, _, _ = _masks(robot)
    free = jnp.isinf(robot.lower) & jnp.isinf(robot.upper)
    return jnp.asarray(angle) & free


def topology(robot: Robot) -> str:
    """The topology of C as a product, e.g. "T^6" (six circles), "R^2 x S^1", "I^7 x SO(3)".

    Factors: R (a line: linear coordinate without limits), S^1 / T^k (circles: angles without
    limits), I (a closed interval: a coordinate with limits), SO(3) (a spherical joint, or the
    rotation of a free joint). A robot without coordinates has the point "{pt}".
    """
    angle, on_group, rotations = _masks(robot)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    if lo.ndim > 1:  # a stack of robots: the first one's limits
        lo, hi = lo.reshape(-1, robot.num_joints)[0], hi.reshape(-1, robot.num_joints)[0]
    free = np.isinf(lo) & np.isinf(hi)
    counts = {"R": 0, "T": 0, "I": 0}
    for i in range(robot.num_joints):
        if on_group[i]:
            continue
        counts["T" if angle[i] and free[i] else "R" if free[i] else "I"] += 1
    parts = []
    for name, k in counts.items():
        if k:
            base = "S^1" if name == "T" and k == 1 else name
            parts.append(base if k == 1 else f"{name}^{k}")
    if rotations:
        parts.append("SO(3)" if len(rotations) == 1 else f"SO(3)^{len(rotations)}")
    return " x ".join(parts) if parts else "{pt}"


def _check(robot: Robot, *qs):
    return [robot.check_q(q) for q in qs]


def _canonical(r: jax.Array) -> jax.Array:
    """The rotation vector of the same rotation with angle in [0, pi]."""
    theta_sq = jnp.sum(r * r, axis=-1, keepdims=True)
    small = theta_sq < small_angle_threshold(r.dtype)
    theta = safe_sqrt(jnp.where(small, 1.0, theta_sq))
    return jnp.where(small, r, r * (wrap_angle(theta) / theta))


def _on_rotations(q, rotations, fn, *others):
    """q with each SO(3) triple replaced by fn(triple, *matching triples of others)."""
    for idx in rotations:
        sl = np.asarray(idx)
        q = q.at[..., sl].set(fn(q[..., sl], *(o[..., sl] for o in others)))
    return q


@over_robots("q")
def normalize(robot: Robot, q: jax.Array) -> jax.Array:
    """q in the canonical chart: circles wrapped to (-pi, pi], rotation angles in [0, pi].

    Bounded coordinates are left as they are (a limited joint may span more than 2 pi).
    """
    (q,) = _check(robot, q)
    _, _, rotations = _masks(robot)
    q = jnp.where(wrapping(robot), wrap_angle(q), q)
    return _on_rotations(q, rotations, _canonical)


@over_robots("q1", "q2")
def difference(robot: Robot, q1: jax.Array, q2: jax.Array) -> jax.Array:
    """The tangent vector dq from q1 to q2, so that ``integrate(robot, q1, dq)`` is q2.

    Circles take the short way round; spherical joints (and free-joint rotations) give the
    body-frame rotation vector log(exp(r1)^T exp(r2)), of angle at most pi.

    Args:
        q1, q2: (..., num_joints), broadcasting against each other.
    Returns:
        (..., num_joints).
    """
    q1, q2 = _check(robot, q1, q2)
    _, _, rotations = _masks(robot)
    d = q2 - q1
    d = jnp.where(wrapping(robot), wrap_angle(d), d)

    def relative(_, r1, r2):
        return so3.log(jnp.swapaxes(so3.exp(r1), -1, -2) @ so3.exp(r2))

    shape = jnp.broadcast_shapes(q1.shape, q2.shape)
    q1, q2 = jnp.broadcast_to(q1, shape), jnp.broadcast_to(q2, shape)
    return _on_rotations(d, rotations, relative, q1, q2)


@over_robots("q", "dq")
def integrate(robot: Robot, q: jax.Array, dq: jax.Array) -> jax.Array:
    """q moved by the tangent vector dq (the inverse of `difference`), in the canonical chart
    for circles and rotations."""
    q, dq = _check(robot, q, dq)
    _, _, rotations = _masks(robot)
    out = q + dq
    out = jnp.where(wrapping(robot), wrap_angle(out), out)

    def moved(_, r, dr):
        return so3.log(so3.exp(r) @ so3.exp(dr))

    shape = jnp.broadcast_shapes(q.shape, dq.shape)
    q, dq = jnp.broadcast_to(q, shape), jnp.broadcast_to(dq, shape)
    return _on_rotations(out, rotations, moved, q, dq)


@over_robots("q1", "q2")
def interpolate(robot: Robot, q1: jax.Array, q2: jax.Array, t) -> jax.Array:
    """The geodesic from q1 (t = 0) to q2 (t = 1): ``integrate(q1, t * difference(q1, q2))``.

    Args:
        q1, q2: (..., num_joints).
        t: scalar or (...,) fractions (broadcast against the batch of q1 and q2).
    """
    q1, q2 = _check(robot, q1, q2)
    t = jnp.asarray(t, q1.dtype)[..., None]
    return integrate(robot, q1, t * difference(robot, q1, q2))


@over_robots("q1", "q2")
def distance(robot: Robot, q1: jax.Array, q2: jax.Array, weights=None) -> jax.Array:
    """Length of the tangent vector from q1 to q2, sqrt(sum_i w_i dq_i^2); a spherical joint
    contributes its rotation angle. Differentiable everywhere (also at q1 == q2).

    Args:
        weights: None (all 1) or (num_joints,) non-negative weights.
    Returns:
        (...,) distances.
    """
    d = difference(robot, q1, q2)
    w = 1.0 if weights is None else jnp.asarray(weights, d.dtype)
    if weights is not None and w.shape != (robot.num_joints,):
        raise ValueError(f"weights: expected shape ({robot.num_joints},), got {w.shape}")
    return safe_sqrt(jnp.sum(w * d * d, axis=-1))


@over_robots()
def sample(robot: Robot, key, shape: tuple[int, ...] = (), *, unbounded_range=None) -> jax.Array:
    """Configurations drawn uniformly from C.

    Bounded coordinates are uniform within their limits, circles uniform on (-pi, pi], and
    spherical joints (and free-joint rotations) from the Haar measure on SO(3), so that the
    sampled rotations, not the rotation vectors, are uniform.

    Args:
        key: a jax.random.PRNGKey.
        shape: batch shape of the samples.
        unbounded_range: half-width for linear coordinates without limits (a free base, an
            unlimited slider), which have no uniform distribution: required when the robot
            has such coordinates.
    Returns:
        (*shape, num_joints) in the robot's dtype.
    Raises:
        ValueError: the robot has unbounded linear coordinates and no `unbounded_range`.
    """
    angle, on_group, rotations = _masks(robot)
    lo, hi = robot.lower, robot.upper
    free = jnp.isinf(lo) & jnp.isinf(hi)
    linear_free = ~jnp.asarray(angle | on_group) & free
    if unbounded_range is None and not isinstance(lo, jax.core.Tracer):
        names = [robot.joint_names[i] for i in np.flatnonzero(np.asarray(linear_free))]
        if names:
            raise ValueError(
                f"sample: coordinates {names} of robot {robot.name!r} have no limits, so they "
                "have no uniform distribution; pass unbounded_range=<half-width>")
    half = jnp.asarray(PI if unbounded_range is None else unbounded_range, robot.dtype)
    lo = jnp.where(jnp.isfinite(lo), lo, jnp.where(linear_free, -half, -PI))
    hi = jnp.where(jnp.isfinite(hi), hi, jnp.where(linear_free, half, PI))
    k_box, k_rot = jax.random.split(key)
    shape = tuple(shape)
    q = jax.random.uniform(k_box, (*shape, robot.num_joints), robot.dtype, lo, hi)
    if rotations:
        R = so3.sample_uniform(k_rot, (*shape, len(rotations)), robot.dtype)
        r = so3.log(R)
        for k, idx in enumerate(rotations):
            q = q.at[..., np.asarray(idx)].set(r[..., k, :])
    return q
