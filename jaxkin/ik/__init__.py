"""Inverse kinematics: batched numerical solvers, closed-form solvers and implicit gradients."""

from jaxkin.ik.closed_form import analytic_ik as analytic_ik
from jaxkin.ik.solve import IKResult as IKResult
from jaxkin.ik.solve import solve_ik as solve_ik
from jaxkin.ik.solve import solve_ik_path as solve_ik_path
