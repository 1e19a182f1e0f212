"""The kinematics kernel: the joint table, both walks and layouts, self-compiling entry points,
default tip links, and the no-private-imports rule.

Oracles: forward-mode autodiff of each kind's motion (for its twists), the host (numpy) motion
against the traced kernel, Pinocchio-free identities (one layout against the other, a robot
with no moving joints), and the structure tool in shared/tools.
"""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.kinematics import tree
from jaxkin.model import joints

ROOT = Path(__file__).resolve().parents[1]

# One single-joint robot per moving kind, with a non-trivial placement and axis.
AXIS = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
PLACE = np.array([[0.0, -1.0, 0.0, 0.1], [1.0, 0.0, 0.0, -0.2], [0.0, 0.0, 1.0, 0.3],
                  [0.0, 0.0, 0.0, 1.0]])
MOVING = [k for k in joints.KINDS if k != "fixed"]


def _single(kind: str, axis=AXIS) -> jaxkin.Robot:
    b = jaxkin.RobotBuilder(f"one_{kind}", root="base")
    extra = {"pitch": 0.05} if kind == "helical" else {}
    if kind == "rolling":
        extra = {"radius": (0.2, 0.1)}
    b.add_joint("j", kind, "base", "tip", origin=PLACE, axis=axis, **extra)
    b.add_joint("tool", "fixed", "tip", "tool", origin=PLACE)
    return b.build(jnp.float64)


@pytest.mark.parametrize("kind", MOVING)
def test_table_twists_are_the_derivative_of_the_motion(kind):
    """Each coordinate's twist is (dM/dq_k) M^-1 of the table's own motion (autodiff)."""
    robot = _single(kind)
    dof = joints.KINDS[kind].dof
    v = jnp.asarray(np.random.default_rng(1).uniform(-0.9, 0.9, dof))
    M = lambda x: joints.evaluate(robot, 0, tuple(x))[0]  # noqa: E731
    _, S = joints.evaluate(robot, 0, tuple(v))
    dM = jax.jacfwd(M)(v)  # (4, 4, dof)
    for k in range(dof):
        X = dM[..., k] @ jnp.linalg.inv(M(v))
        twist = jnp.array([X[2, 1], X[0, 2], X[1, 0], X[0, 3], X[1, 3], X[2, 3]])
        np.testing.assert_allclose(S[k], twist, atol=1e-12, err_msg=f"{kind} coordinate {k}")


@pytest.mark.parametrize("kind", MOVING)
def test_host_motion_matches_the_kernel(kind):
    robot = _single(kind)
    v = np.random.default_rng(2).uniform(-0.9, 0.9, joints.KINDS[kind].dof)
    q = jnp.asarray(v)
    T = np.asarray(jaxkin.link_pose(robot, q, "tip"))
    np.testing.assert_allclose(PLACE @ joints.host_motion(robot, 0, v), T, atol=1e-12)


@jax.jit
def _both_layouts(robot, q):
    links = (robot.link_index("tip"), robot.link_index("tool"))
    return [tree.transforms(robot, q, links, layout=lay) for lay in ("components", "blocks")]


@pytest.mark.parametrize("kind", MOVING)
def test_component_and_block_walks_agree(kind):
    robot = _single(kind)
    q = jnp.asarray(np.random.default_rng(3).uniform(-1, 1, (5, robot.num_joints)))
    a, b = _both_layouts(robot, q)
    np.testing.assert_allclose(a, b, atol=1e-13)


