"""jaxkin: differentiable, batched robot kinematics on JAX.

Conventions used everywhere:

* twists, screw axes and wrenches are 6-vectors ordered [angular; linear] (Modern Robotics);
* unit quaternions are [w, x, y, z];
* poses are 4x4 homogeneous matrices, rotations 3x3;
* batch dimensions are any number of leading axes, broadcast like NumPy;
* the caller's float dtype is kept (float32 by default, float64 with x64 enabled).

Import the Lie-group modules as namespaces (``from jaxkin import so3, se3``): their functions
share names (``so3.exp``, ``se3.exp``).
"""

from jaxkin import collision as collision
from jaxkin import distributed as distributed
from jaxkin import plot as plot
from jaxkin import robots as robots
from jaxkin import workspace as workspace
from jaxkin.distributed import batch_mesh as batch_mesh
from jaxkin.distributed import shard_batch as shard_batch
from jaxkin.ik import analytic as analytic
from jaxkin.ik.analytic import analytic_ik as analytic_ik
from jaxkin.ik.solve import IKResult as IKResult
from jaxkin.ik.solve import solve_ik as solve_ik
from jaxkin.kinematics import constraints as constraints
from jaxkin.kinematics import manipulability as manipulability
from jaxkin.kinematics import velocity as velocity
from jaxkin.kinematics.analytic import analytic_jacobian as analytic_jacobian
from jaxkin.kinematics.fk import forward_kinematics as forward_kinematics
from jaxkin.kinematics.fk import link_pose as link_pose
from jaxkin.kinematics.fk import link_poses as link_poses
from jaxkin.kinematics.jacobian import jacobian as jacobian
from jaxkin.kinematics.jacobian import jacobian_autodiff as jacobian_autodiff
from jaxkin.kinematics.jacobian import jacobian_dot as jacobian_dot
from jaxkin.kinematics.jacobian import jacobians as jacobians
from jaxkin.kinematics.jacobian import point_jacobian as point_jacobian
from jaxkin.lie import rotations as rotations
from jaxkin.lie import screws as screws
from jaxkin.lie import se2 as se2
from jaxkin.lie import se3 as se3
from jaxkin.lie import so2 as so2
from jaxkin.lie import so3 as so3
from jaxkin.model.dh import from_dh as from_dh
from jaxkin.model.mobility import grubler as grubler
from jaxkin.model.poe import from_poe as from_poe
from jaxkin.model.poe import to_poe as to_poe
from jaxkin.model.robot import Robot as Robot
from jaxkin.model.robot import RobotBuilder as RobotBuilder
from jaxkin.model.urdf import load_urdf as load_urdf
from jaxkin.model.urdf import to_urdf as to_urdf

__version__ = "0.1.0"
