"""Reachable workspace, voxel reachability maps and capability indices (MR 2.5; Handbook 1.5).

The reachable workspace of a link is the set of positions it can reach with some orientation;
the dexterous workspace the positions it can reach with every orientation (MR 2.5). Both are
estimated here by sampling:

* `reachability_map` draws configurations uniformly within the joint limits (coordinates
  with infinite limits in [-pi, pi]) and streams them through one jitted chunk function, which
  bins the link positions into a voxel grid and accumulates, on the device, the hit count and
  the mean and maximum manipulability of every voxel, the per-axis position bounds, the reach
  and a per-direction maximum radius (a boundary estimate with no convex hull). Memory is
  bounded by the chunk size, not the number of samples. Sample i depends only on the key and
  i, so the map does not depend on the chunk size (up to float summation order in the means).
* `capability_index` adds, per reached voxel, the fraction of a fixed set of orientations
  (`orientation_set`: a Fibonacci sphere of approach directions times roll angles) for which
  batched numerical IK reaches the voxel centre: the capability map of Zacharias et al. (2007).
  Voxels where it is 1 form the dexterous-workspace estimate (`dexterous_workspace`,
  `dexterous_radius`).

The manipulability of a sample is mu3 = sqrt(det(J J^T)) of the chosen part of the
world-aligned Jacobian (MR 5.4, `jaxkin.manipulability`); when the part has more rows than the
robot has joints (a planar 2R arm's 3 linear rows) mu3 vanishes identically, so the product of
the singular values, sqrt(det(J^T J)), the volume of the n-dimensional ellipsoid, is used
instead (for k <= n rows the two agree).

References:
    Lynch & Park, Modern Robotics (2017), section 2.5 (task space and workspace).
    Siciliano & Khatib (eds.), Springer Handbook of Robotics (2016), section 1.5.
    F. Zacharias, Ch. Borst, G. Hirzinger, "Capturing robot workspace structure: representing
    robot capabilities", IROS 2007.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.ik.solve import solve_ik
from jaxkin.kinematics import manipulability as manip
from jaxkin.kinematics import tree
from jaxkin.kinematics.fk import link_pose
from jaxkin.kinematics.jacobian import jacobian
from jaxkin.model import cspace
from jaxkin.model.joints import is_pure_rotation
from jaxkin.model.robot import Robot
from jaxkin.model.stack import over_robots
from jaxkin.progress import progress_bar

__all__ = [
    "Boundary",
    "ReachabilityMap",
    "Volume",
    "boundary",
    "capability_index",
    "dexterous_radius",
    "dexterous_workspace",
    "first_joint_axis",
    "orientation_set",
    "reachability_map",
    "sample_configurations",
    "sampling_bounds",
    "volume",
]

DEFAULT_CHUNK = 65_536
_PARTS = ("linear", "angular", "full")


# ---- sampling ---------------------------------------------------------------------------


def sampling_bounds(robot: Robot) -> tuple[jax.Array, jax.Array]:
    """Per-coordinate sampling interval: the joint limits, [-pi, pi] where they are infinite."""
    pi = jnp.asarray(jnp.pi, robot.dtype)
    lo = jnp.where(jnp.isfinite(robot.lower), robot.lower, -pi)
    hi = jnp.where(jnp.isfinite(robot.upper), robot.upper, pi)
    return lo, hi


def _as_key(key) -> tuple[jax.Array, int | None]:
    if key is None:
        key = 0
    if isinstance(key, int | np.integer):
        return jax.random.PRNGKey(int(key)), int(key)
    key = jnp.asarray(key)
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    if key.shape != (2,) or key.dtype != jnp.uint32:
        raise ValueError(f"key: expected an int seed or a jax.random.PRNGKey, got {key!r}")
    return key, None


@over_robots()
def sample_configurations(robot: Robot, key, num: int, *, start=0) -> jax.Array:
    """`num` configurations uniform within the limits, sample i a function of (key, start + i).

    Args:
        robot: the robot (its dtype is the dtype of q).
        key: a jax.random.PRNGKey or an int seed.
        num: number of samples (static).
        start: index of the first sample (may be traced), so that chunks of one stream can be
            drawn independently and any chunking gives the same samples.
    Returns:
        (num, num_joints) configurations drawn by `jaxkin.cspace.sample`: uniform within the
        limits, angles without limits uniform on [-pi, pi], spherical joints from the Haar
        measure on SO(3); linear coordinates without limits lie in [-pi, pi] (metres).
    """
    key, _ = _as_key(key)
    idx = jnp.asarray(start, jnp.uint32) + jnp.arange(num, dtype=jnp.uint32)

    def one(i):
        return cspace.sample(robot, jax.random.fold_in(key, i), unbounded_range=jnp.pi)

    return jax.vmap(one)(idx)


def _volume(J: jax.Array, part: str) -> jax.Array:
    """mu3 of a Jacobian part, or sqrt(det J^T J) when the part has more rows than columns."""
    rows = {"linear": 3, "angular": 3, "full": 6}[part]
    if rows <= J.shape[-1]:
        return manip.measures(J, part).mu3
    sl = {"linear": slice(3, 6), "angular": slice(0, 3), "full": slice(0, 6)}[part]
    return jnp.prod(manip.singular_values(J[..., sl, :]), axis=-1)


# ---- the map -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ReachabilityMap:
    """A voxel reachability map of one link, with its grid and sampling metadata (host numpy).

    Voxel (i, j, k) is the box origin + voxel_size * ([i, j, k] + [0, 1)^3); its centre is
    origin + voxel_size * ([i, j, k] + 0.5).

    Attributes:
        robot: robot name.
        link: link name.
        origin: (3,) lower corner of voxel (0, 0, 0), metres (world frame).
        voxel_size: edge length, metres.
        counts: (nx, ny, nz) number of samples per voxel.
        manipulability_mean, manipulability_max: (nx, ny, nz) mean and max of the measure over
            the samples of each voxel (0 where there are none).
        measure: which measure, e.g. "mu3_linear" (module docstring).
        samples: number of configurations drawn; outside: how many fell outside the grid.
        seed: the int seed (-1 if a key was given); key_data: (2,) uint32 key that was used.
        lower, upper: (3,) per-axis minimum and maximum of the sampled positions.
        centre: (3,) the point reach is measured from (first joint origin by default).
        axis_point, axis: (3,) origin and unit direction of the first joint's axis (axis 0
            if the first joint is not revolute: radial_reach is then measured from the point).
        reach: max distance from `centre`; radial_reach: max distance from the axis line.
        boundary_radius: (n_el, n_az) max distance from `centre` per direction bin (0 where
            no sample fell); bins are equal-area: uniform in z/r and in azimuth.
        capability: (nx, ny, nz) fraction of `num_orientations` orientations reached by IK at
            the voxel centre (0 for voxels with no samples), or None before `capability_index`.
    """

    robot: str
    link: str
    origin: np.ndarray
    voxel_size: float
    counts: np.ndarray
    manipulability_mean: np.ndarray
    manipulability_max: np.ndarray
    measure: str
    samples: int
    outside: int
    seed: int
    key_data: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    centre: np.ndarray
    axis_point: np.ndarray
    axis: np.ndarray
    reach: float
    radial_reach: float
    boundary_radius: np.ndarray
    capability: np.ndarray | None = None
    num_orientations: int = 0

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.counts.shape)  # type: ignore[return-value]

    @property
    def reachable(self) -> np.ndarray:
        """(nx, ny, nz) bool: voxels hit by at least one sample."""
        return self.counts > 0

    def voxel_centres(self) -> np.ndarray:
        """(nx, ny, nz, 3) voxel centres, metres."""
        axes = [self.origin[d] + self.voxel_size * (np.arange(self.shape[d]) + 0.5)
                for d in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def voxel_index(self, points) -> np.ndarray:
        """(..., 3) integer voxel indices of points (may lie outside [0, shape))."""
        p = np.asarray(points, np.float64)
        return np.floor((p - self.origin) / self.voxel_size).astype(np.int64)

    def save(self, path: str | Path) -> None:
        """Write the map and its metadata to a .npz file (`ReachabilityMap.load` reads it)."""
        data = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            data[f.name] = np.asarray(v)
        np.savez_compressed(path, format_version=np.asarray(1), **data)

    @classmethod
    def load(cls, path: str | Path) -> ReachabilityMap:
        """Read a map written by `save`; ValueError if the file is not one."""
        with np.load(path, allow_pickle=False) as z:
            missing = [f.name for f in dataclasses.fields(cls)
                       if f.default is dataclasses.MISSING and f.name not in z.files]
            if missing:
                raise ValueError(f"{path}: not a jaxkin reachability map (missing {missing})")
            kw = {}
            for f in dataclasses.fields(cls):
                if f.name not in z.files:
                    continue
                v = z[f.name]
                if f.name in ("robot", "link", "measure"):
                    v = str(v)
                elif f.name in ("samples", "outside", "seed", "num_orientations"):
                    v = int(v)
                elif f.name in ("voxel_size", "reach", "radial_reach"):
                    v = float(v)
                kw[f.name] = v
        return cls(**kw)


def first_joint_axis(robot: Robot, link: str) -> tuple[np.ndarray, np.ndarray]:
    """Origin and unit axis (world, at q = 0) of the first joint that moves `link`.

    The origin is the point a map's ``reach`` is measured from (the shoulder of an arm, not
    its base plate); the axis is zero if that joint is not revolute or continuous, and both
    are zero if no joint moves the link.

    Returns:
        ((3,), (3,)) float64 arrays, metres and a unit vector.
    """
    chain = robot.ancestors(link)
    moving = [robot.link_joint[i] for i in chain[1:]
              if robot.joints[robot.link_joint[i]].kind != "fixed"]
    if not moving:
        return np.zeros(3), np.zeros(3)
    j = moving[0]
    rob, q0, _ = tree.prepare(robot, jnp.zeros(robot.num_joints, robot.dtype))
    _, frames = tree.joint_frames(rob, q0)
    W = np.asarray(frames[j][0], np.float64)
    axis = np.zeros(3)
    if is_pure_rotation(robot.joints[j].kind):  # the axis the first joint turns about
        axis = W[:, :3] @ np.asarray(robot.axis[j], np.float64)
        axis /= np.linalg.norm(axis)
    return W[:, 3], axis


def _init_state(shape, n_bins: int, dtype) -> dict:
    size = math.prod(shape)
    inf = jnp.asarray(jnp.inf, dtype)
    return {
        "counts": jnp.zeros(size, jnp.int32),
        "mu_sum": jnp.zeros(size, dtype),
        "mu_max": jnp.zeros(size, dtype),
        "outside": jnp.zeros((), jnp.int32),
        "lower": jnp.full(3, inf),
        "upper": jnp.full(3, -inf),
        "reach": jnp.zeros((), dtype),
        "radial": jnp.zeros((), dtype),
        "boundary": jnp.zeros(n_bins, dtype),
    }


@functools.partial(jax.jit, static_argnames=("link", "chunk", "shape", "part", "bins",
                                             "admissible"))
def _accumulate(robot, key, start, num_valid, state, origin, voxel_size, centre, axis_point,
                axis, *, link, chunk, shape, part, bins, admissible=None):
    """Draw one chunk of samples and add it to the accumulators (all on the device)."""
    dtype = robot.dtype
    q = sample_configurations(robot, key, chunk, start=start)
    valid = jnp.arange(chunk) < num_valid
    if admissible is not None:  # e.g. collision-free: the others are not counted anywhere
        valid = valid & admissible(robot, q)
    p = link_pose(robot, q, link)[:, :3, 3]
    mu = _volume(jacobian(robot, q, link, "world_aligned"), part)

    dims = jnp.asarray(shape, jnp.int32)
    # clip before the cast: far-away points must not wrap around int32 into the grid
    cell = jnp.clip(jnp.floor((p - origin) / voxel_size), -1, jnp.asarray(shape, dtype))
    ijk = cell.astype(jnp.int32)
    finite = jnp.all(jnp.isfinite(p), axis=-1)
    inside = valid & finite & jnp.all((ijk >= 0) & (ijk < dims), axis=-1)
    flat = (ijk[:, 0] * shape[1] + ijk[:, 1]) * shape[2] + ijk[:, 2]
    flat = jnp.where(inside, flat, math.prod(shape))  # out of range: dropped
    zero = jnp.zeros((), dtype)

    d = p - centre
    r = jnp.sqrt(jnp.sum(d * d, axis=-1))
    da = p - axis_point
    perp = da - jnp.sum(da * axis, axis=-1, keepdims=True) * axis
    r_axis = jnp.sqrt(jnp.sum(perp * perp, axis=-1))
    n_el, n_az = bins
    pos = r > 0
    cz = jnp.where(pos, d[:, 2] / jnp.where(pos, r, jnp.ones_like(r)), zero)
    az = jnp.arctan2(d[:, 1], d[:, 0])
    i_el = jnp.clip(jnp.floor((cz + 1) * (0.5 * n_el)).astype(jnp.int32), 0, n_el - 1)
    i_az = jnp.floor((az + jnp.pi) * (n_az / (2 * jnp.pi))).astype(jnp.int32)
    i_az = jnp.clip(i_az, 0, n_az - 1)
    r_valid = jnp.where(valid, r, zero)
    big = jnp.asarray(jnp.inf, dtype)

    return {
        "counts": state["counts"].at[flat].add(1, mode="drop"),
        "mu_sum": state["mu_sum"].at[flat].add(mu, mode="drop"),
        "mu_max": state["mu_max"].at[flat].max(mu, mode="drop"),
        "outside": state["outside"] + jnp.sum(valid & ~inside, dtype=jnp.int32),
        "lower": jnp.minimum(state["lower"], jnp.min(jnp.where(valid[:, None], p, big), 0)),
        "upper": jnp.maximum(state["upper"], jnp.max(jnp.where(valid[:, None], p, -big), 0)),
        "reach": jnp.maximum(state["reach"], jnp.max(r_valid)),
        "radial": jnp.maximum(state["radial"], jnp.max(jnp.where(valid, r_axis, zero))),
        "boundary": state["boundary"].at[i_el * n_az + i_az].max(r_valid),
    }


@functools.partial(jax.jit, static_argnames=("link", "num"))
def _pilot_positions(robot, key, *, link, num):
    return link_pose(robot, sample_configurations(robot, key, num), link)[:, :3, 3]


def reachability_map(
    robot: Robot,
    link: str | None = None,
    *,
    samples: int = 1_000_000,
    voxel_size: float = 0.05,
    bounds=None,
    key=0,
    chunk_size: int = DEFAULT_CHUNK,
    part: str = "linear",
    direction_bins: tuple[int, int] = (15, 32),
    centre=None,
    progress: bool = False,
    admissible=None,
) -> ReachabilityMap:
    """Voxel reachability map of a link from `samples` uniformly drawn configurations.

    Configurations are drawn within the joint limits ([-pi, pi] for unbounded coordinates)
    and processed `chunk_size` at a time by one jitted function; counts and statistics stay
    on the device between chunks, so memory does not grow with `samples`.

    Args:
        robot: the robot (its dtype is used throughout).
        link: link name (default: the robot's tip link, `Robot.tip_link`).
        samples: number of configurations.
        voxel_size: voxel edge, metres.
        bounds: ((xmin, ymin, zmin), (xmax, ymax, zmax)) of the grid; default: the box of
            the positions of a pilot of up to 65,536 of the same samples, padded by 10% of its
            extent plus half a voxel per side (samples outside the grid are counted in
            ``outside``, never silently lost).
        key: int seed or jax.random.PRNGKey.
        chunk_size: samples per jitted chunk (memory is about 1 kB times this).
        part: Jacobian part of the manipulability measure: "linear", "angular" or "full".
        direction_bins: (n_el, n_az) equal-area direction bins of the boundary estimate.
        centre: (3,) point the reach is measured from (default: origin of the first joint).
        progress: show a progress bar on stderr (tqdm if installed, else a text bar).
        admissible: optional callable admissible(robot, q (chunk, n)) -> (chunk,) bool, e.g.
            `jaxkin.collision.collision_free` for a collision-free map (a table, a wall);
            samples where it is False are left out of every statistic (``outside``
            included), so counts are of admissible samples. Compiled as part of the chunk
            function (a static argument: pass the same object to reuse the compilation).
    Returns:
        The `ReachabilityMap`.
    Raises:
        ValueError: bad sizes, bounds or part; KeyError: unknown link.
    """
    link = robot.tip_link if link is None else link
    link = robot.link_names[robot.link_index(link)]
    if part not in _PARTS:
        raise ValueError(f"part: expected one of {_PARTS}, got {part!r}")
    if int(samples) < 1 or int(chunk_size) < 1:
        raise ValueError(f"samples and chunk_size must be positive, got {samples}, {chunk_size}")
    if not voxel_size > 0 or not np.isfinite(voxel_size):
        raise ValueError(f"voxel_size: expected a positive length in metres, got {voxel_size}")
    n_el, n_az = (int(b) for b in direction_bins)
    if n_el < 1 or n_az < 1:
        raise ValueError(f"direction_bins: expected two positive ints, got {direction_bins}")
    samples, chunk = int(samples), int(min(chunk_size, samples))
    if samples >= 2**32:
        raise ValueError(f"samples: at most 2**32 - 1, got {samples}")
    jkey, seed = _as_key(key)
    dtype = robot.dtype

    if bounds is None:
        p = np.asarray(_pilot_positions(robot, jkey, link=link, num=min(samples, 65_536)))
        lo, hi = p.min(0), p.max(0)
        pad = 0.1 * (hi - lo) + 0.5 * voxel_size
        lo, hi = lo - pad, hi + pad
    else:
        lo, hi = (np.asarray(b, np.float64).reshape(3) for b in bounds)
        if not np.all(hi > lo):
            raise ValueError(f"bounds: expected (min xyz, max xyz) with max > min, got {bounds}")
    shape = tuple(max(1, int(np.ceil((hi[d] - lo[d]) / voxel_size - 1e-9))) for d in range(3))
    if math.prod(shape) > 2**28:
        raise ValueError(f"grid of {shape} voxels is too large; increase voxel_size")

    axis_point, axis = first_joint_axis(robot, link)
    c = axis_point if centre is None else np.asarray(centre, np.float64).reshape(3)
    state = _init_state(shape, n_el * n_az, dtype)
    origin = jnp.asarray(lo, dtype)
    vs = jnp.asarray(voxel_size, dtype)
    geometry = (jnp.asarray(c, dtype), jnp.asarray(axis_point, dtype), jnp.asarray(axis, dtype))
    bar = progress_bar(samples, f"workspace {robot.name}:{link}", unit="samples",
                       enabled=progress)
    kw = dict(link=link, chunk=chunk, shape=shape, part=part, bins=(n_el, n_az),
              admissible=admissible)
    for start in range(0, samples, chunk):
        n_valid = min(chunk, samples - start)
        state = _accumulate(robot, jkey, start, n_valid, state, origin, vs, *geometry, **kw)
        if progress:
            jax.block_until_ready(state["outside"])
        bar.update(n_valid)
    bar.close()
    host = {k: np.asarray(v) for k, v in state.items()}
    counts = host["counts"].astype(np.int64).reshape(shape)
    mu_sum = host["mu_sum"].reshape(shape)
    mean = np.where(counts > 0, mu_sum / np.maximum(counts, 1), 0.0).astype(mu_sum.dtype)
    return ReachabilityMap(
        robot=robot.name,
        link=link,
        origin=np.asarray(lo, np.float64),
        voxel_size=float(voxel_size),
        counts=counts,
        manipulability_mean=mean,
        manipulability_max=host["mu_max"].reshape(shape),
        measure=f"mu3_{part}",
        samples=samples,
        outside=int(host["outside"]),
        seed=-1 if seed is None else seed,
        key_data=np.asarray(jkey, np.uint32),
        lower=host["lower"].astype(np.float64),
        upper=host["upper"].astype(np.float64),
        centre=np.asarray(c, np.float64),
        axis_point=np.asarray(axis_point, np.float64),
        axis=np.asarray(axis, np.float64),
        reach=float(host["reach"]),
        radial_reach=float(host["radial"]),
        boundary_radius=host["boundary"].reshape(n_el, n_az),
    )


# ---- boundary and dexterous workspace -----------------------------------------------------


class Boundary(NamedTuple):
    """Per-direction workspace boundary: the farthest sample from the centre in each bin.

    directions: (K, 3) unit bin-centre directions; radius: (K,) metres (0 where empty);
    hit: (K,) bool, bins that received samples. Points centre + radius * direction trace the
    outer boundary without a convex hull (non-convex workspaces keep their shape).
    """

    directions: np.ndarray
    radius: np.ndarray
    hit: np.ndarray


def boundary(rmap: ReachabilityMap) -> Boundary:
    """Outer-boundary estimate of a map: max radius per equal-area direction bin."""
    n_el, n_az = rmap.boundary_radius.shape
    cz = -1.0 + (np.arange(n_el) + 0.5) * (2.0 / n_el)
    az = -np.pi + (np.arange(n_az) + 0.5) * (2 * np.pi / n_az)
    CZ, AZ = np.meshgrid(cz, az, indexing="ij")
    s = np.sqrt(1.0 - CZ**2)
    dirs = np.stack([s * np.cos(AZ), s * np.sin(AZ), CZ], axis=-1).reshape(-1, 3)
    radius = np.asarray(rmap.boundary_radius, np.float64).reshape(-1)
    return Boundary(dirs, radius, radius > 0)


class Volume(NamedTuple):
    """Volume of the reached voxels of a map, with an estimate of what sampling missed.

    observed_m3: reached voxels times the voxel volume: grows with the sample count (voxels
    that no sample has hit yet are missing) and, at the boundary, counts whole voxels that are
    only partly reachable (an excess of about half the `shell_m3`).
    estimate_m3, standard_error_m3: the voxel volume corrected for unseen voxels by the
    bias-corrected Chao1 estimator from the voxels hit once (f1) and twice (f2):
    S = S_obs + f1 (f1 - 1) / (2 (f2 + 1)), with its standard error. Chao1 is a lower bound
    when hit probabilities differ a lot between voxels (they do near the boundary), so read it
    as "at least"; it converges as the samples grow, where `observed_m3` only creeps up.
    shell_m3: volume of the reached voxels with an unreached face neighbour (the boundary
    layer, the scale of the discretisation error).
    voxels, singletons, doubletons: S_obs, f1, f2.
    """

    observed_m3: float
    estimate_m3: float
    standard_error_m3: float
    shell_m3: float
    voxels: int
    singletons: int
    doubletons: int


def volume(rmap: ReachabilityMap) -> Volume:
    """Reachable volume of a map: observed, Chao1-corrected for unseen voxels, and its error.

    References:
        A. Chao, "Nonparametric estimation of the number of classes in a population",
        Scandinavian Journal of Statistics 11 (1984) 265-270; the bias-corrected form and its
        variance as in R. K. Colwell, EstimateS user's guide (2013), appendix B.
    """
    counts = np.asarray(rmap.counts)
    reached = counts > 0
    s_obs, f1, f2 = int(reached.sum()), int((counts == 1).sum()), int((counts == 2).sum())
    unseen = f1 * (f1 - 1) / (2.0 * (f2 + 1))
    var = (unseen + f1 * (2 * f1 - 1) ** 2 / (4.0 * (f2 + 1) ** 2)
           + f1**2 * f2 * (f1 - 1) ** 2 / (4.0 * (f2 + 1) ** 4))
    padded = np.pad(reached, 1)
    interior = np.ones_like(reached)
    for d in range(3):
        for shift in (-1, 1):
            interior &= np.roll(padded, shift, axis=d)[1:-1, 1:-1, 1:-1]
    v = rmap.voxel_size**3
    return Volume(observed_m3=s_obs * v, estimate_m3=(s_obs + unseen) * v,
                  standard_error_m3=float(np.sqrt(var)) * v,
                  shell_m3=int((reached & ~interior).sum()) * v,
                  voxels=s_obs, singletons=f1, doubletons=f2)


def orientation_set(num_directions: int = 20, num_rolls: int = 6) -> np.ndarray:
    """A deterministic, near-uniform set of num_directions * num_rolls rotations.

    The z axis (approach direction) of rotation (i, k) is point i of a Fibonacci sphere,
    z_i = 1 - (2 i + 1) / N, azimuth i * golden angle; its x axis is a fixed perpendicular
    rolled by 2 pi k / num_rolls about z (as in Zacharias et al. 2007).

    Returns:
        (num_directions * num_rolls, 3, 3) rotation matrices, float64, direction-major.
    """
    if num_directions < 1 or num_rolls < 1:
        raise ValueError(f"num_directions and num_rolls must be >= 1, got "
                         f"{num_directions}, {num_rolls}")
    i = np.arange(num_directions)
    z = 1.0 - (2 * i + 1) / num_directions
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    s = np.sqrt(1.0 - z**2)
    a = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=-1)
    ref = np.where(np.abs(a[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x0 = ref - np.sum(ref * a, -1, keepdims=True) * a
    x0 /= np.linalg.norm(x0, axis=-1, keepdims=True)
    y0 = np.cross(a, x0)
    roll = 2 * np.pi * np.arange(num_rolls) / num_rolls
    c, sn = np.cos(roll)[None, :, None], np.sin(roll)[None, :, None]
    x = c * x0[:, None] + sn * y0[:, None]
    y = -sn * x0[:, None] + c * y0[:, None]
    zz = np.broadcast_to(a[:, None], x.shape)
    return np.stack([x, y, zz], axis=-1).reshape(-1, 3, 3)


def _freeze(v):
    """Arrays and lists as nested tuples, so IK options can be static jit arguments."""
    if isinstance(v, np.ndarray | jax.Array | list):
        a = np.asarray(v)
        return a.item() if a.ndim == 0 else tuple(_freeze(x) for x in a)
    return v  # scalars, strings, callables, tuples (e.g. an optax transformation)


@functools.partial(jax.jit, static_argnames=("link", "options"))
def _ik_success(robot, targets, key, *, link, options):
    return solve_ik(robot, targets, link, key=key, **dict(options)).success


def capability_index(
    robot: Robot,
    rmap: ReachabilityMap,
    orientations=None,
    *,
    key=0,
    chunk_size: int = 4096,
    progress: bool = False,
    **ik_options,
) -> ReachabilityMap:
    """Capability index per voxel: the fraction of orientations that IK reaches at its centre.

    For every voxel with samples, each target (voxel centre, R_k) is solved by
    `jaxkin.solve_ik` (batched, `chunk_size` targets per call, same compiled function for
    every chunk); the index is the fraction of successes (Zacharias et al. 2007). Voxels with
    no samples get 0 without solving (they are outside the sampled workspace).

    Args:
        robot: the robot of the map.
        rmap: a map from `reachability_map` (its ``link`` is the IK link).
        orientations: (N, 3, 3) rotations (default `orientation_set()`: 120).
        key: int seed or PRNGKey for the IK restarts.
        chunk_size: IK targets per batched call.
        progress: show a progress bar on stderr (tqdm if installed, else a text bar).
        **ik_options: passed to `jaxkin.solve_ik` (restarts, pos_tol, max_iters, ...).
    Returns:
        A copy of `rmap` with ``capability`` (nx, ny, nz) in [0, 1] and ``num_orientations``.
    """
    if robot.name != rmap.robot:
        raise ValueError(f"robot {robot.name!r} does not match the map's {rmap.robot!r}")
    R = orientation_set() if orientations is None else np.asarray(orientations, np.float64)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"orientations: expected (N, 3, 3) rotations, got {R.shape}")
    jkey, _ = _as_key(key)
    reached = np.argwhere(rmap.reachable)
    centres = rmap.voxel_centres()[rmap.reachable]  # (M, 3), same order as `reached`
    M, N = centres.shape[0], R.shape[0]
    T = np.zeros((M, N, 4, 4))
    T[..., :3, :3] = R[None]
    T[..., :3, 3] = centres[:, None]
    T[..., 3, 3] = 1.0
    T = T.reshape(-1, 4, 4)
    total = T.shape[0]
    chunk = max(1, min(int(chunk_size), total)) if total else 1
    dtype = robot.dtype
    options = tuple(sorted((k, _freeze(v)) for k, v in ik_options.items()))  # hashable
    solve = functools.partial(_ik_success, link=rmap.link, options=options)
    ok = np.zeros(total, bool)
    bar = progress_bar(total, f"capability {robot.name}:{rmap.link}", unit="targets",
                       enabled=progress)
    for c, start in enumerate(range(0, total, chunk)):
        block = T[start:start + chunk]
        n = block.shape[0]
        if n < chunk:  # pad with copies of the first target: one compiled shape
            block = np.concatenate([block, np.broadcast_to(block[:1], (chunk - n, 4, 4))])
        s = solve(robot, jnp.asarray(block, dtype), jax.random.fold_in(jkey, c))
        ok[start:start + n] = np.asarray(s)[:n]
        bar.update(n)
    bar.close()
    cap = np.zeros(rmap.shape)
    if M:
        cap[tuple(reached.T)] = ok.reshape(M, N).mean(axis=1)
    return dataclasses.replace(rmap, capability=cap, num_orientations=int(N))


def _need_capability(rmap: ReachabilityMap) -> np.ndarray:
    if rmap.capability is None:
        raise ValueError("the map has no capability index yet; run capability_index first")
    return rmap.capability


def dexterous_workspace(rmap: ReachabilityMap, threshold: float = 1.0) -> np.ndarray:
    """(nx, ny, nz) bool: voxels whose capability index is at least `threshold` (MR 2.5)."""
    return _need_capability(rmap) >= threshold - 1e-12


def dexterous_radius(rmap: ReachabilityMap, centre: Sequence[float] | None = None) -> float:
    """Radius of the ball about `centre` (default the map's) in which every reached voxel is
    dexterous: the distance to the nearest reached voxel centre with capability < 1 (or to
    the farthest reached voxel centre if all are dexterous). Up to voxel discretisation.
    """
    cap = _need_capability(rmap)
    c = rmap.centre if centre is None else np.asarray(centre, np.float64)
    dist = np.linalg.norm(rmap.voxel_centres() - c, axis=-1)
    reached = rmap.reachable
    bad = reached & (cap < 1.0 - 1e-12)
    if bad.any():
        return float(dist[bad].min())
    return float(dist[reached].max()) if reached.any() else 0.0
