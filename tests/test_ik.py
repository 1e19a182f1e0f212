"""solve_ik with its defaults on every bundled robot, checked by an independent FK (Pinocchio).

Targets are FK of configurations drawn inside the limits with a fixed seed, so each is
reachable within limits; every reported success is re-measured by Pinocchio on the robot's
exported URDF, and every returned q must lie inside the limits.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

import jaxkin
from jaxkin.model.urdf import to_urdf
from tests.test_urdf import _pin_q, random_q

B = 24
# Success-rate floors with the seeds fixed (the benchmark measures the real rates on 1,024
# targets); a regression in convergence or in the limit handling falls below them.
FLOORS = {"planar_3r": 1.0, "ur5": 0.95, "panda": 0.95, "puma560": 0.95,
          "stanford_arm": 0.95, "iiwa14": 0.95, "two_arm_torso": 0.9}


@functools.cache
def pin_model(name: str):
    robot = jaxkin.robots.get(name, dtype=jnp.float64)
    model = pin.buildModelFromXML(to_urdf(robot))
    return robot, model, model.createData()


def pin_pose(name: str, link: str, q: np.ndarray) -> np.ndarray:
    robot, model, data = pin_model(name)
    pin.framesForwardKinematics(model, data, _pin_q(model, robot, q))
    return data.oMf[model.getFrameId(link)].homogeneous


def rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def targets(name: str, seed: int = 0, n: int = B):
    robot = jaxkin.robots.get(name, dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot)
    q = random_q(robot, np.random.default_rng(seed), n)
    return robot, link, q, jaxkin.link_pose(robot, jnp.asarray(q), link)


@pytest.mark.parametrize("name", sorted(FLOORS))
def test_defaults_solve_bundled_robot(name):
    robot, link, q_true, T = targets(name)
    res = jaxkin.solve_ik(robot, T, link, key=jax.random.PRNGKey(1))
    assert res.q.shape == (B, robot.num_joints) and res.success.shape == (B,)
    assert res.position_error.shape == (B,) and res.iterations.dtype == jnp.int32
    assert np.isfinite(np.asarray(res.q)).all()
    assert float(res.success.mean()) >= FLOORS[name], (name, float(res.success.mean()))
    q = np.asarray(res.q)
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    cont = np.asarray(robot.continuous)
    assert np.all(cont | ((q >= lower) & (q <= upper))), "a returned q left the joint limits"
    assert np.all(~cont | (np.abs(q) <= np.pi + 1e-12)), "continuous joints are wrapped"
    for i in np.flatnonzero(np.asarray(res.success)):
        T_pin = pin_pose(name, link, q[i])
        T_i = np.asarray(T[i])
        assert np.linalg.norm(T_pin[:3, 3] - T_i[:3, 3]) < 1e-6 + 1e-12
        assert rotation_angle(T_pin[:3, :3].T @ T_i[:3, :3]) < 1e-5 + 1e-7
        # The reported errors are the true ones (to rounding).
        assert abs(np.linalg.norm(T_pin[:3, 3] - T_i[:3, 3]) - float(res.position_error[i])) < 1e-9


def test_unreachable_targets_fail_finitely_and_leave_the_others_alone():
    """Targets 3 m away fail with a finite residual; the reachable ones in the same batch
    get exactly the answers they get alone (no coupling except the iteration count)."""
    robot, link, _, T = targets("panda")
    far = np.asarray(T).copy()
    far[::3, :3, 3] += np.array([3.0, 0.0, 0.0])
    res = jaxkin.solve_ik(robot, far, link, key=jax.random.PRNGKey(1))
    bad = np.zeros(B, bool)
    bad[::3] = True
    assert not np.any(np.asarray(res.success)[bad])
    assert np.all(np.asarray(res.position_error)[bad] > 1.0)  # the Panda reaches ~0.9 m
    assert np.isfinite(np.asarray(res.q)).all()
    assert np.isfinite(np.asarray(res.position_error)).all()
    alone = jaxkin.solve_ik(robot, T, link, key=jax.random.PRNGKey(1))
    ok = ~bad
    np.testing.assert_array_equal(np.asarray(res.success)[ok], np.asarray(alone.success)[ok])
    np.testing.assert_allclose(np.asarray(res.q)[ok], np.asarray(alone.q)[ok], atol=1e-12)


def test_fewer_slots_than_elements_give_the_same_answers():
    """The batch loop as a queue: with 5 slots for 24 elements (uneven queues, slots handed
    on mid-loop), every element gets exactly the answer it gets with a slot of its own, the
    unreachable ones included (their uniform re-seeds are drawn per element)."""
    from jaxkin.ik import numerical, problem

    robot, link, _, T = targets("panda")
    far = np.asarray(T).copy()
    far[::3, :3, 3] += np.array([3.0, 0.0, 0.0])
    links = problem.parse_links(robot, link)[0]
    tgt = jnp.asarray(far)[:, None]
    lo, hi, _ = problem.limits(robot)
    q_init = problem.sample(jax.random.PRNGKey(2), (B,), lo, hi, jnp.float64)

    def run(slots):
        return numerical.newton_loop(
            robot, tgt, links, q_init, jnp.ones((1, 6)), jax.random.PRNGKey(3), method="lm",
            pos_tol=1e-6, rot_tol=1e-5, max_iters=40, attempt_iters=10, slots=slots)

    alone, queued = run(B), run(5)
    np.testing.assert_array_equal(np.asarray(queued[1]), np.asarray(alone[1]))
    for a, b in zip(alone, queued, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=1e-12)
    pos = np.linalg.norm(np.asarray(queued[2])[:, 0, 3:], axis=-1)
    reach = np.ones(B, bool)
    reach[::3] = False
    assert np.all(pos[~reach] > 1.0) and np.mean(pos[reach] < 1e-6) >= 0.4  # uniform seeds
    assert np.all(np.asarray(queued[1]) <= 40)


def test_tight_tolerance_is_honoured_in_float64():
    robot, link, _, T = targets("ur5", seed=4, n=8)
    res = jaxkin.solve_ik(robot, T, link, pos_tol=1e-9, rot_tol=1e-9)
    assert float(res.success.mean()) >= 0.85
    s = np.asarray(res.success)
    for i in np.flatnonzero(s):
        T_pin = pin_pose("ur5", link, np.asarray(res.q[i]))
        assert np.linalg.norm(T_pin[:3, 3] - np.asarray(T[i])[:3, 3]) < 1e-9 + 1e-12
    assert np.all(np.asarray(res.position_error)[s] <= 1e-9)


def test_float32_and_batch_shapes():
    robot, link, _, T = targets("ur5", seed=5, n=6)
    T32 = jnp.asarray(T, jnp.float32).reshape(2, 3, 4, 4)
    res = jaxkin.solve_ik(robot, T32, link, key=jax.random.PRNGKey(2))
    assert res.q.dtype == jnp.float32 and res.q.shape == (2, 3, 6)
    assert res.success.shape == (2, 3) and res.position_error.dtype == jnp.float32
    assert float(res.success.mean()) >= 5 / 6
    one = jaxkin.solve_ik(robot, T32[0, 0], link, key=jax.random.PRNGKey(2))
    assert one.q.shape == (6,) and one.success.shape == ()


# test_q0_at_the_solution_returns_it is in test_ik_methods.py, where its solve is the
# null-space test's plain one (one compiled program for both).


def test_bad_input_raises_clear_errors():
    robot, link, _, T = targets("ur5", n=2)
    with pytest.raises(KeyError, match="closest"):
        jaxkin.solve_ik(robot, T, "ee_linkk")
    with pytest.raises(ValueError, match=r"target: expected shape \(\.\.\., 4, 4\)"):
        jaxkin.solve_ik(robot, T[..., :3, :], link)
    with pytest.raises(ValueError, match="not a rigid transform"):
        jaxkin.solve_ik(robot, T.at[0, 0, 0].mul(2.0), link)
    with pytest.raises(ValueError, match=r"q0: expected shape \(\.\.\., 6\)"):
        jaxkin.solve_ik(robot, T, link, q0=jnp.zeros(5))
    with pytest.raises(ValueError, match="method"):
        jaxkin.solve_ik(robot, T, link, method="ccd")
    with pytest.raises(ValueError, match=r"weights: expected shape \(6,\)"):
        jaxkin.solve_ik(robot, T, link, weights=jnp.ones(3))
    with pytest.raises(ValueError, match=r"target: expected shape \(\.\.\., 2, 4, 4\)"):
        jaxkin.solve_ik(robot, T[0], [link, link])
    with pytest.raises(ValueError, match="nullspace"):
        jaxkin.solve_ik(robot, T, link, nullspace="nearest")


def test_float32_successes_hold_in_exact_arithmetic():
    """A float32 solve measures its error with float32 FK against a float32-rounded target,
    which is off from the exact error by up to ~3e-7 m on the Panda; every success it
    reports must still be within the tolerances by Pinocchio's float64 FK against the
    float64 target. (With the success test at the bare 1e-6 m, this batch had 3 reported
    successes at 1.00-1.04e-6 m.)"""
    robot64 = jaxkin.robots.get("panda", dtype=jnp.float64)
    link = jaxkin.robots.end_effector(robot64)
    lo, hi = np.asarray(robot64.lower), np.asarray(robot64.upper)
    q = lo + (hi - lo) * np.random.default_rng(2).uniform(size=(256, robot64.num_joints))
    T = np.asarray(jaxkin.link_pose(robot64, jnp.asarray(q), link))
    res = jaxkin.solve_ik(robot64.astype(jnp.float32), jnp.asarray(T, jnp.float32), link)
    ok = np.flatnonzero(np.asarray(res.success))
    assert len(ok) >= 250
    for i in ok:
        T_pin = pin_pose("panda", link, np.asarray(res.q[i], np.float64))
        assert np.linalg.norm(T_pin[:3, 3] - T[i, :3, 3]) < 1e-6, i
        assert rotation_angle(T_pin[:3, :3].T @ T[i, :3, :3]) < 1e-5, i


def test_certified_tolerances_guard_float32_rounding_only():
    from jaxkin.ik import problem

    robot = jaxkin.robots.get("panda", dtype=jnp.float64)
    links = problem.parse_links(robot, jaxkin.robots.end_effector(robot))[0]
    anchors, reach = problem.reach_bounds(robot, links)
    scale = float(np.linalg.norm(anchors[0]) + reach[0])  # about 1.42 m
    eps32 = float(np.finfo(np.float32).eps)
    pos, rot = problem.certified_tolerances(robot, links, 1e-6, 1e-5, jnp.float32)
    np.testing.assert_allclose(float(pos[0]), 1e-6 - 3 * eps32 * scale, rtol=1e-6)
    np.testing.assert_allclose(float(rot[0]), 1e-5 - 3 * eps32 * 7, rtol=1e-6)
    pos64, rot64 = problem.certified_tolerances(robot, links, 1e-6, 1e-5, jnp.float64)
    assert abs(float(pos64[0]) - 1e-6) < 1e-14 and abs(float(rot64[0]) - 1e-5) < 1e-14
    tight, _ = problem.certified_tolerances(robot, links, 1e-7, 1e-5, jnp.float32)
    assert float(tight[0]) == pytest.approx(0.25e-7)  # a floor, not a negative tolerance
