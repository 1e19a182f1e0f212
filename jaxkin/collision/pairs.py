"""Self-collision pair selection (MoveIt setup assistant style) and `from_urdf`.

`self_collision_pairs` starts from every pair of links that carry shapes and disables:

* "adjacent": a link and its nearest ancestor with shapes (links without shapes in between,
  such as a flange frame, are skipped, as MoveIt does);
* "srdf" / "user": pairs listed in an SRDF's ``<disable_collisions>`` or given by the caller;
* "always": pairs in collision in every sampled configuration (rigidly overlapping shapes);
* "never": pairs in collision in none of the samples (they cannot reach each other).

Samples are uniform within the joint limits ([-pi, pi] where unbounded), drawn from `key`;
like MoveIt's sampling density this is statistical: a pair that collides only in a sliver of
configuration space may be missed with too few samples (10,000 by default, MoveIt's default).

References:
    MoveIt Setup Assistant, "Self-Collisions" (moveit.ros.org docs); I. Sucan and S. Chitta.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.collision.geometry import RobotGeometry, from_records
from jaxkin.collision.queries import self_distances
from jaxkin.model.geometry import read_srdf_disabled_pairs, read_urdf_collisions
from jaxkin.model.robot import Robot

__all__ = ["SelfPairs", "adjacent_pairs", "from_urdf", "self_collision_pairs"]


class SelfPairs(NamedTuple):
    """Result of `self_collision_pairs`.

    Attributes:
        pairs: the enabled link pairs (names), sorted by link index.
        disabled: {(link1, link2): reason} with reason "adjacent", "srdf", "user", "always"
            or "never".
        collision_fraction: {(link1, link2): fraction of samples in collision} for the pairs
            that were sampled.
    """

    pairs: tuple[tuple[str, str], ...]
    disabled: dict
    collision_fraction: dict


def adjacent_pairs(robot: Robot, geom: RobotGeometry) -> tuple[tuple[int, int], ...]:
    """(ancestor, link) index pairs: each link with shapes and its nearest ancestor with shapes."""
    has = set(geom.links)
    out = set()
    for li in geom.links:
        p = robot.link_parent[li]
        while p >= 0 and p not in has:
            p = robot.link_parent[p]
        if p >= 0:
            out.add((min(p, li), max(p, li)))
    return tuple(sorted(out))


@functools.partial(jax.jit, static_argnames=("num",))
def _collision_counts(robot, geom, key, start, *, num):
    lo = jnp.where(jnp.isfinite(robot.lower), robot.lower, -jnp.pi).astype(robot.dtype)
    hi = jnp.where(jnp.isfinite(robot.upper), robot.upper, jnp.pi).astype(robot.dtype)
    u = jax.random.uniform(jax.random.fold_in(key, start), (num, robot.num_joints), robot.dtype)
    d = self_distances(robot, geom, lo + u * (hi - lo))
    return jnp.sum(d < 0, axis=0, dtype=jnp.int32)


def self_collision_pairs(
    robot: Robot,
    geom: RobotGeometry,
    *,
    srdf=None,
    disable: Sequence[tuple[str, str]] = (),
    samples: int = 10_000,
    key=0,
    chunk: int = 2_000,
) -> SelfPairs:
    """Choose the self-collision pairs to check (see the module docstring).

    Args:
        robot, geom: the robot and its geometry (``geom.pairs`` is ignored).
        srdf: optional SRDF path or XML text; its ``<disable_collisions>`` pairs are dropped
            (pairs naming links without shapes are ignored).
        disable: further (link1, link2) pairs to drop.
        samples: configurations sampled to find the "always" and "never" pairs (0: keep them).
        key: int seed or PRNG key.
        chunk: samples per jitted call.
    Returns:
        `SelfPairs`; use ``geom.with_pairs(result.pairs)``.
    """
    geom.check(robot)
    names = robot.link_names
    with_shapes = set(geom.links)
    disabled: dict = {}

    def name_pair(i, j):
        return (names[i], names[j])

    for i, j in adjacent_pairs(robot, geom):
        disabled[name_pair(i, j)] = "adjacent"
    listed = [(p, "user") for p in disable]
    if srdf is not None:
        listed += [(p, "srdf") for p in read_srdf_disabled_pairs(srdf)]
    for (a, b), why in listed:
        if why == "user":
            robot.link_index(a), robot.link_index(b)  # KeyError with close names
        if a in names and b in names:
            i, j = sorted((names.index(a), names.index(b)))
            if i != j and i in with_shapes and j in with_shapes:
                disabled.setdefault(name_pair(i, j), why)
    remaining = [p for p in geom.all_pairs() if name_pair(*p) not in disabled]
    fraction: dict = {}
    if samples > 0 and remaining:
        g = geom.with_pairs(remaining)
        k = jax.random.PRNGKey(key) if isinstance(key, int) else key
        counts = np.zeros(len(remaining), np.int64)
        done = 0
        while done < samples:
            n = min(chunk, samples - done)
            counts += np.asarray(_collision_counts(robot, g, k, done, num=n))
            done += n
        kept = []
        for (i, j), c in zip(remaining, counts, strict=True):
            fraction[name_pair(i, j)] = float(c) / samples
            if c == samples:
                disabled[name_pair(i, j)] = "always"
            elif c == 0:
                disabled[name_pair(i, j)] = "never"
            else:
                kept.append((i, j))
        remaining = kept
    return SelfPairs(tuple(name_pair(i, j) for i, j in remaining), disabled, fraction)


def from_urdf(
    robot: Robot,
    urdf,
    *,
    srdf=None,
    mesh_tolerance: float = 0.01,
    package_dirs: Sequence[str | os.PathLike] = (),
    spheres=None,
    cylinder: str = "capsule",
    pairs="sample",
    samples: int = 10_000,
    key=0,
    missing: str = "error",
    cache: bool = True,
) -> RobotGeometry:
    """Collision geometry of a robot from its URDF's ``<collision>`` elements.

    Args:
        robot: the robot (usually ``jaxkin.load_urdf(urdf)``; links are matched by name).
        urdf: URDF path or XML text.
        srdf: optional SRDF whose ``<disable_collisions>`` pairs are not checked.
        mesh_tolerance: metres; meshes become sphere covers within it (cached by file hash).
        package_dirs: directories searched for ``package://`` mesh names.
        spheres: optional spheres per link (mapping or JSON/YAML file) replacing those links'
            URDF shapes (cuRobo-style sphere configurations).
        cylinder: "capsule" (containing capsule) or "spheres" (sphere cover).
        pairs: "sample" (MoveIt-style selection, `self_collision_pairs`), "all" (every pair
            of links with shapes except adjacent and SRDF-disabled ones), or an explicit list
            of (link1, link2) pairs.
        samples, key: sampling for ``pairs="sample"``.
        missing: "error" or "skip" for links or mesh files the robot or disk lacks.
        cache: use the on-disk sphere cache.
    Returns:
        The `RobotGeometry` with its self-collision pairs.
    Raises:
        jaxkin.collision.NoCollisionGeometryError (a ValueError): the URDF has no collision
            elements (build `capsules_from_links` instead).
    """
    records = read_urdf_collisions(urdf, package_dirs=package_dirs)
    geom = from_records(robot, records, mesh_tolerance=mesh_tolerance, cylinder=cylinder,
                        spheres=spheres, missing=missing, cache=cache)
    if isinstance(pairs, str):
        if pairs not in ("sample", "all"):
            raise ValueError(f"pairs: expected 'sample', 'all' or a list, got {pairs!r}")
        sel = self_collision_pairs(robot, geom, srdf=srdf,
                                   samples=samples if pairs == "sample" else 0, key=key)
        return geom.with_pairs(sel.pairs)
    return geom.with_pairs(pairs)
