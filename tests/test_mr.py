"""jaxkin.mr against the `modern_robotics` package itself.

Every facade function is compared with MR on (a) the examples from MR's own docstrings, with
MR computing the expected value, and (b) seeded random inputs in float32 and float64 for batch
shapes (), (4,) and (2, 3), where jaxkin gets the whole batch at once (jitted) and MR is
called in a Python loop. The special cases MR branches on (identity, angle pi, pure
translation) are tested separately; at angle pi the axis sign is arbitrary, so results are
compared through the exponential.
"""

from __future__ import annotations

import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.helpers import DTYPES, assert_close, random_rotvec

mrc = pytest.importorskip("modern_robotics")
Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

from jaxkin import mr  # noqa: E402

MR_SHAPES = ((), (4,), (2, 3))

# One jit wrapper per function, reused by every test (each new shape/dtype compiles once).
# Chapters 4-5 (FKin*, Jacobian*) are tested in test_mr_ch45.py.
CH3 = [name for name in mr.__all__ if not name.startswith(("FKin", "Jacobian", "IKin"))]
_JIT = {name: jax.jit(getattr(mr, name)) for name in CH3}


# ------------------------------------------------------------------------------------------------
# numpy input generators (independent of jaxkin)
# ------------------------------------------------------------------------------------------------


def _skew(w: np.ndarray) -> np.ndarray:
    w = np.asarray(w)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def _se3mat(xi: np.ndarray) -> np.ndarray:
    out = np.zeros(xi.shape[:-1] + (4, 4))
    out[..., :3, :3] = _skew(xi[..., :3])
    out[..., :3, 3] = xi[..., 3:]
    return out


def _rot(rotvec: np.ndarray) -> np.ndarray:
    flat = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix()
    return flat.reshape(rotvec.shape[:-1] + (3, 3))


