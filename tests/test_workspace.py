"""Workspace sampling and reachability maps against closed-form planar arms (MR 2.5).

Oracles: the planar 2R arm's reachable annulus |l1 - l2| <= r <= l1 + l2, its end-effector
density under uniform joint sampling 2 / (4 pi^2 l1 l2 |sin q2|) (two elbow branches, the
inverse of |det J|), its manipulability |l1 l2 sin q2| with cos q2 = (r^2 - l1^2 - l2^2) /
(2 l1 l2); the box of a joint-limited 2R arm; and the planar 3R arm's orientation set at a
point, {phi : |p - l3 (cos phi, sin phi)| <= l1 + l2} (the wrist must be reachable by the
2R sub-arm), whose full-circle region is the dexterous disc r <= l1 + l2 - l3 for l1 = l2.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxkin
from jaxkin import workspace as ws

L1, L2 = 1.0, 0.5
BOUNDS = ((-1.6, -1.6, -0.05), (1.6, 1.6, 0.05))
N = 100_000


def _two_r(lower=None, upper=None):
    return jaxkin.from_dh(a=(L1, L2), alpha=(0.0, 0.0), d=(0.0, 0.0), lower=lower, upper=upper,
                          name="planar_2r")


@pytest.fixture(scope="module")
def annulus():
    robot = _two_r()
    return robot, ws.reachability_map(robot, "link2", samples=N, voxel_size=0.1, bounds=BOUNDS,
                                      key=3, chunk_size=N)


def _voxel_radii(rmap):
    """Per voxel: min and max distance of its (x, y) square from the origin."""
    lo = rmap.origin[:2] + rmap.voxel_size * np.stack(
        np.meshgrid(np.arange(rmap.shape[0]), np.arange(rmap.shape[1]), indexing="ij"), -1)
    hi = lo + rmap.voxel_size
    nearest = np.clip(0.0, lo, hi)
    farthest = np.maximum(np.abs(lo), np.abs(hi))
    return np.linalg.norm(nearest, axis=-1), np.linalg.norm(farthest, axis=-1), lo


def _mu(r):
    c = (r**2 - L1**2 - L2**2) / (2 * L1 * L2)
    return L1 * L2 * np.sqrt(np.clip(1 - c**2, 0, 1))


def test_counts_fill_exactly_the_annulus(annulus):
    _, m = annulus
    assert m.shape == (32, 32, 1) and m.counts.sum() == N and m.outside == 0
    rmin, rmax, _ = _voxel_radii(m)
    hit = m.counts[..., 0] > 0
    assert not np.any(hit & ((rmin > L1 + L2) | (rmax < abs(L1 - L2))))
    inside = (rmin > abs(L1 - L2) + 0.02) & (rmax < L1 + L2 - 0.02)
    assert inside.sum() > 300 and np.all(hit[inside])


def test_counts_follow_the_closed_form_density(annulus):
    _, m = annulus
    rmin, rmax, lo = _voxel_radii(m)
    sel = (rmin > 0.6) & (rmax < 1.4)
    k = 12  # midpoint quadrature of the density over each voxel
    t = (np.arange(k) + 0.5) / k * m.voxel_size
    pts = lo[..., None, None, :] + np.stack(np.meshgrid(t, t, indexing="ij"), -1)
    r = np.linalg.norm(pts, axis=-1)
    density = 2.0 / (4 * np.pi**2 * np.maximum(_mu(r), 1e-3))  # 1e-3: outside `sel` only
    expected = N * density.mean(axis=(-1, -2)) * m.voxel_size**2
    n, e = m.counts[..., 0][sel], expected[sel]
    z = (n - e) / np.sqrt(e)
    assert sel.sum() > 100
    assert np.abs(z).max() < 5.0
    assert np.mean(z**2) < 1.5  # chi^2 per voxel ~ 1 +- 0.13


def test_manipulability_matches_closed_form(annulus):
    _, m = annulus
    rmin, rmax, _ = _voxel_radii(m)
    hit = m.counts[..., 0] > 0
    r_grid = np.linspace(rmin, rmax, 50)  # closed-form range over each voxel's radii
    mu = _mu(np.clip(r_grid, abs(L1 - L2), L1 + L2))
    lo, hi = mu.min(0), mu.max(0)
    peak = (rmin <= np.hypot(L1, L2)) & (np.hypot(L1, L2) <= rmax)  # sin q2 = 1 inside
    hi = np.where(peak, L1 * L2, hi)
    mean, mx = m.manipulability_mean[..., 0], m.manipulability_max[..., 0]
    assert np.all(mx[hit] <= hi[hit] + 1e-9) and np.all(mx[hit] >= lo[hit] - 1e-9)
    assert np.all(mean[hit] <= mx[hit] + 1e-12) and np.all(mean[hit] >= lo[hit] - 1e-9)
    assert np.all(mean[~hit] == 0) and m.measure == "mu3_linear"
    assert abs(mx.max() - L1 * L2) < 1e-3  # the elbow at 90 degrees


def test_reach_bounds_and_boundary(annulus):
    _, m = annulus
    np.testing.assert_allclose(m.centre, 0, atol=1e-12)
    np.testing.assert_allclose(m.axis, (0, 0, 1), atol=1e-12)
    assert L1 + L2 - 1e-3 < m.reach <= L1 + L2 + 1e-12
    assert abs(m.radial_reach - m.reach) < 1e-12  # the motion is normal to the first axis
    np.testing.assert_allclose(m.lower, (-(L1 + L2), -(L1 + L2), 0), atol=2e-3)
    np.testing.assert_allclose(m.upper, (L1 + L2, L1 + L2, 0), atol=2e-3)
    b = ws.boundary(m)
    n_el, n_az = m.boundary_radius.shape
    assert b.hit.sum() == n_az  # the plane z = 0 is the middle elevation band, every azimuth
    np.testing.assert_allclose(b.directions[b.hit][:, 2], 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(b.directions, axis=-1), 1, atol=1e-12)
    assert np.all(np.abs(b.radius[b.hit] - (L1 + L2)) < 5e-3)


def test_npz_round_trip(annulus, tmp_path):
    _, m = annulus
    m.save(tmp_path / "map.npz")
    back = ws.ReachabilityMap.load(tmp_path / "map.npz")
    assert (back.robot, back.link, back.samples, back.seed) == ("planar_2r", "link2", N, 3)
    assert back.voxel_size == m.voxel_size and back.capability is None
    for f in ("origin", "counts", "manipulability_mean", "manipulability_max", "key_data",
              "lower", "upper", "boundary_radius"):
        np.testing.assert_array_equal(getattr(back, f), getattr(m, f))
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a jaxkin reachability map"):
        ws.ReachabilityMap.load(tmp_path / "other.npz")


def test_chunking_does_not_change_the_map_and_limits_shape_the_box():
    # q1, q2 in [0, pi/2]: x in [-l2, l1 + l2], y in [0, l1 + l2] (closed form)
    robot = _two_r(lower=(0.0, 0.0), upper=(np.pi / 2, np.pi / 2))
    kw = dict(samples=20_000, voxel_size=0.1, key=7, bounds=((-0.7, -0.2, -0.05), (1.6, 1.6, 0.05)))
    one = ws.reachability_map(robot, "link2", chunk_size=20_000, **kw)
    many = ws.reachability_map(robot, "link2", chunk_size=6_007, progress=True, **kw)
    np.testing.assert_array_equal(one.counts, many.counts)  # 4 chunks, the last partial
    np.testing.assert_array_equal(one.manipulability_max, many.manipulability_max)
    np.testing.assert_allclose(one.manipulability_mean, many.manipulability_mean, atol=1e-12)
    np.testing.assert_array_equal(one.boundary_radius, many.boundary_radius)
    assert one.outside == 0 and one.counts.sum() == 20_000
    # extremes at corners of the joint box; the nearest of 20k samples is ~0.01 rad away
    np.testing.assert_allclose(one.lower[:2], (-L2, 0.0), atol=0.05)
    np.testing.assert_allclose(one.upper[:2], (L1 + L2, L1 + L2), atol=0.05)
    assert one.lower[0] >= -L2 - 1e-12 and one.lower[1] >= -1e-12
    q = np.asarray(ws.sample_configurations(robot, 7, 1000))
    assert q.min() >= 0 and q.max() <= np.pi / 2
    with pytest.raises(ValueError, match="voxel_size"):
        ws.reachability_map(robot, "link2", samples=10, voxel_size=0.0)
    with pytest.raises(KeyError):
        ws.reachability_map(robot, "link9", samples=10)


def test_orientation_set_is_a_near_uniform_set_of_rotations():
    R = ws.orientation_set(30, 4)
    assert R.shape == (120, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1, atol=1e-12)
    approach = R[::4, :, 2]
    assert np.linalg.norm(approach.mean(0)) < 0.05  # Fibonacci sphere: balanced
    gram = approach @ approach.T - 2 * np.eye(30)
    assert gram.max() < np.cos(0.3)  # no two directions closer than 0.3 rad
    rolls = R[:4]  # same approach, x axes rolled by 90 degrees
    np.testing.assert_allclose(rolls[1][:, 0], rolls[0][:, 1], atol=1e-12)


def test_capability_index_of_planar_3r_matches_closed_form():
    l1, l2, l3 = 1.0, 1.0, 0.5
    robot = jaxkin.robots.planar_3r(l1, l2, l3)
    m = ws.reachability_map(robot, "link3", samples=20_000, voxel_size=0.5,
                            bounds=((-2.5, -2.5, -0.25), (2.5, 2.5, 0.25)), key=1)
    n_phi = 12
    phi = 2 * np.pi * np.arange(n_phi) / n_phi
    c, s = np.cos(phi), np.sin(phi)
    R = np.zeros((n_phi, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1
    m = ws.capability_index(robot, m, R, key=0, restarts=4)
    assert m.num_orientations == n_phi
    centres = m.voxel_centres()[..., 0, :2]
    wrist = centres[..., None, :] - l3 * np.stack([c, s], -1)  # (nx, ny, n_phi, 2)
    w = np.linalg.norm(wrist, axis=-1)
    ok = w <= l1 + l2
    unsure = np.abs(w - (l1 + l2)) < 0.02  # too close to the boundary to call
    reached = m.reachable[..., 0]
    cap = m.capability[..., 0]
    lo = (ok & ~unsure).sum(-1) / n_phi
    hi = (ok | unsure).sum(-1) / n_phi
    assert np.all(cap[reached] >= lo[reached] - 1e-12)
    assert np.all(cap[reached] <= hi[reached] + 1e-12)
    assert np.all(cap[~reached] == 0)
    r = np.linalg.norm(centres, axis=-1)
    assert np.all(ws.dexterous_workspace(m)[..., 0][reached & (r < l1 + l2 - l3 - 0.02)])
    radius = ws.dexterous_radius(m)  # nearest reached voxel centre that is not dexterous
    assert r[reached & (hi < 1)].min() >= radius >= r[reached & (lo < 1)].min() - 1e-12
    assert abs(radius - (l1 + l2 - l3)) < m.voxel_size * np.sqrt(2)


# ---- volume: a Cartesian (PPP) robot fills a known box uniformly ---------------------------


def _cartesian(a=0.4, b=0.3, c=0.2):
    from jaxkin.model.robot import RobotBuilder

    rb = RobotBuilder("ppp")
    for name, axis, top, parent, child in (("x", (1, 0, 0), a, "base", "s1"),
                                           ("y", (0, 1, 0), b, "s1", "s2"),
                                           ("z", (0, 0, 1), c, "s2", "tool")):
        rb.add_joint(name, "prismatic", parent, child, axis=axis, lower=0.0, upper=top)
    return rb.build()


def test_volume_of_a_box_workspace():
    """Joint space maps onto the box [0, .4] x [0, .3] x [0, .2] (0.024 m^3, 8 x 6 x 4 voxels
    of 5 cm, each hit with probability 1/192): few samples miss voxels, Chao1 finds them."""
    robot = _cartesian()
    box = ((0.0, 0.0, 0.0), (0.4, 0.3, 0.2))
    dense = ws.reachability_map(robot, "tool", samples=20_000, voxel_size=0.05, bounds=box,
                                key=1, chunk_size=4096)
    v = ws.volume(dense)
    assert dense.shape == (8, 6, 4) and v.voxels == 192 and v.singletons == 0
    assert v.observed_m3 == pytest.approx(0.024) and v.estimate_m3 == pytest.approx(0.024)
    assert v.shell_m3 == pytest.approx((192 - 6 * 4 * 2) * 0.05**3)  # all but the 6x4x2 core
    # 300 samples miss (1 - 1/192)^300 ~ 21% of the voxels; Chao1 recovers most of them.
    thin = ws.volume(ws.reachability_map(robot, "tool", samples=300, voxel_size=0.05,
                                         bounds=box, key=2))
    assert thin.observed_m3 < 0.9 * 0.024
    assert abs(thin.estimate_m3 - 0.024) < abs(thin.observed_m3 - 0.024)
    assert abs(thin.estimate_m3 - 0.024) < 3 * thin.standard_error_m3 + 0.05**3
