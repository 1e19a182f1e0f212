"""jaxkin.mr.IKinBody / IKinSpace against the modern_robotics package (MR chapter 6)."""

from __future__ import annotations

import jax.numpy as jnp
import modern_robotics as mr
import numpy as np
import pytest

from jaxkin import mr as jm

# MR Example 6.1 / the IKinBody and IKinSpace docstrings (RRP arm).
BLIST = np.array([[0, 0, -1, 2, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 1, 0, 0, 0.1]]).T
SLIST = np.array([[0, 0, 1, 4, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, -1, -6, 0, -0.1]]).T
M = np.array([[-1, 0, 0, 0], [0, 1, 0, 6], [0, 0, -1, 2], [0, 0, 0, 1.0]])
T = np.array([[0, 1, 0, -5], [1, 0, 0, 4], [0, 0, -1, 1.6858], [0, 0, 0, 1.0]])
TH0 = np.array([1.5, 2.5, 3.0])


def test_book_example_body_and_space():
    theta, ok = jm.IKinBody(BLIST, M, T, TH0, 0.01, 0.001)
    ref, ref_ok = mr.IKinBody(BLIST, M, T, TH0, 0.01, 0.001)
    np.testing.assert_allclose(np.asarray(theta), ref, atol=1e-12)
    assert bool(ok) == ref_ok is True
    theta, ok = jm.IKinSpace(SLIST, M, T, TH0, 0.01, 0.001)
    ref, ref_ok = mr.IKinSpace(SLIST, M, T, TH0, 0.01, 0.001)
    np.testing.assert_allclose(np.asarray(theta), ref, atol=1e-12)
    assert bool(ok) == ref_ok is True


@pytest.mark.parametrize("body", [True, False])
def test_batched_ur5_matches_modern_robotics_element_by_element(body):
    """MR Example 4.5's UR5, 12 targets from FK of random q, guesses perturbed by 0.1 rad:
    each element's success flag and result equal the package's for that element."""
    W1, W2, L1, L2, H1, H2 = 0.109, 0.082, 0.425, 0.392, 0.089, 0.095
    M5 = np.array([[-1, 0, 0, L1 + L2], [0, 0, 1, W1 + W2], [0, 1, 0, H1 - H2], [0, 0, 0, 1.0]])
    S = np.array([[0, 0, 1, 0, 0, 0], [0, 1, 0, -H1, 0, 0], [0, 1, 0, -H1, 0, L1],
                  [0, 1, 0, -H1, 0, L1 + L2], [0, 0, -1, -W1, L1 + L2, 0],
                  [0, 1, 0, H2 - H1, 0, L1 + L2]]).T
    B = np.stack([mr.Adjoint(mr.TransInv(M5)) @ S[:, i] for i in range(6)], axis=1)
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (12, 6))
    Ts = np.stack([mr.FKinSpace(M5, S, qi) for qi in q])
    q0 = q + rng.normal(0.0, 0.1, q.shape)
    screws, fn, ref_fn = (B, jm.IKinBody, mr.IKinBody) if body else (S, jm.IKinSpace, mr.IKinSpace)
    theta, ok = fn(screws, M5, jnp.asarray(Ts), jnp.asarray(q0), 1e-6, 1e-6)
    assert theta.shape == (12, 6) and ok.shape == (12,)
    for i in range(12):
        ref, ref_ok = ref_fn(screws, M5, Ts[i], q0[i], 1e-6, 1e-6)
        assert bool(ok[i]) == ref_ok
        np.testing.assert_allclose(np.asarray(theta[i]), ref, atol=1e-8)
    assert ok.mean() > 0.9


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="Blist"):
        jm.IKinBody(BLIST[:5], M, T, TH0, 0.01, 0.001)
    with pytest.raises(ValueError, match=r"T: expected shape \(\.\.\., 4, 4\)"):
        jm.IKinBody(BLIST, M, T[:3], TH0, 0.01, 0.001)
