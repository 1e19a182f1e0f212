"""Sphere sets covering triangle meshes, computed once on the host with trimesh and cached.

`mesh_spheres(mesh, tolerance)` returns spheres (K, 4) rows [x, y, z, r] with two guarantees,
both stated with the same `tolerance` and checked by the tests:

* coverage: every vertex of the mesh and every point of a dense surface sampling (about four
  points per tolerance^2 of area) lies inside some sphere, so the surface lies within about
  `tolerance` of the union of the spheres;
* tightness: every sphere lies within `tolerance` of the solid, i.e. a sphere centred at an
  interior point at depth D (distance to the surface) has radius at most D + tolerance.

Construction (a greedy set cover over candidate spheres): candidates are the interior points of
a grid of spacing about `tolerance` with radius D + tolerance, plus every vertex with radius
`tolerance` (so a cover always exists, even for parts thinner than the grid); the candidate
covering most still-uncovered surface points is taken until all are covered. This is the
"spheres inside the mesh, inflated by the tolerance" approximation used for GPU collision
checking (cuRobo's robot sphere configurations), with the tolerance as the single knob:
halving it roughly quadruples the sphere count on a flat surface.

Meshes that are not watertight (no well-defined inside) are replaced by their convex hull,
which contains them; most URDF collision meshes are convex hulls already.

Results are cached on disk by the SHA-256 of the mesh file (plus scale, tolerance and the
algorithm version) in ``$JAXKIN_CACHE_DIR`` or ``$XDG_CACHE_HOME/jaxkin`` (default
``~/.cache/jaxkin``), under ``spheres/``. Spheres can also come from a user file
(`load_sphere_file`): JSON or YAML mapping link names to lists of [x, y, z, r] in the link
frame, the format of cuRobo's robot configurations (``collision_spheres``).
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib

import numpy as np

__all__ = ["cache_dir", "load_sphere_file", "mesh_file_spheres", "mesh_spheres"]

_VERSION = 1  # bump when the algorithm changes: old cache entries are then ignored
_MAX_GRID = 40  # grid points per axis at most (coarser than tolerance for large meshes)
_MAX_SAMPLES = 20_000


def cache_dir() -> pathlib.Path:
    """Directory of the sphere cache (created on first use)."""
    env = os.environ.get("JAXKIN_CACHE_DIR")
    if env:
        return pathlib.Path(env) / "spheres"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache"
    return base / "jaxkin" / "spheres"


def _trimesh():
    try:
        import trimesh
    except ImportError as e:  # pragma: no cover - trimesh comes with yourdfpy
        raise ImportError("mesh approximation needs trimesh (installed with yourdfpy)") from e
    return trimesh


def _depth(mesh, points: np.ndarray) -> np.ndarray:
    """Unsigned distance of points to the mesh surface."""
    trimesh = _trimesh()
    _, dist, _ = trimesh.proximity.closest_point(mesh, points)
    return np.asarray(dist, np.float64)


def mesh_spheres(mesh, tolerance: float, *, seed: int = 0) -> np.ndarray:
    """Spheres covering a mesh within `tolerance` (see the module docstring).

    Args:
        mesh: a ``trimesh.Trimesh`` (or anything with ``vertices`` and ``faces``), in metres.
        tolerance: metres; coverage and tightness bound (> 0).
        seed: seed of the surface sampling.
    Returns:
        (K, 4) float64 rows [x, y, z, r] in the mesh frame.
    Raises:
        ValueError: non-positive tolerance or an empty mesh.
    """
    trimesh = _trimesh()
    tol = float(tolerance)
    if not tol > 0 or not np.isfinite(tol):
        raise ValueError(f"tolerance: expected a positive length in metres, got {tolerance}")
    if not isinstance(mesh, trimesh.Trimesh):
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    if len(mesh.faces) == 0:
        raise ValueError("mesh has no faces")
    if not mesh.is_watertight:
        mesh = mesh.convex_hull
    verts = np.asarray(mesh.vertices, np.float64)
    lo, hi = verts.min(0), verts.max(0)
    # Surface points to cover: the vertices and an even sampling at spacing <= tol.
    area = float(mesh.area)
    n_samples = int(min(_MAX_SAMPLES, max(100, 4.0 * area / tol**2)))
    samples, _ = trimesh.sample.sample_surface(mesh, n_samples, seed=seed)
    targets = np.concatenate([verts, np.asarray(samples, np.float64)])
    # Candidate centres: interior grid points (radius depth + tol) and the vertices (radius tol).
    pitch = max(tol, float((hi - lo).max()) / _MAX_GRID)
    axes = [np.arange(lo[d] + 0.5 * pitch, hi[d], pitch) for d in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inner = grid[mesh.contains(grid)] if len(grid) else grid
    centres = np.concatenate([inner, verts])
    radii = np.concatenate([_depth(mesh, inner) + tol if len(inner) else np.zeros(0),
                            np.full(len(verts), tol)])
    # Greedy set cover; coverage tested with a small relative slack for rounding.
    d2 = np.sum((centres[:, None, :] - targets[None, :, :]) ** 2, axis=-1)
    covers = (d2 <= (radii[:, None] * (1.0 - 1e-9)) ** 2).astype(np.float32)
    uncovered = np.ones(len(targets), bool)
    chosen = []
    while uncovered.any():
        gain = covers @ uncovered.astype(np.float32)
        best = int(np.argmax(gain))
        if gain[best] == 0:  # cannot happen (every vertex covers itself); guard anyway
            raise RuntimeError("sphere cover failed")
        chosen.append(best)
        uncovered &= covers[best] == 0
    return np.concatenate([centres[chosen], radii[chosen, None]], axis=1)


def mesh_file_spheres(path, tolerance: float, *, scale=(1.0, 1.0, 1.0),
                      cache: bool = True) -> np.ndarray:
    """`mesh_spheres` of a mesh file (scaled per axis), cached by file hash.

    Args:
        path: a mesh file trimesh reads (STL, OBJ, DAE, ...).
        tolerance: metres (see `mesh_spheres`).
        scale: per-axis scale applied to the vertices first (URDF ``<mesh scale>``).
        cache: read and write the on-disk cache (`cache_dir`).
    Returns:
        (K, 4) rows [x, y, z, r] in the mesh frame.
    """
    trimesh = _trimesh()
    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file {str(path)!r} does not exist")
    scale = np.broadcast_to(np.asarray(scale, np.float64), (3,))
    digest = hashlib.sha256(path.read_bytes())
    digest.update(json.dumps([_VERSION, float(tolerance), scale.tolist()]).encode())
    entry = cache_dir() / f"{digest.hexdigest()}.json"
    if cache and entry.is_file():
        try:
            return np.asarray(json.loads(entry.read_text())["spheres"], np.float64).reshape(-1, 4)
        except (ValueError, KeyError):
            pass  # a damaged entry is recomputed
    mesh = trimesh.load(str(path), force="mesh")
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices) * scale, np.asarray(mesh.faces))
    spheres = mesh_spheres(mesh, tolerance)
    if cache:
        try:
            entry.parent.mkdir(parents=True, exist_ok=True)
            tmp = entry.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"file": str(path), "tolerance": float(tolerance),
                                       "scale": scale.tolist(), "spheres": spheres.tolist()}))
            tmp.replace(entry)
        except OSError:
            pass  # a read-only cache is not an error
    return spheres


def load_sphere_file(path) -> dict[str, np.ndarray]:
    """Spheres per link from a JSON or YAML file: ``{link: [[x, y, z, r], ...]}``.

    A top-level ``collision_spheres`` key (cuRobo's robot configuration layout) is entered
    if present. Coordinates are metres in the link frame.

    Raises:
        ValueError: a link whose entry is not a list of 4-number rows, or a negative radius.
    """
    path = pathlib.Path(path)
    text = path.read_text()
    if path.suffix.lower() in (".yml", ".yaml"):
        try:
            import yaml
        except ImportError as e:
            raise ImportError("reading a YAML sphere file needs PyYAML; use JSON") from e
        data = yaml.safe_load(text)
    else:
        data = json.loads(text)
    for key in ("robot_cfg", "kinematics", "collision_spheres"):
        if isinstance(data, dict) and key in data and isinstance(data[key], dict):
            data = data[key]
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping link -> list of [x, y, z, r]")
    out = {}
    for link, rows in data.items():
        if rows and isinstance(rows[0], dict):  # cuRobo: [{"center": [..], "radius": r}]
            rows = [[*row["center"], row["radius"]] for row in rows]
        arr = np.asarray(rows, np.float64)
        if arr.size == 0:
            continue
        if arr.ndim != 2 or arr.shape[1] != 4 or not np.all(np.isfinite(arr)):
            raise ValueError(f"{path}: link {link!r}: expected rows [x, y, z, r], got {rows!r}")
        if np.any(arr[:, 3] < 0):
            raise ValueError(f"{path}: link {link!r}: negative sphere radius")
        out[str(link)] = arr
    return out
