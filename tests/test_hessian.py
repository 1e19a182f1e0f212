"""`jaxkin.hessian`, `jacobian_dot`, `link_acceleration` and the manipulability gradients.

Oracles, none of them jaxkin's closed form:

* Pinocchio's `getJointKinematicHessian` (WORLD, LOCAL, LOCAL_WORLD_ALIGNED) on the Panda's
  last joint frame, and its frame accelerations after `forwardKinematics(q, v, a)`:
  `getFrameAcceleration` (spatial, WORLD / LOCAL) and `getFrameClassicalAcceleration`
  (LOCAL_WORLD_ALIGNED). Pinocchio is linear-first (`tests.helpers.swap_halves`), and its
  Python binding hands the (6, nv, nv) tensor over in column-major order (`_pin_tensor`).
* roboticstoolbox's `hessian0` / `hessiane` (skipped if it is not installed) on the same URDF;
  `hessian0[j, :, i]` is dJ_i/dq_j of the world-aligned Jacobian, rows [v; w].
* `jax.jacfwd` of `jaxkin.jacobian` and float64 central finite differences of it, on a tree
  with every joint kind of the joint table (free, helical, universal, cylindrical, rolling,
  spherical, planar, prismatic, revolute, continuous) and mimic joints.
* `jax.grad` of `jaxkin.manipulability.measures` for the manipulability gradients.

Compiled functions are shared between tests through module-level caches.
"""

from __future__ import annotations

import functools
import os
import tempfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxkin
from jaxkin.kinematics import hessian as hs
from jaxkin.kinematics import manipulability as manip
from tests.helpers import swap_halves

FRAMES = ("space", "body", "world_aligned")
TCP = "panda_hand_tcp"


def swap_rows(x: np.ndarray, axis: int) -> np.ndarray:
    """Linear-first <-> angular-first along `axis` of a (..., 6, ...) array."""
    x = np.moveaxis(np.asarray(x), axis, -1)
    return np.moveaxis(swap_halves(x), -1, axis)


@functools.cache
def panda(dtype=jnp.float64):
    return jaxkin.robots.panda(dtype=dtype)


def panda_q(n_q: int = 2, seed: int = 0) -> np.ndarray:
    robot = panda()
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(robot.lower), np.asarray(robot.upper), (n_q, 7))


def _pose(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-0.3, 0.3, 3)
    return T


@functools.cache
def every_kind():
    """A tree with every joint kind on the path to "tip", and a branch of mimic joints
    ("b3") driven by coordinates on both branches."""
    rng = np.random.default_rng(21)
    b = jaxkin.RobotBuilder("every_kind", root="base")
    b.add_joint("free", "free", "base", "l0", origin=_pose(rng))
    b.add_joint("hel", "helical", "l0", "l1", origin=_pose(rng), axis=(0.3, -0.5, 0.8),
                pitch=0.07, offset=0.2, post=_pose(rng))
    b.add_joint("uni", "universal", "l1", "l2", origin=_pose(rng), axis=(0, 0, 1),
                axis2=(0, 1, 0))
    b.add_joint("cyl", "cylindrical", "l2", "l3", origin=_pose(rng), axis=(1, 1, 0))
    b.add_joint("roll", "rolling", "l3", "l4", origin=_pose(rng), radius=(0.3, 0.1))
    b.add_joint("sph", "spherical", "l4", "l5", origin=_pose(rng))
    b.add_joint("pla", "planar", "l5", "l6", origin=_pose(rng), axis=(0, 0, 1))
    b.add_joint("pri", "prismatic", "l6", "l7", origin=_pose(rng), axis=(0, 1, 1))
    b.add_joint("rev", "revolute", "l7", "tip", origin=_pose(rng), axis=(0, 1, 0), offset=0.5,
                post=_pose(rng))
    b.add_joint("m_hel", "revolute", "l2", "b1", origin=_pose(rng), axis=(1, 0, 0),
                mimic=("hel", -0.5, 0.1))
    b.add_joint("con", "continuous", "b1", "b2", origin=_pose(rng), axis=(0, 0, 1))
    b.add_joint("m_pri", "rolling", "b2", "b3", origin=_pose(rng), radius=(0.2, 0.15),
                mimic=("pri", -0.7, 0.3))
    return b.build(jnp.float64)


