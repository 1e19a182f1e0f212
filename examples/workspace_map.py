"""Workspace map of the Panda: a million configurations, voxelised on the fly, and two plots.

`jaxkin.workspace.reachability_map` draws configurations uniformly within the joint limits and
streams them through one jitted chunk function (FK and the world-aligned Jacobian of the tool
centre point for 65,536 configurations at a time), which bins the positions into a voxel grid
and accumulates per voxel the hit count and the mean and maximum manipulability
mu3 = sqrt(det(J_v J_v^T)) of the linear part (MR 5.4), plus the reach, the distance from the
first joint axis and a per-direction boundary radius. Memory stays bounded by the chunk.

The script prints the map's figures (reachable volume, reach, bounds, where manipulability is
highest) and checks the reach against an independent bound: by the triangle inequality no
configuration can put the tool centre farther from the shoulder than the sum of the
shoulder-elbow, elbow-wrist and wrist-TCP distances of the DH table. Then `jaxkin.plot` draws
the reached voxels coloured by mean manipulability and the horizontal slice through the
densest layer (matplotlib, headless), saved as PNGs in ``--out``.

``--capability`` adds `jaxkin.workspace.capability_index` on a coarse grid: for every reached
voxel the fraction of a set of tool orientations that batched IK (`jaxkin.solve_ik`) reaches
at its centre (Zacharias et al. 2007), and its best voxel (a few minutes: ~28,000 IK
problems).

Run ``python examples/workspace_map.py`` (1,000,000 samples; ``--small`` for 20,000 and a
coarser grid). CPU only; needs matplotlib for the plots (skipped with a note otherwise).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxkin
from jaxkin import workspace

SHOULDER = (0.0, 0.0, 0.333)  # joints 1 and 2 meet here (d_1 of the Panda's DH table)


def panda_reach_bound() -> float:
    """Upper bound on |p_tcp - p_shoulder| from the Panda's DH table (triangle inequality).

    Frames (Franka's modified DH, `jaxkin.robots.panda`): the shoulder is the common origin of
    joints 1 and 2 (z = 0.333), the elbow point is offset (a = 0.0825, d = 0.316) from it, the
    wrist centre (a = -0.0825, d = 0.384) from the elbow, and the TCP (a = 0.088,
    d = 0.107 + 0.1034) from the wrist.
    """
    return (math.hypot(0.0825, 0.316) + math.hypot(0.0825, 0.384)
            + math.hypot(0.088, 0.107 + 0.1034))


def plots(rmap, out: Path) -> list[str]:
    """The two figures as PNGs; [] with a note if matplotlib is missing."""
    try:
        from jaxkin import plot
    except ImportError as e:  # jaxkin.plot itself imports matplotlib lazily
        print(f"plots skipped: {e}")
        return []
    out.mkdir(parents=True, exist_ok=True)
    try:
        cloud = out / "panda_workspace.png"
        plot.workspace(rmap, values=rmap.manipulability_mean[rmap.reachable],
                       colorbar_label="mean manipulability mu3 (linear)",
                       title="Panda TCP: reached voxels", path=cloud)
        layer = out / "panda_reachability_slice.png"
        plot.reachability_slice(rmap, axis="z", quantity="manipulability_max", path=layer)
    except ImportError as e:
        print(f"plots skipped: {e}")
        return []
    return [str(cloud), str(layer)]


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000, help="configurations")
    parser.add_argument("--voxel", type=float, default=0.05, help="voxel edge (m)")
    parser.add_argument("--chunk", type=int, default=65_536, help="samples per jitted chunk")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("."), help="folder for the PNGs")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--capability", action="store_true",
                        help="also the IK capability index on a 0.15 m grid")
    parser.add_argument("--small", action="store_true", help="20,000 samples, 0.1 m voxels")
    args = parser.parse_args(argv)
    if args.small:
        args.samples, args.voxel, args.chunk = 20_000, 0.1, 20_000
    if args.samples < 1 or args.chunk < 1 or not args.voxel > 0:
        parser.error("--samples, --chunk and --voxel must be positive")

    dtype = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
    robot = jaxkin.robots.panda(dtype=dtype)
    link = jaxkin.robots.end_effector(robot)

    # The grid: the ball the reach bound allows around the shoulder, plus half a voxel. (The
    # default bounds come from a pilot batch of samples; these are known in advance, and any
    # sample beyond the bound would show up in `rmap.outside`.)
    bound = panda_reach_bound()
    pad = bound + 0.5 * args.voxel
    bounds = (np.asarray(SHOULDER) - pad, np.asarray(SHOULDER) + pad)

    t0 = time.perf_counter()
    rmap = workspace.reachability_map(robot, link, samples=args.samples, voxel_size=args.voxel,
                                      bounds=bounds, key=args.seed, chunk_size=args.chunk)
    seconds = time.perf_counter() - t0

    reached = rmap.reachable
    volume = reached.sum() * rmap.voxel_size**3
    centres = rmap.voxel_centres()
    best = np.unravel_index(np.argmax(rmap.manipulability_mean), rmap.shape)
    dist = np.linalg.norm(centres - rmap.centre, axis=-1)
    shells = [(r0, r0 + 0.2) for r0 in np.arange(0.0, 1.0, 0.2)]
    shell_mu = [float(rmap.manipulability_mean[reached & (dist >= a) & (dist < b)].mean())
                if (reached & (dist >= a) & (dist < b)).any() else 0.0 for a, b in shells]

    summary = {
        "dtype": str(jnp.dtype(dtype)),
        "samples": rmap.samples,
        "outside": rmap.outside,
        "counted": int(rmap.counts.sum()),
        "voxels_reached": int(reached.sum()),
        "volume_m3": float(volume),
        "reach": rmap.reach,
        "radial_reach": rmap.radial_reach,
        "reach_bound": bound,
        "centre": rmap.centre.tolist(),
        "lower": rmap.lower.tolist(),
        "upper": rmap.upper.tolist(),
        "max_manipulability": float(rmap.manipulability_max.max()),
        "best_voxel_centre": centres[best].tolist(),
        "best_voxel_mean_manipulability": float(rmap.manipulability_mean[best]),
        "seconds": seconds,
    }
    rate = args.samples / seconds
    print(f"Panda ({link}) reachability map: {args.samples:,} configurations, "
          f"{args.voxel} m voxels, grid {rmap.shape} ({summary['dtype']}; {seconds:.2f} s "
          f"incl. compile, {rate:,.0f} configurations/s)")
    print(f"reached voxels {summary['voxels_reached']:,}: about {volume:.2f} m^3 "
          f"(voxelised, so an over-estimate by up to a voxel shell)")
    print(f"reach from the shoulder {np.round(rmap.centre, 3)}: {rmap.reach:.4f} m "
          f"(bound from the DH table {bound:.4f} m); from the joint-1 axis "
          f"{rmap.radial_reach:.3f} m")
    print(f"position bounds: x [{rmap.lower[0]:.3f}, {rmap.upper[0]:.3f}], "
          f"y [{rmap.lower[1]:.3f}, {rmap.upper[1]:.3f}], "
          f"z [{rmap.lower[2]:.3f}, {rmap.upper[2]:.3f}] m")
    print("mean manipulability by distance from the shoulder: "
          + ", ".join(f"{a:.1f}-{b:.1f} m: {m:.3f}" for (a, b), m in zip(shells, shell_mu,
                                                                            strict=True)))
    print(f"most manipulable voxel (mean mu3 {summary['best_voxel_mean_manipulability']:.3f}) "
          f"at {np.round(centres[best], 3)} m")

    if args.capability:
        coarse = workspace.reachability_map(robot, link, samples=min(args.samples, 200_000),
                                            voxel_size=0.15, key=args.seed,
                                            chunk_size=args.chunk)
        orientations = workspace.orientation_set(8, 3)
        t1 = time.perf_counter()
        coarse = workspace.capability_index(robot, coarse, orientations, key=args.seed,
                                            restarts=2)
        cap_seconds = time.perf_counter() - t1
        cap = coarse.capability[coarse.reachable]
        k = np.unravel_index(np.argmax(coarse.capability), coarse.shape)
        summary["capability_mean"] = float(cap.mean())
        summary["capability_max"] = float(cap.max())
        print(f"capability index ({len(orientations)} orientations x {cap.size} voxels of "
              f"0.15 m, {cap_seconds:.1f} s): mean {cap.mean():.2f}, best "
              f"{cap.max():.2f} at {np.round(coarse.voxel_centres()[k], 3)} m; dexterous "
              f"voxels (index 1): {int(workspace.dexterous_workspace(coarse).sum())}")

    summary["figures"] = [] if args.no_plots else plots(rmap, args.out)
    for path in summary["figures"]:
        print(f"wrote {path}")
    return summary


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
