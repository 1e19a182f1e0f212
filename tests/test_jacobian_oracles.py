"""`jaxkin.jacobian` against Pinocchio in all three frames, and the textbook singularities.

Pinocchio oracle: ``pin.computeFrameJacobian(model, data, q, frame, ref)`` on the BODY frame
of every link, with ``ref`` = ``pin.WORLD`` (MR's space Jacobian J_s), ``pin.LOCAL`` (the body
Jacobian J_b) and ``pin.LOCAL_WORLD_ALIGNED`` (our "world_aligned"). Pinocchio's rows are
linear first (swapped by `tests.helpers.swap_halves`), and its columns are its velocity
coordinates (model.nv), which are not always the rates of our q:

* revolute, prismatic, continuous (nq = 2, nv = 1: the angle rate): one column each;
* planar (nq = 4, nv = 3): (v_x, v_y, omega_z) in the joint's moved frame, so for our
  (x, y, theta) the map is v_xy = Rot(theta)^T (xdot, ydot), omega_z = thetadot;
* free flyer (nq = 7, nv = 6): the body twist (R^T pdot, omega_b) of the moved frame; our
  coordinates are (p, rotation vector r) with R = exp([r]), so omega_b = J_r(r) rdot with the
  right Jacobian of SO(3) (written here in numpy, independent of jaxkin);
* mimic joints have no columns (Pinocchio >= 3 folds them into their source's).

So Pinocchio's Jacobian times that map C (nv x num_joints, built by joint name through
model.idx_vs) must equal ours, to 1e-9 in float64. Robots: the URDF fixtures, random trees from
`tests.urdf_gen.random_urdf` (pin_compatible), and every bundled robot exported with
`jaxkin.to_urdf`, with q mapped by joint name (`tests.test_urdf._pin_q`), and a robot with
the kinds URDF lacks (helical, universal, cylindrical, rolling) through its export. Our
Jacobians run eagerly, as test_urdf.py's FK sweeps do (no multi-second compile per tree).

Singularities (MR 5.3), asserted with `jaxkin.kinematics.manipulability` on the bundled UR5
and PUMA 560: rank drop, `is_singular`, smallest singular value ~0 next to a clear gap, finite
measures (mu2 capped at 1/eps) and force ellipsoid, and finite gradients of mu1, mu2, mu3
near each singularity. One jitted analysis per robot serves every configuration.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin.kinematics import manipulability as manip
from jaxkin.model.urdf import load_urdf, to_urdf
from tests.helpers import swap_halves
from tests.urdf_gen import random_urdf

pin = pytest.importorskip("pinocchio")
mrc = pytest.importorskip("modern_robotics")

from tests.test_urdf import FIXTURES, PIN_FIXTURES, _pin_q, random_q  # noqa: E402

PIN_FRAMES = {"space": pin.WORLD, "body": pin.LOCAL, "world_aligned": pin.LOCAL_WORLD_ALIGNED}
TOL = 1e-9  # float64
N_Q = 3  # configurations per robot

# Random trees: plain, mimic-heavy, floating root, planar joints, free and planar joints
# inside the tree (with a mimic), wide branching, fixed-joint chains, floating root + mimic.
RANDOM_CASES = [
    dict(seed=30, n_links=8),
    dict(seed=31, n_links=12, p_mimic=0.4),
    dict(seed=32, n_links=10, floating_root=True),
    dict(seed=33, n_links=10, planar=True),
    dict(seed=58, n_links=12, floating=True, planar=True),
    dict(seed=35, n_links=14, p_branch=0.7),
    dict(seed=36, n_links=15, p_fixed=0.4),
    dict(seed=37, n_links=12, p_mimic=0.3, floating_root=True),
]


# ------------------------------------------------------------------------------------------------
# Pinocchio side (numpy only)
# ------------------------------------------------------------------------------------------------


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def right_jacobian_so3(r: np.ndarray) -> np.ndarray:
    """J_r(r) = I - (1 - cos t)/t^2 [r] + (t - sin t)/t^3 [r]^2, t = |r| (series near 0)."""
    t = float(np.linalg.norm(r))
    K = _skew(r)
    if t < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    return np.eye(3) - (1 - np.cos(t)) / t**2 * K + (t - np.sin(t)) / t**3 * K @ K


def velocity_map(model, robot, q: np.ndarray) -> np.ndarray:
    """C (model.nv, num_joints) with Pinocchio's velocity v = C qdot, by joint name."""
    C = np.zeros((model.nv, robot.num_joints))
    for jid in range(1, model.njoints):
        name, short, iv = model.names[jid], model.joints[jid].shortname(), model.idx_vs[jid]
        if "Mimic" in short:
            continue  # no velocity coordinates of its own
        if "FreeFlyer" in short:
            ip = [robot.joint_index(f"{name}:{s}") for s in ("x", "y", "z")]
            ir = [robot.joint_index(f"{name}:{s}") for s in ("rx", "ry", "rz")]
            C[iv : iv + 3, ip] = Rotation.from_rotvec(q[ir]).as_matrix().T
            C[iv + 3 : iv + 6, ir] = right_jacobian_so3(q[ir])
        elif "Planar" in short:
            ixy = [robot.joint_index(f"{name}:{s}") for s in ("x", "y")]
            it = robot.joint_index(f"{name}:theta")
            c, s = np.cos(q[it]), np.sin(q[it])
            C[iv : iv + 2, ixy] = [[c, s], [-s, c]]  # Rot(theta)^T
            C[iv + 2, it] = 1.0
        else:
            assert model.nvs[jid] == 1, short
            C[iv, robot.joint_index(name)] = 1.0
    return C