# ---- jitted functions, compiled once per (robot, link, frame) ------------------------------------


_JACOBIANS: dict = {}


def jacobians_fn(robot, link, frames):
    """One jitted function giving jaxkin.jacobian in each of `frames` (one compile, shared FK),
    per (robot, link, frames); the robots are the cached ones above."""
    key = (id(robot), link, frames)
    if key not in _JACOBIANS:
        _JACOBIANS[key] = jax.jit(lambda q: [jaxkin.jacobian(robot, q, link, f) for f in frames])
    return _JACOBIANS[key]


def finite_difference_hessians(robot, q: np.ndarray, link, frames, h: float = 1e-6):
    """Central differences of jaxkin.jacobian per frame, (B, 6, n, n) [:, :, i, j] = dJ_i/dq_j."""
    B, n = q.shape
    steps = h * np.eye(n)
    qs = np.concatenate([q[:, None] + steps, q[:, None] - steps], axis=1)  # (B, 2n, n)
    out = []
    for J in jacobians_fn(robot, link, frames)(jnp.asarray(qs)):
        J = np.asarray(J)
        out.append(np.moveaxis((J[:, :n] - J[:, n:]) / (2 * h), 1, -1))
    return out


EVERY_KIND_Q = np.random.default_rng(11).uniform(-1.0, 1.0, (2, 21))


@functools.cache
def every_kind_hessians(link, frames):
    """(J, H) of `every_kind()` at EVERY_KIND_Q per frame, from one jitted call."""
    robot = every_kind()
    fn = jax.jit(lambda q: [hs.jacobian_and_hessian(robot, q, link, f) for f in frames])
    return [tuple(np.asarray(x) for x in JH) for JH in fn(jnp.asarray(EVERY_KIND_Q))]


def _pin_tensor(H) -> np.ndarray:
    """Pinocchio's (6, nv, nv) kinematic Hessian as a numpy array with the right layout.

    The binding exposes the column-major Eigen tensor with C-order strides, so the values are
    read back in Fortran order; then H[:, i, j] = dJ_i/dq_j (checked against jacfwd below).
    """
    H = np.asarray(H)
    return H.reshape(-1, order="C").reshape(H.shape, order="F")


# ---- Pinocchio ----------------------------------------------------------------------------------


def test_panda_hessian_matches_pinocchio_in_every_frame():
    pin = pytest.importorskip("pinocchio")
    robot = panda()
    model = pin.buildModelFromXML(jaxkin.to_urdf(robot))
    data = model.createData()
    jid = model.getJointId("panda_joint7")  # its frame is link panda_link7's
    idx = [model.idx_vs[model.getJointId(name)] for name in robot.joint_names]
    qs = panda_q(2)
    for frame, ref in zip(FRAMES, (pin.WORLD, pin.LOCAL, pin.LOCAL_WORLD_ALIGNED), strict=True):
        J, H = hs.jacobian_and_hessian(robot, jnp.asarray(qs), "panda_link7", frame)
        for k, q in enumerate(qs):
            pq = np.zeros(model.nq)
            pq[idx] = q
            pin.computeJointJacobians(model, data, pq)
            pin.computeJointKinematicHessians(model, data)
            H_pin = swap_rows(_pin_tensor(pin.getJointKinematicHessian(model, data, jid, ref)),
                              0)[:, idx][:, :, idx]
            np.testing.assert_allclose(H[k], H_pin, atol=1e-12, err_msg=frame)
            J_pin = swap_rows(pin.getJointJacobian(model, data, jid, ref), 0)[:, idx]
            np.testing.assert_allclose(J[k], J_pin, atol=1e-12, err_msg=frame)


