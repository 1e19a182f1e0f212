"""First-order pose covariance (jaxkin.uncertainty) against Monte Carlo with 10^5 samples."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin import calibration, uncertainty
from jaxkin.kinematics.parameters import measurement_pose
from jaxkin.lie import se3

UR5 = jaxkin.robots.ur5(dtype=jnp.float64)
Q0 = jnp.asarray([0.3, -1.1, 1.4, -0.6, 1.2, 0.4])
SIG_Q = np.array([1.0, 1.5, 1.0, 2.0, 2.0, 3.0]) * 1e-3  # rad
N = 100_000
_pose = jax.jit(lambda q: jaxkin.link_pose(UR5, q, "ee"))


def _whitened_check(xi, cov):
    """Sample covariance of xi whitened by the predicted one ~ I; mean chi-square ~ 6 (1%)."""
    L = np.linalg.cholesky(cov)
    w = np.linalg.solve(L, np.asarray(xi).T).T
    S = np.cov(w, rowvar=False)
    assert np.abs(S - np.eye(6)).max() < 0.03, S
    chi2 = np.mean(np.sum(w * w, axis=-1))
    assert abs(chi2 - 6.0) < 0.06, chi2  # std of the mean ~0.011


@pytest.mark.slow
def test_joint_and_parameter_covariance_matches_monte_carlo_body_frame():
    params = calibration.parameter_map(UR5)  # q offsets and every placement
    sig_x = np.where(np.asarray(params.units) == "m", 2e-4, 3e-4)
    cov = uncertainty.pose_covariance(UR5, Q0, "ee", joint_cov=SIG_Q**2, params=params,
                                      param_cov=np.diag(sig_x**2), frame="body")
    assert cov.shape == (6, 6)
    k1, k2 = jax.random.split(jax.random.PRNGKey(0))
    dq = SIG_Q * jax.random.normal(k1, (10, N // 10, 6), jnp.float64)
    dx = sig_x * jax.random.normal(k2, (10, N // 10, params.size), jnp.float64)
    T0 = _pose(Q0)

    @jax.jit
    def chunk(args):
        dq_, dx_ = args
        T = jax.vmap(lambda a, b: measurement_pose(params, UR5, b, Q0 + a, "ee"))(dq_, dx_)
        return se3.log(se3.inverse(T0) @ T)

    xi = jax.lax.map(chunk, (dq, dx)).reshape(N, 6)
    _whitened_check(xi, np.asarray(cov))


def test_space_frame_covariance_matches_monte_carlo_and_batches():
    qs = jnp.stack([Q0, Q0 + 0.5])
    cov = uncertainty.pose_covariance(UR5, qs, "ee", joint_cov=np.diag(SIG_Q**2), frame="space")
    assert cov.shape == (2, 6, 6)
    body = uncertainty.pose_covariance(UR5, qs[1], "ee", joint_cov=SIG_Q**2)
    Ad = se3.adjoint(_pose(qs[1]))
    np.testing.assert_allclose(cov[1], Ad @ body @ Ad.T, atol=1e-15)
    dq = SIG_Q * jax.random.normal(jax.random.PRNGKey(1), (N, 6), jnp.float64)
    T0 = _pose(Q0)
    # Left perturbation: T = exp(xi) T0.
    xi = jax.jit(lambda d: se3.log(_pose(Q0 + d) @ se3.inverse(T0)))(dq)
    _whitened_check(xi, np.asarray(cov[0]))


def test_pose_covariance_rejects_bad_input():
    with pytest.raises(ValueError, match="frame"):
        uncertainty.pose_covariance(UR5, Q0, "ee", joint_cov=SIG_Q**2, frame="world")
    with pytest.raises(ValueError, match="params"):
        uncertainty.pose_covariance(UR5, Q0, "ee", param_cov=np.ones(3))
    with pytest.raises(ValueError, match="joint_cov"):
        uncertainty.pose_covariance(UR5, Q0, "ee", joint_cov=np.ones(5))
