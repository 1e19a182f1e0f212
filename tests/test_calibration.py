"""Calibration API (jaxkin.calibration, jaxkin.kinematics.parameters).

Oracles: central finite differences of the measured pose for the identification Jacobian
(float64, every parameter group at a non-nominal point); the count of identifiable
parameters of a serial arm, 4R + 2P + 6 for pose and 4R + 2P + 3 for position measurements
(Everett, Driels & Mooring 1987; Hollerbach & Wampler 1996); chi-square statistics of the
recovered parameters and of the final cost under known noise (scipy.stats); the geometric
fact that the base and the first joint's placement are one rigid transform.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxkin
from jaxkin import calibration as cal
from jaxkin.kinematics import parameters as kp
from jaxkin.lie import se3

F64 = jnp.float64
UR5 = jaxkin.robots.ur5(dtype=F64)
T_TOOL = np.eye(4)
T_TOOL[:3, 3] = [0.03, -0.02, 0.1]  # a target off the last joint's axis
SIGMA = 5e-5  # measurement noise, rad and m


def _measure(params, robot, x, q, link, rng, measure):
    T = jax.jit(lambda x, q: kp.measurement_pose(params, robot, x, q, link,
                                                 T_link_tool=jnp.asarray(T_TOOL)))(x, q)
    if measure == "pose":
        return T @ se3.exp(jnp.asarray(SIGMA * rng.normal(size=(q.shape[0], 6))))
    return T[:, :3, 3] + SIGMA * rng.normal(size=(q.shape[0], 3))


def _check_recovery(res, x_true):
    """The identifiable part of x_true is recovered within the noise: chi-square test."""
    info = res.identifiability
    M = np.concatenate([info.identifiable_basis, info.null_space], axis=1)
    coef = np.linalg.solve(M, x_true)
    x_ref = info.identifiable_basis @ coef[: info.rank]  # x_true minus its null-space part
    e = res.x - x_ref
    chi2 = e @ np.linalg.pinv(res.covariance, rcond=1e-10, hermitian=True) @ e
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], info.rank)
    assert lo < chi2 < hi, (chi2, info.rank)
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], res.dof)
    assert lo < res.cost < hi, (res.cost, res.dof)
    # Left at nominal: x moved only within the identifiable subspace.
    z = np.linalg.lstsq(info.identifiable_basis, res.x, rcond=None)[0]
    np.testing.assert_allclose(info.identifiable_basis @ z, res.x, atol=1e-12)
    assert np.abs(np.asarray(res.x)).max() > 5e-4  # it did move


def test_parameter_jacobian_matches_finite_differences_for_every_group():
    robot = jaxkin.robots.puma560(dtype=F64)  # standard DH: has post-transforms
    link = jaxkin.robots.end_effector(robot)
    j = robot.all_joint_names
    params = kp.parameter_map(robot, q_offset=True, placement=j[1:3], post=j[2:4], dh=j[3:5],
                              base=True, tool=True)
    rng = np.random.default_rng(0)
    x = jnp.asarray(1e-2 * rng.normal(size=params.size))
    q = jnp.asarray(rng.uniform(-2, 2, (3, robot.num_joints)))
    Tb = np.asarray(se3.exp(jnp.asarray([0.1, -0.2, 0.3, 1.0, 2.0, 0.3])))
    kw = dict(T_world_base=jnp.asarray(Tb), T_link_tool=jnp.asarray(T_TOOL))
    J, Jp = jax.jit(lambda x: [kp.parameter_jacobian(params, robot, q, link, x, measure=m, **kw)
                               for m in ("pose", "position")])(x)
    h = 1e-6
    E = h * np.eye(params.size)
    poses = jax.jit(jax.vmap(lambda dx: kp.measurement_pose(params, robot, x + dx, q, link, **kw)))
    Tp, Tm, T0 = poses(jnp.asarray(E)), poses(jnp.asarray(-E)), poses(jnp.zeros((1, params.size)))
    fd = (se3.log(se3.inverse(T0) @ Tp) - se3.log(se3.inverse(T0) @ Tm)) / (2 * h)  # (P, N, 6)
    np.testing.assert_allclose(J, np.moveaxis(np.asarray(fd), 0, -1), atol=1e-7)
    fd_p = (Tp[..., :3, 3] - Tm[..., :3, 3]) / (2 * h)
    np.testing.assert_allclose(Jp, np.moveaxis(np.asarray(fd_p), 0, -1), atol=1e-7)


@pytest.fixture(scope="module")
def ur5_setup():
    params = cal.parameter_map(UR5, base=True, tool=True)
    rng = np.random.default_rng(1)
    x_true = 1e-3 * rng.normal(size=params.size)  # 1 mm, 1 mrad on every parameter
    q = jnp.asarray(rng.uniform(-np.pi, np.pi, (60, 6)))
    return params, x_true, q, rng


def test_ur5_pose_calibration_recovers_identifiable_parameters(ur5_setup):
    params, x_true, q, rng = ur5_setup
    measured = _measure(params, UR5, jnp.asarray(x_true), q, "ee", rng, "pose")
    res = cal.calibrate(params, UR5, q, measured, "ee", sigma=(SIGMA, SIGMA),
                        T_link_tool=T_TOOL)
    info = res.identifiability
    assert info.rank == 4 * 6 + 6  # 4R + 2P + 6
    assert len(info.combinations) == params.size - info.rank == len(info.dependent)
    assert all(set(d.split(".")[0]) for d in info.dependent)
    assert any(c.startswith("joint1.placement.tz") and "base.tz" in c for c in info.combinations)
    # The base and joint 1's placement are one rigid transform: 6 combinations between them.
    inside = np.array([n.startswith(("base.", "joint1.placement.")) for n in params.names])
    within = len(info.combinations) - np.linalg.matrix_rank(info.null_space[~inside], tol=1e-8)
    assert within == 6
    _check_recovery(res, x_true)
    assert res.converged and set(info.observability) == set(cal.INDICES)
    calibrated = kp.measurement_pose(params, UR5, jnp.asarray(res.x), q[:5], "ee",
                                     T_link_tool=jnp.asarray(T_TOOL))
    via_robot = jnp.asarray(res.T_world_base) @ jaxkin.link_pose(res.robot, q[:5], "ee") @ (
        jnp.asarray(res.T_link_tool))
    np.testing.assert_allclose(calibrated, via_robot, atol=1e-12)


def test_pose_selection_beats_random_subsets(ur5_setup):
    params, _, q, _ = ur5_setup
    idx, values = cal.select_poses(params, UR5, q, "ee", 12, index="O1", sigma=(SIGMA, SIGMA),
                                   T_link_tool=T_TOOL)
    assert len(set(idx.tolist())) == 12 and values.shape == (12,)
    J = np.asarray(cal.identification_jacobian(params, UR5, q, "ee", sigma=(SIGMA, SIGMA),
                                               T_link_tool=T_TOOL))
    rank = cal.identifiability(J, params).rank
    chosen = cal.identifiability(J[idx], params).observability["O1"]
    rng = np.random.default_rng(2)
    for _ in range(20):
        sub = rng.choice(len(q), 12, replace=False)
        info = cal.identifiability(J[sub], params)
        assert info.rank <= rank
        assert chosen > info.observability["O1"]
    assert cal.identifiability(J[idx], params).rank == rank


def test_observability_indices_definitions():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(5, 6, 8))
    s = np.linalg.svd(J.reshape(30, 8), compute_uv=False)
    o = cal.observability_indices(J)
    np.testing.assert_allclose(o["O1"], np.prod(s) ** (1 / 8) / np.sqrt(30))
    np.testing.assert_allclose(o["O2"], 1 / np.linalg.cond(J.reshape(30, 8)))
    np.testing.assert_allclose([o["O3"], o["O4"], o["O5"]],
                               [s.min(), s.min() ** 2 / s.max(), 1 / np.sum(1 / s)])


@pytest.mark.slow
def test_panda_position_calibration_recovers_identifiable_parameters():
    robot = jaxkin.robots.panda(dtype=F64)
    link = "panda_hand_tcp"
    params = cal.parameter_map(robot, base=True, tool=True)
    rng = np.random.default_rng(4)
    x_true = 1e-3 * rng.normal(size=params.size)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    q = jnp.asarray(lo + rng.uniform(size=(80, 7)) * (hi - lo))
    measured = _measure(params, robot, jnp.asarray(x_true), q, link, rng, "position")
    res = cal.calibrate(params, robot, q, measured, link, measure="position", sigma=SIGMA,
                        T_link_tool=T_TOOL)
    assert res.identifiability.rank == 4 * 7 + 3  # 4R + 2P + 3
    assert any("tool.rx" in c for c in res.identifiability.combinations)
    _check_recovery(res, x_true)


def test_parameter_map_rejects_bad_selections():
    with pytest.raises(KeyError, match="closest"):
        cal.parameter_map(UR5, placement=["joint_9"])
    with pytest.raises(ValueError, match="q_offset"):
        cal.parameter_map(UR5, q_offset=["ee_joint"])
    with pytest.raises(ValueError, match="no parameters"):
        cal.parameter_map(UR5, q_offset=False, placement=False)
    params = cal.parameter_map(UR5)
    with pytest.raises(ValueError, match="x: expected"):
        kp.measurement_pose(params, UR5, jnp.zeros(3), jnp.zeros(6), "ee")
