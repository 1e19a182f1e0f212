"""Batches sharded over devices (jaxkin.distributed), and the FK traversals agree.

The sharding checks need several devices, which XLA:CPU only fakes when
``--xla_force_host_platform_device_count`` is set before jax starts, so they run in one
subprocess (`_CHILD`) with 4 host devices, which runs every check and prints one JSON line;
the tests below read it. For each batched entry point the sharded run is compared with the
same computation on one device, the output's sharding with the input's batch sharding, and
the compiled program is searched for collectives (all-gather, all-reduce, ...): elementwise
batch work needs none. examples/two_process.py (two processes, jax.distributed on loopback)
runs in its own test.

The traversal tests run in this process: the level scan of `jaxkin.kinematics.fk` against
the unrolled loop, forced on the same robots (serial, branching, prismatic, mimic, helical).
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin import distributed
from jaxkin.kinematics import fk as fk_module
from jaxkin.kinematics import tree as tree_module
from jaxkin.model.robot import RobotBuilder
from tests.helpers import assert_close

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"

_CHILD = r'''
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import jaxkin
from jaxkin import distributed

COLLECTIVES = ("all-gather", "all-reduce", "all-to-all", "collective-permute",
               "reduce-scatter")
out = {"devices": jax.device_count()}
mesh = distributed.batch_mesh()
one = jax.devices()[0]


def check(name, fn, args, sharded_args):
    """fn on one device vs on the sharded args; output sharding; collectives in the HLO."""
    try:
        jf = jax.jit(fn)
        ref = jf(*[jax.device_put(a, one) for a in args])
        compiled = jf.lower(*sharded_args).compile()
        got = compiled(*sharded_args)
        hlo = compiled.as_text()
        leaves_ref = jax.tree_util.tree_leaves(ref)
        leaves_got = jax.tree_util.tree_leaves(got)
        err = max(float(np.max(np.abs(np.asarray(g, np.float64) - np.asarray(r, np.float64))))
                  if np.size(r) else 0.0 for g, r in zip(leaves_got, leaves_ref))
        batch = sharded_args[-1].shape[0]
        sharded = [bool(g.sharding.is_equivalent_to(
                       distributed.batch_sharding(mesh, g.ndim), g.ndim))
                   for g in leaves_got if g.ndim and g.shape[0] == batch]
        out[name] = {"err": err, "sharded": sharded,
                     "collectives": sorted(c for c in COLLECTIVES if c in hlo)}
    except Exception as e:  # reported, and failed, by the parent test
        out[name] = {"error": f"{type(e).__name__}: {e}"}


robot = jaxkin.robots.ur5()
ee = jaxkin.robots.end_effector("ur5")
rng = np.random.default_rng(0)
q = rng.uniform(-1.0, 1.0, (8, robot.num_joints))
qs = distributed.shard_batch(q, mesh)
out["q_sharding"] = list(qs.sharding.spec)
out["q_shards"] = [list(s.data.shape) for s in qs.addressable_shards]


def kinematics(q, traversal):
    return (jaxkin.forward_kinematics(robot, q, traversal=traversal),
            jaxkin.link_pose(robot, q, ee, traversal=traversal),
            jaxkin.jacobian(robot, q, ee, "body", traversal=traversal))


# One program per traversal: FK of all links, one link's pose, its body Jacobian.
check("kinematics", lambda q: kinematics(q, "unrolled"), [q], [qs])
check("kinematics_levels", lambda q: kinematics(q, "levels"), [q], [qs])
# A stack of four robots split across the four devices, one robot (and its q) per device.
robots = jaxkin.stack([robot.replace(T_parent_joint=robot.T_parent_joint.at[:, :3, 3].add(1e-3 * k))
                       for k in range(4)])
q_r = rng.uniform(-1.0, 1.0, (4, 2, robot.num_joints))
check("robot_stack",
      lambda S, q: (jaxkin.link_pose(S, q, ee), jaxkin.jacobian(S, q, ee, "world_aligned")),
      [robots, q_r],
      [jax.tree_util.tree_map(lambda x: distributed.shard_batch(x, mesh), robots),
       distributed.shard_batch(q_r, mesh)])
q32 = q.astype(np.float32).reshape(4, 2, -1)  # two batch axes, the first one sharded
check("fk_float32_2d_batch", lambda q: jaxkin.forward_kinematics(robot, q), [q32],
      [distributed.shard_batch(q32, mesh)])

# Pad-free: a batch that does not divide raises, naming the problem.
try:
    distributed.shard_batch(q[:6], mesh)
    out["indivisible"] = "no error"
except ValueError as e:
    out["indivisible"] = str(e)

solve_ik = getattr(jaxkin, "solve_ik", None)
if solve_ik is None:
    try:
        from jaxkin.ik.solve import solve_ik
    except ImportError:
        solve_ik = None
if solve_ik is not None:
    targets = jaxkin.link_pose(robot, rng.uniform(-1.0, 1.0, (8, robot.num_joints)), ee)
    check("solve_ik",
          lambda T: solve_ik(robot, T, ee, key=jax.random.PRNGKey(0), restarts=1),
          [targets], [distributed.shard_batch(targets, mesh)])
else:
    out["solve_ik"] = "absent"

try:
    from jaxkin.workspace import sample_configurations
except ImportError:
    out["workspace"] = "absent"
else:
    try:
        n = 16
        ref = sample_configurations(robot, 3, n)
        sampler = jax.jit(lambda s: sample_configurations(robot, 3, n, start=s),
                          out_shardings=distributed.batch_sharding(mesh, 2))
        got = sampler(0)
        T_ws = jax.jit(lambda q: jaxkin.forward_kinematics(robot, q))(got)
        out["workspace"] = {
            "err": float(np.max(np.abs(np.asarray(got) - np.asarray(ref)))),
            "sharded": [bool(x.sharding.is_equivalent_to(
                distributed.batch_sharding(mesh, x.ndim), x.ndim)) for x in (got, T_ws)],
        }
    except Exception as e:
        out["workspace"] = {"error": f"{type(e).__name__}: {e}"}
print("JSON " + json.dumps(out))
'''


@pytest.fixture(scope="module")
def child() -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd=ROOT, text=True,
                          capture_output=True, timeout=600)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("JSON ")]
    assert proc.returncode == 0 and lines, f"child failed:\n{proc.stdout}\n{proc.stderr}"
    return json.loads(lines[-1][len("JSON "):])


def _assert_sharded_like_unsharded(result, tol=1e-12, allow_collectives=()):
    assert "error" not in result, result.get("error")
    assert result["err"] <= tol
    assert result["sharded"] and all(result["sharded"]), result
    assert set(result["collectives"]) <= set(allow_collectives), result["collectives"]


def test_shard_batch_splits_the_batch_axis_over_four_devices(child):
    assert child["devices"] == 4
    assert child["q_sharding"] in (["batch"], ["batch", None])
    assert child["q_shards"] == [[2, 6]] * 4
    assert "not a multiple of the 4 devices" in child["indivisible"]


@pytest.mark.parametrize("name", ["kinematics", "kinematics_levels"])
def test_sharded_kinematics_match_one_device_without_collectives(child, name):
    _assert_sharded_like_unsharded(child[name])
    assert len(child[name]["sharded"]) == 3  # FK, link pose and Jacobian all batch-sharded


def test_sharded_robot_stack_needs_no_collectives(child):
    _assert_sharded_like_unsharded(child["robot_stack"])  # asserts no collectives too
    assert len(child["robot_stack"]["sharded"]) == 2


def test_sharded_float32_two_batch_axes(child):
    _assert_sharded_like_unsharded(child["fk_float32_2d_batch"], tol=1e-6)


def test_sharded_solve_ik(child):
    if child["solve_ik"] == "absent":
        pytest.skip("jaxkin.solve_ik not available")
    result = child["solve_ik"]
    # The batch loop stops when every element has converged: that global test is one
    # all-reduce of a flag per iteration, never a gather of the batch.
    _assert_sharded_like_unsharded(result, tol=1e-9, allow_collectives=("all-reduce",))


def test_sharded_workspace_sampler(child):
    if child["workspace"] == "absent":
        pytest.skip("jaxkin.workspace not available")
    result = child["workspace"]
    assert "error" not in result, result.get("error")
    assert result["err"] <= 1e-15 and all(result["sharded"])


def test_pad_batch_repeats_the_last_row():
    x = np.arange(10.0).reshape(5, 2)
    (padded, y), n = distributed.pad_batch((x, x[:, 0]), 4)
    assert n == 5 and padded.shape == (8, 2) and y.shape == (8,)
    np.testing.assert_array_equal(padded[5:], np.repeat(x[-1:], 3, axis=0))
    same, n = distributed.pad_batch(x[:4], 4)
    assert n == 4 and same.shape == (4, 2)
    with pytest.raises(ValueError, match="multiple"):
        distributed.pad_batch(x, 0)


def test_two_process_example_runs():
    cmd = [sys.executable, str(ROOT / "examples" / "two_process.py"),
           "--small", "--timeout", "300"]
    proc = subprocess.run(cmd, cwd=ROOT, text=True, capture_output=True, timeout=360)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    results = [json.loads(ln[len("RESULT "):]) for ln in proc.stdout.splitlines()
               if ln.startswith("RESULT ")]
    assert sorted(r["process_id"] for r in results) == [0, 1]
    for r in results:
        assert r["process_count"] == 2 and r["global_devices"] == 4
        assert r["local_blocks"] == 2 and r["global_shape"][0] == 8
        assert r["max_abs_error"] == 0.0 and r["output_batch_sharded"] and r["ok"]


# ---- traversals: the level scan against the unrolled loop -------------------------------------


def _serial_chain(n: int, seed: int = 0):
    """n revolute/prismatic/helical joints with random placements and oblique axes."""
    rng = np.random.default_rng(seed)
    b = RobotBuilder(f"chain{n}", root="l0")
    kinds = ("revolute", "prismatic", "revolute", "helical", "continuous")
    for i in range(n):
        T = np.eye(4)
        T[:3, :3] = np.asarray(jaxkin.so3.exp(jnp.asarray(rng.normal(size=3))))
        T[:3, 3] = rng.uniform(-0.3, 0.3, 3)
        axis = rng.normal(size=3) if i % 2 else np.eye(3)[i % 3]
        kind = kinds[i % len(kinds)]
        b.add_joint(f"j{i}", kind, f"l{i}", f"l{i + 1}", origin=T, axis=axis,
                    pitch=0.05 if kind == "helical" else 0.0,
                    post=T if i % 4 == 1 else None)
    return b.build()


_ROBOTS = {
    "panda": lambda: jaxkin.robots.panda(),
    "tree_fixed": lambda: jaxkin.load_urdf(FIXTURES / "tree_fixed.urdf"),
    "mimic": lambda: jaxkin.load_urdf(FIXTURES / "mimic.urdf"),
    "chain8": lambda: _serial_chain(8),
}


def _everything(robot, q, links, traversal):
    """FK of all links and Jacobians of `links` (one program per traversal)."""
    return (jaxkin.forward_kinematics(robot, q, traversal=traversal),
            jaxkin.jacobians(robot, q, links, "space", traversal=traversal),
            jaxkin.jacobians(robot, q, links, "body", traversal=traversal))


_everything_jit = jax.jit(_everything, static_argnames=("links", "traversal"))


@pytest.mark.parametrize("name", sorted(_ROBOTS))
def test_level_scan_matches_unrolled_loop(name):
    robot = _ROBOTS[name]()
    q = jnp.asarray(np.random.default_rng(1).uniform(-1.5, 1.5, (3, robot.num_joints)))
    links = tuple(robot.link_names[::-2])  # out of storage order, some links skipped
    levels = _everything_jit(robot, q, links, "levels")
    unrolled = _everything_jit(robot, q, links, "unrolled")
    for got, expected in zip(levels, unrolled, strict=True):
        assert_close(got, expected)


def test_level_scan_gradients_and_dtype():
    robot = _serial_chain(5, seed=3)
    q = jnp.asarray(np.random.default_rng(2).uniform(-1.0, 1.0, (2, robot.num_joints)))

    @functools.partial(jax.jit, static_argnames="path")
    def grad(q, path):
        return jax.grad(lambda q: jnp.sum(
            jaxkin.link_pose(robot, q, -1, traversal=path)[..., :3, :] ** 2))(q)

    assert_close(grad(q, "levels"), grad(q, "unrolled"))
    # float32 in, float32 out (strict promotion would raise on any silent upcast).
    out = jax.eval_shape(lambda q: jaxkin.forward_kinematics(robot, q, traversal="levels"),
                         q.astype(jnp.float32))
    assert out.dtype == jnp.float32 and out.shape == (2, robot.num_links, 4, 4)


def test_traversal_choice_and_errors():
    links = range(3)
    small = _serial_chain(6)
    big = _serial_chain(fk_module.LEVELS_MIN_JOINTS)
    assert tree_module.choose_traversal(small, list(links), "auto") == "unrolled"
    assert tree_module.choose_traversal(big, list(range(big.num_links)), "auto") == "levels"
    # Only the requested links' paths count.
    assert tree_module.choose_traversal(big, [3], "auto") == "unrolled"
    with pytest.raises(ValueError, match="traversal"):
        jax.eval_shape(lambda q: jaxkin.forward_kinematics(small, q, traversal="scan"),
                       jnp.zeros(6))
    floating = jaxkin.load_urdf(FIXTURES / "floating_base.urdf")
    with pytest.raises(ValueError, match="'floating'|'free'"):
        jax.eval_shape(lambda q: jaxkin.forward_kinematics(floating, q, traversal="levels"),
                       jnp.zeros(floating.num_joints))
    assert tree_module.choose_traversal(
        floating, list(range(floating.num_links)), "auto") == "unrolled"