def _trans(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.zeros(R.shape[:-2] + (4, 4))
    out[..., :3, :3], out[..., :3, 3], out[..., 3, 3] = R, p, 1.0
    return out


def _seed(rng: np.random.Generator) -> int:
    return int(rng.integers(2**31))


def _rotvec(rng, shape, scale=np.pi - 0.05):
    return random_rotvec(_seed(rng), shape, scale=scale)


def _near_so3(rng, shape, noise):
    """Rotations plus Gaussian noise of per-element std `noise`; a third are reflected."""
    M = _rot(_rotvec(rng, shape)) + noise[..., None, None] * rng.normal(size=(*shape, 3, 3))
    flip = rng.uniform(size=shape) < 1 / 3
    return np.where(flip[..., None, None], -M, M)


def _near_se3(rng, shape, noise):
    M = np.zeros((*shape, 4, 4))
    M[..., :3, :3] = _near_so3(rng, shape, noise)
    M[..., :3, 3] = rng.uniform(-2, 2, size=(*shape, 3))
    M[..., 3, :] = [0, 0, 0, 1] + noise[..., None] * rng.normal(size=(*shape, 4))
    return M


def _valid_or_not(rng, shape):
    """Per-element noise: 1e-6 (passes MR's 1e-3 test) or 0.1 (fails it), never in between."""
    return np.where(rng.uniform(size=shape) < 0.5, 1e-6, 0.1)


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _near_proper_se3(rng, shape):
    """4x4 matrices near SE(3) with det R > 0 (the inputs MR's ProjectToSE3 is meant for)."""
    M = np.zeros((*shape, 4, 4))
    M[..., :3, :3] = _rot(_rotvec(rng, shape)) + 0.05 * rng.normal(size=(*shape, 3, 3))
    M[..., :3, 3] = rng.uniform(-2, 2, size=(*shape, 3))
    M[..., 3, :] = [0, 0, 0, 1] + 0.01 * rng.normal(size=(*shape, 4))
    return M


def _axisang6_input(rng, shape):
    xi = rng.normal(size=(*shape, 6))
    kind = rng.integers(0, 3, size=shape)  # 0: screw, 1: pure translation, 2: tiny rotation
    xi[..., :3] *= np.where(kind == 0, 1.0, np.where(kind == 1, 0.0, 1e-8))[..., None]
    return (xi,)


# name -> (rng, shape) -> tuple of float64 numpy inputs, one per argument, full batch shape
GENERATORS = {
    "NearZero": lambda rng, s: (
        rng.choice([-1.0, 1.0], size=s) * 10.0 ** rng.uniform(-8.0, -4.0, size=s),
    ),
    "Normalize": lambda rng, s: (rng.normal(size=(*s, 3)),),
    "RotInv": lambda rng, s: (_rot(_rotvec(rng, s)),),
    "VecToso3": lambda rng, s: (rng.normal(size=(*s, 3)),),
    "so3ToVec": lambda rng, s: (_skew(rng.normal(size=(*s, 3))),),
    "AxisAng3": lambda rng, s: (_rotvec(rng, s, scale=2 * np.pi),),
    "MatrixExp3": lambda rng, s: (_skew(_rotvec(rng, s, scale=2 * np.pi)),),
    "MatrixLog3": lambda rng, s: (_rot(_rotvec(rng, s)),),
    "RpToTrans": lambda rng, s: (_rot(_rotvec(rng, s)), rng.uniform(-2, 2, size=(*s, 3))),
    "TransToRp": lambda rng, s: (_trans(_rot(_rotvec(rng, s)), rng.uniform(-2, 2, (*s, 3))),),
    "TransInv": lambda rng, s: (_trans(_rot(_rotvec(rng, s)), rng.uniform(-2, 2, (*s, 3))),),
    "VecTose3": lambda rng, s: (rng.normal(size=(*s, 6)),),
    "se3ToVec": lambda rng, s: (_se3mat(rng.normal(size=(*s, 6))),),
    "Adjoint": lambda rng, s: (_trans(_rot(_rotvec(rng, s)), rng.uniform(-2, 2, (*s, 3))),),
    "ScrewToAxis": lambda rng, s: (
        rng.uniform(-2, 2, size=(*s, 3)),
        _unit(rng.normal(size=(*s, 3))),
        rng.normal(size=s),
    ),
    "AxisAng6": _axisang6_input,
    "MatrixExp6": lambda rng, s: (
        _se3mat(np.concatenate([_rotvec(rng, s, 2 * np.pi), rng.normal(size=(*s, 3))], -1)),
    ),
    "MatrixLog6": lambda rng, s: (_trans(_rot(_rotvec(rng, s)), rng.uniform(-2, 2, (*s, 3))),),
    "ProjectToSO3": lambda rng, s: (_rot(_rotvec(rng, s)) + 0.05 * rng.normal(size=(*s, 3, 3)),),
    "ProjectToSE3": lambda rng, s: (_near_proper_se3(rng, s),),
    "DistanceToSO3": lambda rng, s: (_near_so3(rng, s, np.full(s, 0.05)),),
    "DistanceToSE3": lambda rng, s: (_near_se3(rng, s, np.full(s, 0.05)),),
    "TestIfSO3": lambda rng, s: (_near_so3(rng, s, _valid_or_not(rng, s)),),
    "TestIfSE3": lambda rng, s: (_near_se3(rng, s, _valid_or_not(rng, s)),),
}


# ------------------------------------------------------------------------------------------------
# running MR element by element and comparing
# ------------------------------------------------------------------------------------------------


def _mr_loop(name: str, args: tuple[np.ndarray, ...], shape: tuple[int, ...]):
    """Call MR's `name` once per batch element and stack the results to the batch shape."""
    fn = getattr(mrc, name)
    with np.errstate(all="ignore"):  # MR's arccos/divisions warn at its edge cases (angle pi)
        results = [fn(*(np.asarray(a)[idx] for a in args)) for idx in np.ndindex(*shape)]

    def stack(items):
        arr = np.array([np.asarray(x) for x in items])
        return arr.reshape(shape + arr.shape[1:])

    if isinstance(results[0], tuple):
        return tuple(stack([r[k] for r in results]) for k in range(len(results[0])))
    return stack(results)


def _compare(actual, expected, dtype, scale: float = 1.0) -> None:
    if isinstance(expected, tuple):
        assert isinstance(actual, tuple) and len(actual) == len(expected)
        for a, e in zip(actual, expected, strict=True):
            _compare(a, e, dtype, scale)
        return
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    if expected.dtype == np.bool_:
        assert actual.dtype == jnp.bool_
        np.testing.assert_array_equal(np.asarray(actual), expected)
    else:
        assert actual.dtype == dtype, (actual.dtype, dtype)
        assert_close(actual, expected, dtype, scale)


# Float32 tolerance multipliers, for outputs that are not O(1)-conditioned in their inputs.
F32_SCALE = {
    "MatrixLog6": 10.0,  # translation part, |p| up to 2*sqrt(3), through V^-1(theta)
    "TransInv": 5.0,  # -R^T p, |p| up to 2*sqrt(3)
    "Adjoint": 5.0,  # [p] R
    "DistanceToSE3": 5.0,
    "ProjectToSO3": 5.0,  # SVD in float32
    "ProjectToSE3": 5.0,
}


def _as_dtype(args, dtype):
    """Round the inputs to `dtype` once; MR sees those same rounded values, in float64."""
    ours = tuple(jnp.asarray(np.asarray(a, dtype=jnp.dtype(dtype))) for a in args)
    theirs = tuple(np.asarray(a, dtype=jnp.dtype(dtype)).astype(np.float64) for a in args)
    return ours, theirs


@pytest.mark.parametrize("name", CH3)
@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
@pytest.mark.parametrize("shape", MR_SHAPES, ids=str)
def test_random_batched_against_mr(name, dtype, shape):
    rng = np.random.default_rng(zlib.crc32(f"{name}{shape}".encode()))  # stable across runs
    ours_in, mr_in = _as_dtype(GENERATORS[name](rng, shape), dtype)
    actual = _JIT[name](*ours_in)
    expected = _mr_loop(name, mr_in, shape)
    scale = F32_SCALE.get(name, 1.0) if jnp.dtype(dtype) == jnp.float32 else 1.0
    _compare(actual, expected, dtype, scale)


@pytest.mark.parametrize("name", CH3)
def test_jit_matches_eager(name):
    rng = np.random.default_rng(7)
    args, _ = _as_dtype(GENERATORS[name](rng, (4,)), jnp.float64)
    eager = getattr(mr, name)(*args)
    jitted = _JIT[name](*args)
    for e, j in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted), strict=True
    ):
        assert e.dtype == j.dtype and e.shape == j.shape
        if e.dtype == jnp.bool_:
            np.testing.assert_array_equal(np.asarray(e), np.asarray(j))
        else:
            assert_close(j, e, jnp.float64)


