"""Parallel mechanisms: Stewart-Gough platform and Delta robot (jaxkin.kinematics.parallel).

Oracles: leg lengths computed with scipy's Rotation, IK/FK round trips, the Dietmaier (1998)
platform with 40 real assembly modes (plus its published pose), central finite differences
of re-solved FK for the implicit gradients (float64), the loop equations of the Delta
checked directly, and Grübler's formula.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin.kinematics import parallel as par
from jaxkin.lie import se3

F64 = jnp.float64


def _hexapod(dtype=F64):
    """A general 6-6 platform about 1 m tall: paired anchors (base pairs at 0, 120, 240 deg,
    platform pairs at 60, 180, 300 deg, legs crossing between them), jittered off symmetry."""
    rng = np.random.default_rng(3)
    ang_b = np.deg2rad([-10, 10, 110, 130, 230, 250]) + rng.uniform(-0.05, 0.05, 6)
    ang_p = np.deg2rad([-50, 50, 70, 170, 190, 290]) + rng.uniform(-0.05, 0.05, 6)
    b = np.stack([np.cos(ang_b), np.sin(ang_b), rng.uniform(-0.05, 0.05, 6)], -1)
    p = 0.5 * np.stack([np.cos(ang_p), np.sin(ang_p), rng.uniform(-0.05, 0.05, 6)], -1)
    return par.stewart_platform(b, p, dtype)


def _poses(n, seed, dtype=F64):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.uniform(-0.3, 0.3, (n, 3))).as_matrix()
    t = np.array([0.0, 0.0, 1.0]) + rng.uniform(-0.15, 0.15, (n, 3))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R, t
    return T.astype(dtype)


@jax.jit
def _fk64(platform, lengths, T0):
    return par.stewart_forward_kinematics(platform, lengths, T0, iterations=40)


def test_stewart_inverse_kinematics_matches_scipy_rotations():
    plat = _hexapod()
    T = _poses(5, 0)
    b, p = np.asarray(plat.base_points), np.asarray(plat.platform_points)
    expected = np.linalg.norm(
        np.einsum("nij,kj->nki", T[:, :3, :3], p) + T[:, None, :3, 3] - b, axis=-1)
    np.testing.assert_allclose(par.stewart_inverse_kinematics(plat, T), expected, atol=1e-12)
    g = par.stewart_constraints(plat, T, expected)
    assert np.abs(np.asarray(g)).max() < 1e-12


def test_stewart_constraint_jacobian_matches_autodiff():
    plat = _hexapod()
    T = jnp.asarray(_poses(3, 1))
    L = par.stewart_inverse_kinematics(plat, T) + 0.01

    def g_of_xi(xi):
        return par.stewart_constraints(plat, T @ se3.exp(xi), L)

    J_ad = jax.jit(jax.jacfwd(g_of_xi))(jnp.zeros((3, 6), F64))  # (3, 6, 3, 6)
    J_ad = jnp.einsum("aibj->aij", J_ad * jnp.eye(3, dtype=F64)[:, None, :, None])
    np.testing.assert_allclose(par.stewart_constraint_jacobian(plat, T), J_ad, atol=1e-12)


def test_stewart_forward_kinematics_round_trip_batched():
    plat = _hexapod()
    T = jnp.asarray(_poses(16, 2))
    L = par.stewart_inverse_kinematics(plat, T)
    seeds = T @ se3.exp(jnp.asarray(np.random.default_rng(4).normal(0, 0.05, (16, 6))))
    sol = _fk64(plat, L, seeds)
    assert sol.T.shape == (16, 4, 4) and bool(jnp.all(sol.converged))
    np.testing.assert_allclose(sol.T, T, atol=1e-9)
    assert float(jnp.max(sol.residual)) < 1e-12


def test_stewart_forward_kinematics_float32_keeps_dtype():
    plat = _hexapod(jnp.float32)
    T = jnp.asarray(_poses(4, 5, np.float32))
    L = par.stewart_inverse_kinematics(plat, T)
    sol = jax.jit(par.stewart_forward_kinematics)(
        plat, L, T @ se3.exp(jnp.full((6,), 0.02, jnp.float32)))
    assert sol.T.dtype == jnp.float32 and bool(jnp.all(sol.converged))
    np.testing.assert_allclose(sol.T, T, atol=2e-4)


def test_stewart_implicit_gradients_match_finite_differences_of_resolved_fk():
    plat = _hexapod()
    T_true = jnp.asarray(_poses(1, 6)[0])
    L = par.stewart_inverse_kinematics(plat, T_true)
    T0 = T_true @ se3.exp(jnp.full((6,), 0.03, F64))

    def fk(lengths, base):
        return _fk64(plat._replace(base_points=base), lengths, T0).T

    J_len_fwd = jax.jit(jax.jacfwd(fk, argnums=0))(L, plat.base_points)
    J_len_rev, J_base = jax.jit(jax.jacrev(fk, argnums=(0, 1)))(L, plat.base_points)
    h = 1e-6
    fd_len = np.stack([(fk(L.at[i].add(h), plat.base_points)
                        - fk(L.at[i].add(-h), plat.base_points)) / (2 * h) for i in range(6)], -1)
    for J in (J_len_fwd, J_len_rev):
        np.testing.assert_allclose(J, fd_len, atol=1e-6 * np.abs(fd_len).max())
    for i, k in ((0, 0), (2, 1), (5, 2)):
        Bp = plat.base_points.at[i, k].add(h)
        Bm = plat.base_points.at[i, k].add(-h)
        fd = (fk(L, Bp) - fk(L, Bm)) / (2 * h)
        np.testing.assert_allclose(J_base[..., i, k], fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
    # The tangent is a tangent of SE(3): T^-1 dT is an se(3) matrix.
    X = jnp.einsum("ij,jkl->ikl", se3.inverse(fk(L, plat.base_points)), J_len_fwd)
    np.testing.assert_allclose(X[:3, :3] + jnp.swapaxes(X[:3, :3], 0, 1), 0, atol=1e-9)
    np.testing.assert_allclose(X[3], 0, atol=1e-12)


# Dietmaier (1998): one of the 40 poses, as published with the platform (genSGP type 100).
_R_PUBLISHED = np.array([
    [-0.040450357031281, -0.932229494397471, 0.359599691867884],
    [0.983337493748685, 0.026695523074364, 0.179818582009314],
    [-0.177231887661606, 0.360881585597300, 0.915616371179918]])
_T_PUBLISHED = np.array([0.955868038233880, -0.046995628998516, -0.290013283037649])


@pytest.mark.slow
def test_dietmaier_platform_has_40_real_assembly_modes():
    plat, L = par.dietmaier_platform(F64)
    modes = par.stewart_assembly_modes(plat, L, num_seeds=16384, iterations=100, key=2)
    assert modes.T.shape == (40, 4, 4), f"found {len(modes.T)} modes, hits {modes.hits}"
    # Each is a real solution: closed-form leg lengths reproduce the given ones...
    legs = np.asarray(par.stewart_inverse_kinematics(plat, jnp.asarray(modes.T)))
    np.testing.assert_allclose(legs, np.broadcast_to(np.asarray(L), legs.shape), atol=1e-9)
    R = modes.T[:, :3, :3]
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", R, R), np.broadcast_to(np.eye(3),
                               R.shape), atol=1e-10)
    assert np.all(np.linalg.det(R) > 0)
    # ...and they are distinct.
    D = np.linalg.norm(R[:, None] - R[None], axis=(-1, -2)) + np.linalg.norm(
        modes.T[:, None, :3, 3] - modes.T[None, :, :3, 3], axis=-1)
    np.fill_diagonal(D, np.inf)
    assert D.min() > 1e-3
    d_pub = (np.linalg.norm(R - _R_PUBLISHED, axis=(-1, -2))
             + np.linalg.norm(modes.T[:, :3, 3] - _T_PUBLISHED, axis=-1))
    assert d_pub.min() < 1e-10


def test_grubler_mobility_of_the_parallel_mechanisms():
    assert jaxkin.grubler(*par.stewart_topology()) == 6
    assert jaxkin.grubler(*par.delta_topology()) == 3
    # Both rod ends spherical: Grübler adds the six idle spins of the rods.
    n, joints = par.delta_topology()
    assert jaxkin.grubler(n, tuple("S" if j == "U" else j for j in joints)) == 9


# ---- Delta --------------------------------------------------------------------------------

DELTA = par.delta_robot(0.2, 0.05, 0.3, 0.8, F64)
_delta_fk = jax.jit(par.delta_forward_kinematics)
_delta_ik = jax.jit(par.delta_inverse_kinematics)


def _elbow_out(theta, P):
    """Independent branch test: the elbow lies beyond the hinge-to-attachment line, outwards."""
    u = np.stack([np.cos(np.deg2rad([0, 120, 240])), np.sin(np.deg2rad([0, 120, 240]))], -1)
    x = np.einsum("nk,ik->ni", P[..., :2], u) + 0.05  # radial coordinate of the attachment
    ex, ez = np.cos(theta), -np.sin(theta)
    return (x - 0.2) * ez - P[..., None, 2] * ex > 0  # 2-D cross (E - B) x e > 0


def test_delta_forward_kinematics_closes_the_loops_and_inverts():
    theta = jnp.asarray(np.random.default_rng(0).uniform(-0.5, 1.2, (256, 3)))
    fk = _delta_fk(DELTA, theta)
    assert bool(jnp.all(fk.valid))
    P = np.asarray(fk.position)
    phi = np.deg2rad([0, 120, 240])
    u = np.stack([np.cos(phi), np.sin(phi), np.zeros(3)], -1)
    th = np.asarray(theta)
    J = (0.2 + 0.3 * np.cos(th))[..., None] * u + (-0.3 * np.sin(th))[..., None] * [0, 0, 1]
    np.testing.assert_allclose(np.linalg.norm(P[:, None] + 0.05 * u - J, axis=-1), 0.8,
                               atol=1e-12)
    assert np.all(P[:, 2] < J[..., 2].min(-1))  # the working mode hangs below the elbows
    ik = _delta_ik(DELTA, fk.position)
    assert bool(jnp.all(ik.valid))
    out = _elbow_out(th, P)
    assert out.all(axis=-1).mean() > 0.9
    np.testing.assert_allclose(np.asarray(ik.theta)[out], th[out], atol=1e-10)
    np.testing.assert_allclose(_delta_fk(DELTA, ik.theta).position, P, atol=1e-12)


def test_delta_outside_the_workspace_is_finite_and_flagged():
    far = jnp.asarray([[0.0, 0.0, -2.0], [1.5, 0.0, -0.5], [0.0, 0.0, -0.7]])
    ik = _delta_ik(DELTA, far)
    assert np.all(np.isfinite(np.asarray(ik.theta)))
    np.testing.assert_array_equal(np.asarray(ik.valid).all(-1), [False, False, True])
    g = jax.jit(jax.grad(lambda p: jnp.sum(_delta_ik(DELTA, p).theta)))(far)
    assert np.all(np.isfinite(np.asarray(g)))
    # Short forearms, arms horizontal: the sphere centres' circumradius 0.45 exceeds l = 0.3.
    short = DELTA._replace(forearm=jnp.asarray(0.3, F64))
    fk = _delta_fk(short, jnp.asarray([[0.0, 0.0, 0.0], [1.2, 1.2, 1.2]]))
    np.testing.assert_array_equal(np.asarray(fk.valid), [False, True])
    gf = jax.jit(jax.grad(lambda t: jnp.sum(_delta_fk(short, t).position)))(jnp.zeros(3, F64))
    assert np.all(np.isfinite(np.asarray(fk.position))) and np.all(np.isfinite(np.asarray(gf)))


def test_delta_vmap_and_batch_shapes_agree():
    theta = jnp.asarray(np.random.default_rng(1).uniform(-0.3, 0.9, (2, 3, 3)))
    a = par.delta_forward_kinematics(DELTA, theta).position
    b = jax.jit(jax.vmap(jax.vmap(lambda t: _delta_fk(DELTA, t).position)))(theta)
    np.testing.assert_allclose(a, b, atol=1e-14)
    assert par.delta_inverse_kinematics(DELTA, a).theta.shape == (2, 3, 3)


def test_delta_workspace_map_voxels_are_reachable():
    counts, origin, vs = par.delta_workspace(DELTA, samples=20_000, voxel_size=0.05)
    assert counts.sum() == 20_000  # every angle triple in [-pi/2, pi/2]^3 assembles here
    idx = np.argwhere(counts > 0)
    centres = origin + vs * (idx + 0.5)
    # Most reached voxel centres are reachable (boundary voxels may be partly outside).
    assert np.asarray(_delta_ik(DELTA, jnp.asarray(centres)).valid).all(-1).mean() > 0.8
