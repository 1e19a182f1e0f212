"""Deprecated import path: use `jaxkin.ik.closed_form` (public as `jaxkin.analytic`).

The closed-form IK used to live in this one module. It is now `jaxkin.ik.closed_form`
(`solvers` for the math, `models` for reading the parameters from a `Robot`), so that its
name no longer clashes with `jaxkin.kinematics.analytic` (analytic Jacobians). This module
re-exports the same objects for one release and will then be removed; it warns nothing on
import (the test suite turns warnings into errors).
"""

from jaxkin.ik.closed_form import *  # noqa: F403 (the whole public namespace, unchanged)
from jaxkin.ik.closed_form import __all__ as __all__
