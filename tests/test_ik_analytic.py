"""Closed-form IK (`jaxkin.ik.closed_form` = `jaxkin.analytic`): every valid solution must
reproduce its target.

Oracles: jaxkin FK of the bundled robots (built from DH / PoE tables, independent of the
solvers' geometry), an OPW robot built with `RobotBuilder` straight from the paper's zero-pose
description, `modern_robotics.FKinSpace` with the UR5 screw table of MR Example 4.5 written
out here, Pinocchio on the PUMA's exported URDF, scipy's ZYZ Euler angles for the wrist.

Compile time dominates, so every jitted solver is cached at module level per (robot, dtype,
limits) and every batch is padded to the same size B: each compiles once.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.ik import closed_form as A

N = 24  # random targets per robot
B = N + 2  # every batch is padded to this size
ROBOTS = ("ur5", "puma560", "stanford_arm")
REVOLUTE = {
    "ur5": (True,) * 6,
    "puma560": (True,) * 6,
    "stanford_arm": (True, True, False, True, True, True),
}


@functools.cache
def _robot(name: str, dtype=jnp.float64):
    return jaxkin.robots.get(name, dtype=dtype)


@functools.cache
def _ik(name: str, dtype=jnp.float64, within_limits: bool = True):
    robot = _robot(name, dtype)
    return jax.jit(lambda T: A.analytic_ik(robot, T, within_limits=within_limits))


@functools.cache
def _fk(name: str):
    robot = _robot(name)
    link = jaxkin.robots.end_effector(robot)
    return jax.jit(lambda q: jaxkin.link_pose(robot, q, link))


def _pad(x, n: int = B):
    """Pad a batch (leading axis) to n rows with copies of its first row."""
    x = np.asarray(x)
    return np.concatenate([x, np.repeat(x[:1], n - len(x), axis=0)]) if len(x) < n else x


def _random_q(name: str, n: int, seed: int = 0) -> np.ndarray:
    robot = _robot(name)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    margin = 0.02 * (hi - lo)  # keep the generating q off the limits
    return np.random.default_rng(seed).uniform(lo + margin, hi - margin, size=(n, 6))


def _pose_errors(T_sol, T_target):
    """(position, rotation) max-abs errors of solution poses (..., k, 4, 4) vs targets."""
    T_sol = np.asarray(T_sol, np.float64)
    T_target = np.asarray(T_target, np.float64)[..., None, :, :]
    pos = np.max(np.abs(T_sol[..., :3, 3] - T_target[..., :3, 3]), axis=-1)
    rot = np.max(np.abs(T_sol[..., :3, :3] - T_target[..., :3, :3]), axis=(-1, -2))
    return pos, rot


def _max_valid_error(T_sol, T_target, valid) -> float:
    pos, rot = _pose_errors(T_sol, T_target)
    return float(np.max(np.where(np.asarray(valid), np.maximum(pos, rot), 0.0)))


def _angle_diff(a, b, revolute):
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return np.where(np.asarray(revolute), (d + np.pi) % (2 * np.pi) - np.pi, d)


def _contains(qs, valid, q, revolute, tol: float) -> np.ndarray:
    """Per target: is q among the valid solutions (angles compared modulo 2 pi)?"""
    d = _angle_diff(qs, np.asarray(q)[:, None], revolute)
    return np.any(np.all(np.abs(d) < tol, axis=-1) & np.asarray(valid), axis=-1)


@functools.cache
def _targets(name: str):
    """N random reachable targets, then one far out of reach and one wrist-singular one."""
    q = _random_q(name, N)
    q_sing = q[0].copy()
    q_sing[4] = 0.0  # theta5 = 0: axes 4 and 6 aligned
    T = np.asarray(_fk(name)(jnp.asarray(_pad(np.vstack([q, q_sing[None]])))))
    far = T[1].copy()
    far[:3, 3] += (10.0, -10.0, 10.0)
    return q, np.concatenate([T[:N], far[None], T[N : N + 1]])


@pytest.mark.parametrize("name", ROBOTS)
def test_bundled_robots_all_solutions_reproduce_targets(name):
    q, T = _targets(name)
    sol = _ik(name)(jnp.asarray(T))
    qs, valid = np.asarray(sol.q), np.asarray(sol.valid)
    n_sol = 4 if name == "stanford_arm" else 8
    assert qs.shape == (B, n_sol, 6) and valid.shape == (B, n_sol)
    assert sol.q.dtype == jnp.float64 and valid.dtype == bool
    assert np.all(np.isfinite(qs))
    # Every valid solution reproduces its target (position and rotation < 1e-9) ...
    assert _max_valid_error(_fk(name)(sol.q), T, valid) < 1e-9
    # ... and respects the joint limits; revolute angles are wrapped to (-pi, pi] unless a
    # 2 pi shift was needed to enter the limits.
    robot = _robot(name)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    assert np.all(~valid[..., None] | ((qs >= lo - 1e-12) & (qs <= hi + 1e-12)))
    wrapped = (qs > -np.pi) & (qs <= np.pi)
    shifted = (qs < lo + 2 * np.pi) | (qs > hi - 2 * np.pi)
    assert np.all(wrapped | shifted | ~np.asarray(REVOLUTE[name]))
    # The generating configuration is among the solutions.
    found = _contains(qs[:N], valid[:N], q, REVOLUTE[name], 1e-7)
    assert found.all(), np.flatnonzero(~found)
    # Far out of reach: nothing valid, finite numbers (checked above).
    assert not valid[N].any()
    # Wrist-singular target: a valid, finite solution reproducing it (theta4 = 0 split).
    assert valid[N + 1].any()
    if name == "stanford_arm":
        assert np.all(qs[valid][:, 2] >= 0)  # d3 >= 0 branches only


@pytest.mark.parametrize("name", ["ur5", "puma560"])
def test_generic_pose_has_eight_distinct_solutions_and_limits_mask(name):
    q0 = {"ur5": (0.4, -1.0, 1.2, -0.8, 1.0, 0.5), "puma560": (0.3, 0.6, -0.8, 0.4, 0.9, -0.5)}
    qs = np.vstack([np.asarray(q0[name])[None], _random_q(name, B - 1, seed=3)])
    T = _fk(name)(jnp.asarray(qs))
    free = _ik(name, within_limits=False)(T)
    assert np.asarray(free.valid)[0].all()  # all 8 exist
    sols = np.asarray(free.q)[0]
    gaps = np.abs(_angle_diff(sols[:, None], sols[None], (True,) * 6)).max(-1)
    assert np.all(gaps[~np.eye(8, dtype=bool)] > 1e-3)  # pairwise distinct
    assert _max_valid_error(_fk(name)(free.q), T, free.valid) < 1e-9
    # With limits: exactly the unconstrained solutions that fit (per joint, up to 2 pi).
    limited = _ik(name)(T)
    robot = _robot(name)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    qf = np.asarray(free.q)
    fits = np.zeros(qf.shape, bool)
    for shift in (0.0, 2 * np.pi, -2 * np.pi):
        fits |= (qf + shift >= lo) & (qf + shift <= hi)
    assert np.array_equal(np.asarray(limited.valid), np.asarray(free.valid) & fits.all(-1))


def test_branch_names_match_geometry():
    """PUMA_BRANCHES: wrist 'noflip' has the OPW theta5 >= 0, i.e. the PUMA's DH q5 <= 0."""
    q = _random_q("puma560", B, seed=5)
    sol = _ik("puma560", within_limits=False)(_fk("puma560")(jnp.asarray(q)))
    names = A.PUMA_BRANCHES
    assert len(names) == 8 and len(set(names)) == 8 and names[0] == "front-up-noflip"
    q5 = np.asarray(sol.q)[..., 4]
    for k, nm in enumerate(names):
        if nm.endswith("noflip"):
            assert np.all(q5[:, k] <= 1e-12)
        else:
            assert np.all(q5[:, k] >= -1e-12)
    assert len(set(A.UR_BRANCHES)) == 8 and len(set(A.STANFORD_BRANCHES)) == 4


