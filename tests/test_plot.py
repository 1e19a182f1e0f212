"""Headless (Agg) rendering of every jaxkin.plot figure, and the message without matplotlib."""

from __future__ import annotations

import builtins
import struct

import jax.numpy as jnp
import numpy as np
import pytest

import jaxkin
from jaxkin import workspace as ws

pytest.importorskip("matplotlib")
from jaxkin import plot  # noqa: E402


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def planar_map():
    robot = jaxkin.robots.planar_3r(1.0, 0.5, 0.25)
    return ws.reachability_map(robot, "link3", samples=4096, voxel_size=0.2, key=0,
                               bounds=((-1.8, -1.8, -0.1), (1.8, 1.8, 0.1)))


def test_figures_render_to_png_of_the_requested_size(tmp_path, planar_map):
    panda = jaxkin.robots.panda()
    q = jnp.asarray([0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8], panda.dtype)
    cloud = np.random.default_rng(0).normal(size=(500, 3))
    figures = {
        "robot": lambda p: plot.robot(panda, q, path=p, figsize=(4, 3), dpi=50),
        "torso": lambda p: plot.robot(jaxkin.robots.two_arm_torso(), jnp.zeros(8), path=p,
                                      figsize=(4, 3), dpi=50, label_links=True),
        "cloud": lambda p: plot.workspace(cloud, values=cloud[:, 2], path=p, figsize=(4, 3),
                                          dpi=50),
        "voxels": lambda p: plot.workspace(planar_map, path=p, figsize=(4, 3), dpi=50),
        "slice": lambda p: plot.reachability_slice(planar_map, quantity="manipulability_max",
                                                   path=p, figsize=(4, 3), dpi=50),
        "ellipsoid": lambda p: plot.manipulability_ellipsoid(panda, q, path=p, figsize=(4, 3),
                                                             dpi=50),
    }
    for name, draw in figures.items():
        path = tmp_path / f"{name}.png"
        fig = draw(path)
        assert type(fig).__name__ == "Figure"
        assert _png_size(path) == (200, 150), name
        assert path.stat().st_size > 3000, name  # more than an empty canvas


def test_slice_picks_the_layer_and_checks_its_arguments(planar_map):
    fig = plot.reachability_slice(planar_map, axis="z", value=0.0)
    image = fig.axes[0].images[0].get_array()
    k = int(np.floor(-planar_map.origin[2] / planar_map.voxel_size))
    # Coloured by a property of the robot (its best manipulability), not by sample counts.
    np.testing.assert_array_equal(image.T.filled(0), planar_map.manipulability_max[:, :, k])
    np.testing.assert_array_equal(image.mask.T, planar_map.counts[:, :, k] == 0)
    label = fig.axes[1].get_ylabel()
    assert "max manipulability mu3 (linear part)" in label and "(m/rad)^3" in label
    fig = plot.reachability_slice(planar_map, axis="z", value=0.0, quantity="counts")
    assert "not a robot property" in fig.axes[1].get_ylabel()
    with pytest.raises(ValueError, match="outside the grid"):
        plot.reachability_slice(planar_map, axis="z", value=10.0)
    with pytest.raises(ValueError, match="capability"):
        plot.reachability_slice(planar_map, quantity="capability")
    with pytest.raises(ValueError, match="axis"):
        plot.reachability_slice(planar_map, axis="w")


def test_missing_matplotlib_gives_a_clear_import_error(monkeypatch):
    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name.startswith("matplotlib"):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    with pytest.raises(ImportError, match=r"pip install 'jaxkin\[plot\]'"):
        plot.workspace(np.zeros((3, 3)))


def test_stick_figure_geometry_matches_fk_and_the_space_jacobian():
    panda = jaxkin.robots.panda()
    q = jnp.asarray([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.8], panda.dtype)
    O, segments, arrows = plot._skeleton(panda, q)
    X = np.asarray(jaxkin.forward_kinematics(panda, q))
    np.testing.assert_allclose(O, X[:, :3, 3], atol=1e-12)
    J = np.asarray(jaxkin.jacobian(panda, q, "panda_hand_tcp", "space"))
    assert len(arrows) == panda.num_joints
    for k, (p, axis) in enumerate(arrows):  # screw axis S_k = (w, -w x p) (MR 5.1)
        np.testing.assert_allclose(axis, J[:3, k], atol=1e-12)
        np.testing.assert_allclose(-np.cross(axis, p), J[3:, k], atol=1e-12)
    # segments chain the origins: every segment ends where another starts or at a link
    starts = [tuple(np.round(a, 9)) for a, _ in segments]
    for _, b in segments:
        assert tuple(np.round(b, 9)) in starts or np.min(np.linalg.norm(O - b, axis=1)) < 1e-12


def test_coincident_frames_share_one_label():
    panda = jaxkin.robots.panda()  # link8 (flange) and hand sit at one point, as do 1 and 2
    fig = plot.robot(panda, jnp.zeros(7), label_links=True, figsize=(3, 3), dpi=40)
    texts = [t.get_text() for t in fig.axes[0].texts]
    names = [n for t in texts for n in t.split(", ")]
    assert sorted(names) == sorted(panda.link_names)  # every link named exactly once
    assert "panda_link8, panda_hand" in texts
    positions = [tuple(np.round(t.get_position_3d(), 6)) for t in fig.axes[0].texts]
    assert len(set(positions)) == len(positions)  # no two labels on one spot
