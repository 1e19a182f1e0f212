"""Figure from `jaxkin bench --out bench.json`: IK success vs tolerance, throughput vs batch.

    jaxkin bench panda --batch 256 4096 65536 --ik-batch 256 1024 --out bench.json
    python benchmarks/plot_bench.py bench.json bench.png

Left: the fraction of IK targets whose final position and rotation errors are both within a
tolerance pair (position tolerance on the axis, rotation tolerance 10x it in radians), one line
per IK batch. The solver ran once at its default tolerance (1e-6 m, 1e-5 rad), so points to
the left of it show how far below it the solver went, not a solve at that tolerance. Right:
configurations (or IK targets) per second against the batch size, log-log, one line per
program; the best of ``repeats`` calls, compile time excluded. The title names the robot,
dtype, device and versions from the JSON. Needs matplotlib (``pip install 'jaxkin[plot]'``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

LABELS = {"fk_all_links": "FK, all links", "fk_end_effector": "FK, end effector",
          "jacobian": "Jacobian (world-aligned)", "ik": "IK (solve_ik defaults)"}


def figure(bench: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.2), dpi=100, layout="constrained")
    ax_ik, ax_tp = fig.subplots(1, 2)
    ik_rows = [r for r in bench["results"] if r["name"] == "ik" and "success_vs_tolerance" in r]
    for r in ik_rows:
        pts = r["success_vs_tolerance"]
        ax_ik.semilogx([p["pos_tol_m"] for p in pts], [100 * p["fraction"] for p in pts],
                       marker="o", label=f"{r['batch']:,} targets")
    if ik_rows:
        ax_ik.legend(loc="lower right")
    else:
        ax_ik.text(0.5, 0.5, "no IK rows\n(run bench with --ik-batch N)", ha="center",
                   va="center", transform=ax_ik.transAxes)
    ax_ik.set_xlabel("position tolerance [m] (rotation tolerance 10x, in rad)")
    ax_ik.set_ylabel("targets within tolerance [%]")
    ax_ik.set_ylim(0, 102)
    ax_ik.set_title("IK success vs tolerance")
    ax_ik.grid(True, which="both", alpha=0.3)

    names = list(dict.fromkeys(r["name"] for r in bench["results"]))
    for name in names:
        rows = sorted((r for r in bench["results"] if r["name"] == name),
                      key=lambda r: r["batch"])
        ax_tp.loglog([r["batch"] for r in rows], [r["per_s"] for r in rows], marker="o",
                     label=LABELS.get(name, name))
    ax_tp.set_xlabel("batch size")
    ax_tp.set_ylabel("per second (best call, compile excluded)")
    ax_tp.set_title("throughput vs batch")
    ax_tp.grid(True, which="both", alpha=0.3)
    ax_tp.legend(loc="best")
    fig.suptitle(f"jaxkin {bench.get('jaxkin', '?')} bench: {bench['robot']} -> {bench['link']}"
                 f", {bench['dtype']} on {bench['device']} (JAX {bench.get('jax', '?')})")
    return fig


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench_json", type=Path, help="output of jaxkin bench --out")
    parser.add_argument("out", type=Path, help="image to write (.png, .pdf, .svg)")
    args = parser.parse_args(argv)
    try:
        bench = json.loads(args.bench_json.read_text())
        rows = bench["results"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        print(f"plot_bench: {args.bench_json}: not a jaxkin bench JSON ({e})", file=sys.stderr)
        return 2
    if not rows:
        print(f"plot_bench: {args.bench_json}: no results", file=sys.stderr)
        return 2
    figure(bench).savefig(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