# ---- OPW: published parameter sets against a robot built from the paper's description ----


def _opw_robot(P: A.OPWParameters):
    """The OPW arm of Brandstötter et al. (2014), Fig. 1, as a RobotBuilder chain.

    Zero pose: all links upright; joint axes z, y, y, z, y, z; the robot's q relates to the
    geometric angles by theta_i = sign_i * q_i - offset_i (axis sign_i * e, joint offset
    -offset_i * sign_i).
    """

    def tr(x=0.0, y=0.0, z=0.0):
        T = np.eye(4)
        T[:3, 3] = (x, y, z)
        return T

    axes = [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]
    origins = [tr(), tr(P.a1, P.b, P.c1), tr(z=P.c2), tr(P.a2, 0, P.c3), tr(), tr()]
    b = jaxkin.RobotBuilder("opw", root="base")
    parent = "base"
    for i in range(6):
        s = P.sign_corrections[i]
        b.add_joint(f"j{i + 1}", "revolute", parent, f"l{i + 1}", origin=origins[i],
                    axis=np.asarray(axes[i], float) * s, offset=-P.offsets[i] * s)  # fmt: skip
        parent = f"l{i + 1}"
    b.add_joint("flange", "fixed", parent, "flange", origin=tr(z=P.c4))
    return b.build(jnp.float64)


