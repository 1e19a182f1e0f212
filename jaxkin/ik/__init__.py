"""Inverse kinematics: batched numerical solvers, closed-form solvers and implicit gradients."""

from jaxkin.ik.solve import IKResult as IKResult
from jaxkin.ik.solve import solve_ik as solve_ik
from jaxkin.ik.solve import solve_ik_path as solve_ik_path


def __getattr__(name: str):
    # The closed-form solvers load on first use (0.1 s that numerical IK does not need).
    if name == "analytic_ik":
        from jaxkin.ik.closed_form import analytic_ik

        return analytic_ik
    raise AttributeError(f"module 'jaxkin.ik' has no attribute {name!r}")
