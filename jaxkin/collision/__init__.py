"""Collision geometry and collision-aware kinematics.

    from jaxkin import collision
    robot = jaxkin.load_urdf("panda.urdf")
    geom = collision.from_urdf(robot, "panda.urdf")           # per-link primitives
    scene = collision.obstacles(boxes=(T_world_box, half), halfspaces=([[0, 0, 1]], [0.0]))
    collision.in_collision(robot, geom, q, scene)              # (...,) bool
    collision.collision_cost(robot, geom, q, scene, margin=0.02)  # smooth, differentiable

Floors: `distance` (signed distances of primitive pairs, no robot), `mesh` (host-side sphere
covers of meshes), `geometry` (the `Geometry` pytree and its builders), `scene` (robot
distances, costs, pair pruning), `ik` (collision terms for `jaxkin.solve_ik`).
"""

from jaxkin.collision import distance as distance
from jaxkin.collision import mesh as mesh
from jaxkin.collision.geometry import Geometry as Geometry
from jaxkin.collision.geometry import from_links as from_links
from jaxkin.collision.geometry import from_mjcf as from_mjcf
from jaxkin.collision.geometry import from_spheres as from_spheres
from jaxkin.collision.geometry import from_urdf as from_urdf
from jaxkin.collision.geometry import read_srdf as read_srdf
from jaxkin.collision.ik import collision_free as collision_free
from jaxkin.collision.ik import ik_cost as ik_cost
from jaxkin.collision.ik import solve_ik as solve_ik
from jaxkin.collision.mesh import cover_mesh as cover_mesh
from jaxkin.collision.scene import Obstacles as Obstacles
from jaxkin.collision.scene import collision_cost as collision_cost
from jaxkin.collision.scene import in_collision as in_collision
from jaxkin.collision.scene import min_distance as min_distance
from jaxkin.collision.scene import obstacles as obstacles
from jaxkin.collision.scene import penalty as penalty
from jaxkin.collision.scene import placed as placed
from jaxkin.collision.scene import prune_pairs as prune_pairs
from jaxkin.collision.scene import self_distances as self_distances
from jaxkin.collision.scene import self_pair_links as self_pair_links
from jaxkin.collision.scene import world_distances as world_distances

__all__ = [
    "distance", "mesh", "Geometry", "from_urdf", "from_mjcf", "from_spheres", "from_links",
    "read_srdf", "cover_mesh", "Obstacles", "obstacles", "placed", "self_distances",
    "self_pair_links", "world_distances", "min_distance", "in_collision", "collision_cost",
    "penalty", "prune_pairs", "ik_cost", "collision_free", "solve_ik",
]
