"""Closed-form inverse kinematics: every solution of 6-DOF arms with a known structure, and
of 7-DOF SRS arms (KUKA iiwa) for a given arm angle.

Public as `jaxkin.analytic` (and `jaxkin.analytic_ik`). Three modules: `solvers` (the math of
each 6-DOF structure on its parameters), `models` (reading those parameters from a
`Robot`), `polish` (LM on the robot itself, for robots near a structure) and `srs` (the
7-DOF SRS arm, its parameters and its robot mapping). The
old path `jaxkin.ik.analytic` re-exports these names for one release (deprecated).

Each solver maps targets T_base_tool (..., 4, 4) to all its closed-form solutions at once:

* `q`: (..., n_solutions, 6) joint values ((..., 8, 7) for `srs_ik`, per arm angle), revolute
  angles wrapped to (-pi, pi] (then moved by +-2 pi into the joint limits where only that
  representative satisfies them);
* `valid`: (..., n_solutions) bool: the branch exists (the target is reachable on it) and,
  when limits are given, lies within them.

Invalid branches still hold finite numbers (clipped square roots and arccosines, double
`where` guards), so a batch never carries NaN and gradients through the valid branches stay
finite. Solution slots are fixed: slot k is always the branch named ``*_BRANCHES[k]``.

============================  =====  ==========================================================
solver                        sols   structure
============================  =====  ==========================================================
`opw_ik` (`OPWParameters`)    8      ortho-parallel basis + spherical wrist (Brandstötter 2014)
`puma_ik` (`PumaParameters`)  8      PUMA-type standard DH, a special case of OPW
`stanford_ik`                 4      RRP + spherical wrist (Stanford arm), d3 >= 0
`ur_ik` (`URParameters`)      8      three parallel axes, non-spherical wrist (UR family)
`spherical_wrist`             2      the ZYZ wrist of frames 3 -> 6, reused by the others
`srs_ik` (`SRSParameters`)    8      7-DOF SRS arm at an arm angle psi (Shimizu et al. 2008);
                                     `srs_arm_angle` gives psi of a q, `srs_model` the mapping,
                                     `srs_arm_angle_intervals` the psi within joint limits
`analytic_ik(robot, ...)`     -      the bundled ur5 / puma560 / stanford_arm (or any robot
                                     with one of these structures, OPW arms included): frames,
                                     offsets and signs mapped from the model itself and
                                     checked by FK; robots near a structure are polished;
                                     iiwa14 (any SRS arm) with ``arm_angle=``
============================  =====  ==========================================================

Calibrated robots: a robot whose joint placements are millimetres off a family (every real
UR5 after calibration) is not of the family, so `analytic_model` reads the nearest nominal
family model from it (``exact=False``, ``deviation`` = its largest FK difference, at most
`NEAR_LIMIT`), and `analytic_ik` polishes each nominal branch by `POLISH_ITERATIONS`
Levenberg-Marquardt steps on the robot's own FK (`polish`), all branches of all targets in
one batch. Valid: the branch exists on the nominal model, its residual is within tolerance
(`default_tolerances`) and within limits; ``residual`` holds each solution's position (m) and
rotation (rad) error on the robot (``residual=True`` measures it on exact models too). Eager
calls run one jitted program cached per robot and options.

Decoupling (Handbook of Robotics, 2nd ed., section 1.7.1; MR section 6.1): for a spherical
wrist the wrist centre p_c = p - c4 * z_tool depends on the first three joints only, so they
follow from p_c (position IK, up to 4 solutions) and the last three from
R_3_6 = R_0_3^T R_0_6 (orientation IK, 2 solutions each).

Singular cases (documented splits, never NaN):

* wrist singular (theta5 = 0 or pi; axes 4 and 6 aligned): theta4 = 0 on the "noflip" branch
  (theta4 = pi on "flip") and theta6 takes the whole rotation about the aligned axis;
* UR wrist singular (sin theta5 = 0; axes 2, 3, 4, 6 parallel): theta6 = 0, and theta2..4
  solve the remaining planar problem;
* wrist centre on axis 1 (shoulder singular, b = 0): theta1 = 0 for the first shoulder branch;
* arm fully stretched or folded: the two elbow branches coincide (both valid).

References:
    Lynch & Park, Modern Robotics (2017), section 6.1. Siciliano & Khatib (eds.), Springer
    Handbook of Robotics, 2nd ed. (2016), ch. 1 section 1.7.1 and Tables 1.9-1.10.
    M. Brandstötter, A. Angerer, M. Hofbaur, "An analytical solution of the inverse
    kinematics problem of industrial serial manipulators with an ortho-parallel basis and a
    spherical wrist", Austrian Robotics Workshop 2014. N. Yamashita, M. Fukushima, "On the
    rate of convergence of the Levenberg-Marquardt method", Computing Suppl. 15 (2001).
    K. P. Hawkins, "Analytic inverse kinematics for the Universal Robots UR-5/UR-10 arms",
    Georgia Tech tech. report, 2013.
"""