def test_link_acceleration_matches_pinocchio_spatial_and_classical():
    """space/body: the spatial acceleration (WORLD/LOCAL); world_aligned: the classical one."""
    pin = pytest.importorskip("pinocchio")
    robot = panda()
    model = pin.buildModelFromXML(jaxkin.to_urdf(robot))
    data = model.createData()
    fid = model.getFrameId(TCP, pin.BODY)
    idx = [model.idx_vs[model.getJointId(name)] for name in robot.joint_names]
    rng = np.random.default_rng(3)
    qs, vs, acc = panda_q(2, seed=3), rng.normal(size=(2, 7)), rng.normal(size=(2, 7))
    cases = (("space", pin.WORLD, False), ("body", pin.LOCAL, False),
             ("world_aligned", pin.LOCAL_WORLD_ALIGNED, True))
    for frame, ref, classical in cases:
        a = np.asarray(jaxkin.link_acceleration(robot, qs, vs, acc, TCP, frame))
        for k in range(2):
            pq, pv, pa = (np.zeros(model.nv) for _ in range(3))
            pq[idx], pv[idx], pa[idx] = qs[k], vs[k], acc[k]
            pin.forwardKinematics(model, data, pq, pv, pa)
            pin.updateFramePlacements(model, data)
            get = pin.getFrameClassicalAcceleration if classical else pin.getFrameAcceleration
            np.testing.assert_allclose(a[k], swap_halves(get(model, data, fid, ref).vector),
                                       atol=1e-12, err_msg=frame)


# ---- roboticstoolbox ----------------------------------------------------------------------------


def test_panda_hessian_matches_roboticstoolbox():
    rtb = pytest.importorskip("roboticstoolbox")
    from roboticstoolbox.models.URDF.URDFRobot import URDF_file

    robot = panda()
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "panda.urdf")
        with open(path, "w") as fh:
            fh.write(jaxkin.to_urdf(robot))
        elinks, name, _ = URDF_file(path)
    r = rtb.Robot(elinks, name=name)
    qs = panda_q(3, seed=7)  # the configurations of the jacfwd test: one compiled Hessian
    H = np.asarray(jaxkin.hessian(robot, qs, TCP, "world_aligned"))
    R = [np.asarray(r.fkine(q, end=TCP).A)[:3, :3] for q in qs]
    for k, q in enumerate(qs):
        H0 = np.moveaxis(swap_rows(r.hessian0(q, end=TCP), 1), 0, -1)  # -> [:, i, j]
        np.testing.assert_allclose(H[k], H0, atol=1e-12)
        # hessiane is hessian0 in end-effector axes: blockdiag(R^T, R^T) H0.
        He = np.moveaxis(swap_rows(r.hessiane(q, end=TCP), 1), 0, -1)
        Rt = np.kron(np.eye(2), R[k].T)
        np.testing.assert_allclose(He, np.einsum("ab,bij->aij", Rt, H[k]), atol=1e-12)


# ---- autodiff and finite differences ----------------------------------------------------------


def test_panda_hessian_matches_jacfwd_and_is_symmetric_in_position():
    robot = panda()
    qs = jnp.asarray(panda_q(3, seed=7))
    H = jaxkin.hessian(robot, qs, TCP, "world_aligned")
    ref = jax.jit(jax.vmap(jax.jacfwd(lambda q: jaxkin.jacobian(robot, q, TCP, "world_aligned"))))
    np.testing.assert_allclose(H, ref(qs), atol=1e-13)
    # The linear block is the second derivative of the position: symmetric in (i, j).
    np.testing.assert_allclose(H[:, 3:], jnp.swapaxes(H[:, 3:], -1, -2), atol=1e-14)


@pytest.mark.parametrize("link, frames", [("tip", FRAMES), ("b3", ("space",))])
def test_every_joint_kind_matches_finite_differences(link, frames):
    robot = every_kind()
    assert robot.num_joints == EVERY_KIND_Q.shape[1]
    fds = finite_difference_hessians(robot, EVERY_KIND_Q, link, frames)
    for frame, (_, H), fd in zip(frames, every_kind_hessians(link, frames), fds, strict=True):
        np.testing.assert_allclose(H, fd, atol=1e-7 * np.abs(fd).max(), err_msg=frame)
    if link == "b3":
        # Coordinates that do not move b3 (the spherical joint's, on the other branch) give
        # zero rows and columns; the mimic-driven ones (hel, pri) do not.
        off = [robot.joint_index(f"sph:{s}") for s in ("rx", "ry", "rz")]
        assert np.all(H[:, :, off] == 0) and np.all(H[:, :, :, off] == 0)
        for name in ("hel", "pri"):
            assert np.abs(H[:, :, robot.joint_index(name)]).max() > 1e-3