def test_large_batches_take_the_component_walk_with_the_same_result():
    """At B >= COMPONENT_MIN_BATCH `link_pose` switches layout; the answer does not change."""
    robot = jaxkin.robots.panda(dtype=jnp.float64)
    B = tree.COMPONENT_MIN_BATCH
    q = jax.random.uniform(jax.random.PRNGKey(0), (B, 7), jnp.float64, robot.lower, robot.upper)
    big = jaxkin.link_pose(robot, q)
    small = jax.vmap(lambda qq: jaxkin.link_pose(robot, qq))(q.reshape(B // 16, 16, 7))
    np.testing.assert_allclose(big, small.reshape(B, 4, 4), atol=1e-13)


def test_eager_calls_compile_once_per_shape(caplog):
    robot = jaxkin.robots.ur5()
    q, q3 = jnp.zeros((3, 6)), jnp.zeros((4, 6))
    q2 = q + 0.1
    jaxkin.link_pose(robot, q)  # compile
    with jax.log_compiles(True), caplog.at_level(logging.WARNING):
        caplog.clear()
        for _ in range(3):
            jaxkin.link_pose(robot, q2)
            jaxkin.link_pose(robot, q)
        again = [r.getMessage() for r in caplog.records if "Compiling" in r.getMessage()]
        jaxkin.link_pose(robot, q3)
        new_shape = [r.getMessage() for r in caplog.records if "Compiling" in r.getMessage()]
    assert not again, again
    assert len(new_shape) == 1, new_shape  # one program per new shape, nothing else


def test_default_tip_links():
    assert jaxkin.robots.panda().tip_link == "panda_hand_tcp"
    assert jaxkin.robots.panda(hand=False).tip_link == "panda_link8"
    assert jaxkin.robots.ur5().tip_link == "ee"
    assert jaxkin.robots.two_arm_torso().tip_link == "left_hand"
    robot = jaxkin.robots.iiwa14()
    q = jnp.full((2, robot.num_joints), 0.3)
    np.testing.assert_array_equal(jaxkin.link_pose(robot, q),
                                  jaxkin.link_pose(robot, q, robot.tip_link))
    np.testing.assert_array_equal(jaxkin.jacobian(robot, q),
                                  jaxkin.jacobian(robot, q, robot.tip_link, "space"))
    # A URDF's default is the deepest link of the longest chain; `tip=` and `with_tip` override.
    text = jaxkin.to_urdf(jaxkin.robots.two_arm_torso())
    assert jaxkin.load_urdf(text).tip_link in ("left_hand", "right_hand")
    assert jaxkin.load_urdf(text, tip="torso").tip_link == "torso"
    assert robot.with_tip("iiwa_link_3").tip_link == "iiwa_link_3"
    with pytest.raises(KeyError, match="closest"):
        robot.with_tip("iiwa_link_77")


def test_robot_without_moving_joints_has_empty_jacobians():
    b = jaxkin.RobotBuilder("camera_mount", root="table")
    b.add_joint("mount", "fixed", "table", "camera", origin=PLACE)
    robot = b.build()
    q = jnp.zeros((3, 0))
    assert jaxkin.jacobian(robot, q, "camera").shape == (3, 6, 0)
    assert jaxkin.jacobians(robot, q, ["table", "camera"], "body").shape == (3, 2, 6, 0)
    np.testing.assert_allclose(jaxkin.link_pose(robot, q, "camera")[0], PLACE, atol=1e-7)


def test_old_spellings_still_work_with_a_warning():
    robot = jaxkin.robots.ur5(dtype=jnp.float64)
    q, qd = jnp.full(6, 0.2), jnp.full(6, 0.1)
    new = jaxkin.jacobian_dot(robot, q, "ee", qd)
    with pytest.warns(DeprecationWarning, match="jacobian_dot"):
        old = jaxkin.jacobian_dot(robot, q, qd, "ee")
    np.testing.assert_array_equal(new, old)


def test_mr_fkin_runs_through_the_kernel_and_matches_the_product():
    """FKinSpace/FKinBody of concrete screws use the kernel; the explicit product agrees."""
    from jaxkin import mr

    robot = jaxkin.robots.ur5(dtype=jnp.float64)
    S, M = jaxkin.to_poe(robot)
    Bs, _ = jaxkin.to_poe(robot, body=True)
    q = jnp.asarray(np.random.default_rng(4).uniform(-3, 3, (4, 6)))
    prod = jnp.eye(4)
    for k in range(6):
        prod = prod @ jax.vmap(jaxkin.se3.exp)(q[:, k, None] * S[k])
    np.testing.assert_allclose(mr.FKinSpace(M, S.T, q), prod @ M, atol=1e-12)
    np.testing.assert_allclose(mr.FKinBody(M, Bs.T, q), prod @ M, atol=1e-12)
    # Traced screws (a gradient with respect to the screw list) take the explicit product.
    g = jax.grad(lambda Sl: mr.FKinSpace(M, Sl, q[0])[0, 3])(S.T)
    assert g.shape == (6, 6) and bool(jnp.all(jnp.isfinite(g)))
def test_no_private_name_crosses_a_module():
    tool = ROOT.parent / "shared" / "tools" / "private_imports.py"
    if not tool.exists():
        pytest.skip(f"structure tool not found at {tool}")
    out = subprocess.run([sys.executable, str(tool), str(ROOT), "--verbose"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
