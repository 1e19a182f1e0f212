"""Analytic Jacobians and rate maps against autodiff of the parameterised FK orientation.

The oracle is independent of the closed forms: jax.jacfwd of
rotations.matrix_to_euler / so3.log / rotations.matrix_to_quat applied to jaxkin.link_pose.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.kinematics import analytic as an
from jaxkin.lie import rotations as rot
from jaxkin.lie import so3
from jaxkin.model.robot import RobotBuilder

# (seq, extrinsic) covering all 24 Euler conventions.
CONVENTIONS = [(s, ext) for s in rot.EULER_SEQUENCES for ext in (False, True)]
TAIT_BRYAN = rot.EULER_SEQUENCES[:6]


def _rotation_oracle(R_fn, x, frame):
    """Columns vee(dR/dx_k R^T) (world) or vee(R^T dR/dx_k) (body), by forward-mode autodiff.

    R_fn maps (B, k) parameters to (B, 3, 3) rotations; returns (B, 3, k).
    """
    k = x.shape[-1]
    R, dR = jax.vmap(lambda t: jax.jvp(R_fn, (x,), (jnp.broadcast_to(t, x.shape),)),
                     out_axes=(None, 0))(jnp.eye(k, dtype=x.dtype))
    Rt = jnp.swapaxes(R, -1, -2)
    W = dR @ Rt if frame in ("world", "space") else Rt @ dR
    return jnp.moveaxis(so3.vee(W), 0, -1)


def _sigma_min(E):
    return np.linalg.svd(np.asarray(E), compute_uv=False)[..., -1]


@jax.jit
def _all_euler_rate_maps(angles):
    """(24, B, 3, 3) closed forms and autodiff oracles (world frame), one compilation."""
    got, want = [], []
    for seq, ext in CONVENTIONS:
        def R_fn(x, s=seq, e=ext):
            return rot.euler_to_matrix(x, s, extrinsic=e)

        got.append(an.rate_map(angles, "euler", seq, extrinsic=ext))
        want.append(_rotation_oracle(R_fn, angles, "world"))
    return jnp.stack(got), jnp.stack(want), an.rate_map(angles, "euler", "xyz")


def test_euler_rate_map_matches_autodiff_all_conventions():
    angles = jnp.asarray(np.random.default_rng(0).uniform(-np.pi, np.pi, (4, 3)))
    got, want, lower_xyz = _all_euler_rate_maps(angles)
    assert got.shape == (24, 4, 3, 3)
    np.testing.assert_allclose(got, want, atol=1e-12)
    # Lower-case names are extrinsic (scipy's rule), as in jaxkin.lie.rotations.
    np.testing.assert_allclose(lower_xyz, got[CONVENTIONS.index(("XYZ", True))], atol=0)


def test_euler_rate_map_textbook_zyx():
    # Intrinsic Z-Y-X (yaw a, pitch b, roll c), world frame:
    # omega = [[0, -sa, ca cb], [0, ca, sa cb], [1, 0, -sb]] (adot, bdot, cdot).
    a, b, c = 0.3, -0.4, 1.1
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    want = np.array([[0, -sa, ca * cb], [0, ca, sa * cb], [1, 0, -sb]])
    np.testing.assert_allclose(an.rate_map(jnp.array([a, b, c]), "euler", "ZYX"), want,
                               atol=1e-15)
    # det E = -cos(pitch): singular at gimbal lock.
    np.testing.assert_allclose(np.linalg.det(want), -cb, atol=1e-15)


BODY_CASES = [("euler", "ZYX", None), ("euler", "xzx", None), ("euler", "YZX", True),
              ("rotvec", "ZYX", None), ("quat", "ZYX", None)]


def _params_to_matrix(rep, seq, ext):
    if rep == "euler":
        return lambda x: rot.euler_to_matrix(x, seq, extrinsic=ext)
    if rep == "rotvec":
        return so3.exp
    # Normalising makes the oracle defined for every direction of qdot; E annihilates the
    # radial direction, as it should.
    return lambda x: rot.quat_to_matrix(rot.quat_normalize(x))


@jax.jit
def _rate_maps_both_frames(r):
    """Closed forms and oracles for BODY_CASES in both frames; r (B, 3) rotation vectors."""
    out = []
    for rep, seq, ext in BODY_CASES:
        x = r if rep != "quat" else rot.rotvec_to_quat(r)
        for frame in ("space", "body"):
            out.append((an.rate_map(x, rep, seq, extrinsic=ext, frame=frame),
                        _rotation_oracle(_params_to_matrix(rep, seq, ext), x, frame),
                        an.rate_map_inverse(x, rep, seq, extrinsic=ext, frame=frame)))
    # The quaternion rate qdot = 1/2 (0, omega) * q (world frame), and J_l^-1 for rotvec.
    qt = rot.rotvec_to_quat(r)
    omega = r[::-1]
    qdot = 0.5 * rot.quat_multiply(jnp.concatenate([jnp.zeros_like(omega[:, :1]), omega], -1),
                                   qt)
    qdot_map = jnp.sum(an.rate_map_inverse(qt, "quat") * omega[:, None, :], axis=-1)
    return out, (qdot, qdot_map), (an.rate_map_inverse(r, "rotvec"), so3.left_jacobian_inverse(r))


def test_rate_maps_both_frames_match_autodiff():
    r = jnp.asarray(np.random.default_rng(1).normal(size=(4, 3)))
    out, qdots, rotvec_inverses = _rate_maps_both_frames(r)
    out = iter(out)
    for rep, seq, _ in BODY_CASES:
        for frame in ("space", "body"):
            E, want, Einv = next(out)
            np.testing.assert_allclose(E, want, atol=1e-12, err_msg=f"{rep} {seq} {frame}")
            k = an.num_params(rep)
            assert E.shape == (4, 3, k) and Einv.shape == (4, k, 3)
            np.testing.assert_allclose(E @ Einv, np.broadcast_to(np.eye(3), (4, 3, 3)),
                                       atol=1e-12)
            if rep != "quat":
                np.testing.assert_allclose(Einv @ E, np.broadcast_to(np.eye(3), (4, 3, 3)),
                                           atol=1e-12)
            else:
                qt = np.asarray(rot.rotvec_to_quat(r))
                proj = np.eye(4) - qt[:, :, None] * qt[:, None, :]
                np.testing.assert_allclose(Einv @ E, proj, atol=1e-12)
    np.testing.assert_allclose(*qdots, atol=1e-15)
    np.testing.assert_allclose(*rotvec_inverses, atol=1e-12)


@jax.jit
def _all_euler_inverses(angles, damping):
    E = jnp.stack([an.rate_map(angles, "euler", s, extrinsic=e) for s, e in CONVENTIONS])
    Einv = jnp.stack([an.rate_map_inverse(angles, "euler", s, extrinsic=e)
                      for s, e in CONVENTIONS])
    Einv_d = jnp.stack([an.rate_map_inverse(angles, "euler", s, extrinsic=e, damping=damping)
                        for s, e in CONVENTIONS])
    grads = jnp.stack([jax.vmap(jax.jacfwd(
        lambda a, s=s, e=e: an.rate_map_inverse(a, "euler", s, extrinsic=e)))(angles)
        for s, e in CONVENTIONS[::6]])  # 2 Tait-Bryan and 2 proper conventions
    return E, Einv, Einv_d, grads


def _dls(E, delta):
    U, s, Vt = np.linalg.svd(np.asarray(E))
    return np.swapaxes(Vt, -1, -2) @ ((s / (s * s + delta * delta))[..., :, None]
                                       * np.swapaxes(U, -1, -2))


def test_rate_map_inverse_away_from_singularities():
    rng = np.random.default_rng(2)
    x = jnp.asarray(rng.uniform(-np.pi, np.pi, (12, 3)))
    E, Einv, _, _ = _all_euler_inverses(x, 1e-3)
    ok = _sigma_min(E) > 0.1
    err = np.abs(np.asarray(Einv @ E) - np.eye(3)).max(axis=(-1, -2))
    assert ok.sum(axis=1).min() >= 4
    assert err[ok].max() < 1e-12


def test_rate_map_inverse_finite_at_singularities():
    # Gimbal lock of every sequence: middle angle +-pi/2 (Tait-Bryan) or 0, pi (proper Euler),
    # exactly and within 1e-9 and 1e-6.
    x = []
    for mids in ((np.pi / 2, -np.pi / 2), (0.0, np.pi)):
        for m in mids:
            for d in (0.0, 1e-9, 1e-6):
                x.append([0.4, m - d, -0.7])
    x = jnp.asarray(x)  # (12, 3): the first 6 lock Tait-Bryan, the last 6 proper sequences
    E, Einv, Einv_d, grads = _all_euler_inverses(x, 1e-3)
    tb = np.array([s in TAIT_BRYAN for s, _ in CONVENTIONS])
    at_lock = np.zeros((24, 12), bool)
    at_lock[tb, :6] = True
    at_lock[~tb, 6:] = True
    assert _sigma_min(E)[at_lock].max() < 1e-5
    delta = float(jnp.finfo(jnp.float64).eps) ** 0.5
    for arr in (Einv, Einv_d, grads):
        assert np.all(np.isfinite(arr))
    assert np.abs(Einv).max() <= 1.0 / (2 * delta) * 1.01
    # The damped inverse is damped least squares (QR of [E; delta I] agrees with the SVD form),
    # which with a damping well above rounding is the pseudo-inverse at the exact lock.
    np.testing.assert_allclose(Einv_d, _dls(E, 1e-3), atol=1e-9)
    exact = np.asarray(x[:, 1]) % (np.pi / 2) == 0
    lock = at_lock & exact[None, :]
    np.testing.assert_allclose(Einv_d[lock], np.linalg.pinv(np.asarray(E)[lock]), atol=1e-5)
    # Rotation vectors at |r| = 2 pi k and just below; quaternions are never singular.
    axis = np.array([0.6, 0.0, 0.8])
    r = jnp.asarray([2 * np.pi * k * s * axis for k in (1, 2) for s in (1.0, 1.0 - 1e-10)])
    qt = jnp.array([[1.0, 0, 0, 0], [0.0, 1, 0, 0]])
    Einv, Qinv = jax.jit(lambda r, qt: (an.rate_map_inverse(r, "rotvec"),
                                        an.rate_map_inverse(qt, "quat")))(r, qt)
    assert np.all(np.isfinite(Einv)) and np.abs(Einv).max() <= 1.0 / (2 * delta) * 1.01
    assert np.all(np.isfinite(Qinv))


# ---- analytic Jacobians of robots ----------------------------------------------------------

ROBOTS = {
    "panda": (jaxkin.robots.panda(), "panda_hand_tcp"),
    "two_arm_torso": (jaxkin.robots.two_arm_torso(), "right_hand"),  # a tree, skewed axis
}

# Representations per robot: together several Euler conventions (intrinsic and extrinsic,
# Tait-Bryan and proper, by case and by keyword), rotation vectors and quaternions. The gimbal
# robots below add exact checks and the lock.
REPS = {
    "panda": [("euler", "ZYX", None), ("euler", "xyz", None), ("quat", "ZYX", None)],
    "two_arm_torso": [("euler", "YXZ", True), ("euler", "zxz", False), ("rotvec", "ZYX", None)],
}


def _phi(R, rep, seq, ext):
    if rep == "euler":
        return rot.matrix_to_euler(R, seq, extrinsic=ext)
    if rep == "rotvec":
        return so3.log(R)
    return rot.matrix_to_quat(R)


def _robot_case(robot, link, reps):
    """One compiled function: analytic Jacobians of `reps` and their autodiff oracles."""

    def run(q):
        def pose(qq):
            return jaxkin.link_pose(robot, qq, link)

        # Oracle: jax.jacfwd of q -> representation(link_pose(q)), one forward tangent per
        # joint through FK, then through matrix_to_euler / so3.log / matrix_to_quat.
        T, dT = jax.vmap(lambda t: jax.jvp(pose, (q,), (jnp.broadcast_to(t, q.shape),)),
                         out_axes=(None, -1))(jnp.eye(robot.num_joints, dtype=q.dtype))
        R, dR = T[..., :3, :3], dT[..., :3, :3, :]
        out = {"dp": dT[..., :3, 3, :], "Jb": jaxkin.jacobian(robot, q, link, "body")}
        for rep, seq, ext in reps:
            def phi(RR, rep=rep, seq=seq, ext=ext):
                return _phi(RR, rep, seq, ext)

            want = jax.vmap(lambda t, f=phi: jax.jvp(f, (R,), (t,))[1], in_axes=-1,
                            out_axes=-1)(dR)
            x = an.analytic_pose(robot, q, link, rep, seq, extrinsic=ext)
            k = an.num_params(rep)
            out[f"{rep}:{seq}"] = (
                an.analytic_jacobian(robot, q, link, rep, seq, extrinsic=ext), want, x,
                an.params_to_matrix(x[:, :k], rep, seq, extrinsic=ext),
                _regular(x[:, :k], rep, seq, ext))
        out["R"] = R
        out["Ainv_body"] = an.rate_map_inverse(_phi(R, "rotvec", "ZYX", None), "rotvec",
                                               frame="body")
        return out

    return jax.jit(run)


def _regular(phi, rep, seq, ext):
    """Samples well away from the representation's singularities and branch jumps."""
    if rep == "euler":
        E = an.rate_map(phi, "euler", seq, extrinsic=ext)
        return jnp.linalg.svd(E, compute_uv=False)[..., -1] > 0.2
    if rep == "rotvec":
        return jnp.linalg.norm(phi, axis=-1) < np.pi - 0.2
    return phi[..., 0] > 0.1


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_analytic_jacobian_matches_autodiff(name):
    robot, link = ROBOTS[name]
    q = jnp.asarray(np.random.default_rng(3).uniform(-1.5, 1.5, (12, robot.num_joints)))
    out = _robot_case(robot, link, REPS[name])(q)
    for rep, seq, _ in REPS[name]:
        Ja, want, x, R_of_x, ok = out[f"{rep}:{seq}"]
        k = an.num_params(rep)
        assert Ja.shape == (12, k + 3, robot.num_joints) and x.shape == (12, k + 3)
        ok = np.asarray(ok)
        assert ok.sum() >= 4, (rep, seq)
        np.testing.assert_allclose(Ja[ok, :k], want[ok], atol=1e-9, rtol=1e-9,
                                   err_msg=f"{name} {rep} {seq}")
        # Position rows: d p_world_link / dq.
        np.testing.assert_allclose(Ja[:, k:], out["dp"], atol=1e-12)
        # analytic_pose holds the parameters of the link rotation and the link position.
        np.testing.assert_allclose(R_of_x, out["R"], atol=1e-12)
    if "rotvec:ZYX" in out:
        # MR 5.1.5: the rotvec rows are A(r)^-1 J_b,omega, body rate map A(r) = J_r(r).
        Ja = out["rotvec:ZYX"][0]
        np.testing.assert_allclose(Ja[:, :3], out["Ainv_body"] @ out["Jb"][:, :3], atol=1e-12)