def _opw_q(params, theta) -> np.ndarray:
    """Robot q of geometric OPW angles (the convention of `OPWParameters`)."""
    return (np.asarray(theta) + np.asarray(params.offsets)) * np.asarray(params.sign_corrections)


_OPW_IK = jax.jit(A.opw_ik)


@pytest.mark.parametrize("params", [A.KUKA_KR6_R700_SIXX, A.ABB_IRB2400_10], ids=["kr6", "irb2400"])
def test_opw_published_parameters_against_builder_robot(params):
    robot = _opw_robot(params)
    fk = jax.jit(lambda q: jaxkin.link_pose(robot, q, "flange"))
    q = np.random.default_rng(7).uniform(-1.2, 1.2, size=(B, 6))
    q[0] = _opw_q(params, [0.3, 0.1, 1.2, 0.6, 0.7, 0.2])  # elbow bent: all 8 exist
    T = fk(jnp.asarray(q))
    sol = _OPW_IK(params, T)
    assert np.asarray(sol.valid)[0].all()
    assert _max_valid_error(fk(sol.q), T, sol.valid) < 1e-9
    assert _contains(sol.q, sol.valid, q, (True,) * 6, 1e-7).all()


def test_puma_ik_is_the_opw_special_case():
    """puma_ik from the PUMA 560 table as published (Corke), on the bundled DH model."""
    P = A.PumaParameters(d1=0.0, a1=0.0, a2=0.4318, a3=0.0203, d3=0.15005, d4=0.4318, d6=0.0)
    q = _random_q("puma560", B, seed=11)
    T = _fk("puma560")(jnp.asarray(q))
    sol = jax.jit(A.puma_ik)(P, T)
    assert _max_valid_error(_fk("puma560")(sol.q), T, sol.valid) < 1e-9
    assert _contains(sol.q, sol.valid, q, (True,) * 6, 1e-7).all()


# ---- float32, batch shapes, bad input, gradients --------------------------------------------


@pytest.mark.parametrize("name", ["ur5", "puma560"])
def test_float32(name):
    q = _random_q(name, B, seed=1)
    T = np.asarray(_fk(name)(jnp.asarray(q)))
    sol = _ik(name, jnp.float32)(jnp.asarray(T, jnp.float32))
    assert sol.q.dtype == jnp.float32
    qs = np.asarray(sol.q)
    assert np.all(np.isfinite(qs))
    assert _max_valid_error(_fk(name)(jnp.asarray(qs, jnp.float64)), T, sol.valid) < 1e-4
    assert _contains(qs, sol.valid, q, (True,) * 6, 1e-4).all()


def from_ur_dh(P: A.URParameters):
    """A UR5 straight from Universal Robots' published DH table (standard DH)."""
    return jaxkin.from_dh(
        a=(0.0, P.a2, P.a3, 0.0, 0.0, 0.0),
        alpha=(np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0),
        d=(P.d1, 0.0, 0.0, P.d4, P.d5, P.d6),
        dtype=jnp.float64,
    )


