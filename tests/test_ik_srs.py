"""Closed-form IK of the 7-DOF SRS arm (`jaxkin.analytic.srs_ik`, iiwa14) at an arm angle.

Oracles: Pinocchio FK of the iiwa14's exported URDF (every valid solution must reproduce its
target), the generating configuration (one slot must reproduce it), Pinocchio's elbow
positions (the arm angle turns the elbow about the shoulder-wrist line by exactly the change
of psi) and `jaxkin.solve_ik` (its solution lies on the closed-form family at its own arm
angle).

Compile time dominates: one jitted solver per (dtype, shape), batches of B targets.
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.ik.closed_form import srs

pin = pytest.importorskip("pinocchio")

B = 64  # targets per batch
K = 6  # arm angles per target in the sweep
LINK = "iiwa_link_7"
FIXTURES = Path(__file__).parent / "fixtures"
TOL64 = 1e-9
# float32: every valid solution reproduces its target to 1e-5 (max-abs entry, positions up to
# ~1.3 m; 8e-7 seen over 1,024 random targets). The joint values themselves are only as well
# conditioned as the pose allows: near theta2 = 0 or theta6 = 0 only theta1 + theta3 (or
# theta5 + theta7) is sharp, so q is compared to 1e-3 there.
TOL32 = 1e-5


@functools.cache
def _robot(dtype=jnp.float64):
    return jaxkin.robots.iiwa14(dtype=dtype)


def _ik(dtype=jnp.float64, within_limits: bool = True):
    # analytic_ik compiles its SRS core once per shape and dtype (a jit inside), so the
    # tests call it eagerly and every robot and call site shares those compilations.
    robot = _robot(dtype)
    return lambda T, psi: jaxkin.analytic_ik(robot, T, arm_angle=psi,
                                             within_limits=within_limits)  # fmt: skip


def _psi():
    return functools.partial(srs.srs_arm_angle, srs.srs_model(_robot()))


@functools.cache
def _pin():
    model = pin.buildModelFromXML(jaxkin.to_urdf(_robot()))
    return model, model.createData()


def pin_fk(q, frame: str = LINK) -> np.ndarray:
    """Pinocchio FK of the iiwa14 for q (..., 7): (..., 4, 4)."""
    model, data = _pin()
    fid = model.getFrameId(frame)
    q = np.asarray(q, np.float64)
    out = np.empty((*q.shape[:-1], 4, 4))
    for idx in np.ndindex(q.shape[:-1]):
        pin.framesForwardKinematics(model, data, q[idx])
        out[idx] = data.oMf[fid].homogeneous
    return out


def random_q(n: int, seed: int) -> np.ndarray:
    robot = _robot()
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    margin = 0.02 * (hi - lo)
    return np.random.default_rng(seed).uniform(lo + margin, hi - margin, size=(n, 7))


def pose_error(T_sol, T_target) -> np.ndarray:
    """Max-abs entry difference of poses (..., 4, 4) against broadcast targets."""
    return np.max(np.abs(np.asarray(T_sol) - np.asarray(T_target)), axis=(-1, -2))


def angle_diff(a, b) -> np.ndarray:
    """|a - b| up to 2 pi wraps, elementwise."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return np.abs(np.arctan2(np.sin(d), np.cos(d)))


def check_valid_by_pinocchio(sol, T, tol: float, limits: bool = True) -> None:
    q, valid = np.asarray(sol.q, np.float64), np.asarray(sol.valid)
    assert np.all(np.isfinite(q))
    err = pose_error(pin_fk(q), np.asarray(T, np.float64)[..., None, :, :])
    assert float(np.max(np.where(valid, err, 0.0))) < tol
    if not limits:
        return
    robot = _robot()
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    inside = (q >= lo - 1e-6) & (q <= hi + 1e-6)
    assert np.all(inside[valid])