def _gimbal(axes, name="gimbal"):
    """Three revolute joints about coordinate axes at one point (R = R1 R2 R3), then a tool."""
    b = RobotBuilder(name, root="base")
    parent = "base"
    for i, ax in enumerate(axes):
        axis = np.eye(3)["xyz".index(ax)]
        b.add_joint(f"j{i}", "revolute", parent, f"l{i}", axis=axis)
        parent = f"l{i}"
    tool = np.eye(4)
    tool[:3, 3] = (0.1, 0.2, 0.3)
    b.add_joint("tool", "fixed", parent, "tool", origin=tool)
    return b.build()


_analytic = jax.jit(an.analytic_jacobian,
                    static_argnames=("link", "representation", "seq", "extrinsic"))


def test_gimbal_robot_euler_rows_are_identity_and_finite_at_lock():
    # An intrinsic Z-Y-X gimbal: the ZYX angles are the joint angles, so J_phi = I.
    robot = _gimbal("zyx")
    pitches = [0.5, -1.2, np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-10, np.pi / 2 - 1e-7]
    q = jnp.asarray([[0.3, p, -0.2] for p in pitches])

    @jax.jit
    def run(q):
        J = an.analytic_jacobian(robot, q, "tool", "euler", "ZYX")
        Jx = an.analytic_jacobian(robot, q, "tool", "euler", "xyz")
        return J, Jx

    J, Jx = run(q)
    np.testing.assert_allclose(J[:2, :3], np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)
    # Extrinsic x-y-z angles are the same rotation with the angles reversed.
    np.testing.assert_allclose(Jx[:2, :3], np.broadcast_to(np.eye(3)[::-1], (2, 3, 3)),
                               atol=1e-12)
    # Gimbal lock (pitch = +-pi/2, exactly and nearly): finite values (finite gradients of the
    # damped inverse at the lock are checked in test_rate_map_inverse_finite_at_singularities).
    assert np.all(np.isfinite(J)) and np.all(np.isfinite(Jx))
    delta = float(jnp.finfo(jnp.float64).eps) ** 0.5
    assert np.abs(J).max() <= 1.0 / delta
    # Proper Euler lock (middle angle 0) on a Z-Y-Z gimbal.
    robot = _gimbal("zyz", "zyz")
    J = _analytic(robot, jnp.array([[0.3, 0.0, 0.4], [0.3, 0.8, 0.4]]), "tool", "euler", "ZYZ")
    assert np.all(np.isfinite(J))
    np.testing.assert_allclose(J[1, :3], np.eye(3), atol=1e-12)