def test_batch_shapes_and_vmap():
    P = A.UR5_PARAMETERS
    ur = from_ur_dh(P)
    q = _random_q("ur5", 6, seed=2)
    T = jax.jit(lambda q: jaxkin.link_pose(ur, q, "link6"))(jnp.asarray(q))
    T = np.asarray(T).reshape(2, 3, 4, 4)
    solve = jax.jit(lambda T: A.ur_ik(P, T))
    ref = solve(T)
    assert ref.q.shape == (2, 3, 8, 6) and ref.valid.shape == (2, 3, 8)
    # vmap traces the solver on a single (4, 4) target (batch shape ()); 1-D batches are
    # the other tests' (B,) shape.
    row = jax.jit(jax.vmap(lambda t: A.ur_ik(P, t)))(T[1])
    assert row.q.shape == (3, 8, 6)
    np.testing.assert_allclose(row.q, ref.q[1], atol=1e-12)
    np.testing.assert_array_equal(row.valid, ref.valid[1])
    # Targets from UR's own DH table are solved by the generic `ur_ik` with UR's numbers.
    qs, valid = np.asarray(ref.q).reshape(6, 8, 6), np.asarray(ref.valid).reshape(6, 8)
    assert _contains(qs, valid, q, (True,) * 6, 1e-7).all()


def test_bad_input_raises():
    P = A.UR5_PARAMETERS
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 4\)"):
        A.ur_ik(P, jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="4, 4"):
        A.opw_ik(A.KUKA_KR6_R700_SIXX, jnp.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="float"):
        A.stanford_ik(A.StanfordParameters(0.4, 0.15, 0.26), jnp.eye(4, dtype=jnp.int32))
    with pytest.raises(ValueError, match="3, 3"):
        A.spherical_wrist(jnp.eye(3), jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="need 6"):
        A.analytic_ik(jaxkin.robots.panda(), jnp.eye(4))
    skew = jaxkin.from_dh(a=[0.1] * 6, alpha=[np.pi / 3] * 6, d=[0.05] * 6)
    with pytest.raises(ValueError, match="no closed-form solver matches"):
        A.analytic_ik(skew, jnp.eye(4))
    with pytest.raises(KeyError):
        A.analytic_ik(_robot("ur5"), jnp.eye(4), link="no_such_link")


def test_ur_dh_robot_maps_like_the_poe_model():
    """A UR5 from UR's DH table goes through the same screw-axis extraction as MR's PoE one."""
    model = A.analytic_model(from_ur_dh(A.UR5_PARAMETERS), "link6")
    assert model.family == "ur"
    got = sorted(np.abs([model.params.a2, model.params.a3]))
    np.testing.assert_allclose(got, [0.39225, 0.425], atol=1e-12)
    np.testing.assert_allclose(abs(model.params.d4), 0.10915, atol=1e-12)
    assert A.analytic_model(_robot("puma560")).family == "puma"
    assert A.analytic_model(_robot("stanford_arm")).family == "stanford"


def test_gradients_finite_and_match_finite_differences():
    """d q / d (target, params) through valid branches: finite everywhere, equal to FD."""
    params = A.KUKA_KR6_R700_SIXX
    robot = _opw_robot(params)
    q = _opw_q(params, [[0.3, 0.1, 1.2, 0.6, 0.7, 0.2], [-0.5, 0.4, -0.2, 1.0, 0.0, 0.4]])
    T = np.asarray(jax.jit(lambda q: jaxkin.link_pose(robot, q, "flange"))(jnp.asarray(q)))
    far = T[0].copy()
    far[:3, 3] += 5.0
    T = jnp.asarray(np.stack([T[0], T[1], far]))  # generic, wrist-singular, unreachable
    w = jnp.asarray(np.random.default_rng(4).normal(size=(8, 6)))

    def f(T, c2):
        sol = A.opw_ik(params._replace(c2=c2), T)
        return jnp.sum(jnp.where(sol.valid[..., None], jnp.sin(sol.q) * w, 0.0))

    grad = jax.jit(jax.grad(f, (0, 1)))
    g_T, g_c2 = grad(T, jnp.asarray(params.c2))
    assert np.all(np.isfinite(g_T)) and np.isfinite(g_c2) and g_c2 != 0
    fj = jax.jit(f)
    h = 1e-6
    for i in range(3):
        E = np.zeros(T.shape)
        E[0, i, 3] = h
        fd = (fj(T + E, params.c2) - fj(T - E, params.c2)) / (2 * h)
        np.testing.assert_allclose(g_T[0, i, 3], fd, rtol=1e-5, atol=1e-6)
    # d / d c2 on the generic target only (at the singular one theta4, theta6 jump with c2).
    Tg = T.at[1:].set(T[0])
    _, g_c2 = grad(Tg, jnp.asarray(params.c2))
    fd = (fj(Tg, params.c2 + h) - fj(Tg, params.c2 - h)) / (2 * h)
    np.testing.assert_allclose(g_c2, fd, rtol=1e-5, atol=1e-6)