@pytest.fixture(scope="module")
def targets():
    q = random_q(B, seed=0)
    return q, pin_fk(q)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_round_trip_every_valid_slot_reaches_the_target(targets, dtype):
    q, T = targets
    psi = np.asarray(_psi()(jnp.asarray(q)))
    sol = _ik(dtype)(jnp.asarray(T, dtype), jnp.asarray(psi, dtype))
    assert sol.q.dtype == dtype and sol.q.shape == (B, 8, 7) and sol.valid.shape == (B, 8)
    tol = TOL64 if dtype == jnp.float64 else TOL32
    check_valid_by_pinocchio(sol, T, tol)
    # The generating q (within limits) is one of the valid slots.
    d = np.max(angle_diff(sol.q, q[:, None, :]), axis=-1)
    d = np.where(np.asarray(sol.valid), d, np.inf)
    assert float(np.max(np.min(d, axis=-1))) < (TOL64 if dtype == jnp.float64 else 1e-3)
    # The three branch signs are those the slot names: theta2, -q4 (iiwa joint 4 is -y), theta6.
    if dtype == jnp.float64:
        k = np.argmin(d, axis=-1)
        name = np.asarray(srs.SRS_BRANCHES)[k]
        for i, (part, j, s) in enumerate((("shoulder", 1, 1), ("elbow", 3, -1), ("wrist", 5, 1))):
            pos = np.char.find(name.astype(str), f"{part}_pos") >= 0
            assert np.all((s * q[:, j] >= 0) == pos), i


def test_sweep_turns_the_elbow_about_the_shoulder_wrist_line(targets):
    """psi (K,) against targets (B, 1, 4, 4): valid solutions reach the target, and
    Pinocchio's elbow position turns about S -> W by psi - psi_0."""
    q, T = targets
    n = 16
    psi = np.linspace(-np.pi, np.pi, K, endpoint=False) + 0.1
    sol = _ik(within_limits=False)(jnp.asarray(T[:n, None]), jnp.asarray(psi))
    assert sol.q.shape == (n, K, 8, 7)
    valid = np.asarray(sol.valid)
    assert valid.all()  # reachable targets, no limits: every branch exists at every psi
    err = pose_error(pin_fk(sol.q), T[:n, None, None])
    assert float(err.max()) < TOL64
    S = pin_fk(sol.q, "iiwa_link_2")[..., :3, 3]
    E = pin_fk(sol.q, "iiwa_link_4")[..., :3, 3]
    W = pin_fk(sol.q, "iiwa_link_6")[..., :3, 3]
    u = (W - S) / np.linalg.norm(W - S, axis=-1, keepdims=True)
    e = E - S
    e -= np.sum(e * u, -1, keepdims=True) * u
    e0 = e[:, :1]
    turn = np.arctan2(np.sum(u * np.cross(e0, e), -1), np.sum(e0 * e, -1))
    assert float(np.max(angle_diff(turn, (psi - psi[0])[None, :, None]))) < 1e-9
    # Both elbow branches at the same psi put the elbow on opposite sides (SRS_BRANCHES).
    a, b = e[..., 0, :], e[..., 2, :]  # slots shoulder_pos-elbow_pos/neg-wrist_pos
    side = np.arctan2(np.sum(u[..., 0, :] * np.cross(a, b), -1), np.sum(a * b, -1))
    assert float(np.max(angle_diff(side, np.pi))) < 1e-9


def test_agrees_with_numerical_ik(targets):
    """solve_ik's answer q* has an arm angle psi*; srs_ik at psi* contains q*."""
    _, T = targets
    n = 16
    robot = _robot()
    res = jaxkin.solve_ik(robot, jnp.asarray(T[:n]), LINK, key=jax.random.PRNGKey(3))
    assert np.all(np.asarray(res.success))
    q_star = np.asarray(res.q)
    psi = np.asarray(_psi()(jnp.asarray(np.pad(q_star, ((0, B - n), (0, 0))))))[:n]
    T_star = pin_fk(q_star)  # the pose q* actually reaches (within solve_ik's tolerances)
    sol = _ik()(jnp.asarray(np.pad(T_star, ((0, B - n), (0, 0), (0, 0)), mode="edge")),
                jnp.asarray(np.pad(psi, (0, B - n))))  # fmt: skip
    d = np.max(angle_diff(np.asarray(sol.q)[:n], q_star[:, None]), axis=-1)
    assert float(np.max(np.min(np.where(np.asarray(sol.valid)[:n], d, np.inf), -1))) < 1e-9
    # And at the original targets, to solve_ik's own accuracy (without limits: solve_ik may
    # stop on a limit that the closed form, 1e-7 away, then crosses).
    sol = _ik(within_limits=False)(jnp.asarray(T), jnp.asarray(np.pad(psi, (0, B - n))))
    d = np.max(angle_diff(np.asarray(sol.q)[:n], q_star[:, None]), axis=-1)
    assert float(np.max(np.min(np.where(np.asarray(sol.valid)[:n], d, np.inf), -1))) < 1e-4


