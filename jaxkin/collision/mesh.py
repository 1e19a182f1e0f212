"""Spheres covering a triangle mesh, computed once on the host (numpy, scipy, trimesh).

`cover_mesh(vertices, faces, tolerance)` returns spheres whose union contains the whole surface
of the mesh and none of which sticks out of the mesh's solid by more than `tolerance`:

1. The surface is subdivided until every edge is at most `tolerance / 4`, so every surface point
   lies within `h = tolerance / 4` of a sample (a vertex of the subdivided mesh).
2. Candidate centres are the points of a grid of pitch `tolerance / 2` inside the solid (the mesh
   itself when it is watertight, else its convex hull, which is documented as conservative),
   plus the points a quarter of the tolerance inside the surface along the vertex normals
   (thin parts). Each candidate gets the radius (distance to the nearest sample) + tolerance - h,
   so it sticks out of the solid by at most `tolerance`.
3. A greedy set cover picks the candidate covering the most uncovered samples until all are
   covered (a sample counts as covered when it lies h inside a sphere, so the surface between
   samples is covered too).

Results are cached in memory by (mesh bytes, tolerance).
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["cover_mesh", "load_mesh", "trimesh_module"]

_CACHE: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def trimesh_module():
    """The trimesh module, or an ImportError with the one-line install hint."""
    try:
        import trimesh
    except ImportError:
        raise ImportError(
            "collision meshes need trimesh: pip install 'jaxkin[collision]' (or: pip install "
            "trimesh)"
        ) from None
    return trimesh


def load_mesh(path, scale=(1.0, 1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) float64, faces (F, 3) int) of a mesh file (STL, OBJ, DAE, ...), scaled."""
    trimesh = trimesh_module()
    mesh = trimesh.load(str(path), force="mesh", process=True)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh {path}: no triangles could be read")
    return np.asarray(mesh.vertices, np.float64) * np.asarray(scale, np.float64), np.asarray(
        mesh.faces, np.int64)


def cover_mesh(vertices, faces, tolerance: float = 0.01, *, max_spheres: int = 256
               ) -> tuple[np.ndarray, np.ndarray]:
    """Spheres covering a mesh's surface within `tolerance` (see the module docstring).

    Args:
        vertices: (V, 3) mesh vertices in metres.
        faces: (F, 3) triangle vertex indices.
        tolerance: how far (metres, > 0) a sphere may stick out of the mesh's solid.
        max_spheres: refuse (ValueError) to return more spheres than this; raise the tolerance.
    Returns:
        (centres (K, 3), radii (K,)) in the mesh's frame, float64.
    """
    if not tolerance > 0:
        raise ValueError(f"tolerance: expected a positive length in metres, got {tolerance}")
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    key = hashlib.sha1(vertices.tobytes() + faces.tobytes() + repr(
        (tolerance, max_spheres)).encode()).hexdigest()
    if key not in _CACHE:
        _CACHE[key] = _cover(vertices, faces, float(tolerance), max_spheres)
    c, r = _CACHE[key]
    return c.copy(), r.copy()


def _cover(vertices, faces, tol: float, max_spheres: int):
    trimesh = trimesh_module()
    from scipy.sparse import csr_matrix
    from scipy.spatial import cKDTree

    mesh = trimesh.Trimesh(vertices, faces, process=True)
    solid = mesh if mesh.is_watertight else mesh.convex_hull
    h = tol / 4
    v, _ = trimesh.remesh.subdivide_to_size(solid.vertices, solid.faces, max_edge=h)
    samples = np.asarray(v, np.float64)
    lo, hi = solid.bounds
    pitch = tol / 2
    axes = [np.arange(lo[i] + pitch / 2, hi[i], pitch) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inner = solid.vertices - solid.vertex_normals * (tol / 4)
    cand = np.concatenate([grid, inner])
    cand = cand[solid.contains(cand)] if len(cand) else cand
    if len(cand) == 0:  # a sliver thinner than the grid: the centroid of its hull
        cand = solid.convex_hull.centroid[None]
    tree = cKDTree(samples)
    depth, _ = tree.query(cand)
    radius = depth + tol - h
    # covers[i] = samples within radius_i - h of candidate i (so the patch around them is in)
    uncovered = np.ones(len(samples), bool)
    members = tree.query_ball_point(cand, np.maximum(radius - h, 0.0))
    rows = np.repeat(np.arange(len(members)), [len(m) for m in members])
    cols = np.fromiter((j for m in members for j in m), np.int64, count=len(rows))
    cover = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(cand), len(samples)))
    chosen: list[int] = []
    while uncovered.any():
        gain = cover @ uncovered.astype(np.float64)
        best = int(np.argmax(gain))
        if gain[best] == 0:  # samples no interior sphere reaches: a sphere on each, radius h
            rest = samples[uncovered]
            chosen.extend(range(len(cand), len(cand) + len(rest)))
            cand = np.concatenate([cand, rest])
            radius = np.concatenate([radius, np.full(len(rest), h)])
            break
        chosen.append(best)
        uncovered[cover.indices[cover.indptr[best]:cover.indptr[best + 1]]] = False
        if len(chosen) > max_spheres:
            raise ValueError(
                f"cover_mesh: more than {max_spheres} spheres for tolerance {tol} m; use a "
                f"larger tolerance (the mesh spans {np.ptp(samples, 0).round(3)} m)"
            )
    return cand[chosen], radius[chosen]