def swap_rows(J: np.ndarray) -> np.ndarray:
    """(..., 6, n) Jacobian rows linear-first <-> angular-first, through `swap_halves`.

    The columns go through swap_halves as (..., n, 1, 6) vectors, so that a 6x6 Jacobian is
    not mistaken for a 6x6 matrix whose rows *and* columns would be swapped.
    """
    cols = np.swapaxes(J, -1, -2)[..., None, :]
    return np.swapaxes(swap_halves(cols)[..., 0, :], -1, -2)


def pin_jacobians(xml: str, robot, qs: np.ndarray, links) -> dict[str, np.ndarray]:
    """Pinocchio's Jacobians in our conventions: {frame: (len(qs), len(links), 6, n)}."""
    model = pin.buildModelFromXML(xml, mimic=True)
    data = model.createData()
    fids = [model.getFrameId(link, pin.BODY) for link in links]
    assert all(f < len(model.frames) for f in fids), "a link is missing in Pinocchio's model"
    out = {f: np.zeros((len(qs), len(links), 6, robot.num_joints)) for f in PIN_FRAMES}
    for k, q in enumerate(qs):
        pq, C = _pin_q(model, robot, q), velocity_map(model, robot, q)
        for i, fid in enumerate(fids):
            for frame, ref in PIN_FRAMES.items():
                out[frame][k, i] = swap_rows(
                    pin.computeFrameJacobian(model, data, pq, fid, ref) @ C
                )
    return out


def assert_matches_pinocchio(robot, xml: str, seed: int) -> None:
    """`jaxkin.jacobians` of every link in every frame, at N_Q configurations at once.

    One call per frame for all links (one compiled program per robot and frame: compiling a
    program per link dominated this file's time).
    """
    links = list(robot.link_names)
    qs = random_q(robot, np.random.default_rng(seed), n=N_Q)
    expected = pin_jacobians(xml, robot, qs, links)
    q = jnp.asarray(qs)
    for frame in PIN_FRAMES:
        got = np.asarray(jaxkin.jacobians(robot, q, links, frame))
        for i, link in enumerate(links):
            np.testing.assert_allclose(
                got[:, i],
                expected[frame][:, i],
                atol=TOL,
                rtol=TOL,
                err_msg=f"frame {frame!r}, link {link!r}",
            )