def _singular_cases():
    """(B, 4, 4) targets and (B,) arm angles: stretched elbow, wrist on axis 1, the singular
    arm angles of the shoulder (axes 1, 3 aligned) and wrist (5, 7), and unreachable."""
    P = srs.srs_model(_robot()).params
    rng = np.random.default_rng(5)
    q = random_q(B, seed=1)
    q[0:8, 3] = 0.0  # elbow stretched
    q[8:16, 1] = 0.0  # shoulder singular: theta2 = 0
    q[16:24, 5] = 0.0  # wrist singular: theta6 = 0
    q[24:28, [1, 3, 5]] = 0.0  # all three at once (arm straight up)
    T = pin_fk(q)
    psi = np.array(_psi()(jnp.asarray(q)))
    # Wrist centre exactly on axis 1: W = (0, 0, d_bs + h), any orientation.
    for b in range(28, 36):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.linalg.det(R)
        h = rng.uniform(0.3, 0.8) * rng.choice([-1.0, 1.0])
        T[b, :3, :3] = R
        T[b, :3, 3] = np.array([0.0, 0.0, P.d_bs + h]) + P.d_wf * R[:, 2]
        psi[b] = rng.uniform(-np.pi, np.pi)
    unreachable = np.zeros(B, bool)
    unreachable[36:44] = True
    T[36:44, :3, 3] *= 3.0 / np.linalg.norm(T[36:44, :3, 3], axis=-1, keepdims=True)
    return q, T, psi, unreachable


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_singular_and_unreachable_targets_are_finite(dtype):
    q, T, psi, unreachable = _singular_cases()
    ik = _ik(dtype, within_limits=False)
    sol = ik(jnp.asarray(T, dtype), jnp.asarray(psi, dtype))
    valid = np.asarray(sol.valid)
    assert np.all(np.isfinite(np.asarray(sol.q)))
    assert not valid[unreachable].any() and valid[~unreachable].all()
    check_valid_by_pinocchio(sol, T, TOL64 if dtype == jnp.float64 else TOL32, limits=False)
    if dtype == jnp.float64:
        # With the elbow stretched the generating q is still a slot, to sqrt(eps): theta4 is
        # the arccosine of |W - S|^2 at cos = 1. Where axes 1 and 3 (or 5 and 7) align only
        # the sum of their angles is determined (the split puts it on joint 3, or 7), so
        # there the pose check above is the test.
        d = np.max(angle_diff(np.asarray(sol.q)[:8], q[:8, None]), axis=-1)
        assert float(np.max(np.min(d, axis=-1))) < 1e-6

    # Gradients through a slot, with respect to the target and the arm angle, are finite.
    def loss(T, psi):
        s = ik(T, psi)
        return jnp.sum(jnp.where(s.valid[..., None], s.q, 0.0)[:, 0] ** 2) + jnp.sum(s.q[:, 5] ** 2)

    grad = jax.jit(jax.grad(loss, argnums=(0, 1)))
    gT, gp = grad(jnp.asarray(T, dtype), jnp.asarray(psi, dtype))
    assert np.all(np.isfinite(np.asarray(gT))) and np.all(np.isfinite(np.asarray(gp)))


def test_shapes_broadcasting_and_bad_input(targets):
    q, T = targets
    robot = _robot()
    psi = np.linspace(-3.0, 3.0, 3)
    # A sweep: targets (2, 1, 4, 4) against arm angles (3,) -> (2, 3, 8, 7).
    sweep = jaxkin.analytic_ik(robot, jnp.asarray(T[:2, None]), arm_angle=jnp.asarray(psi))
    assert sweep.q.shape == (2, 3, 8, 7) and sweep.valid.shape == (2, 3, 8)
    # The parameter-level solver gives the same (the iiwa14's base and tool are identities).
    model = srs.srs_model(robot)
    direct = srs.srs_ik(model.params, jnp.asarray(T[:2, None]), psi, lower=model.lower,
                        upper=model.upper)  # fmt: skip
    np.testing.assert_array_equal(np.asarray(direct.q), np.asarray(sweep.q))
    np.testing.assert_array_equal(np.asarray(direct.valid), np.asarray(sweep.valid))
    err = pose_error(pin_fk(sweep.q), T[:2, None, None])
    assert float(np.max(np.where(np.asarray(sweep.valid), err, 0.0))) < TOL64
    with pytest.raises(ValueError, match="arm_angle"):
        jaxkin.analytic_ik(robot, jnp.asarray(T))
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 4\)"):
        jaxkin.analytic_ik(robot, jnp.zeros((2, 3, 4)), arm_angle=0.0)
    with pytest.raises(ValueError, match=r"q: expected \(\.\.\., 7\)"):
        srs.srs_arm_angle(model, jnp.zeros((2, 6)))
    with pytest.raises(ValueError, match="axis"):  # the Panda is 7-DOF but not SRS
        srs.srs_model(jaxkin.robots.panda())