# ------------------------------------------------------------------------------------------------
# MR's docstring examples (inputs from the docstrings, expected values computed by MR)
# ------------------------------------------------------------------------------------------------

_R_PERM = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
_SKEW123 = [[0, -3, 2], [3, 0, -1], [-2, 1, 0]]
_T_EX = [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 3], [0, 0, 0, 1]]
_SE3_123 = [[0, -3, 2, 4], [3, 0, -1, 5], [-2, 1, 0, 6], [0, 0, 0, 0]]
_NEAR_SO3 = [[0.675, 0.150, 0.720], [0.370, 0.771, -0.511], [-0.630, 0.619, 0.472]]
_NEAR_SE3 = [
    [0.675, 0.150, 0.720, 1.2],
    [0.370, 0.771, -0.511, 5.4],
    [-0.630, 0.619, 0.472, 3.6],
    [0.003, 0.002, 0.010, 0.9],
]
_NOT_SO3 = [[1.0, 0.0, 0.0], [0.0, 0.1, -0.95], [0.0, 1.0, 0.1]]
_NOT_SE3 = [
    [1.0, 0.0, 0.0, 1.2],
    [0.0, 0.1, -0.95, 1.5],
    [0.0, 1.0, 0.1, -0.9],
    [0.0, 0.0, 0.1, 0.98],
]

DOCSTRING_EXAMPLES = {
    "NearZero": (-1e-7,),
    "Normalize": ([1, 2, 3],),
    "RotInv": (_R_PERM,),
    "VecToso3": ([1, 2, 3],),
    "so3ToVec": (_SKEW123,),
    "AxisAng3": ([1, 2, 3],),
    "MatrixExp3": (_SKEW123,),
    "MatrixLog3": (_R_PERM,),
    "RpToTrans": ([[1, 0, 0], [0, 0, -1], [0, 1, 0]], [1, 2, 5]),
    "TransToRp": (_T_EX,),
    "TransInv": (_T_EX,),
    "VecTose3": ([1, 2, 3, 4, 5, 6],),
    "se3ToVec": (_SE3_123,),
    "Adjoint": (_T_EX,),
    "ScrewToAxis": ([3, 0, 0], [0, 0, 1], 2),
    "AxisAng6": ([1, 0, 0, 1, 2, 3],),
    "MatrixExp6": (
        [
            [0, 0, 0, 0],
            [0, 0, -1.57079632, 2.35619449],
            [0, 1.57079632, 0, 2.35619449],
            [0, 0, 0, 0],
        ],
    ),
    "MatrixLog6": (_T_EX,),
    "ProjectToSO3": (_NEAR_SO3,),
    "ProjectToSE3": (_NEAR_SE3,),
    "DistanceToSO3": (_NOT_SO3,),
    "DistanceToSE3": (_NOT_SE3,),
    "TestIfSO3": (_NOT_SO3,),
    "TestIfSE3": (_NOT_SE3,),
}


