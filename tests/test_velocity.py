"""jaxkin.velocity.weighted with shared and per-element weights, against NumPy's closed form.

Oracle: qdot = W^-1 J^T (J W^-1 J^T)^-1 V evaluated per batch element in float64 NumPy
(np.linalg.inv / solve), independent of the broadcasting logic under test.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin

vel = jaxkin.velocity

B, M, N = 3, 6, 7
_rng = np.random.default_rng(11)
J_BATCH = _rng.normal(size=(B, M, N))
V_BATCH = _rng.normal(size=(B, M))


def _spd(rng, *shape):
    A = rng.normal(size=(*shape, N, N))
    return A @ np.swapaxes(A, -1, -2) + N * np.eye(N)


W_DIAG = _rng.uniform(0.5, 2.0, size=N)
W_DIAG_EACH = _rng.uniform(0.5, 2.0, size=(B, N))
W_FULL = _spd(_rng)
W_FULL_EACH = _spd(_rng, B)


def _oracle(J, V, W):
    """Per-element closed form; W given per element as a full (N, N) matrix."""
    out = []
    for Jb, Vb, Wb in zip(J, V, W, strict=True):
        Wi = np.linalg.inv(Wb)
        out.append(Wi @ Jb.T @ np.linalg.solve(Jb @ Wi @ Jb.T, Vb))
    return np.stack(out)


def _as_full(W):
    W = np.asarray(W)
    full = W[..., None] * np.eye(N) if W.shape[-1:] == (N,) and W.shape[-2:] != (N, N) else W
    return np.broadcast_to(full, (B, N, N))


@pytest.mark.parametrize(
    "W, diagonal",
    [
        (W_DIAG, None),  # one diagonal weight shared by the batch (failed before: ValueError)
        (W_FULL, None),  # one full matrix shared by the batch (failed before: TypeError)
        (W_DIAG_EACH, None),
        (W_FULL_EACH, None),
        (W_DIAG, True),
        (W_FULL, False),
    ],
    ids=["shared-diag", "shared-full", "each-diag", "each-full", "diag-kw", "full-kw"],
)
def test_weighted_batched_matches_closed_form(W, diagonal):
    qd = vel.weighted(jnp.asarray(J_BATCH), jnp.asarray(V_BATCH), jnp.asarray(W), diagonal=diagonal)
    ref = _oracle(J_BATCH, V_BATCH, _as_full(W))
    assert qd.shape == (B, N)
    np.testing.assert_allclose(np.asarray(qd), ref, rtol=1e-10, atol=1e-12)
    # The defining properties: the task is met, and the weighted-norm minimiser is W^-1 J^T y.
    np.testing.assert_allclose(
        np.einsum("bij,bj->bi", J_BATCH, np.asarray(qd)), V_BATCH, atol=1e-10
    )


def test_weighted_shared_jacobian_batched_weights_and_twists():
    """One J, a batch of weights and twists: the batch comes from W and V."""
    J = J_BATCH[0]
    qd = vel.weighted(jnp.asarray(J), jnp.asarray(V_BATCH), jnp.asarray(W_FULL_EACH))
    ref = _oracle(np.broadcast_to(J, (B, M, N)), V_BATCH, W_FULL_EACH)
    np.testing.assert_allclose(np.asarray(qd), ref, rtol=1e-10, atol=1e-12)


def test_weighted_ambiguous_shape_follows_keyword():
    """W (7, 7) for a batch of 7 Jacobians: diagonal rows by default, one matrix on request."""
    rng = np.random.default_rng(5)
    J, V = rng.normal(size=(N, M, N)), rng.normal(size=(N, M))
    W = rng.uniform(0.5, 2.0, size=(N, N))
    W_spd = W @ W.T + N * np.eye(N)
    rows = vel.weighted(jnp.asarray(J), jnp.asarray(V), jnp.asarray(W))
    np.testing.assert_allclose(
        np.asarray(rows), _oracle(J, V, W[:, None, :] * np.eye(N)), rtol=1e-10, atol=1e-12
    )
    full = vel.weighted(jnp.asarray(J), jnp.asarray(V), jnp.asarray(W_spd), diagonal=False)
    np.testing.assert_allclose(
        np.asarray(full), _oracle(J, V, np.broadcast_to(W_spd, (N, N, N))), rtol=1e-10, atol=1e-12
    )


@pytest.mark.parametrize(
    "shape, diagonal, match",
    [
        ((6,), None, r"\(\.\.\., 7\) or \(\.\.\., 7, 7\)"),
        ((4, 7), None, "broadcast"),
        ((7,), False, r"\(\.\.\., 7, 7\)"),
        ((2, 7, 7), None, "got \\(2, 7, 7\\)"),
    ],
)
def test_weighted_bad_weight_shape(shape, diagonal, match):
    with pytest.raises(ValueError, match=match):
        vel.weighted(jnp.asarray(J_BATCH), jnp.asarray(V_BATCH), jnp.ones(shape), diagonal=diagonal)