def test_jacobian_dot_and_acceleration_are_h_contracted_with_rates():
    robot = every_kind()
    rng = np.random.default_rng(12)
    q, n = EVERY_KIND_Q, robot.num_joints
    qd, qdd = rng.normal(size=(2, n)), rng.normal(size=(2, n))
    J, H = every_kind_hessians("tip", FRAMES)[0]  # space
    Jd = jaxkin.jacobian_dot(robot, q, "tip", qd, "space")
    np.testing.assert_allclose(Jd, np.einsum("baij,bj->bai", H, qd), atol=1e-12)
    a = jaxkin.link_acceleration(robot, q, qd, qdd, "tip")
    expected = np.einsum("bai,bi->ba", J, qdd) + np.einsum("baij,bi,bj->ba", H, qd, qd)
    np.testing.assert_allclose(a, expected, atol=1e-11)
    # Old argument order still works (with its warning) and agrees.
    with pytest.warns(DeprecationWarning, match="jacobian_dot"):
        old = jaxkin.jacobian_dot(robot, q, qd, "tip", "space")
    np.testing.assert_allclose(old, Jd, atol=0)


# ---- batching, dtype, errors -------------------------------------------------------------------


def test_batching_vmap_and_dtype():
    robot32 = panda(jnp.float32)
    q64 = panda_q(3, seed=7)  # the jacfwd test's configurations (its float64 Hessian is cached)
    q = jnp.asarray(q64.reshape(3, 1, 7), jnp.float32)
    H = jaxkin.hessian(robot32, q, TCP, "world_aligned")
    assert H.shape == (3, 1, 6, 7, 7) and H.dtype == jnp.float32
    H64 = jaxkin.hessian(panda(), q64, TCP, "world_aligned")
    np.testing.assert_allclose(H[:, 0], H64, atol=2e-5)
    Hv = jax.vmap(lambda qq: jaxkin.hessian(robot32, qq, TCP, "world_aligned"))(q[:, 0])
    np.testing.assert_allclose(Hv, H[:, 0], atol=1e-6)
    # qdot broadcasts against q; float32 kept.
    ones = jnp.ones(7, jnp.float32)
    a = jaxkin.link_acceleration(robot32, q, ones, jnp.zeros(7, jnp.float32), TCP,
                                 "world_aligned")
    assert a.shape == (3, 1, 6) and a.dtype == jnp.float32
    np.testing.assert_allclose(a, jnp.einsum("...aij,j,i->...a", H, ones, ones), atol=1e-4)


def test_bad_arguments_raise():
    robot = panda()
    q = jnp.zeros(7)
    with pytest.raises(ValueError, match="frame"):
        jaxkin.hessian(robot, q, TCP, "tool")
    with pytest.raises(ValueError, match="qdot"):
        jaxkin.jacobian_dot(robot, q, TCP, jnp.zeros(6))
    with pytest.raises(ValueError, match="qddot"):
        jaxkin.link_acceleration(robot, q, q, jnp.zeros(3), TCP)
    with pytest.raises(KeyError):
        jaxkin.hessian(robot, q, "no_such_link")
    with pytest.raises(ValueError, match="measure"):
        jaxkin.manipulability_gradient(robot, q, TCP, "volume")


# ---- manipulability gradients and IK -----------------------------------------------------------

PARTS = ("full", "linear", "angular")