def test_urdf_layout_mount_and_tool(targets):
    """An iiwa in the ROS packages' frame layout, on a tilted mount, with an offset tool:
    srs_model finds frames, signs and tool; Pinocchio FK of the URDF file is the oracle."""
    path = str(FIXTURES / "iiwa14_ros.urdf")
    robot = jaxkin.load_urdf(path, tip="tool")
    srs.srs_model(jaxkin.load_urdf(path, tip="tool", dtype=jnp.float32))  # maps in float32 too
    model = pin.buildModelFromUrdf(path)
    data = model.createData()
    fid = model.getFrameId("tool")

    def fk(qs):
        out = []
        for qi in np.asarray(qs).reshape(-1, 7):
            pin.framesForwardKinematics(model, data, qi)
            out.append(data.oMf[fid].homogeneous)
        return np.asarray(out).reshape(*np.shape(qs)[:-1], 4, 4)

    q = targets[0]  # within +-(170, 120, 170, 120, 170, 120, 175) deg, the same limits
    T = fk(q)
    psi = srs.srs_arm_angle(srs.srs_model(robot), jnp.asarray(q))
    sol = jaxkin.analytic_ik(robot, jnp.asarray(T), arm_angle=psi)
    valid = np.asarray(sol.valid)
    err = pose_error(fk(sol.q), T[:, None])
    assert float(np.max(np.where(valid, err, 0.0))) < TOL64
    d = np.where(valid, np.max(angle_diff(sol.q, q[:, None]), axis=-1), np.inf)
    assert float(np.max(np.min(d, axis=-1))) < TOL64


def test_feasible_arm_angle_intervals_match_a_dense_sweep(targets):
    """The analytic boundaries (Shimizu section IV) against a 721-point psi grid whose limits
    are checked here in numpy, every boundary edge has a joint on a limit, and the
    generating q's arm angle is feasible for its own slot."""
    q, T = targets
    n = 16
    robot = _robot()
    model = srs.srs_model(robot)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    iv = srs.srs_arm_angle_intervals(model, jnp.asarray(T[:n]))
    edges, feasible = np.asarray(iv.edges), np.asarray(iv.feasible)
    assert edges.shape == (n, 58) and feasible.shape == (n, 57, 8)
    assert np.all(np.diff(edges, axis=-1) >= 0) and np.all(np.abs(edges[:, [0, -1]]) == np.pi)
    grid = np.linspace(-np.pi, np.pi, 721)
    psi = np.concatenate([np.broadcast_to(grid, (n, grid.size)), edges], -1)
    sol = _ik(within_limits=False)(jnp.asarray(T[:n, None]), jnp.asarray(psi))
    qs, reach = np.asarray(sol.q), np.asarray(sol.valid)
    inside = reach & np.all((qs >= lo - 1e-9) & (qs <= hi + 1e-9), axis=-1)  # (n, P, 8)
    g_inside, e_q = inside[:, : grid.size], qs[:, grid.size :]
    idx = np.clip([np.searchsorted(e, grid, side="right") - 1 for e in edges], 0, 56)
    pred = np.take_along_axis(feasible, idx[..., None].repeat(8, -1), axis=1)
    near = np.min(np.abs(grid[None, :, None] - edges[:, None, :]), -1) < 1e-7
    assert np.all((pred == g_inside) | near[..., None])
    assert 0.05 < g_inside.mean() < 0.95  # the limits do cut the sweep
    # An edge where a slot's feasibility changes has one of its joints on a limit.
    change = feasible[:, :-1] != feasible[:, 1:]  # at edges 1 .. 56
    gap = np.min(np.minimum(np.abs(e_q - lo), np.abs(e_q - hi)), -1)[:, 1:-1]  # (n, 56, 8)
    assert change.any() and float(np.max(np.where(change, gap, 0.0))) < 1e-8
    # The generating configuration's own slot is feasible at its arm angle.
    psi0 = np.asarray(_psi()(jnp.asarray(q)))
    sol0 = _ik()(jnp.asarray(T), jnp.asarray(psi0))
    k0 = np.argmin(np.max(angle_diff(sol0.q, q[:, None]), -1), -1)[:n]
    i0 = np.clip(
        [np.searchsorted(e, p, side="right") - 1 for e, p in zip(edges, psi0[:n], strict=True)],
        0,
        56,
    )
    assert np.all(feasible[np.arange(n), i0, k0])
