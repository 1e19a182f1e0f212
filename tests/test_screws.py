"""Tests for jaxkin.lie.screws.

Oracles: the `modern_robotics` package (ScrewToAxis, AxisAng6, MatrixExp6, Adjoint,
TransInv) and its docstring examples, numpy re-implementations of the Handbook's Chasles
formulas (theta from the trace, q = (I - R^T) p / (2 (1 - cos theta))), brute-force least
squares for line distances, and direct point transformations for Plücker lines.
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
from scipy.spatial.transform import Rotation

from jaxkin.lie import screws as sc
from tests.helpers import BATCH_SHAPES, DTYPES, assert_close

mr = pytest.importorskip("modern_robotics")

PI = np.pi
HYP = settings(max_examples=25, deadline=None, derandomize=True)
seed_st = st.integers(0, 2**32 - 1)

# Jitted once at import; each (function, shape, dtype) compiles once for the whole file.
J = types.SimpleNamespace(**{n: jax.jit(getattr(sc, n)) for n in sc.__all__ if n[0].islower()})


# --------------------------------------------------------------------------- numpy references


def unit(rng, shape=()):
    x = rng.normal(size=(*shape, 3))
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def np_rot(s, theta):
    # scipy, not MR's MatrixExp3: MR returns the identity for angles below 1e-6.
    return Rotation.from_rotvec(np.asarray(s, np.float64) * theta).as_matrix()


def np_T(R, p):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def np_exp6(xi):
    return mr.MatrixExp6(mr.VecTose3(np.asarray(xi, np.float64)))


def np_line_distance(p1, u1, p2, u2):
    """min_{t1, t2} |p1 + t1 u1 - p2 - t2 u2| by least squares (handles parallel lines)."""
    A = np.stack([u1, -u2], axis=1)
    t, *_ = np.linalg.lstsq(A, p2 - p1, rcond=None)
    return np.linalg.norm(p1 + t[0] * u1 - p2 - t[1] * u2)


# Regimes for rigid displacements: (angle, translation scale); angle None = random.
REGIMES = {
    "generic": None,
    "tiny": 1e-7,
    "pi": PI,
    "near_pi": PI - 1e-6,
    "translation": 0.0,
}


def sample_transform(rng, regime):
    s = unit(rng)
    theta = rng.uniform(0.1, 3.0) if REGIMES[regime] is None else REGIMES[regime]
    p = rng.uniform(-2.0, 2.0, size=3)
    return np_T(np_rot(s, theta), p)


# ------------------------------------------------------------------------------- screw axes


def test_mr_docstring_examples():
    # MR ScrewToAxis docstring: q = (3, 0, 0), s = z, h = 2 -> (0, 0, 1, 0, -3, 2).
    S = J.screw_axis(jnp.asarray([3.0, 0, 0]), jnp.asarray([0.0, 0, 1]), 2.0)
    assert_close(S, [0, 0, 1, 0, -3, 2])
    # MR AxisAng6 docstring: (1, 0, 0, 1, 2, 3) -> S = same, theta = 1.
    S, theta = J.twist_to_screw(jnp.asarray([1.0, 0, 0, 1, 2, 3]))
    assert_close(S, [1, 0, 0, 1, 2, 3])
    assert_close(theta, 1.0)
    # MR MatrixExp6 docstring: rotation by pi/2 about x, T = [[1,0,0,0],[0,0,-1,0],[0,1,0,3]].
    T = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]])
    m = J.transform_to_screw_motion(jnp.asarray(T))
    # A pure rotation (h = 0) by pi/2 about the x-parallel line through (0, -1.5, 1.5).
    assert_close(m.s, [1, 0, 0])
    assert_close(m.q, [0, -1.5, 1.5])
    assert_close(m.theta, PI / 2)
    assert_close(m.d, 0.0)
    assert_close(m.h, 0.0)
    assert not bool(m.is_translation)
    assert_close(J.screw_motion_to_transform(m.s, m.q, m.theta, m.d), T)


@pytest.mark.parametrize("dtype", DTYPES)
def test_screw_axis_matches_mr(dtype):
    rng = np.random.default_rng(0)
    q, s, h = rng.normal(size=(5, 3)), unit(rng, (5,)), rng.normal(size=5)
    S = J.screw_axis(jnp.asarray(q, dtype), jnp.asarray(s, dtype), jnp.asarray(h, dtype))
    assert S.dtype == dtype and S.shape == (5, 6)
    assert_close(S, np.stack([mr.ScrewToAxis(q[i], s[i], h[i]) for i in range(5)]), dtype)
    St = J.screw_axis_translation(jnp.asarray(s, dtype))
    assert St.dtype == dtype
    assert_close(St, np.concatenate([np.zeros((5, 3)), s], -1), dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_screw_axis_to_params(dtype):
    rng = np.random.default_rng(1)
    q, s, h = rng.normal(size=(5, 3)), unit(rng, (5,)), rng.normal(size=5)
    S = J.screw_axis(jnp.asarray(q, dtype), jnp.asarray(s, dtype), jnp.asarray(h, dtype))
    out = J.screw_axis_to_params(S)
    assert out.q_point.dtype == dtype and out.h.dtype == dtype
    q_perp = q - np.sum(q * s, -1, keepdims=True) * s  # closest point of the axis to 0
    assert_close(out.q_point, q_perp, dtype, scale=10)
    assert_close(out.s_hat, s, dtype)
    assert_close(out.h, h, dtype, scale=10)
    assert not bool(jnp.any(out.is_translation))
    # Non-unit omega (a twist) gives the same axis and pitch.
    out2 = J.screw_axis_to_params(S * 2.5)
    assert_close(out2.q_point, q_perp, dtype, scale=10)
    assert_close(out2.h, h, dtype, scale=10)
    # Pure translation: flag, direction of v, q = 0, pitch as requested.
    St = jnp.asarray([0.0, 0, 0, 0, 3, 4], dtype)
    tr = sc.screw_axis_to_params(St)
    assert bool(tr.is_translation) and float(tr.h) == np.inf
    assert_close(tr.s_hat, [0, 0.6, 0.8], dtype)
    assert_close(tr.q_point, np.zeros(3), dtype)
    assert float(sc.screw_axis_to_params(St, translation_pitch=0.0).h) == 0.0


@pytest.mark.parametrize("dtype", DTYPES)
def test_twist_to_screw_matches_mr(dtype):
    rng = np.random.default_rng(2)
    V = rng.normal(size=(6, 6))
    V[4, :3] = 0.0  # pure translation
    S, theta = J.twist_to_screw(jnp.asarray(V, dtype))
    assert S.dtype == dtype and theta.dtype == dtype
    for i in range(6):
        S_mr, th_mr = mr.AxisAng6(V[i])
        assert_close(S[i], S_mr, dtype, scale=4)
        assert_close(theta[i], th_mr, dtype, scale=4)
    assert_close(J.screw_to_twist(S, theta), V, dtype, scale=4)
    # Zero twist: theta = 0 and S = 0 (MR's AxisAng6 divides by zero here).
    S0, t0 = J.twist_to_screw(jnp.zeros(6, dtype))
    assert_close(S0, np.zeros(6), dtype)
    assert float(t0) == 0.0


@pytest.mark.parametrize("dtype", DTYPES)
def test_screw_motion_matches_matrix_exp6(dtype):
    """Rotating theta about (s, q) and sliding h * theta equals exp([S] theta), S = ScrewToAxis."""
    rng = np.random.default_rng(3)
    n = 3
    s, q = unit(rng, (n,)), rng.normal(size=(n, 3))
    h, theta = rng.normal(size=n), rng.uniform(-3.0, 3.0, size=n)
    theta[0], theta[1] = 1e-7, PI
    T = J.screw_motion_to_transform(*(jnp.asarray(x, dtype) for x in (s, q, theta, h * theta)))
    assert T.dtype == dtype and T.shape == (n, 4, 4)
    for i in range(n):
        xi = mr.ScrewToAxis(q[i], s[i], h[i]) * theta[i]
        # MR's MatrixExp6 treats |omega| < 1e-6 as zero; use scipy's expm there.
        expected = scipy.linalg.expm(mr.VecTose3(xi)) if i == 0 else np_exp6(xi)
        assert_close(T[i], expected, dtype, scale=10)
    # screw_displace_point agrees with applying the transform.
    x = rng.normal(size=(n, 3))
    moved = J.screw_displace_point(*(jnp.asarray(v, dtype) for v in (s, q, theta, h * theta, x)))
    assert moved.dtype == dtype
    expected = np.einsum("nij,nj->ni", np.asarray(T, np.float64)[:, :3, :3], x)
    assert_close(moved, expected + np.asarray(T, np.float64)[:, :3, 3], dtype, scale=10)


def _np_chasles(T):
    """Handbook Table 1.4 in numpy: theta from the trace, s from the skew part, q, d, h."""
    R, p = T[:3, :3], T[:3, 3]
    theta = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    s = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * np.sin(theta))
    q = (np.eye(3) - R.T) @ p / (2 * (1 - np.cos(theta)))
    d = s @ p
    return s, q, theta, d, d / theta


@pytest.mark.parametrize("dtype", DTYPES)
def test_transform_to_screw_motion_matches_handbook(dtype):
    rng = np.random.default_rng(4)
    Ts = np.stack([sample_transform(rng, "generic") for _ in range(3)])
    m = J.transform_to_screw_motion(jnp.asarray(Ts, dtype))
    for name in ("s", "q", "h", "theta", "d"):
        assert getattr(m, name).dtype == dtype
    for i in range(len(Ts)):
        s, q, theta, d, h = _np_chasles(Ts[i])
        assert_close(m.s[i], s, dtype, scale=20)
        assert_close(m.q[i], q, dtype, scale=100)
        assert_close(m.theta[i], theta, dtype, scale=20)
        assert_close(m.d[i], d, dtype, scale=20)
        assert_close(m.h[i], h, dtype, scale=100)


@pytest.mark.parametrize("dtype", DTYPES)
def test_chasles_degenerate_cases(dtype):
    rng = np.random.default_rng(5)
    T_pi = sample_transform(rng, "pi")
    Ts = np.stack([np.eye(4), np_T(np.eye(3), [1.0, 2.0, 2.0]), T_pi]).astype(dtype)
    m = J.transform_to_screw_motion(jnp.asarray(Ts))
    m = type(m)(*(np.asarray(x) for x in m))
    # Identity: documented default axis, everything finite.
    assert_close(m.s[0], [0, 0, 1], dtype)
    assert_close(m.q[0], np.zeros(3), dtype)
    assert m.theta[0] == 0.0 and m.d[0] == 0.0 and m.h[0] == 0.0
    assert not m.is_translation[0]
    # Pure translation: s = p/|p|, d = |p|, q = 0, h = inf, theta = 0.
    assert m.is_translation[1] and m.h[1] == np.inf and m.theta[1] == 0.0
    assert_close(m.s[1], np.array([1, 2, 2]) / 3, dtype)
    assert_close(m.d[1], 3.0, dtype)
    assert_close(m.q[1], np.zeros(3), dtype)
    # Rotation by exactly pi: finite, q = (p - d s) / 2.
    p = T_pi[:3, 3]
    s = m.s[2].astype(np.float64)
    assert not m.is_translation[2]
    assert_close(m.theta[2], PI, dtype, scale=4)
    assert_close(m.q[2], 0.5 * (p - (s @ p) * s), dtype, scale=10)
    assert_close(m.d[2], s @ p, dtype, scale=10)
    # Each of the three maps back to its transform.
    back = J.screw_motion_to_transform(*(jnp.asarray(x) for x in (m.s, m.q, m.theta, m.d)))
    assert_close(back, Ts, dtype, scale=10)
    # translation_pitch replaces the infinite pitch (and only it).
    h0 = _to_screw_motion_h0(jnp.asarray(Ts)).h
    assert_close(h0, [0.0, 0.0, m.h[2]], dtype)


_to_screw_motion_h0 = jax.jit(lambda T: sc.transform_to_screw_motion(T, translation_pitch=0.0))


@given(seed_st, st.sampled_from(sorted(REGIMES)))
@HYP
def test_chasles_roundtrip_property(seed, regime):
    rng = np.random.default_rng(seed)
    Ts = np.stack([sample_transform(rng, regime) for _ in range(3)])
    for dtype in DTYPES:
        m = J.transform_to_screw_motion(jnp.asarray(Ts, dtype))
        assert bool(jnp.all(jnp.isfinite(m.q)))
        back = J.screw_motion_to_transform(m.s, m.q, m.theta, m.d)
        assert_close(back, Ts, dtype, scale=20)
        assert_close(jnp.linalg.norm(m.s, axis=-1), np.ones(3), dtype, scale=4)
        assert bool(jnp.all(m.is_translation == (regime == "translation")))
        # q is the point of the axis closest to the origin: q . s = 0.
        assert_close(
            jnp.sum(m.q * m.s, -1) / (1 + jnp.linalg.norm(m.q, axis=-1)),
            np.zeros(3),
            dtype,
            scale=20,
        )


@given(seed_st)
@HYP
def test_screw_params_roundtrip_property(seed):
    rng = np.random.default_rng(seed)
    s = unit(rng, (3,))
    q = rng.normal(size=(3, 3))
    q -= np.sum(q * s, -1, keepdims=True) * s
    theta, d = rng.uniform(0.1, 3.0, size=3), rng.uniform(-2.0, 2.0, size=3)
    T = J.screw_motion_to_transform(*(jnp.asarray(x) for x in (s, q, theta, d)))
    m = J.transform_to_screw_motion(T)
    assert_close(m.s, s, scale=1e3)
    assert_close(m.q, q, scale=1e3)
    assert_close(m.theta, theta, scale=1e3)
    assert_close(m.d, d, scale=1e3)
    assert_close(m.h, d / theta, scale=1e3)
    # The twist of the same motion, via MR: V = S theta with S = ScrewToAxis(q, s, h).
    V = np.stack([mr.ScrewToAxis(q[i], s[i], d[i] / theta[i]) * theta[i] for i in range(3)])
    assert_close(T, np.stack([np_exp6(v) for v in V]), scale=100)
    S, th = J.twist_to_screw(jnp.asarray(V))
    assert_close(th, theta, scale=10)
    params = J.screw_axis_to_params(S)
    assert_close(params.q_point, q, scale=100)
    assert_close(params.h, d / theta, scale=100)


# ---------------------------------------------------------------------------------- Plücker


@pytest.mark.parametrize("dtype", DTYPES)
def test_plucker_construction(dtype):
    rng = np.random.default_rng(6)
    p1, p2 = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    L = J.plucker_from_points(jnp.asarray(p1, dtype), jnp.asarray(p2, dtype))
    assert L.dtype == dtype and L.shape == (4, 6)
    u = (p2 - p1) / np.linalg.norm(p2 - p1, axis=-1, keepdims=True)
    assert_close(L[:, :3], u, dtype)
    assert_close(L[:, 3:], np.cross(p1, u), dtype)
    assert_close(L[:, 3:], np.cross(p2, u), dtype, scale=4)  # any point of the line
    assert_close(jnp.sum(L[:, :3] * L[:, 3:], -1), np.zeros(4), dtype, scale=4)
    L2 = J.plucker_from_point_direction(jnp.asarray(p1, dtype), jnp.asarray(3.0 * u, dtype))
    assert_close(L2, L, dtype, scale=4)
    raw = sc.plucker_from_points(
        jnp.asarray(p1, dtype), jnp.asarray(p2, dtype), normalize_direction=False
    )
    assert_close(raw, np.concatenate([p2 - p1, np.cross(p1, p2)], -1), dtype, scale=4)
    # Closest point to the origin: the projection of p1 perpendicular to u.
    closest = p1 - np.sum(p1 * u, -1, keepdims=True) * u
    assert_close(J.plucker_closest_point(L), closest, dtype, scale=4)
    assert_close(J.plucker_closest_point(raw), closest, dtype, scale=10)


@given(seed_st)
@HYP
def test_plucker_transform_property(seed):
    rng = np.random.default_rng(seed)
    T = np_exp6(rng.normal(size=6))
    p1, p2 = rng.normal(size=(2, 3))
    L = J.plucker_from_points(jnp.asarray(p1), jnp.asarray(p2))
    moved = J.plucker_from_points(
        jnp.asarray(T[:3, :3] @ p1 + T[:3, 3]), jnp.asarray(T[:3, :3] @ p2 + T[:3, 3])
    )
    out = J.plucker_transform(jnp.asarray(T), L)
    assert_close(out, moved, scale=10)
    # The same 6x6 as the twist adjoint in (u, m) ordering (MR Adjoint).
    assert_close(out, mr.Adjoint(T) @ np.asarray(L), scale=10)


@given(seed_st, st.sampled_from(["skew", "parallel", "antiparallel", "intersecting"]))
@HYP
def test_line_distance_property(seed, kind):
    rng = np.random.default_rng(seed)
    p1, p2 = rng.normal(size=(2, 3))
    u1 = unit(rng)
    u2 = {"skew": unit(rng), "parallel": u1, "antiparallel": -u1, "intersecting": unit(rng)}[kind]
    if kind == "intersecting":
        p2 = p1 + 0.7 * u1
    expected = np_line_distance(p1, u1, p2, u2)
    L1 = J.plucker_from_point_direction(jnp.asarray(p1), jnp.asarray(2.0 * u1))
    L2 = J.plucker_from_point_direction(jnp.asarray(p2), jnp.asarray(u2))
    assert_close(J.line_distance(L1, L2), expected, scale=1e3)
    assert_close(J.line_distance(L2, L1), expected, scale=1e3)
    # Non-normalised lines give the same distance.
    L2_raw = sc.plucker_from_point_direction(
        jnp.asarray(p2), jnp.asarray(3.0 * u2), normalize_direction=False
    )
    assert_close(J.line_distance(L1, L2_raw), expected, scale=1e3)
    if kind == "skew":  # the classical formula |(p2 - p1) . (u1 x u2)| / |u1 x u2|
        c = np.cross(u1, u2)
        assert_close(expected, abs((p2 - p1) @ c) / np.linalg.norm(c), scale=1e3)
    if kind == "intersecting":
        assert bool(J.is_reciprocal(L1, L2))  # coplanar lines are reciprocal
    # Invariant under a rigid motion applied to both lines.
    T = jnp.asarray(np_exp6(rng.normal(size=6)))
    assert_close(
        J.line_distance(J.plucker_transform(T, L1), J.plucker_transform(T, L2)), expected, scale=1e3
    )


# ------------------------------------------------------------------------- wrenches and twists


@pytest.mark.parametrize("dtype", DTYPES)
def test_frame_changes_match_mr(dtype):
    rng = np.random.default_rng(7)
    T = np.stack([np_exp6(rng.normal(size=6)) for _ in range(4)])
    V, F = rng.normal(size=(4, 6)), rng.normal(size=(4, 6))
    Va = J.twist_change_frame(jnp.asarray(T, dtype), jnp.asarray(V, dtype))
    Fa = J.wrench_change_frame(jnp.asarray(T, dtype), jnp.asarray(F, dtype))
    assert Va.dtype == dtype and Fa.dtype == dtype
    for i in range(4):
        assert_close(Va[i], mr.Adjoint(T[i]) @ V[i], dtype, scale=10)
        assert_close(Fa[i], mr.Adjoint(mr.TransInv(T[i])).T @ F[i], dtype, scale=10)
        # MR eq. 3.95 read the other way: F_b = Ad_{T_ab}^T F_a.
        assert_close(mr.Adjoint(T[i]).T @ np.asarray(Fa[i], np.float64), F[i], dtype, scale=20)
    P = J.power(jnp.asarray(V, dtype), jnp.asarray(F, dtype))
    assert P.dtype == dtype
    assert_close(P, np.sum(V * F, -1), dtype)
    assert_close(J.power(Va, Fa), P, dtype, scale=20)


@given(seed_st)
@HYP
def test_power_invariance_and_point_forces(seed):
    rng = np.random.default_rng(seed)
    T = jnp.asarray(np_exp6(rng.normal(size=6)))
    V_b, point, force = rng.normal(size=6), rng.normal(size=3), rng.normal(size=3)
    F_b = J.wrench_from_force(jnp.asarray(point), jnp.asarray(force))
    assert_close(F_b, np.concatenate([np.cross(point, force), force]))
    V_a = J.twist_change_frame(T, jnp.asarray(V_b))
    F_a = J.wrench_change_frame(T, F_b)
    assert_close(J.power(V_a, F_a), J.power(jnp.asarray(V_b), F_b), scale=10)
    # The same force expressed at the transformed point gives the same wrench in frame a.
    Tn = np.asarray(T)
    F_a2 = J.wrench_from_force(
        jnp.asarray(Tn[:3, :3] @ point + Tn[:3, 3]), jnp.asarray(Tn[:3, :3] @ force)
    )
    assert_close(F_a, F_a2, scale=10)
    # Power = reciprocal product with the wrench in screw ordering (f, m).
    F_screw = jnp.concatenate([F_b[3:], F_b[:3]])
    assert_close(
        J.reciprocal_product(jnp.asarray(V_b), F_screw), J.power(jnp.asarray(V_b), F_b), scale=10
    )


def test_reciprocity_textbook():
    # A force through a revolute axis does no work on it: the screws are reciprocal.
    S_rev = sc.screw_axis(jnp.asarray([1.0, 2.0, 0.0]), jnp.asarray([0.0, 0.0, 1.0]), 0.0)
    F_line = sc.plucker_from_point_direction(
        jnp.asarray([1.0, 2.0, 5.0]), jnp.asarray([1.0, 1.0, 0.0])
    )
    assert bool(sc.is_reciprocal(S_rev, F_line))
    # A pure moment (zero pitch wrench at infinity, (0, m)) about the axis direction does work.
    assert not bool(sc.is_reciprocal(S_rev, jnp.asarray([0.0, 0, 0, 0, 0, 1.0])))
    # A prismatic joint is reciprocal to every pure moment and to forces perpendicular to it.
    S_pri = sc.screw_axis_translation(jnp.asarray([1.0, 0.0, 0.0]))
    assert bool(sc.is_reciprocal(S_pri, jnp.asarray([0.0, 0, 0, 1.0, 2.0, 3.0])))
    assert bool(sc.is_reciprocal(S_pri, jnp.asarray([0.0, 1.0, 0.0, 4.0, 0.0, 0.0])))
    assert not bool(sc.is_reciprocal(S_pri, jnp.asarray([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])))


# --------------------------------------------------------------------- shapes, dtypes, jit, vmap


def _everything(s, q, theta, T, L, V):
    """One call of every public function; all inputs share a batch shape."""
    S = sc.screw_axis(q, s, theta)
    m = sc.transform_to_screw_motion(T)
    return {
        "screw_axis": S,
        "screw_axis_translation": sc.screw_axis_translation(s),
        "params": sc.screw_axis_to_params(S, translation_pitch=0.0),
        "twist_to_screw": sc.twist_to_screw(V),
        "screw_to_twist": sc.screw_to_twist(S, theta),
        "motion": m,
        "motion_T": sc.screw_motion_to_transform(m.s, m.q, m.theta, m.d),
        "displace": sc.screw_displace_point(s, q, theta, theta, q),
        "plucker_points": sc.plucker_from_points(q, s),
        "plucker_dir": sc.plucker_from_point_direction(q, s),
        "plucker_T": sc.plucker_transform(T, L),
        "closest": sc.plucker_closest_point(L),
        "distance": sc.line_distance(L, sc.plucker_transform(T, L)),
        "reciprocal": sc.reciprocal_product(S, V),
        "twist_frame": sc.twist_change_frame(T, V),
        "wrench_frame": sc.wrench_change_frame(T, V),
        "power": sc.power(S, V),
        "force": sc.wrench_from_force(q, s),
    }


_everything_jit = jax.jit(_everything)


def _inputs(shape, dtype, seed=0):
    rng = np.random.default_rng(seed)
    n = int(np.prod(shape, dtype=int))
    s = unit(rng, (n,))
    q = rng.normal(size=(n, 3))
    theta = rng.uniform(0.1, 3.0, size=n)
    T = np.stack([np_exp6(rng.normal(size=6)) for _ in range(n)])
    L = np.stack([np.concatenate([s[i], np.cross(q[i], s[i])]) for i in range(n)])
    V = rng.normal(size=(n, 6))
    arrays = (s, q, theta, T, L, V)
    return tuple(jnp.asarray(a.reshape((*shape, *a.shape[1:])), dtype) for a in arrays)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_shapes_and_dtypes(shape, dtype):
    # Shapes and dtypes are fixed at trace time: eval_shape checks them without compiling
    # (and strict dtype promotion would raise here on any silent upcast).
    out = jax.eval_shape(_everything, *_inputs(shape, dtype))
    for leaf in jax.tree_util.tree_leaves(out):
        if leaf.dtype != jnp.bool_:
            assert leaf.dtype == dtype
        assert leaf.shape[: len(shape)] == shape


@pytest.mark.parametrize("dtype", DTYPES)
def test_batched_values_finite(dtype):
    out = _everything_jit(*_inputs((3, 1, 2), dtype))
    for leaf in jax.tree_util.tree_leaves(out):
        assert leaf.dtype in (dtype, jnp.bool_)
        assert bool(jnp.all(jnp.isfinite(leaf))) or leaf.dtype == jnp.bool_


def _vmap_subset(s, q, theta, T, L, V):
    return (
        sc.transform_to_screw_motion(T),
        sc.screw_axis_to_params(sc.screw_axis(q, s, theta), translation_pitch=0.0),
        sc.twist_to_screw(V),
        sc.line_distance(L, V),
        sc.wrench_change_frame(T, V),
        sc.screw_displace_point(s, q, theta, theta, q),
    )


def test_jit_vmap_equivalence():
    args = _inputs((3, 1, 2), jnp.float64, seed=3)
    batched = _everything_jit(*args)  # compiled already by test_batched_values_finite
    expected = (
        batched["motion"],
        batched["params"],
        batched["twist_to_screw"],
        sc.line_distance(args[4], args[5]),
        batched["wrench_frame"],
        batched["displace"],
    )
    got = jax.jit(jax.vmap(_vmap_subset))(*args)
    for a, b in zip(
        jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(expected), strict=True
    ):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-10)
    # jit == eager, for the functions that are cheap to run op by op.
    s, q, theta, T, L, V = args
    for f, xs in (
        (sc.screw_axis, (q, s, theta)),
        (sc.twist_to_screw, (V,)),
        (sc.wrench_change_frame, (T, V)),
        (sc.line_distance, (L, V)),
    ):
        for a, b in zip(
            jax.tree_util.tree_leaves(jax.jit(f)(*xs)),
            jax.tree_util.tree_leaves(f(*xs)),
            strict=True,
        ):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-10)


def test_broadcasting():
    f32 = jnp.float32
    S = jax.ShapeDtypeStruct
    shape = lambda f, *a: jax.eval_shape(f, *a)  # noqa: E731
    assert shape(sc.screw_axis, S((3, 1, 3), f32), S((2, 3), f32), S((), f32)).shape == (3, 2, 6)
    assert shape(sc.twist_change_frame, S((4, 4), f32), S((5, 6), f32)).shape == (5, 6)
    assert shape(sc.wrench_change_frame, S((2, 1, 4, 4), f32), S((3, 6), f32)).shape == (2, 3, 6)
    out = shape(sc.screw_motion_to_transform, S((3,), f32), S((3,), f32), S((5,), f32), S((), f32))
    assert out.shape == (5, 4, 4) and out.dtype == f32
    out = shape(sc.line_distance, S((4, 1, 6), f32), S((2, 6), f32))
    assert out.shape == (4, 2)
    out = shape(sc.transform_to_screw_motion, S((2, 4, 4), f32))
    assert out.theta.shape == (2,) and out.q.shape == (2, 3)


# ------------------------------------------------------------------------------------ gradients


def _grad_loss(T, V, L1, L2):
    m = sc.transform_to_screw_motion(T, translation_pitch=0.0)
    S, theta = sc.twist_to_screw(V)
    params = sc.screw_axis_to_params(V, translation_pitch=0.0)
    back = sc.screw_motion_to_transform(m.s, m.q, m.theta, m.d)
    return (
        jnp.sum(m.s)
        + jnp.sum(m.q)
        + m.h
        + m.theta
        + m.d
        + jnp.sum(back)
        + jnp.sum(S)
        + theta
        + jnp.sum(params.q_point)
        + jnp.sum(params.s_hat)
        + params.h
        + sc.line_distance(L1, L2)
        + jnp.sum(sc.plucker_closest_point(L1))
    )


_grad_all = jax.jit(jax.grad(_grad_loss, argnums=(0, 1, 2, 3)))


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize(
    "case", ["identity", "translation", "pi", "tiny", "zero_twist", "parallel", "generic"]
)
def test_finite_gradients_at_degenerate_inputs(dtype, case):
    rng = np.random.default_rng(11)
    T = {
        "identity": np.eye(4),
        "translation": np_T(np.eye(3), [1.0, 2, 3]),
        "pi": sample_transform(rng, "pi"),
        "tiny": sample_transform(rng, "tiny"),
    }.get(case, sample_transform(rng, "generic"))
    V = {"zero_twist": np.zeros(6), "translation": np.array([0, 0, 0, 1.0, 2, 3])}.get(
        case, rng.normal(size=6)
    )
    u = unit(rng)
    L1 = np.concatenate([u, np.cross([1.0, 0, 0], u)])
    u2 = u if case == "parallel" else unit(rng)
    L2 = np.concatenate([u2, np.cross([0.0, 1, 0], u2)])
    grads = _grad_all(*(jnp.asarray(x, dtype) for x in (T, V, L1, L2)))
    for g in grads:
        assert g.dtype == dtype
        assert bool(jnp.all(jnp.isfinite(g))), case


_loss_jit = jax.jit(_grad_loss)


def test_gradients_match_finite_differences():
    """Reverse-mode gradients of the combined loss vs central differences (float64, generic)."""
    rng = np.random.default_rng(12)
    T = sample_transform(rng, "generic")
    V = rng.normal(size=6)
    u1, u2 = unit(rng), unit(rng)
    args = [
        T,
        V,
        np.concatenate([u1, np.cross([1.0, 0, 0], u1)]),
        np.concatenate([u2, np.cross([0.0, 1, 0], u2)]),
    ]
    grads = _grad_all(*(jnp.asarray(a) for a in args))
    eps = 1e-6
    for k, x in enumerate(args):
        fd = np.zeros(x.size)
        for i in range(x.size):
            hi = [a.copy() for a in args]
            lo = [a.copy() for a in args]
            hi[k].flat[i] += eps
            lo[k].flat[i] -= eps
            fd[i] = (float(_loss_jit(*hi)) - float(_loss_jit(*lo))) / (2 * eps)
        np.testing.assert_allclose(np.asarray(grads[k]).ravel(), fd, rtol=1e-5, atol=1e-5)


# ------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("call", "expected"),
    [
        (lambda: sc.screw_axis(jnp.zeros(2), jnp.zeros(3), 0.0), r"q_point: .*\(\.\.\., 3\)"),
        (lambda: sc.screw_axis_to_params(jnp.zeros(3)), r"S: .*\(\.\.\., 6\)"),
        (lambda: sc.twist_to_screw(jnp.zeros((6, 3))), r"V: .*\(\.\.\., 6\)"),
        (lambda: sc.transform_to_screw_motion(jnp.eye(3)), r"T: .*\(\.\.\., 4, 4\)"),
        (
            lambda: sc.screw_motion_to_transform(jnp.zeros(4), jnp.zeros(3), 0.0, 0.0),
            r"s: .*\(\.\.\., 3\)",
        ),
        (lambda: sc.plucker_transform(jnp.eye(4), jnp.zeros(3)), r"L: .*\(\.\.\., 6\)"),
        (lambda: sc.line_distance(jnp.zeros(6), jnp.zeros(5)), r"L2: .*\(\.\.\., 6\)"),
        (lambda: sc.wrench_change_frame(jnp.eye(4), jnp.zeros(3)), r"F_b: .*\(\.\.\., 6\)"),
        (lambda: sc.twist_change_frame(jnp.eye(3), jnp.zeros(6)), r"T_a_b: .*\(\.\.\., 4, 4\)"),
        (lambda: sc.wrench_from_force(jnp.zeros(3), jnp.zeros(2)), r"force: .*\(\.\.\., 3\)"),
        (lambda: sc.power(jnp.zeros(6), jnp.zeros(3)), r"F: .*\(\.\.\., 6\)"),
    ],
)
def test_bad_shapes(call, expected):
    with pytest.raises(ValueError, match=expected):
        call()