# ------------------------------------------------------------------------------------------------
# Pinocchio oracle
# ------------------------------------------------------------------------------------------------


def test_swap_rows_and_right_jacobian_helpers():
    J = np.arange(36.0).reshape(6, 6)
    np.testing.assert_array_equal(swap_rows(J), np.r_[J[3:], J[:3]])
    # omega_b = J_r(r) rdot: compare with R^T dR/dt by central differences.
    rng = np.random.default_rng(0)
    for r in (rng.normal(size=3), 1e-8 * rng.normal(size=3), np.array([0.0, 0.0, 3.0])):
        rdot, eps = rng.normal(size=3), 1e-6
        dR = (
            Rotation.from_rotvec(r + eps * rdot).as_matrix()
            - Rotation.from_rotvec(r - eps * rdot).as_matrix()
        ) / (2 * eps)
        W = Rotation.from_rotvec(r).as_matrix().T @ dR
        np.testing.assert_allclose(
            right_jacobian_so3(r) @ rdot, [W[2, 1], W[0, 2], W[1, 0]], atol=1e-8
        )


@pytest.mark.parametrize("name", PIN_FIXTURES)
def test_fixture_matches_pinocchio(name):
    robot = load_urdf(FIXTURES / name)
    assert_matches_pinocchio(robot, (FIXTURES / name).read_text(), seed=1)


@pytest.mark.parametrize("case", RANDOM_CASES, ids=lambda c: f"seed{c['seed']}")
def test_random_tree_matches_pinocchio(case):
    xml = random_urdf(**case)
    assert_matches_pinocchio(load_urdf(xml), xml, seed=case["seed"])


def test_random_cases_cover_every_joint_kind():
    robots = [load_urdf(random_urdf(**case)) for case in RANDOM_CASES]
    kinds = {j.kind for r in robots for j in r.joints}
    assert kinds >= {"revolute", "continuous", "prismatic", "fixed", "free", "planar"}
    assert any(j.mimic >= 0 for r in robots for j in r.joints)
    inner_free = [j for r in robots for j in r.joints if j.kind == "free" and j.parent != 0]
    assert inner_free  # a free joint below the root link (not only a floating base)
    assert max(sum(p == i for p in r.link_parent) for r in robots for i in range(r.num_links)) > 2


@pytest.mark.parametrize("name", jaxkin.robots.list_robots())
def test_bundled_robot_matches_pinocchio(name):
    """The robot itself against Pinocchio on its exported URDF (links and q by name)."""
    robot = jaxkin.robots.get(name, dtype=jnp.float64)
    assert_matches_pinocchio(robot, to_urdf(robot), seed=2)


def _pose(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-0.5, 0.5, size=3)
    return T


def test_kinds_beyond_urdf_match_pinocchio_through_export():
    """Helical, universal, cylindrical and rolling joints (with offsets, post-transforms and a
    mimic): `to_urdf` writes them as revolute/prismatic joints and mimics, whose Pinocchio
    Jacobian columns, by coordinate name, must be our columns of the original joints."""
    rng = np.random.default_rng(21)
    b = jaxkin.RobotBuilder("beyond_urdf", root="base")
    b.add_joint(
        "hel",
        "helical",
        "base",
        "l1",
        origin=_pose(rng),
        axis=(0.3, -0.5, 0.8),
        pitch=0.07,
        offset=0.2,
        post=_pose(rng),
        lower=-3,
        upper=3,
    )
    b.add_joint("uni", "universal", "l1", "l2", origin=_pose(rng), axis=(0, 0, 1), axis2=(0, 1, 0))
    b.add_joint("cyl", "cylindrical", "l2", "l3", origin=_pose(rng), axis=(1, 1, 0))
    b.add_joint("roll", "rolling", "l3", "l4", origin=_pose(rng), radius=(0.3, 0.1))
    b.add_joint(
        "rev",
        "revolute",
        "l4",
        "l5",
        origin=_pose(rng),
        axis=(0, 1, 0),
        offset=0.5,
        post=_pose(rng),
        lower=-2,
        upper=2,
    )
    b.add_joint(
        "mim", "revolute", "l2", "l6", origin=_pose(rng), axis=(1, 0, 0), mimic=("hel", -0.5, 0.1)
    )
    robot = b.build(jnp.float64)
    assert {j.kind for j in robot.joints} >= {"helical", "universal", "cylindrical", "rolling"}
    assert_matches_pinocchio(robot, to_urdf(robot), seed=4)