# ---- the spherical wrist on its own ----------------------------------------------------------


def test_spherical_wrist_both_branches_and_singular_split():
    Rot = pytest.importorskip("scipy.spatial.transform").Rotation
    R03 = Rot.random(5, random_state=9).as_matrix()
    R06 = Rot.random(5, random_state=10).as_matrix()
    R06[0] = R03[0] @ Rot.from_euler("z", 0.7).as_matrix()  # singular: R_3_6 = Rz(0.7)
    ang = np.asarray(jax.jit(A.spherical_wrist)(jnp.asarray(R03), jnp.asarray(R06)))
    assert ang.shape == (5, 2, 3)
    for i in range(5):
        for br in range(2):
            Rw = R03[i] @ Rot.from_euler("ZYZ", ang[i, br]).as_matrix()  # intrinsic z-y-z
            np.testing.assert_allclose(Rw, R06[i], atol=1e-12)
        assert ang[i, 0, 1] >= 0 and ang[i, 1, 1] <= 0
    np.testing.assert_allclose(ang[0, 0], [0.0, 0.0, 0.7], atol=1e-12)  # theta4 = 0 split


# ---- independent oracles -----------------------------------------------------------------


def test_ur5_against_modern_robotics_fkinspace():
    mr = pytest.importorskip("modern_robotics")
    # MR Example 4.5 (UR5), written out from the book.
    W1, W2, L1, L2, H1, H2 = 0.109, 0.082, 0.425, 0.392, 0.089, 0.095
    M = np.array([[-1, 0, 0, L1 + L2], [0, 0, 1, W1 + W2], [0, 1, 0, H1 - H2], [0, 0, 0, 1.0]])
    Slist = np.array([[0, 0, 1, 0, 0, 0], [0, 1, 0, -H1, 0, 0], [0, 1, 0, -H1, 0, L1],
                      [0, 1, 0, -H1, 0, L1 + L2], [0, 0, -1, -W1, L1 + L2, 0],
                      [0, 1, 0, H2 - H1, 0, L1 + L2]], dtype=float).T  # fmt: skip
    qs = np.random.default_rng(12).uniform(-np.pi, np.pi, size=(4, 6))
    T = np.stack([mr.FKinSpace(M, Slist, q) for q in qs])
    sol = _ik("ur5")(jnp.asarray(_pad(T)))
    for b in range(4):
        valid = np.asarray(sol.valid)[b]
        assert valid.sum() >= 1
        for q in np.asarray(sol.q)[b][valid]:
            np.testing.assert_allclose(mr.FKinSpace(M, Slist, q), T[b], atol=1e-9)


def test_puma560_against_pinocchio():
    pin = pytest.importorskip("pinocchio")
    robot = _robot("puma560")
    model = pin.buildModelFromXML(jaxkin.to_urdf(robot))
    data = model.createData()
    fid = model.getFrameId("link6")
    q, T = _targets("puma560")
    sol = _ik("puma560")(jnp.asarray(T))
    for b in range(4):
        for qs in np.asarray(sol.q)[b][np.asarray(sol.valid)[b]]:
            pin.framesForwardKinematics(model, data, qs)
            np.testing.assert_allclose(data.oMf[fid].homogeneous, T[b], atol=1e-9)


def test_deprecated_module_path_reexports_the_same_objects():
    """`jaxkin.ik.analytic` (the old path, kept for one release) is a plain re-export."""
    import jaxkin.ik.analytic as old

    assert sorted(old.__all__) == sorted(A.__all__)
    assert all(getattr(old, name) is getattr(A, name) for name in A.__all__)
    assert jaxkin.analytic is A and jaxkin.analytic_ik is A.analytic_ik