def test_batching_vmap_and_dtype():
    robot = _gimbal("xzy", "small")
    q = jnp.asarray(np.random.default_rng(5).uniform(-1, 1, (2, 3, 3)))

    def f(qq):
        return an.analytic_jacobian(robot, qq, "tool", "euler", "zxz")

    @jax.jit
    def run(q, q32):
        return f(q), jax.vmap(jax.vmap(f))(q), f(q32)

    J, Jv, J32 = run(q, q.astype(jnp.float32))
    assert J.shape == (2, 3, 6, 3)
    np.testing.assert_allclose(J, Jv, atol=1e-14)
    assert J32.dtype == jnp.float32
    np.testing.assert_allclose(J32, J, atol=2e-4)
    for rep in ("euler", "rotvec", "quat"):
        x = jax.ShapeDtypeStruct((5, an.num_params(rep)), jnp.float32)
        assert jax.eval_shape(lambda p, r=rep: an.rate_map(p, r), x).dtype == jnp.float32
        assert jax.eval_shape(lambda p, r=rep: an.rate_map_inverse(p, r), x).dtype == jnp.float32


def test_bad_arguments():
    robot = _gimbal("zyx")
    q = jnp.zeros(3)
    with pytest.raises(ValueError, match="representation"):
        an.analytic_jacobian(robot, q, "tool", "ZYX")
    with pytest.raises(ValueError, match="seq"):
        an.analytic_jacobian(robot, q, "tool", "euler", "ZYY")
    with pytest.raises(ValueError, match="seq"):
        an.rate_map(jnp.zeros(3), "euler", "ZyX")
    with pytest.raises(ValueError, match=r"params: expected shape \(\.\.\., 4\)"):
        an.rate_map(jnp.zeros(3), "quat")
    with pytest.raises(ValueError, match="frame"):
        an.rate_map(jnp.zeros(3), "rotvec", frame="local")
    # The old spelling "world" still works for one release, with a DeprecationWarning.
    with pytest.warns(DeprecationWarning, match="space"):
        old = an.rate_map(jnp.ones(3), "rotvec", frame="world")
    np.testing.assert_array_equal(old, an.rate_map(jnp.ones(3), "rotvec", frame="space"))
    with pytest.raises(ValueError, match="q: expected"):
        an.analytic_jacobian(robot, jnp.zeros(5), "tool")
