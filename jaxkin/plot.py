"""Matplotlib figures: robot stick figures, workspace clouds, reachability slices, ellipsoids.

matplotlib is an optional dependency (``pip install 'jaxkin[plot]'``); it is imported when a
function here is called, and a clear ImportError says so if it is missing. Figures are built
on `matplotlib.figure.Figure` directly (no pyplot state, no GUI backend), so everything works
headless; each function returns the Figure and, given ``path``, also saves it (PNG by suffix).
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.kinematics import manipulability as manip
from jaxkin.kinematics import tree
from jaxkin.kinematics.jacobian import jacobian
from jaxkin.model.robot import Robot

__all__ = ["robot", "workspace", "reachability_slice", "manipulability_ellipsoid",
           "quantity_label", "require_matplotlib"]

_QUANTITIES = ("counts", "manipulability_mean", "manipulability_max", "capability")
_UNITS = {"linear": "(m/rad)^3", "angular": "rad/rad, dimensionless", "full": "mixed units"}


def _default_quantity(rmap) -> str:
    """A property of the robot: capability if the map has it, else the best manipulability."""
    return "capability" if rmap.capability is not None else "manipulability_max"


def quantity_label(rmap, quantity: str) -> str:
    """Colour-bar label of a map quantity: what is measured, over what, and its unit.

    Manipulability is Yoshikawa's mu3 = sqrt(det(J J^T)) of the map's Jacobian part (for the
    linear part of an arm with at least 3 revolute joints its unit is (m/rad)^3; with fewer
    joints the exponent is the number of joints).
    """
    part = rmap.measure.split("_", 1)[1] if "_" in rmap.measure else rmap.measure
    if quantity == "capability":
        return (f"capability: fraction of {rmap.num_orientations} orientations "
                "reached by IK [0-1]")
    if quantity in ("manipulability_mean", "manipulability_max"):
        stat = "mean" if quantity.endswith("mean") else "max"
        return f"{stat} manipulability mu3 ({part} part) [{_UNITS.get(part, '?')}]"
    return "samples per voxel (sampling density, not a robot property)"


def require_matplotlib():
    """The matplotlib Figure class, or an ImportError that says how to install it."""
    try:
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError(
            "jaxkin.plot needs matplotlib, an optional dependency: "
            "pip install 'jaxkin[plot]' (or pip install matplotlib)"
        ) from e
    return Figure


def _figure(figsize, dpi):
    return require_matplotlib()(figsize=figsize, dpi=dpi)


def _finish(fig, path):
    if path is not None:
        fig.savefig(Path(path))
    return fig


def _axes3d(fig, ax):
    if ax is not None:
        return ax
    return fig.add_subplot(projection="3d")


def _equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(0), pts.max(0)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3) * 1.1
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


@jax.jit
def _frames(rob: Robot, qb: jax.Array):
    """World poses of every link and the joint frames before their motion (one compile)."""
    return tree.joint_frames(rob, qb)


@functools.partial(jax.jit, static_argnames=("link", "part", "kind"))
def _ellipsoid(rob: Robot, q: jax.Array, *, link, part, kind):
    return manip.ellipsoid(jacobian(rob, q, link, "world_aligned"), part, kind)


def _skeleton(rob: Robot, q) -> tuple[np.ndarray, list, list]:
    """Link origins (num_links, 3), segments [(a, b)] and joint arrows [(origin, axis)]."""
    rob_c, qb, _ = tree.prepare(rob, jnp.asarray(q))
    if qb.shape[0] != 1:
        raise ValueError(f"q: expected one configuration ({rob.num_joints},), got "
                         f"{tuple(jnp.shape(q))}")
    world, frames = _frames(rob_c, qb)
    O = np.asarray(world)[0, :, :, 3]  # (num_links, 3)
    segments, arrows = [], []
    for i in range(1, rob.num_links):
        j = rob.link_joint[i]
        parent = rob.link_parent[i]
        if j in frames:
            W = np.asarray(frames[j])[0]
            p_joint = W[:, 3]
            axis = W[:, :3] @ np.asarray(rob.axis[j], np.float64)
            arrows.append((p_joint, axis))
        else:  # fixed joint: the child frame's origin is where it attaches
            p_joint = O[i]
        segments.append((O[parent], p_joint))
        segments.append((p_joint, O[i]))
    return O, segments, arrows


def robot(
    rob: Robot,
    q,
    *,
    ax=None,
    axis_length: float | None = None,
    label_links: bool = False,
    title: str | None = None,
    path: str | Path | None = None,
    figsize=(6.0, 6.0),
    dpi: int = 100,
):
    """Stick figure of a robot at one configuration: links as segments through the joint
    origins, joint axes as short arrows (revolute/prismatic first axis), link frames as dots.

    Args:
        rob: the robot.
        q: (num_joints,) configuration.
        ax: an existing 3D Axes to draw into (its figure is returned), else a new figure.
        axis_length: arrow length (default 8% of the figure's extent).
        label_links: write link names next to their origins.
        title: axes title (default the robot name).
        path: if given, save the figure there (PNG for ``.png``).
        figsize, dpi: size of a new figure in inches and its resolution.
    Returns:
        The matplotlib Figure.
    """
    fig = _figure(figsize, dpi) if ax is None else ax.figure
    ax = _axes3d(fig, ax)
    O, segments, arrows = _skeleton(rob, q)
    pts = np.concatenate([O] + [np.stack(s) for s in segments]) if segments else O
    extent = float(np.ptp(pts, axis=0).max()) or 1.0
    L = 0.08 * extent if axis_length is None else axis_length
    for a, b in segments:
        ax.plot(*np.stack([a, b]).T, color="0.25", linewidth=3, solid_capstyle="round")
    ax.scatter(*O.T, color="tab:blue", s=12, depthshade=False)
    for p, a in arrows:
        ax.quiver(*p, *(L * a), color="tab:red", linewidth=1.5, arrow_length_ratio=0.3)
    ax.scatter(*O[0], color="k", s=40, marker="s")
    if label_links:  # frames at one point (flange, hand, tcp) share one label
        groups: dict[tuple, list[str]] = {}
        for name, p in zip(rob.link_names, O, strict=True):
            groups.setdefault(tuple(np.round(p / (1e-3 * extent)).astype(int)), []).append(name)
        for names in groups.values():
            p = O[rob.link_names.index(names[0])]
            ax.text(*p, ", ".join(names), fontsize=7)
    _equal_3d(ax, np.concatenate([pts, pts + L, pts - L]))
    ax.set_title(rob.name if title is None else title)
    return _finish(fig, path)


def workspace(
    points,
    *,
    values=None,
    ax=None,
    max_points: int = 20_000,
    title: str = "workspace",
    colorbar_label: str = "",
    path: str | Path | None = None,
    figsize=(6.0, 6.0),
    dpi: int = 100,
):
    """Point cloud of workspace positions, or of the reached voxels of a `ReachabilityMap`.

    Args:
        points: (N, 3) positions, or a ReachabilityMap (its reached voxel centres, coloured
            by count unless `values` is given).
        values: (N,) optional colours (e.g. manipulability). For a map, the default colour is
            its capability index if it has one, else the voxel's best manipulability.
        colorbar_label: what `values` are, with units.
        max_points: draw at most this many (an even subsample), to keep rendering fast.
        ax, title, path, figsize, dpi: as in `robot`.
    Returns:
        The matplotlib Figure.
    """
    from jaxkin.workspace import ReachabilityMap

    if isinstance(points, ReachabilityMap):
        rmap = points
        mask = rmap.reachable
        P = rmap.voxel_centres()[mask]
        if values is None:
            quantity = _default_quantity(rmap)
            values = np.asarray(getattr(rmap, quantity))[mask]
            colorbar_label = colorbar_label or quantity_label(rmap, quantity)
        title = f"{rmap.robot}:{rmap.link} reachable voxels" if title == "workspace" else title
    else:
        P = np.asarray(points, np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"points: expected (N, 3) positions, got {P.shape}")
    if P.shape[0] == 0:
        raise ValueError("points: nothing to draw (no positions / no reached voxels)")
    v = None if values is None else np.asarray(values, np.float64).reshape(-1)
    if v is not None and v.shape[0] != P.shape[0]:
        raise ValueError(f"values: expected ({P.shape[0]},), got {v.shape}")
    step = max(1, int(np.ceil(P.shape[0] / max_points)))
    P = P[::step]
    v = None if v is None else v[::step]
    fig = _figure(figsize, dpi) if ax is None else ax.figure
    ax = _axes3d(fig, ax)
    sc = ax.scatter(*P.T, c=v, s=2, cmap="viridis" if v is not None else None, alpha=0.6,
                    depthshade=False)
    if v is not None:  # pad: keep the colour bar clear of the z axis label
        fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.12, label=colorbar_label)
    _equal_3d(ax, P)
    ax.set_title(title)
    return _finish(fig, path)


def reachability_slice(
    rmap,
    *,
    axis: str = "z",
    value: float | None = None,
    quantity: str | None = None,
    ax=None,
    path: str | Path | None = None,
    figsize=(6.0, 5.0),
    dpi: int = 100,
):
    """Heat map of one voxel layer of a reachability map.

    Args:
        rmap: a `jaxkin.workspace.ReachabilityMap`.
        axis: "x", "y" or "z": the slice is normal to this axis.
        value: coordinate of the slice in metres (default: the layer with the most samples).
        quantity: "capability", "manipulability_max", "manipulability_mean" or "counts"
            (default: capability if the map has it, else manipulability_max; counts are a
            sampling density, not a property of the robot).
        ax: an existing 2D Axes, else a new figure.
        path, figsize, dpi: as in `robot`.
    Returns:
        The matplotlib Figure.
    """
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis: expected 'x', 'y' or 'z', got {axis!r}")
    quantity = _default_quantity(rmap) if quantity is None else quantity
    if quantity not in _QUANTITIES:
        raise ValueError(f"quantity: expected one of {_QUANTITIES}, got {quantity!r}")
    data = getattr(rmap, quantity)
    if data is None:
        raise ValueError(f"quantity {quantity!r}: the map has none (run capability_index)")
    d = "xyz".index(axis)
    if value is None:
        per_layer = rmap.counts.sum(axis=tuple(k for k in range(3) if k != d))
        k = int(np.argmax(per_layer))
    else:
        k = int(np.floor((value - rmap.origin[d]) / rmap.voxel_size))
        if not 0 <= k < rmap.shape[d]:
            raise ValueError(f"value: {axis} = {value} is outside the grid "
                             f"[{rmap.origin[d]:.3f}, "
                             f"{rmap.origin[d] + rmap.shape[d] * rmap.voxel_size:.3f})")
    layer = np.take(np.asarray(data, np.float64), k, axis=d)
    reached = np.take(rmap.reachable, k, axis=d)
    layer = np.ma.masked_where(~reached, layer)
    u, w = [a for a in range(3) if a != d]
    extent = (rmap.origin[u], rmap.origin[u] + rmap.shape[u] * rmap.voxel_size,
              rmap.origin[w], rmap.origin[w] + rmap.shape[w] * rmap.voxel_size)
    fig = _figure(figsize, dpi) if ax is None else ax.figure
    if ax is None:
        ax = fig.add_subplot()
    im = ax.imshow(layer.T, origin="lower", extent=extent, cmap="viridis", aspect="equal",
                   interpolation="nearest")
    fig.colorbar(im, ax=ax, label=quantity_label(rmap, quantity))
    centre = rmap.origin[d] + (k + 0.5) * rmap.voxel_size
    ax.set_title(f"{rmap.robot}:{rmap.link}, {axis} = {centre:.3f} m")
    ax.set_xlabel(f"{'xyz'[u]} [m]")
    ax.set_ylabel(f"{'xyz'[w]} [m]")
    return _finish(fig, path)


def manipulability_ellipsoid(
    rob: Robot,
    q,
    link: str | None = None,
    *,
    part: str = "linear",
    kind: str = "velocity",
    scale: float | None = None,
    ax=None,
    path: str | Path | None = None,
    figsize=(6.0, 6.0),
    dpi: int = 100,
):
    """The stick figure with the manipulability ellipsoid drawn at the link (MR 5.4).

    Uses `jaxkin.manipulability.ellipsoid` of the world-aligned Jacobian: principal axes and
    semi-axis lengths of {J qdot : |qdot| = 1} (velocity) or its force dual. A rank-deficient
    part (a planar arm's linear rows) draws a flat ellipsoid.

    Args:
        rob, q: the robot and one configuration.
        link: the link (default the robot's tip link, `Robot.tip_link`).
        part: "linear" or "angular" (3-D ellipsoids only).
        kind: "velocity" or "force".
        scale: multiply the semi-axes (default: largest semi-axis = 25% of the robot extent).
        ax, path, figsize, dpi: as in `robot`.
    Returns:
        The matplotlib Figure.
    """
    if part not in ("linear", "angular"):
        raise ValueError(f"part: expected 'linear' or 'angular' (a 3-D ellipsoid), got {part!r}")
    link = rob.tip_link if link is None else link
    link = rob.link_names[rob.link_index(link)]
    E = _ellipsoid(rob, rob.check_q(q), link=link, part=part, kind=kind)
    axes, lengths = np.asarray(E.axes, np.float64), np.asarray(E.lengths, np.float64)
    fig = robot(rob, q, ax=ax, figsize=figsize, dpi=dpi,
                title=f"{rob.name}: {kind} ellipsoid ({part}) at {link}")
    ax3 = fig.axes[0] if ax is None else ax
    O, _, _ = _skeleton(rob, q)
    extent = float(np.ptp(O, axis=0).max()) or 1.0
    s = 0.25 * extent / max(float(lengths.max()), 1e-12) if scale is None else scale
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
    p = O[rob.link_index(link)]
    surf = p + (sphere * (s * lengths)) @ axes.T
    ax3.plot_surface(surf[..., 0], surf[..., 1], surf[..., 2], color="tab:orange", alpha=0.35,
                     linewidth=0)
    _equal_3d(ax3, np.concatenate([O, surf.reshape(-1, 3)]))
    return _finish(fig, path)