from jaxkin.ik.closed_form.models import DEVIATION_SAMPLES as DEVIATION_SAMPLES
from jaxkin.ik.closed_form.models import NEAR_LIMIT as NEAR_LIMIT
from jaxkin.ik.closed_form.models import POLISH_ITERATIONS as POLISH_ITERATIONS
from jaxkin.ik.closed_form.models import AnalyticModel as AnalyticModel
from jaxkin.ik.closed_form.models import analytic_ik as analytic_ik
from jaxkin.ik.closed_form.models import analytic_model as analytic_model
from jaxkin.ik.closed_form.models import default_tolerances as default_tolerances
from jaxkin.ik.closed_form.solvers import ABB_IRB2400_10 as ABB_IRB2400_10
from jaxkin.ik.closed_form.solvers import KUKA_KR6_R700_SIXX as KUKA_KR6_R700_SIXX
from jaxkin.ik.closed_form.solvers import OPW_BRANCHES as OPW_BRANCHES
from jaxkin.ik.closed_form.solvers import PUMA_BRANCHES as PUMA_BRANCHES
from jaxkin.ik.closed_form.solvers import STANFORD_BRANCHES as STANFORD_BRANCHES
from jaxkin.ik.closed_form.solvers import UR5_PARAMETERS as UR5_PARAMETERS
from jaxkin.ik.closed_form.solvers import UR_BRANCHES as UR_BRANCHES
from jaxkin.ik.closed_form.solvers import AnalyticIKSolutions as AnalyticIKSolutions
from jaxkin.ik.closed_form.solvers import OPWParameters as OPWParameters
from jaxkin.ik.closed_form.solvers import PumaParameters as PumaParameters
from jaxkin.ik.closed_form.solvers import StanfordParameters as StanfordParameters
from jaxkin.ik.closed_form.solvers import URParameters as URParameters
from jaxkin.ik.closed_form.solvers import opw_ik as opw_ik
from jaxkin.ik.closed_form.solvers import puma_ik as puma_ik
from jaxkin.ik.closed_form.solvers import spherical_wrist as spherical_wrist
from jaxkin.ik.closed_form.solvers import stanford_ik as stanford_ik
from jaxkin.ik.closed_form.solvers import ur_ik as ur_ik
from jaxkin.ik.closed_form.srs import SRS_BRANCHES as SRS_BRANCHES
from jaxkin.ik.closed_form.srs import ArmAngleIntervals as ArmAngleIntervals
from jaxkin.ik.closed_form.srs import SRSModel as SRSModel
from jaxkin.ik.closed_form.srs import SRSParameters as SRSParameters
from jaxkin.ik.closed_form.srs import srs_arm_angle as srs_arm_angle
from jaxkin.ik.closed_form.srs import srs_arm_angle_intervals as srs_arm_angle_intervals
from jaxkin.ik.closed_form.srs import srs_ik as srs_ik
from jaxkin.ik.closed_form.srs import srs_model as srs_model

__all__ = [
    "ABB_IRB2400_10",
    "DEVIATION_SAMPLES",
    "KUKA_KR6_R700_SIXX",
    "NEAR_LIMIT",
    "OPW_BRANCHES",
    "POLISH_ITERATIONS",
    "PUMA_BRANCHES",
    "SRS_BRANCHES",
    "STANFORD_BRANCHES",
    "UR_BRANCHES",
    "UR5_PARAMETERS",
    "AnalyticIKSolutions",
    "ArmAngleIntervals",
    "AnalyticModel",
    "OPWParameters",
    "PumaParameters",
    "SRSModel",
    "SRSParameters",
    "StanfordParameters",
    "URParameters",
    "analytic_ik",
    "analytic_model",
    "default_tolerances",
    "opw_ik",
    "puma_ik",
    "spherical_wrist",
    "srs_arm_angle",
    "srs_arm_angle_intervals",
    "srs_ik",
    "srs_model",
    "stanford_ik",
    "ur_ik",
]