# ------------------------------------------------------------------------------------------------
# Textbook singularities (MR 5.3) via jaxkin.kinematics.manipulability
# ------------------------------------------------------------------------------------------------

SING_TOL = 1e-9  # absolute, on singular values of O(1) Jacobians
W1, W2, L1, L2, H1, H2 = 0.109, 0.082, 0.425, 0.392, 0.089, 0.095  # UR5 (MR Example 4.5)
PUMA_A3, PUMA_D4 = 0.0203, 0.4318  # PUMA 560 (Corke's standard DH)


@functools.cache
def analysis(name: str):
    """One jitted analysis of the end-effector space Jacobian per bundled robot."""
    robot = jaxkin.robots.get(name, dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot)

    def mus(q):  # (mu1, mu2, mu3) of the full Jacobian, then of its linear part
        J = jaxkin.jacobian(robot, q, link, "space")
        return jnp.stack([*manip.measures(J, "full"), *manip.measures(J, "linear")])

    @jax.jit
    def analyse(q):
        J = jaxkin.jacobian(robot, q, link, "space")
        _, s, Vt, mask = manip.singular_directions(J, tol=SING_TOL)
        return {
            "J": J,
            "s": s,
            "Vt": Vt,
            "mask": mask,
            "rank": manip.rank(J, tol=SING_TOL),
            "rank_body": manip.rank(jaxkin.jacobian(robot, q, link, "body"), tol=SING_TOL),
            "singular": manip.is_singular(J, tol=SING_TOL),
            "mus": mus(q),
            "grad_mus": jax.jacrev(mus)(q),
            "force_lengths": manip.ellipsoid(J, "full", "force").lengths,
        }

    return lambda q: jax.tree_util.tree_map(np.asarray, analyse(jnp.asarray(q, jnp.float64)))


def assert_singular(out: dict) -> None:
    s = out["s"]
    assert s[-1] < 1e-12 and s[-2] > 1e-3, s  # one singular value drops, the rest stay
    assert out["rank"] == 5 and out["rank_body"] == 5 and out["singular"]
    assert out["mask"].sum() == 1
    mus = out["mus"]
    assert np.all(np.isfinite(mus)) and np.all(np.isfinite(out["force_lengths"]))
    mu1, mu2, mu3 = mus[:3]
    assert mu2 > 1e12  # condition number at its cap, 1/eps
    np.testing.assert_allclose(mu1, np.sqrt(mu2), rtol=1e-12)
    # No volume. mu3 = sqrt(det(J J^T)) carries the rounding of det(J J^T) (~eps times the
    # product of the other eigenvalues) through a square root: ~1e-9, not the ~1e-17 of
    # prod(s).
    assert mu3 < 1e-7


def assert_regular(out: dict) -> None:
    assert out["rank"] == 6 and not out["singular"] and out["s"][-1] > 1e-3, out["s"]
    assert out["mus"][2] > 1e-4 and out["mus"][1] < 1e6


# MR Example 4.5's screw axes (columns), as in the book's table.
UR5_SLIST = np.array(
    [
        [0, 0, 1, 0, 0, 0],
        [0, 1, 0, -H1, 0, 0],
        [0, 1, 0, -H1, 0, L1],
        [0, 1, 0, -H1, 0, L1 + L2],
        [0, 0, -1, -W1, L1 + L2, 0],
        [0, 1, 0, H2 - H1, 0, L1 + L2],
    ]
).T


