"""Collision geometry and collision-aware kinematics (see the modules for the details).

    geom = collision.from_urdf(robot, "panda.urdf", srdf="panda.srdf")  # shapes + pairs
    world = collision.Obstacles.create(spheres=..., boxes=..., halfspaces=...)
    collision.in_collision(robot, geom, q, world)          # (...) bool
    collision.collision_cost(robot, geom, q, world, margin=0.02)   # smooth, for any loss
    collision.solve_ik_collision_free(robot, geom, T, "ee", obstacles=world)

Modules: `distance` (signed distances of primitives), `geometry` (`RobotGeometry`),
`spheres` (mesh sphere covers and sphere files), `world` (`Obstacles`), `queries`
(distances, checks, costs), `pairs` (self-collision pair selection, `from_urdf`), `ik`.
"""

from jaxkin.collision import distance as distance
from jaxkin.collision.geometry import NoCollisionGeometryError as NoCollisionGeometryError
from jaxkin.collision.geometry import RobotGeometry as RobotGeometry
from jaxkin.collision.geometry import capsules_from_links as capsules_from_links
from jaxkin.collision.geometry import from_records as from_records
from jaxkin.collision.geometry import sphere_geometry as sphere_geometry
from jaxkin.collision.ik import CollisionCost as CollisionCost
from jaxkin.collision.ik import CollisionIKResult as CollisionIKResult
from jaxkin.collision.ik import solve_ik_collision_free as solve_ik_collision_free
from jaxkin.collision.pairs import SelfPairs as SelfPairs
from jaxkin.collision.pairs import from_urdf as from_urdf
from jaxkin.collision.pairs import self_collision_pairs as self_collision_pairs
from jaxkin.collision.queries import clearance as clearance
from jaxkin.collision.queries import collision_cost as collision_cost
from jaxkin.collision.queries import collision_free as collision_free
from jaxkin.collision.queries import in_collision as in_collision
from jaxkin.collision.queries import self_distances as self_distances
from jaxkin.collision.queries import smooth_penalty as smooth_penalty
from jaxkin.collision.queries import world_distances as world_distances
from jaxkin.collision.spheres import load_sphere_file as load_sphere_file
from jaxkin.collision.spheres import mesh_spheres as mesh_spheres
from jaxkin.collision.world import Obstacles as Obstacles