def test_docstring_examples_cover_every_function():
    assert set(DOCSTRING_EXAMPLES) == set(CH3) == set(GENERATORS)


@pytest.mark.parametrize("name", CH3)
def test_docstring_example(name):
    args = tuple(np.asarray(a, np.float64) for a in DOCSTRING_EXAMPLES[name])
    expected = getattr(mrc, name)(*args)
    actual = _JIT[name](*args)  # unbatched float64: reuses test_random_batched's executables
    if isinstance(expected, tuple):
        assert isinstance(actual, tuple) and len(actual) == len(expected)
        pairs = zip(actual, expected, strict=True)
    else:
        pairs = [(actual, expected)]
    for a, e in pairs:
        e = np.asarray(e)
        assert a.shape == e.shape
        if e.dtype == np.bool_:
            assert a.dtype == jnp.bool_
            np.testing.assert_array_equal(np.asarray(a), e)
        else:
            assert jnp.issubdtype(a.dtype, jnp.floating)
            assert_close(a, e, jnp.float64)


def test_python_lists_and_ints_accepted():
    """MR users pass nested lists of ints; those arrive as JAX's default float."""
    T = mr.RpToTrans([[1, 0, 0], [0, 0, -1], [0, 1, 0]], [1, 2, 5])
    assert T.dtype == jnp.float64
    assert_close(
        T, mrc.RpToTrans(np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), np.array([1, 2, 5]))
    )
    assert_close(mr.ScrewToAxis([3, 0, 0], [0, 0, 1], 2), mrc.ScrewToAxis([3, 0, 0], [0, 0, 1], 2))
    S = mr.ScrewToAxis(jnp.array([3.0, 0, 0], jnp.float32), jnp.array([0.0, 0, 1], jnp.float32), 2)
    assert S.dtype == jnp.float32  # a Python pitch does not upcast float32 axes
    assert bool(mr.NearZero(-1e-7)) and not bool(mr.NearZero(2e-6))


# ------------------------------------------------------------------------------------------------
# the special cases MR branches on
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
def test_log_at_identity(dtype):
    eye3 = np.eye(3)
    T = _trans(eye3, np.array([0.3, -1.2, 2.0]))
    _compare(_JIT["MatrixLog3"](jnp.asarray(eye3, dtype)), mrc.MatrixLog3(eye3), dtype)
    ours_in, mr_in = _as_dtype((T,), dtype)
    _compare(_JIT["MatrixLog6"](*ours_in), mrc.MatrixLog6(*mr_in), dtype)


def _pi_axes() -> np.ndarray:
    axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [0, 1, -1], [1, 1, 1]]
    axes += list(np.random.default_rng(3).normal(size=(5, 3)))
    return _unit(np.array(axes, dtype=np.float64))


