"""The public names of `jaxkin`, one import line each.

Type checkers read this stub; at run time `jaxkin/__init__.py` reads the same lines and imports
each name on first use, so that `import jaxkin` (and the `jaxkin` command's `--help`) does not
import JAX. Add a public name here, and nowhere else.
"""

from jaxkin import calibration as calibration
from jaxkin import collision as collision
from jaxkin import distributed as distributed
from jaxkin import plot as plot
from jaxkin import robots as robots
from jaxkin import viewer as viewer
from jaxkin import workspace as workspace
from jaxkin.cache import enable_compilation_cache as enable_compilation_cache
from jaxkin.distributed import batch_mesh as batch_mesh
from jaxkin.distributed import shard_batch as shard_batch
from jaxkin.ik import closed_form as analytic  # noqa: F401 (public name `jaxkin.analytic`)
from jaxkin.ik.closed_form import analytic_ik as analytic_ik
from jaxkin.ik.solve import IKResult as IKResult
from jaxkin.ik.solve import solve_ik as solve_ik
from jaxkin.ik.solve import solve_ik_path as solve_ik_path
from jaxkin.kinematics import constraints as constraints
from jaxkin.kinematics import manipulability as manipulability
from jaxkin.kinematics import parallel as parallel
from jaxkin.kinematics import uncertainty as uncertainty
from jaxkin.kinematics import velocity as velocity
from jaxkin.kinematics.analytic import analytic_jacobian as analytic_jacobian
from jaxkin.kinematics.fk import forward_kinematics as forward_kinematics
from jaxkin.kinematics.fk import link_pose as link_pose
from jaxkin.kinematics.fk import link_poses as link_poses
from jaxkin.kinematics.hessian import hessian as hessian
from jaxkin.kinematics.hessian import jacobian_dot as jacobian_dot
from jaxkin.kinematics.hessian import link_acceleration as link_acceleration
from jaxkin.kinematics.hessian import manipulability_gradient as manipulability_gradient
from jaxkin.kinematics.jacobian import jacobian as jacobian
from jaxkin.kinematics.jacobian import jacobian_autodiff as jacobian_autodiff
from jaxkin.kinematics.jacobian import jacobians as jacobians
from jaxkin.kinematics.jacobian import point_jacobian as point_jacobian
from jaxkin.lie import rotations as rotations
from jaxkin.lie import screws as screws
from jaxkin.lie import se2 as se2
from jaxkin.lie import se3 as se3
from jaxkin.lie import so2 as so2
from jaxkin.lie import so3 as so3
from jaxkin.model import cspace as cspace
from jaxkin.model.dh import from_dh as from_dh
from jaxkin.model.mjcf import from_qpos as from_qpos
from jaxkin.model.mjcf import load_mjcf as load_mjcf
from jaxkin.model.mjcf import to_qpos as to_qpos
from jaxkin.model.mobility import grubler as grubler
from jaxkin.model.poe import from_poe as from_poe
from jaxkin.model.poe import to_poe as to_poe
from jaxkin.model.robot import Robot as Robot
from jaxkin.model.robot import RobotBuilder as RobotBuilder
from jaxkin.model.stack import stack as stack
from jaxkin.model.stack import unstack as unstack
from jaxkin.model.urdf import load_urdf as load_urdf
from jaxkin.model.urdf import to_urdf as to_urdf

__version__: str
__all__: list[str]