def ur5_wrist_point(q: np.ndarray) -> np.ndarray:
    """Where the axes of joints 5 and 6 meet, from the book's screws (modern_robotics)."""
    P = np.eye(4)
    P[:3, 3] = (L1 + L2, W1, H1 - H2)  # on both axes at the home configuration
    return mrc.FKinSpace(P, UR5_SLIST[:, :4], q[:4])[:3, 3]  # joints 5, 6 do not move it


def ur5_shoulder_config(rng) -> np.ndarray:
    """A UR5 shoulder singularity, found on the 1-D family of q2 (others fixed, random).

    The UR5's shoulder offset W1 keeps the wrist point at least W1 from axis 1 (its
    coordinate along the joint 2 axis is always W1), so the wrist centre cannot reach the
    axis of joint 1 itself; the singular configurations are those where it comes closest:
    the wrist point in the plane that contains axis 1 and is parallel to axes 2-4, i.e.
    its coordinate along (cos q1, sin q1, 0) is zero. Roots by sign change + Brent.
    """
    q = rng.uniform(-np.pi, np.pi, 6)
    q[2], q[4] = rng.choice([-1, 1]) * rng.uniform(0.5, 2.5), rng.uniform(0.5, 2.5)

    def radial(t):
        qq = q.copy()
        qq[1] = t
        return ur5_wrist_point(qq) @ np.array([np.cos(q[0]), np.sin(q[0]), 0.0])

    grid = np.linspace(-np.pi, np.pi, 181)
    values = np.array([radial(t) for t in grid])
    k = int(np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0])
    q[1] = brentq(radial, grid[k], grid[k + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return q


def singular_cases() -> dict[str, tuple[str, np.ndarray, int]]:
    """{case: (robot, singular q, coordinate whose change leaves the singularity)}."""
    rng = np.random.default_rng(53)
    ur5_q = rng.uniform(-np.pi, np.pi, (2, 6))
    ur5_q[:, 2] = np.clip(ur5_q[:, 2], 0.5, None)
    ur5_q[:, 4] = np.clip(ur5_q[:, 4], 0.5, None)
    puma_q = rng.uniform(-1.0, 1.0, (2, 6))
    puma_q[:, 2] += 0.5  # keep away from the elbow singularities (theta3 ~ -1.52, 1.62)
    puma_q[:, 4] = np.clip(puma_q[:, 4], 0.4, None)
    wrist_ur5, elbow_ur5 = ur5_q[0].copy(), ur5_q[1].copy()
    wrist_ur5[4], elbow_ur5[2] = 0.0, 0.0
    wrist_puma = puma_q[0].copy()
    wrist_puma[4] = 0.0
    stretched, folded = puma_q[1].copy(), puma_q[1].copy()
    stretched[2] = np.arctan2(-PUMA_D4, PUMA_A3)
    folded[2] = np.arctan2(PUMA_D4, -PUMA_A3)
    return {
        "ur5_wrist": ("ur5", wrist_ur5, 4),
        "ur5_elbow": ("ur5", elbow_ur5, 2),
        "ur5_shoulder": ("ur5", ur5_shoulder_config(rng), 1),
        "puma560_wrist": ("puma560", wrist_puma, 4),
        "puma560_elbow_stretched": ("puma560", stretched, 2),
        "puma560_elbow_folded": ("puma560", folded, 2),
    }


SINGULAR = singular_cases()


@pytest.mark.parametrize("case", sorted(SINGULAR))
def test_textbook_singularity(case):
    name, q, k = SINGULAR[case]
    out = analysis(name)(q)
    assert_singular(out)
    q_off = q.copy()
    q_off[k] += 0.3
    assert_regular(analysis(name)(q_off))


def test_ur5_wrist_singularity_any_other_angles():
    """theta5 = 0 aligns joint 6's axis with joint 4's (parallel, offset by H2), so joints
    2, 3, 4, 6 are four parallel revolute axes: rank 5 whatever the other angles."""
    rng = np.random.default_rng(54)
    for q in rng.uniform(-np.pi, np.pi, (3, 6)):
        q[4] = 0.0
        out = analysis("ur5")(q)
        assert out["rank"] == 5 and out["singular"]
        np.testing.assert_allclose(out["J"][:3, 3], out["J"][:3, 5], atol=1e-12)
        for j in (1, 2):
            np.testing.assert_allclose(out["J"][:3, j], out["J"][:3, 3], atol=1e-12)


def test_ur5_shoulder_singularity_geometry():
    _, q, _ = SINGULAR["ur5_shoulder"]
    p = ur5_wrist_point(q)
    # As close to axis 1 as the shoulder offset allows.
    np.testing.assert_allclose(np.hypot(p[0], p[1]), W1, atol=1e-12)
    # Joint 1's rotation moves the wrist point along the only remaining direction: the
    # end-effector twist of joint 1 lies in the span of the others (rank 5, checked above).
    out = analysis("ur5")(q)
    assert out["rank"] == 5
    J = out["J"]
    coef, *_ = np.linalg.lstsq(J[:, 1:], J[:, 0], rcond=None)
    np.testing.assert_allclose(J[:, 1:] @ coef, J[:, 0], atol=1e-9)


def test_puma560_wrist_alignment():
    """theta5 = 0: axes 4 and 6 coincide; turning them oppositely does not move the tool."""
    _, q, _ = SINGULAR["puma560_wrist"]
    out = analysis("puma560")(q)
    np.testing.assert_allclose(out["J"][:, 3], out["J"][:, 5], atol=1e-12)
    null = out["Vt"][out["mask"]][0]
    np.testing.assert_allclose(np.abs(null), [0, 0, 0, 2**-0.5, 0, 2**-0.5], atol=1e-9)
    assert null[3] * null[5] < 0


def test_puma560_elbow_wrist_centre_on_the_line_of_axes_2_and_3():
    """Elbow singularity: the wrist centre, axis 2 and axis 3 are collinear in the arm plane
    (a3 sin(theta3) + d4 cos(theta3) = 0), stretched out or folded back."""
    robot = jaxkin.robots.puma560(dtype=jnp.float64)
    for case in ("puma560_elbow_stretched", "puma560_elbow_folded"):
        _, q, _ = SINGULAR[case]
        np.testing.assert_allclose(PUMA_A3 * np.sin(q[2]) + PUMA_D4 * np.cos(q[2]), 0.0, atol=1e-15)
        T1, T2, T4 = np.asarray(
            jaxkin.link_poses(robot, jnp.asarray(q), ["link1", "link2", "link4"])
        )
        z = T1[:3, 2]  # axes 2 and 3 are parallel to z1
        d23, d3w = T2[:3, 3] - T1[:3, 3], T4[:3, 3] - T2[:3, 3]
        np.testing.assert_allclose(np.cross(d23, d3w) @ z, 0.0, atol=1e-12)


@pytest.mark.parametrize("case", sorted(SINGULAR))
def test_measure_gradients_finite_near_singularity(case):
    name, q, k = SINGULAR[case]
    q_near = q.copy()
    q_near[k] += 1e-4
    out = analysis(name)(q_near)
    assert not out["singular"] and out["s"][-1] < 1e-2
    g = out["grad_mus"]  # (6 measures, 6 joints): full mu1, mu2, mu3, linear mu1, mu2, mu3
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(out["mus"]))
    assert np.abs(g[2]).max() > 0  # the volume responds
    # A small step up the gradient of mu3 moves away from the singularity.
    step = 1e-4 * g[2] / np.linalg.norm(g[2])
    assert analysis(name)(q_near + step)["mus"][2] > out["mus"][2]
    # At the singularity itself mu3's gradient stays finite (manipulability's docstring).
    assert np.all(np.isfinite(analysis(name)(q)["grad_mus"][2]))
