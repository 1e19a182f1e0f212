"""Tests for jaxkin.lie.so2 and jaxkin.lie.se2.

Oracles: scipy.linalg.expm / logm of the hat matrices (independent of the closed forms), the
numpy SVD for projection, numpy matrix inverses and products, and textbook identities
(T [xi] T^-1 = [Ad_T xi]).

Speed: every function under test is jitted once at import (`S2`, `E2` below) and called with a
few fixed shapes, so each (function, shape, dtype) compiles once for the whole file.
"""

from __future__ import annotations

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from jaxkin.lie import se2, so2
from tests.helpers import BATCH_SHAPES, DTYPES, assert_close, key

PI = np.pi
EDGE_ANGLES = np.array([0.0, 1e-7, -1e-7, 0.3, -2.0, PI, PI - 1e-6, -PI + 1e-6])


_STATIC = {"identity": (0, 1), "sample_uniform": (1, 2)}  # shape and dtype arguments


def _jitted(mod):
    return types.SimpleNamespace(
        **{n: jax.jit(getattr(mod, n), static_argnums=_STATIC.get(n, ())) for n in mod.__all__}
    )


S2 = _jitted(so2)
E2 = _jitted(se2)
se2_roundtrip = jax.jit(lambda xi: se2.log(se2.exp(xi)))
so2_roundtrip = jax.jit(lambda t: so2.log(so2.exp(t)))

HYP = settings(max_examples=30, deadline=None, derandomize=True)
angle_st = st.floats(-PI + 1e-6, PI, allow_nan=False)
coord_st = st.floats(-3.0, 3.0, allow_nan=False)


def np_hat2(t):
    return np.array([[0.0, -t], [t, 0.0]])


def np_hat3(xi):
    w, vx, vy = xi
    return np.array([[0.0, -w, vx], [w, 0.0, vy], [0.0, 0.0, 0.0]])


def mm(a, b):
    return np.einsum("...ij,...jk->...ik", np.asarray(a, np.float64), np.asarray(b, np.float64))


def assert_angle_close(actual, expected, dtype=jnp.float64, scale=1.0):
    """Compare angles modulo 2 pi (float32 pi is slightly above pi, so it wraps to -pi)."""
    d = np.asarray(actual, np.float64) - np.asarray(expected, np.float64)
    d = (d + PI) % (2 * PI) - PI
    assert_close(d, np.zeros_like(d), dtype, scale)


def rand_twists(seed, shape, dtype, angle_scale=PI):
    rng = np.random.default_rng(seed)
    w = rng.uniform(-angle_scale, angle_scale, size=(*shape, 1))
    v = rng.uniform(-2.0, 2.0, size=(*shape, 2))
    return np.concatenate([w, v], -1).astype(dtype)


def edge_twists(dtype):
    rng = np.random.default_rng(7)
    v = rng.uniform(-2.0, 2.0, size=(len(EDGE_ANGLES), 2))
    return np.concatenate([EDGE_ANGLES[:, None], v], -1).astype(dtype)


def expm_twists(xi):
    return np.stack([scipy.linalg.expm(np_hat3(x)) for x in np.asarray(xi, np.float64)])


# ----------------------------------------------------------------------------------------- so2


