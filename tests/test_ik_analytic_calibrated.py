"""Closed-form IK on calibrated robots: every joint placement off by up to 1 mm / 1 mrad.

`analytic_ik` must match the nominal family, polish its branches on the actual robot and
return only solutions that the actual robot reaches. Oracles (independent of jaxkin's FK):
Pinocchio on the UR10 URDF of example-robot-data, perturbed in the XML itself, and on the
exported perturbed UR5; for the OPW arms a float64 numpy FK written here from the perturbed
joint placements. Targets come from the oracle FK too.

Compile time dominates: one program per (robot, dtype), every batch B targets.
"""

from __future__ import annotations

import functools
import importlib.metadata
import pathlib
import xml.etree.ElementTree as ET
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin.ik import closed_form as A
from jaxkin.lie import host

B = 64  # targets per robot (the last one out of reach)
ROBOTS = ("ur5", "ur10", "kr6", "irb2400")
FAMILY = {"ur5": "ur", "ur10": "ur", "kr6": "opw", "irb2400": "opw"}
# Polished solutions in float64 reach rounding error; float32 ones are valid below
# `default_tolerances(float32)` = 1e-4 m / 1e-4 rad by construction; the oracle allows for
# the float32 rounding of q on top.
TOL = {jnp.float64: (1e-9, 1e-9), jnp.float32: (2e-4, 2e-4)}
# Branches next to a reach boundary or a singularity may be lost (module docstring of
# `jaxkin.ik.closed_form.polish`); measured 2-3% of the targets in float64.
KEEP_ALL_EIGHT = 0.9


def _delta(rng, scale_m=1e-3, scale_rad=1e-3) -> np.ndarray:
    """A random rigid transform within scale_m per axis and scale_rad of rotation."""
    axis = rng.normal(size=3)
    return host.trans(*rng.uniform(-scale_m, scale_m, 3)) @ host.rot_axis(
        axis, rng.uniform(-scale_rad, scale_rad)
    )


def perturb(robot, seed: int, scale_m=1e-3, scale_rad=1e-3):
    """`robot` with every joint placement (T_parent_joint) moved by a random `_delta`."""
    rng = np.random.default_rng(seed)
    Tp = np.array(robot.T_parent_joint, np.float64)
    Tp = np.stack([T @ _delta(rng, scale_m, scale_rad) for T in Tp])
    return robot.replace(T_parent_joint=jnp.asarray(Tp, robot.T_parent_joint.dtype))


class Case(NamedTuple):
    nominal: object  # the robot as designed
    actual: object  # the perturbed robot
    oracle: object  # (n, 6) -> (n, 4, 4) float64 FK of the actual robot, not jaxkin's


def _pin_oracle(xml: str, link: str):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromXML(xml)
    data = model.createData()
    fid = model.getFrameId(link, pin.FrameType.BODY)

    def fk(qs):
        out = []
        for q in np.asarray(qs, np.float64):
            pin.framesForwardKinematics(model, data, q)
            out.append(data.oMf[fid].homogeneous.copy())
        return np.stack(out)

    return fk