def _mr_roundtrips(name_log, name_exp, theirs, target) -> np.ndarray:
    """Where MR's own logarithm exponentiates back to `target` (MR misses some pi rotations).

    MR decides "angle pi" by `(tr R - 1) / 2 <= -1`; when rounding leaves the trace a hair
    above -1 it takes its arccos branch with sin(theta) ~ 1e-8 and returns noise. Those
    elements say nothing about jaxkin and are left out of the comparison with MR.
    """
    back = _mr_loop(name_exp, (np.nan_to_num(theirs),), theirs.shape[:1])
    err = np.max(np.abs(back - target), axis=(-1, -2))
    return np.isfinite(theirs).all(axis=(-1, -2)) & (err < 1e-8)


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
def test_log3_at_pi(dtype):
    """At theta = pi both signs of the axis are logarithms: compare via exp and up to sign."""
    axes = _pi_axes()
    R = 2.0 * axes[:, :, None] * axes[:, None, :] - np.eye(3)  # rotation by pi about each axis
    # MR gets the float64 matrices: rounded to float32 they are no longer exactly at pi, and
    # MR's arccos branch then loses all precision (its problem, not the one tested here).
    ours = _JIT["MatrixLog3"](jnp.asarray(R, dtype))
    theirs = _mr_loop("MatrixLog3", (R,), (len(axes),))
    scale = 10.0 if jnp.dtype(dtype) == jnp.float32 else 1.0  # sqrt(1 + R_ii) near pi
    # jaxkin's logarithm exponentiates back to R and has angle pi, ...
    assert_close(_JIT["MatrixExp3"](ours), R, dtype, scale)
    w = np.asarray(mr.so3ToVec(ours), np.float64)
    assert_close(np.linalg.norm(w, axis=-1), np.full(len(axes), np.pi), dtype, scale)
    # ... with an axis equal to MR's up to sign, wherever MR's own answer is right.
    ok = _mr_roundtrips("MatrixLog3", "MatrixExp3", theirs, R)
    assert ok[:3].all()  # the coordinate axes at least
    w_mr = _mr_loop("so3ToVec", (theirs[ok],), (int(ok.sum()),))
    sign = np.sign(np.sum(w[ok] * w_mr, axis=-1, keepdims=True))
    assert_close(w[ok], sign * w_mr, dtype, scale)


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
def test_log6_at_pi(dtype):
    axes = _pi_axes()
    R = 2.0 * axes[:, :, None] * axes[:, None, :] - np.eye(3)
    T = _trans(R, np.random.default_rng(4).uniform(-2, 2, size=(len(axes), 3)))
    ours = _JIT["MatrixLog6"](jnp.asarray(T, dtype))
    theirs = _mr_loop("MatrixLog6", (T,), (len(axes),))  # float64 input, as in test_log3_at_pi
    scale = 10.0 if jnp.dtype(dtype) == jnp.float32 else 1.0
    assert_close(_JIT["MatrixExp6"](ours), T, dtype, scale)
    # Where MR is right and both chose the same axis sign, the whole logarithm agrees.
    ok = _mr_roundtrips("MatrixLog6", "MatrixExp6", theirs, T)
    assert ok[:3].all()
    w_ours = np.asarray(mr.se3ToVec(ours), np.float64)[ok]
    w_mr = _mr_loop("se3ToVec", (theirs[ok],), (int(ok.sum()),))
    agree = np.sum(w_ours[:, :3] * w_mr[:, :3], axis=-1) > 0
    assert agree.any()
    assert_close(w_ours[agree], w_mr[agree], dtype, scale)


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
def test_log_near_pi_matches_mr(dtype):
    """theta = pi - 1e-3: no ambiguity, so jaxkin must match MR (which gets float64 input)."""
    axes = _pi_axes()
    R = _rot(axes * (np.pi - 1e-3))
    T = _trans(R, np.random.default_rng(5).uniform(-2, 2, size=(len(axes), 3)))
    scale = 10.0 if jnp.dtype(dtype) == jnp.float32 else 1e3  # MR: arccos near -1 (1e-13 off)
    for name, x in (("MatrixLog3", R), ("MatrixLog6", T)):
        expected = _mr_loop(name, (x,), (len(axes),))
        _compare(_JIT[name](jnp.asarray(x, dtype)), expected, dtype, scale)


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
def test_exp_below_mr_threshold(dtype):
    """Below |omega| = 1e-6 MR returns I exactly; jaxkin's series is exact (I + [w] + O(w^2))."""
    w = np.array([3e-7, -2e-7, 5e-7])
    W, v = _skew(w), np.array([0.5, -1.0, 2.0])
    R = _JIT["MatrixExp3"](jnp.asarray(W, dtype))
    assert_close(R, np.eye(3) + W + 0.5 * W @ W, dtype)
    np.testing.assert_allclose(np.asarray(R, np.float64), mrc.MatrixExp3(W), rtol=0, atol=1e-6)
    T = _JIT["MatrixExp6"](jnp.asarray(_se3mat(np.r_[w, v]), dtype))
    assert_close(T[:3, :3], np.eye(3) + W + 0.5 * W @ W, dtype)
    assert_close(T[:3, 3], v + 0.5 * W @ v, dtype)