@pytest.mark.parametrize("dtype", DTYPES)
def test_so2_exp_matches_expm(dtype):
    theta = EDGE_ANGLES.astype(dtype)
    R = S2.exp(jnp.asarray(theta))
    assert R.dtype == dtype and R.shape == (len(theta), 2, 2)
    expected = np.stack([scipy.linalg.expm(np_hat2(t)) for t in theta.astype(np.float64)])
    assert_close(R, expected, dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_so2_log_matches_logm_and_range(dtype):
    theta = EDGE_ANGLES.astype(dtype)
    out = S2.log(S2.exp(jnp.asarray(theta)))
    assert out.dtype == dtype
    assert bool(jnp.all((out > -PI) & (out <= PI)))
    assert_angle_close(out, theta, dtype, scale=4)
    keep = np.abs(EDGE_ANGLES) < PI - 1e-3  # logm's branch choice at the cut is not meaningful
    R = np.stack([scipy.linalg.expm(np_hat2(t)) for t in EDGE_ANGLES[keep]])
    expected = np.stack([np.real(scipy.linalg.logm(r))[1, 0] for r in R])
    assert_close(S2.log(jnp.asarray(R, dtype)), expected, dtype, scale=4)
    # Rotation by pi maps to +pi, also when the sine entry is a negative zero.
    R_pi = jnp.asarray([[-1.0, 0.0], [-0.0, -1.0]], dtype)
    assert float(S2.log(R_pi)) == pytest.approx(PI, rel=1e-6)


@given(st.lists(angle_st, min_size=4, max_size=4))
@HYP
def test_so2_roundtrip_property(angles):
    t = jnp.asarray(angles, jnp.float64)
    assert_close(so2_roundtrip(t), t, jnp.float64, scale=10)
    assert_close(S2.vee(S2.hat(t)), t)


@jax.jit
def _so2_axioms(ks, v):
    dtype = v.dtype
    shape = v.shape[:-1]
    A, B, C = (so2.sample_uniform(k, shape, dtype) for k in ks)
    ta, tb = so2.log(A), so2.log(B)
    return {
        "A": A,
        "ABC_left": so2.compose(so2.compose(A, B), C),
        "ABC_right": so2.compose(A, so2.compose(B, C)),
        "AinvA": so2.compose(A, so2.inverse(A)),
        "IA": so2.compose(so2.identity(shape, dtype), A),
        "BA": so2.compose(B, A),
        "AB": so2.compose(A, B),
        "exp_sum": so2.exp(ta + tb),
        "apply": so2.apply(A, v),
        "valid": so2.is_valid(A),
        "vee_hat": so2.vee(so2.hat(ta)),
        "ta": ta,
        "from_angle": so2.from_angle(ta),
        "to_angle": so2.to_angle(A),
        "project": so2.project(A),
        "interp": so2.interpolate(so2.identity(shape, dtype), A, 0.5),
    }


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_so2_group_axioms_and_shapes(shape, dtype):
    v = jnp.asarray(np.random.default_rng(0).normal(size=(*shape, 2)), dtype)
    out = _so2_axioms(jax.random.split(key(1), 3), v)
    for name, val in out.items():
        if name != "valid":
            assert val.dtype == dtype, name
        assert val.shape[: len(shape)] == shape, name
    out = {k: np.asarray(x) for k, x in out.items()}
    A = out["A"]
    assert A.shape == (*shape, 2, 2)
    assert_close(out["ABC_left"], out["ABC_right"], dtype)
    assert_close(out["AinvA"], np.broadcast_to(np.eye(2), A.shape), dtype)
    assert_close(out["IA"], A, dtype)
    # SO(2) is abelian, and exp is a homomorphism from (R, +).
    assert_close(out["AB"], out["BA"], dtype)
    assert_close(out["exp_sum"], out["AB"], dtype)
    assert_close(out["apply"], np.einsum("...ij,...j->...i", A, np.asarray(v)), dtype)
    assert out["valid"].all()
    assert_close(out["vee_hat"], out["ta"], dtype)
    assert_close(out["from_angle"], A, dtype)
    assert_close(out["to_angle"], out["ta"], dtype)
    assert_close(out["project"], A, dtype)
    assert_close(mm(out["interp"], out["interp"]), A, dtype, scale=4)


def test_so2_broadcast_compose():
    t1 = jnp.linspace(0.0, 1.0, 6).reshape(3, 1, 2)
    t2 = jnp.asarray([0.5, -0.25])
    out = S2.compose(S2.exp(t1), S2.exp(t2))
    assert out.shape == (3, 1, 2, 2, 2)
    assert_close(out, S2.exp(t1 + t2))


@pytest.mark.parametrize("dtype", DTYPES)
def test_so2_project_distance(dtype):
    rng = np.random.default_rng(3)
    M = rng.normal(size=(6, 2, 2))
    M[0] = np.diag([1.0, -1.0])  # det < 0
    P = S2.project(jnp.asarray(M, dtype))
    assert P.dtype == dtype
    P = np.asarray(P)
    # Pure reflection: all rotations are equally near (tr(R^T M) = 0); identity is chosen.
    assert_close(P[0], np.eye(2), dtype)
    for i in range(1, len(M)):
        U, _, Vt = np.linalg.svd(M[i])
        D = np.diag([1.0, np.linalg.det(U @ Vt)])
        assert_close(P[i], U @ D @ Vt, dtype, scale=10)
    d = S2.distance(jnp.asarray(M, dtype))
    assert d.dtype == dtype
    d = np.asarray(d)
    for i in range(len(M)):
        if np.linalg.det(M[i]) > 0:
            assert_close(d[i], np.linalg.norm(M[i].T @ M[i] - np.eye(2)), dtype, scale=10)
        else:
            assert float(d[i]) == pytest.approx(1e9)
    assert bool(jnp.all(S2.is_valid(jnp.asarray(P[1:]))))
    assert not bool(jnp.any(S2.is_valid(jnp.asarray(M, dtype))))


@pytest.mark.parametrize("dtype", DTYPES)
def test_so2_interpolate(dtype):
    R = S2.exp(jnp.asarray([3.0, -3.0], dtype))
    R0, R1 = R[0], R[1]  # the shorter arc from 3 to -3 goes through pi
    assert_close(S2.interpolate(R0, R1, 0.0), R0, dtype)
    assert_close(S2.interpolate(R0, R1, 1.0), R1, dtype, scale=4)
    mid = S2.interpolate(R0, R1, jnp.asarray([0.5], dtype))
    assert mid.shape == (1, 2, 2) and mid.dtype == dtype
    assert_close(mid[0], [[-1.0, 0.0], [0.0, -1.0]], dtype, scale=4)


def test_so2_sample_uniform_distribution():
    R = S2.sample_uniform(key(5), (4000,), jnp.float64)
    assert R.shape == (4000, 2, 2)
    t = np.arctan2(np.asarray(R)[:, 1, 0], np.asarray(R)[:, 0, 0])
    hist, _ = np.histogram(t, bins=8, range=(-PI, PI))
    assert hist.min() > 400 and hist.max() < 600
    assert S2.sample_uniform(key(0), (), jnp.float32).dtype == jnp.float32
    assert S2.identity((2,), jnp.float32).dtype == jnp.float32


# ----------------------------------------------------------------------------------------- se2


@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_exp_matches_expm(dtype):
    xi = np.concatenate([edge_twists(dtype), rand_twists(1, (8,), dtype)])
    T = E2.exp(jnp.asarray(xi))
    assert T.dtype == dtype and T.shape == (len(xi), 3, 3)
    assert_close(T, expm_twists(xi), dtype, scale=4)


@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_log_matches_logm(dtype):
    xi = np.concatenate([edge_twists(dtype), rand_twists(2, (8,), dtype)])
    T64 = expm_twists(xi)
    out = E2.log(jnp.asarray(T64.astype(dtype)))
    assert out.dtype == dtype
    keep = np.abs(xi[:, 0].astype(np.float64)) < PI - 1e-3
    L = np.stack([np.real(scipy.linalg.logm(t)) for t in T64[keep]])
    assert_close(out[keep], np.stack([L[:, 1, 0], L[:, 0, 2], L[:, 1, 2]], -1), dtype, scale=10)
    # logm is unreliable at the branch cut (and float32 pi lies past it): there the round trip
    # is the oracle.
    assert_close(E2.exp(out[~keep]), T64[~keep], dtype, scale=20)


@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_log_at_pi(dtype):
    # The largest representable angle <= pi (float32(pi) itself lies just past pi).
    pi_d = float(np.nextafter(dtype(PI), dtype(0))) if float(dtype(PI)) > PI else PI
    T = E2.exp(jnp.asarray([pi_d, 1.0, -2.0], dtype))
    xi = E2.log(T)
    assert bool(jnp.all(jnp.isfinite(xi)))
    assert_close(E2.exp(xi), T, dtype, scale=4)
    assert_close(xi, [pi_d, 1.0, -2.0], dtype, scale=10)
    # V^-1 at pi: alpha = 0, so v = (pi/2) * (py, -px).
    T_exact = jnp.asarray([[-1.0, 0.0, 2.0], [0.0, -1.0, 3.0], [0.0, 0.0, 1.0]], dtype)
    assert_close(E2.log(T_exact), [PI, PI / 2 * 3.0, -PI / 2 * 2.0], dtype, scale=4)


@given(
    st.lists(angle_st, min_size=4, max_size=4),
    st.lists(coord_st, min_size=8, max_size=8),
    st.sampled_from([1.0, 1e-7, 1e-3]),
)
@HYP
def test_se2_roundtrip_property(angles, coords, scale):
    xi = np.concatenate([np.asarray(angles)[:, None] * scale, np.reshape(coords, (4, 2))], -1)
    assert_close(se2_roundtrip(jnp.asarray(xi)), xi, jnp.float64, scale=100)
    T = E2.exp(jnp.asarray(xi))
    assert_close(E2.exp(E2.log(T)), T, jnp.float64, scale=10)
    assert_close(E2.vee(E2.hat(jnp.asarray(xi))), xi)


@jax.jit
def _se2_axioms(xi):
    A, B, C = se2.exp(xi[0]), se2.exp(xi[1]), se2.exp(xi[2])
    x = xi[1]
    AdA = se2.adjoint(A)
    return {
        "A": A,
        "ABC_left": se2.compose(se2.compose(A, B), C),
        "ABC_right": se2.compose(A, se2.compose(B, C)),
        "AinvA": se2.compose(A, se2.inverse(A)),
        "invAA": se2.compose(se2.inverse(A), A),
        "inv": se2.inverse(A),
        "hat_Ad_x": se2.hat(AdA @ x),
        "Ad_AB": se2.adjoint(se2.compose(A, B)),
        "AdA_AdB": AdA @ se2.adjoint(B),
        "exp_Ad": se2.exp(AdA @ x),
        "conj": se2.compose(se2.compose(A, se2.exp(x)), se2.inverse(A)),
    }


@given(st.lists(angle_st, min_size=3, max_size=3), st.lists(coord_st, min_size=6, max_size=6))
@HYP
def test_se2_group_axioms_property(angles, coords):
    xi = np.concatenate([np.asarray(angles)[:, None], np.reshape(coords, (3, 2))], -1)
    out = {k: np.asarray(v) for k, v in _se2_axioms(jnp.asarray(xi)).items()}
    A = out["A"]
    assert_close(out["ABC_left"], out["ABC_right"])
    assert_close(out["AinvA"], np.eye(3))
    assert_close(out["invAA"], np.eye(3))
    assert_close(out["inv"], np.linalg.inv(A))
    # Adjoint: T [xi] T^-1 = [Ad_T xi], Ad is a homomorphism, exp(Ad_T xi) = T exp(xi) T^-1.
    assert_close(out["hat_Ad_x"], A @ np_hat3(xi[1]) @ np.linalg.inv(A))
    assert_close(out["Ad_AB"], out["AdA_AdB"])
    assert_close(out["exp_Ad"], out["conj"])


@jax.jit
def _se2_all(xi):
    dtype = xi.dtype
    shape = xi.shape[:-1]
    T = se2.exp(xi)
    return {
        "T": T,
        "log": se2.log(T),
        "vee": se2.vee(se2.hat(xi)),
        "inverse": se2.inverse(T),
        "adjoint": se2.adjoint(T),
        "project": se2.project(T),
        "distance": se2.distance(T),
        "interpolate": se2.interpolate(se2.identity(shape, dtype), T, 0.5),
        "apply": se2.apply(T, jnp.ones((*shape, 2), dtype)),
        "frt": se2.from_rotation_translation(se2.rotation(T), se2.translation(T)),
        "identity": se2.identity(shape, dtype),
        "valid": se2.is_valid(T),
    }


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_shapes_dtypes(shape, dtype):
    xi = jnp.asarray(rand_twists(4, shape, dtype))
    out = _se2_all(xi)
    for name, val in out.items():
        if name != "valid":
            assert val.dtype == dtype, name
        assert val.shape[: len(shape)] == shape, name
    out = {k: np.asarray(x) for k, x in out.items()}
    T = out["T"]
    assert T.shape == (*shape, 3, 3)
    assert_close(out["log"], xi, dtype, scale=10)
    assert_close(out["vee"], xi, dtype)
    assert_close(out["frt"], T, dtype)
    assert_close(out["project"], T, dtype)
    assert_close(out["distance"], np.zeros(shape), dtype, scale=10)
    assert_close(mm(out["interpolate"], out["interpolate"]), T, dtype, scale=10)
    assert out["valid"].all()
    assert_close(out["inverse"], np.linalg.inv(T.astype(np.float64)), dtype, scale=4)
    assert_close(out["identity"], np.broadcast_to(np.eye(3), T.shape), dtype)
    expected = np.einsum("...ij,...j->...i", T[..., :2, :2], np.ones((*shape, 2))) + T[..., :2, 2]
    assert_close(out["apply"], expected, dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_sample_uniform(dtype):
    T = E2.sample_uniform(key(2), (3, 1, 2), dtype, 0.5)
    assert T.shape == (3, 1, 2, 3, 3) and T.dtype == dtype
    assert bool(jnp.all(E2.is_valid(T)))
    assert bool(jnp.all(jnp.abs(T[..., :2, 2]) <= 0.5))


def test_se2_broadcasting_pairs():
    A = E2.exp(jnp.asarray(rand_twists(5, (3, 1), np.float64)))
    B = E2.exp(jnp.asarray(rand_twists(6, (2,), np.float64)))
    out = E2.compose(A, B)
    assert out.shape == (3, 2, 3, 3)
    assert_close(out, mm(A, B))
    assert E2.apply(A, jnp.zeros((4, 1, 1, 2))).shape == (4, 3, 1, 2)
    T = E2.from_rotation_translation(S2.exp(jnp.zeros((3, 1))), jnp.ones((2, 2)))
    assert T.shape == (3, 2, 3, 3)


@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_project_distance(dtype):
    rng = np.random.default_rng(8)
    M = rng.normal(size=(4, 3, 3))
    P = E2.project(jnp.asarray(M, dtype))
    assert bool(jnp.all(E2.is_valid(P)))
    assert_close(P[..., :2, 2], M[..., :2, 2], dtype)
    d = np.asarray(E2.distance(jnp.asarray(M, dtype)))
    for i in range(4):
        R = M[i, :2, :2]
        if np.linalg.det(R) > 0:
            X = np.zeros((3, 3))
            X[:2, :2] = R.T @ R
            X[2] = M[i, 2]
            assert_close(d[i], np.linalg.norm(X - np.eye(3)), dtype, scale=10)
        else:
            assert d[i] == pytest.approx(1e9)


@pytest.mark.parametrize("dtype", DTYPES)
def test_se2_interpolate(dtype):
    T = E2.exp(jnp.asarray(rand_twists(9, (2,), dtype)))
    T0, T1 = T[0], T[1]
    assert_close(E2.interpolate(T0, T1, 0.0), T0, dtype)
    assert_close(E2.interpolate(T0, T1, 1.0), T1, dtype, scale=10)
    # Constant screw velocity: the midpoint equals T0 exp(log(T0^-1 T1) / 2).
    rel = np.asarray(E2.log(E2.compose(E2.inverse(T0), T1)), np.float64)
    expected = mm(T0, scipy.linalg.expm(np_hat3(0.5 * rel)))
    assert_close(E2.interpolate(T0, T1, 0.5), expected, dtype, scale=4)


def _jv_fn(xi):
    T = se2.exp(xi)
    return T, se2.log(T), se2.adjoint(T), so2.log(so2.exp(xi[..., 0]))


def test_jit_vmap_equivalence():
    xi = jnp.asarray(np.concatenate([edge_twists(np.float64), rand_twists(3, (4,), np.float64)]))
    eager = _jv_fn(xi)
    for got in (jax.jit(_jv_fn)(xi), jax.jit(jax.vmap(_jv_fn))(xi)):
        for a, b in zip(got, eager, strict=True):
            assert_close(a, b)


# ------------------------------------------------------------------------------------ gradients

# Zero, inside the series branch (theta^2 < sqrt(eps)), generic, near pi.
GRAD_POINTS = [0.0, 1e-5, 0.7, PI - 1e-3]


@pytest.mark.parametrize("theta", GRAD_POINTS)
def test_check_grads_so2(theta):
    t = jnp.asarray(theta, jnp.float64)
    check_grads(S2.exp, (t,), order=2, modes=("fwd", "rev"))
    check_grads(S2.log, (S2.exp(t),), order=2, modes=("fwd", "rev"))


@pytest.mark.parametrize("theta", GRAD_POINTS)
def test_check_grads_se2(theta):
    xi = jnp.asarray([theta, 0.8, -1.3], jnp.float64)
    check_grads(E2.exp, (xi,), order=2, modes=("fwd", "rev"))
    check_grads(E2.log, (E2.exp(xi),), order=2, modes=("fwd", "rev"))


@jax.jit
def _all_grads(xi):
    T = se2.exp(xi)
    return {
        "exp_fwd": jax.jacfwd(se2.exp)(xi),
        "exp_rev": jax.jacrev(se2.exp)(xi),
        "log_fwd": jax.jacfwd(se2.log)(T),
        "log_rev": jax.jacrev(se2.log)(T),
        "hess": jax.hessian(lambda x: jnp.sum(se2.log(se2.exp(x))))(xi),
        "so2_log": jax.jacrev(so2.log)(T[:2, :2]),
        "so2_rt": jax.grad(lambda t: so2.log(so2.exp(t)))(xi[0]),
        "so2_hess": jax.hessian(lambda t: jnp.sum(so2.exp(t)))(xi[0]),
        "rt_fwd": jax.jacfwd(lambda x: se2.log(se2.exp(x)))(xi),
    }


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("theta", [0.0, 1e-7, PI, -PI + 1e-6])
def test_finite_grads_at_zero_and_pi(dtype, theta):
    xi = jnp.asarray([theta, 0.5, -0.25], dtype)
    out = _all_grads(xi)
    for name, J in out.items():
        assert J.dtype == dtype, name
        assert bool(jnp.all(jnp.isfinite(J))), name
    assert_close(out["exp_fwd"], out["exp_rev"], dtype)
    assert_close(out["log_fwd"], out["log_rev"], dtype)
    if abs(theta) < 1:  # d log / d xi composed with exp is the identity away from the cut
        assert_close(out["rt_fwd"], np.eye(3), dtype)


# ------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("fn", "arg", "expected"),
    [
        (so2.log, jnp.zeros((3, 3)), r"R: expected shape \(\.\.\., 2, 2\)"),
        (so2.inverse, jnp.zeros((2,)), r"R: expected shape \(\.\.\., 2, 2\)"),
        (so2.vee, jnp.zeros((2, 3)), r"W: expected shape \(\.\.\., 2, 2\)"),
        (so2.project, jnp.zeros((3,)), r"M: expected shape \(\.\.\., 2, 2\)"),
        (se2.exp, jnp.zeros((6,)), r"xi: expected shape \(\.\.\., 3\)"),
        (se2.hat, jnp.zeros((2,)), r"xi: expected shape \(\.\.\., 3\)"),
        (se2.log, jnp.zeros((4, 4)), r"T: expected shape \(\.\.\., 3, 3\)"),
        (se2.adjoint, jnp.zeros((3,)), r"T: expected shape \(\.\.\., 3, 3\)"),
        (se2.vee, jnp.zeros((3, 2)), r"X: expected shape \(\.\.\., 3, 3\)"),
    ],
)
def test_bad_shapes(fn, arg, expected):
    with pytest.raises(ValueError, match=expected):
        fn(arg)
    with pytest.raises(ValueError, match=expected):
        jax.jit(fn)(arg)


def test_bad_shapes_second_argument():
    with pytest.raises(ValueError, match=r"v: expected shape \(\.\.\., 2\)"):
        so2.apply(so2.identity(), jnp.zeros(3))
    with pytest.raises(ValueError, match=r"p: expected shape \(\.\.\., 2\)"):
        se2.apply(se2.identity(), jnp.zeros(3))
    with pytest.raises(ValueError, match=r"T2: expected shape \(\.\.\., 3, 3\)"):
        se2.compose(se2.identity(), jnp.zeros((4, 4)))
    with pytest.raises(ValueError, match=r"p: expected shape \(\.\.\., 2\)"):
        se2.from_rotation_translation(so2.identity(), jnp.zeros(3))


def test_integer_input_promotes():
    assert S2.exp(jnp.asarray(0)).dtype == jnp.result_type(float)
    assert E2.exp(jnp.asarray([0, 1, 2])).dtype == jnp.result_type(float)