def test_manipulability_gradients_match_autodiff():
    robot = panda()
    qs = jnp.asarray(panda_q(3, seed=13))

    def all_measures(q):
        J = jaxkin.jacobian(robot, q, TCP, "world_aligned")
        out = [manip.yoshikawa(J)]
        for part in PARTS:
            m = manip.measures(J, part)
            out += [m.mu1, m.mu2, m.mu3]
        return jnp.stack(out)

    value, grad = jax.jit(jax.vmap(lambda q: (all_measures(q), jax.jacrev(all_measures)(q))))(qs)
    J, H = hs.jacobian_and_hessian(robot, qs, TCP, "world_aligned")
    cases = [("yoshikawa", "full")] + [(m, p) for p in PARTS for m in ("mu1", "mu2", "mu3")]
    closed = jax.jit(lambda J, H: [manip.measure_gradient(J, H, m, p) for m, p in cases])(J, H)
    for k, (measure, part) in enumerate(cases):
        v, g = closed[k]
        np.testing.assert_allclose(v, value[:, k], rtol=1e-9, err_msg=f"{measure} {part}")
        np.testing.assert_allclose(g, grad[:, k], rtol=1e-8,
                                   atol=1e-10 * float(jnp.abs(grad[:, k]).max()),
                                   err_msg=f"{measure} {part}")


def test_solve_ik_manipulability_nullspace_reaches_target_and_raises_manipulability():
    robot = panda()
    q_true = jnp.asarray(panda_q(4, seed=17))
    T = jaxkin.link_pose(robot, q_true, TCP)
    res = jaxkin.solve_ik(robot, T, TCP, q0=q_true, restarts=1, nullspace="manipulability")
    assert bool(jnp.all(res.success))
    w0, g0 = jaxkin.manipulability_gradient(robot, q_true, TCP)
    w1, _ = jaxkin.manipulability_gradient(robot, res.q, TCP)
    assert bool(jnp.all(jnp.linalg.norm(g0, axis=-1) > 0))
    assert bool(jnp.all(w1 >= w0 * (1 - 1e-6))) and bool(jnp.any(w1 > 1.01 * w0))


def test_robot_without_moving_joints_has_empty_hessian_and_zero_acceleration():
    b = jaxkin.RobotBuilder("camera_mount", root="table")
    b.add_joint("mount", "fixed", "table", "camera", origin=np.eye(4))
    robot = b.build(jnp.float64)
    q = jnp.zeros((3, 0))
    assert jaxkin.hessian(robot, q, "camera", "world_aligned").shape == (3, 6, 0, 0)
    np.testing.assert_array_equal(jaxkin.link_acceleration(robot, q, q, q, "camera"), 0.0)


def test_hessian_on_a_base_and_on_a_stack():
    """A base pose (one per configuration) and a stack of robots, against jacfwd of the
    Jacobian of the same based robots (float64)."""
    robot = jaxkin.robots.panda().astype(jnp.float64)
    q = jax.random.uniform(jax.random.PRNGKey(0), (2, 7), jnp.float64, robot.lower, robot.upper)
    qd = jax.random.normal(jax.random.PRNGKey(2), (2, 7), jnp.float64)
    T_b = jaxkin.se3.exp(jax.random.normal(jax.random.PRNGKey(1), (2, 6), jnp.float64))
    based = robot.with_base(T_b)
    frames = ("space", "world_aligned", "body")
    # jacfwd of the Jacobian in the three frames as one program (one compile, not three).
    refs = jax.jit(lambda q, T_b: [jax.vmap(jax.jacfwd(lambda qq, T, frame=frame: jaxkin.jacobian(
        robot.with_base(T), qq, frame=frame)))(q, T_b) for frame in frames])(q, T_b)
    for frame, ref in zip(frames, refs, strict=True):
        H = jaxkin.hessian(based, q, frame=frame)
        np.testing.assert_allclose(H, ref, atol=1e-12)
        np.testing.assert_allclose(jaxkin.jacobian_dot(based, q, None, qd, frame=frame),
                                   jnp.einsum("bain,bn->bai", ref, qd), atol=1e-12)
    stack = jaxkin.stack([robot, robot.replace(q_offset=robot.q_offset + 0.1)])
    H = jaxkin.hessian(stack, jnp.stack([q, q]))
    np.testing.assert_allclose(H[1], jaxkin.hessian(jaxkin.unstack(stack)[1], q), atol=1e-13)