def test_axisang6_pure_translation_and_zero():
    S, theta = mr.AxisAng6(jnp.array([0.0, 0.0, 0.0, 3.0, 0.0, 4.0]))
    S_mr, theta_mr = mrc.AxisAng6(np.array([0.0, 0.0, 0.0, 3.0, 0.0, 4.0]))
    assert_close(S, S_mr)
    assert_close(theta, theta_mr)
    S0, theta0 = mr.AxisAng6(jnp.zeros(6))  # MR: 0/0 = NaN; jaxkin: zeros
    np.testing.assert_array_equal(np.asarray(S0), np.zeros(6))
    assert float(theta0) == 0.0
    axis0, angle0 = mr.AxisAng3(jnp.zeros(3))
    np.testing.assert_array_equal(np.asarray(axis0), np.zeros(3))
    assert float(angle0) == 0.0


# ------------------------------------------------------------------------------------------------
# conventions: broadcasting, booleans, gradients, bad shapes
# ------------------------------------------------------------------------------------------------


def test_broadcasting_arguments():
    rng = np.random.default_rng(11)
    R = _rot(_rotvec(rng, (4,)))
    p = rng.uniform(-1, 1, size=3)
    T = mr.RpToTrans(jnp.asarray(R), jnp.asarray(p))
    assert T.shape == (4, 4, 4)
    assert_close(T, _mr_loop("RpToTrans", (R, np.broadcast_to(p, (4, 3))), (4,)))
    q, s, h = rng.normal(size=(2, 1, 3)), _unit(rng.normal(size=(3, 3))), 0.5
    S = mr.ScrewToAxis(jnp.asarray(q), jnp.asarray(s), h)
    assert S.shape == (2, 3, 6)
    qb, sb = np.broadcast_arrays(q, s)
    assert_close(S, _mr_loop("ScrewToAxis", (qb, sb, np.full((2, 3), h)), (2, 3)))


def test_predicates_return_bool_arrays():
    assert mr.NearZero(jnp.zeros((2, 3))).dtype == jnp.bool_
    assert mr.NearZero(jnp.zeros((2, 3))).shape == (2, 3)
    assert mr.TestIfSO3(jnp.broadcast_to(jnp.eye(3), (5, 3, 3))).shape == (5,)
    assert bool(mr.TestIfSE3(jnp.eye(4)))
    assert not bool(mr.TestIfSO3(-jnp.eye(3)))


def test_gradients_finite_at_special_points():
    """Gradients through the facade's own arithmetic (log/exp gradients are tested in so3/se3)."""
    grad = lambda f, x: np.asarray(jax.jit(jax.grad(f))(x))  # noqa: E731
    f_exp6 = lambda X: jnp.sum(mr.MatrixExp6(X))  # noqa: E731
    f_axisang6 = lambda x: jnp.sum(mr.AxisAng6(x)[0]) + mr.AxisAng6(x)[1]  # noqa: E731
    f_axisang3 = lambda x: jnp.sum(mr.AxisAng3(x)[0]) + mr.AxisAng3(x)[1]  # noqa: E731
    assert np.isfinite(grad(f_exp6, jnp.zeros((4, 4)))).all()
    assert np.isfinite(grad(f_axisang6, jnp.array([0.0, 0, 0, 1, 2, 2]))).all()  # pure translation
    assert np.isfinite(grad(f_axisang6, jnp.zeros(6))).all()
    assert np.isfinite(grad(f_axisang3, jnp.zeros(3))).all()
    assert np.isfinite(grad(lambda x: jnp.sum(mr.Normalize(x)), jnp.zeros(3))).all()


@pytest.mark.parametrize(
    "name, bad",
    [
        ("AxisAng3", np.zeros(4)),
        ("AxisAng6", np.zeros(5)),
        ("MatrixExp3", np.zeros((4, 4))),
        ("MatrixExp6", np.zeros((3, 3))),
        ("MatrixLog6", np.zeros((3, 4))),
        ("VecTose3", np.zeros(3)),
        ("Normalize", np.float64(1.0)),
    ],
)
def test_bad_trailing_shape_raises(name, bad):
    with pytest.raises(ValueError):
        getattr(mr, name)(bad)