def _ur10_xml(seed: int) -> tuple[str, str]:
    """example-robot-data's UR10 URDF, and the same with every joint origin perturbed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    root = pathlib.Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    text = (root / "ur_description/urdf/ur10_robot.urdf").read_text()
    tree = ET.ElementTree(ET.fromstring(text))
    rng = np.random.default_rng(seed)
    for joint in tree.getroot().iter("joint"):
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        xyz = np.fromstring(origin.get("xyz", "0 0 0"), sep=" ")
        rpy = np.fromstring(origin.get("rpy", "0 0 0"), sep=" ")
        xyz = xyz + rng.uniform(-1e-3, 1e-3, 3)
        rpy = rpy + rng.uniform(-1e-3, 1e-3, 3) / np.sqrt(3)  # |d rpy| <= 1 mrad
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
        origin.set("rpy", " ".join(repr(float(v)) for v in rpy))
    return text, ET.tostring(tree.getroot(), encoding="unicode")


def _opw_origins(P: A.OPWParameters) -> list[np.ndarray]:
    """Joint placements of the OPW arm of Brandstötter et al. (2014), Fig. 1, and the flange."""
    return [np.eye(4), host.trans(P.a1, P.b, P.c1), host.trans(z=P.c2),
            host.trans(P.a2, 0, P.c3), np.eye(4), np.eye(4), host.trans(z=P.c4)]  # fmt: skip


OPW_AXES = [(0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]


def _opw_robot(P: A.OPWParameters, origins):
    """RobotBuilder chain on `origins` (robot q: theta_i = sign_i q_i - offset_i)."""
    b = jaxkin.RobotBuilder("opw", root="base")
    parent = "base"
    for i in range(6):
        s = P.sign_corrections[i]
        b.add_joint(f"j{i + 1}", "revolute", parent, f"l{i + 1}", origin=origins[i],
                    axis=np.asarray(OPW_AXES[i], float) * s, offset=-P.offsets[i] * s)  # fmt: skip
        parent = f"l{i + 1}"
    b.add_joint("flange", "fixed", parent, "flange", origin=origins[6])
    return b.build(jnp.float64)


def _opw_oracle(P: A.OPWParameters, origins):
    """numpy FK of the chain above: origin_i Rot(sign_i axis_i, q_i - sign_i offset_i)."""

    def fk(qs):
        out = []
        for q in np.asarray(qs, np.float64):
            T = np.eye(4)
            for i in range(6):
                s = P.sign_corrections[i]
                angle = q[i] - P.offsets[i] * s
                T = T @ origins[i] @ host.rot_axis(np.asarray(OPW_AXES[i], float) * s, angle)
            out.append(T @ origins[6])
        return np.stack(out)

    return fk


@functools.cache
def _case(name: str) -> Case:
    if name == "ur5":
        nominal = jaxkin.robots.ur5(dtype=jnp.float64)
        actual = perturb(nominal, seed=1)
        return Case(nominal, actual, _pin_oracle(jaxkin.to_urdf(actual), actual.tip_link))
    if name == "ur10":
        xml, perturbed = _ur10_xml(seed=2)
        nominal = jaxkin.load_urdf(xml, dtype=jnp.float64)
        actual = jaxkin.load_urdf(perturbed, dtype=jnp.float64)
        return Case(nominal, actual, _pin_oracle(perturbed, actual.tip_link))
    P = {"kr6": A.KUKA_KR6_R700_SIXX, "irb2400": A.ABB_IRB2400_10}[name]
    origins = _opw_origins(P)
    rng = np.random.default_rng(3)
    moved = [T @ _delta(rng) for T in origins]
    return Case(_opw_robot(P, origins), _opw_robot(P, moved), _opw_oracle(P, moved))


def _sample_q(robot, n: int, seed: int) -> np.ndarray:
    lo = np.maximum(np.asarray(robot.lower, np.float64), -np.pi)
    hi = np.minimum(np.asarray(robot.upper, np.float64), np.pi)
    if not np.all(np.isfinite(lo) & np.isfinite(hi)):  # the OPW builder arms: no limits
        lo, hi = np.full(6, -np.pi), np.full(6, np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 6))


@functools.cache
def _targets(name: str):
    """B - 1 oracle-FK targets of random q, then one far out of reach."""
    case = _case(name)
    q = _sample_q(case.nominal, B - 1, seed=4)
    T = case.oracle(q)
    far = T[0].copy()
    far[:3, 3] += (5.0, -5.0, 5.0)
    return q, np.concatenate([T, far[None]])


def _pose_errors(T_sol, T_target):
    """(position m, rotation rad) of solution poses (..., k, 4, 4) against targets (..., 4, 4)."""
    T_target = np.asarray(T_target)[..., None, :, :]
    pos = np.linalg.norm(T_sol[..., :3, 3] - T_target[..., :3, 3], axis=-1)
    chord = np.linalg.norm(T_sol[..., :3, :3] - T_target[..., :3, :3], axis=(-1, -2))
    return pos, 2.0 * np.arcsin(np.minimum(chord / (2.0 * np.sqrt(2.0)), 1.0))


def _wrapped(d):
    return (d + np.pi) % (2 * np.pi) - np.pi


def _check_solutions(name: str, dtype):
    """Every valid solution reproduces its target by the oracle FK; returns the solutions."""
    case = _case(name)
    q, T = _targets(name)
    robot = case.actual.astype(dtype)
    sol = A.analytic_ik(robot, jnp.asarray(T, dtype))
    qs, valid, res = (np.asarray(x) for x in sol)
    assert qs.shape == (B, 8, 6) and valid.shape == (B, 8) and res.shape == (B, 8, 2)
    assert sol.q.dtype == dtype and sol.residual.dtype == dtype
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(res))
    assert not valid[-1].any()  # out of reach
    pos, rot = _pose_errors(case.oracle(qs.reshape(-1, 6)).reshape(B, 8, 4, 4), T)
    tol_pos, tol_rot = TOL[dtype]
    bad = valid & ((pos > tol_pos) | (rot > tol_rot))
    assert not bad.any(), (np.flatnonzero(bad.any(-1)), pos[bad], rot[bad])
    # The reported residual is the actual robot's pose error (on every slot).
    np.testing.assert_allclose(res[..., 0], pos, atol=10 * tol_pos)
    np.testing.assert_allclose(res[..., 1], rot, atol=10 * tol_rot)
    lo, hi = np.asarray(case.actual.lower), np.asarray(case.actual.upper)
    assert np.all(~valid[..., None] | ((qs >= lo - 1e-6) & (qs <= hi + 1e-6)))
    return q, T, qs, valid


@pytest.mark.parametrize("name", ROBOTS)
def test_calibrated_robot_matches_its_family_and_every_solution_is_exact(name):
    case = _case(name)
    exact = A.analytic_model(case.nominal)
    assert exact.family == FAMILY[name] and exact.exact and max(exact.deviation) < 1e-9
    model = A.analytic_model(case.actual)
    assert model.family == FAMILY[name] and not model.exact
    # 1 mm / 1 mrad per placement adds up to millimetres at the tool, within the limit.
    assert 1e-4 < model.deviation[0] < A.NEAR_LIMIT[0]
    assert 1e-4 < model.deviation[1] < A.NEAR_LIMIT[1]
    q, T, qs, valid = _check_solutions(name, jnp.float64)
    # As many solutions as the nominal robot has: all 8 where the nominal robot has 8 ...
    nominal = A.analytic_ik(case.nominal, jnp.asarray(T), residual=True)
    n_nominal, n_actual = np.asarray(nominal.valid).sum(-1), valid.sum(-1)
    assert np.all(np.asarray(nominal.residual)[np.asarray(nominal.valid)] < 1e-9)
    eight = n_nominal[:-1] == 8
    assert eight.sum() >= 0.3 * (B - 1)
    assert np.mean(n_actual[:-1][eight] == 8) >= KEEP_ALL_EIGHT
    # ... and the configuration that generated the target is among them.
    d = np.abs(_wrapped(qs[:-1] - q[:, None])).max(-1)
    found = np.any((d < 1e-6) & valid[:-1], axis=-1)
    assert found.mean() >= KEEP_ALL_EIGHT, np.flatnonzero(~found)


@pytest.mark.parametrize("name", ["ur5", "kr6"])
def test_calibrated_float32(name):
    q, T, qs, valid = _check_solutions(name, jnp.float32)
    eight = valid[:-1].sum(-1) == 8
    assert eight.mean() >= 0.3
    d = np.abs(_wrapped(qs[:-1] - q[:, None])).max(-1)
    assert np.mean(np.any((d < 1e-3) & valid[:-1], axis=-1)) >= 0.85


def test_too_far_from_the_family_raises_naming_it():
    ur5 = jaxkin.robots.ur5(dtype=jnp.float64)
    far = perturb(ur5, seed=5, scale_m=0.05, scale_rad=0.05)
    with pytest.raises(ValueError, match=r"nearest to the 'ur' .* deviates .* m / .* rad"):
        A.analytic_model(far)
    with pytest.raises(ValueError, match="'ur'"):
        A.analytic_ik(far, jnp.eye(4))


def test_eager_calls_share_one_cached_program():
    """The eager call runs one jitted program per (robot, options), compiled once per shape."""
    from jaxkin.ik.closed_form.models import _entry

    case = _case("ur5")
    _, T = _targets("ur5")
    first = A.analytic_ik(case.actual, jnp.asarray(T))
    programs = _entry(case.actual, None)[2]
    assert len(programs) == 1
    (program,) = programs.values()
    compiled = program._cache_size()
    again = A.analytic_ik(case.actual, jnp.asarray(T) + 0.0)
    np.testing.assert_array_equal(first.q, again.q)
    assert len(programs) == 1 and program._cache_size() == compiled
    # Under the caller's jit and vmap the program is inlined: same answers.
    jitted = jax.jit(jax.vmap(lambda t: A.analytic_ik(case.actual, t)))(jnp.asarray(T[:4]))
    np.testing.assert_allclose(jitted.q, first.q[:4], atol=1e-12)
    with pytest.raises(ValueError, match="pos_tol"):
        A.analytic_ik(case.actual, jnp.asarray(T), pos_tol=-1.0)


def test_gradients_through_the_polish_are_finite_and_match_finite_differences():
    """d q / d target through the polished branches: finite (unreachable row included)."""
    case = _case("ur5")
    _, T = _targets("ur5")
    T = jnp.asarray(T)
    w = jnp.asarray(np.random.default_rng(6).normal(size=(8, 6)))

    def f(T):
        sol = A.analytic_ik(case.actual, T)
        return jnp.sum(jnp.where(sol.valid[..., None], jnp.sin(sol.q) * w, 0.0))

    g = np.asarray(jax.grad(f)(T))
    assert np.all(np.isfinite(g))
    h = 1e-6
    for i in range(3):
        E = np.zeros(T.shape)
        E[0, i, 3] = h
        fd = (f(T + E) - f(T - E)) / (2 * h)  # the cached forward program
        np.testing.assert_allclose(g[0, i, 3], fd, rtol=1e-4, atol=1e-6)
