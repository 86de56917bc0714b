#!/usr/bin/env python3
"""Plots of the paper reproduction (bench/reproduce_paper): Fig. 6 (detection time per decision step,
both detectors on the same maps, the surface pipeline split by stage) and Fig. 7 (frontier counts per
decision step), one PNG each per world, from DIR/fig67_<world>/steps.csv; and coverage against
distance for every Table I mission, from DIR/<world>_<config>_<seed>/trajectory.csv.

    plot_paper.py DIR
"""
import csv
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def fig6(rows, world, out):
    steps = [int(r["step"]) for r in rows]
    stage_cols = [c for c in rows[0] if c.startswith("sf_") and c.endswith("_ms") and c != "sf_total_ms"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    bottom = [0.0] * len(rows)
    for c in stage_cols:
        vals = [float(r[c]) for r in rows]
        ax.fill_between(steps, bottom, [b + v for b, v in zip(bottom, vals)], step="mid", alpha=0.55,
                        label="SF " + c[3:-3])
        bottom = [b + v for b, v in zip(bottom, vals)]
    ax.plot(steps, [float(r["sf_total_ms"]) for r in rows], color="black", lw=1.5, label="SF total")
    ax.plot(steps, [float(r["ff_total_ms"]) for r in rows], color="tab:red", lw=1.5, label="FF total")
    ax.set_xlabel("decision step")
    ax.set_ylabel("detection time (ms)")
    ax.set_title(f"Fig. 6 ({world}): surface vs free-space frontier detection on the same maps")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def fig7(rows, world, out):
    steps = [int(r["step"]) for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(steps, [int(r["sf_frontier_voxels"]) for r in rows], label="SF frontier voxels")
    a.plot(steps, [int(r["ff_frontier_voxels"]) for r in rows], color="tab:red", label="FF frontier voxels")
    a.set_xlabel("decision step")
    a.set_ylabel("voxels")
    a.set_yscale("log")
    a.legend()
    a.grid(alpha=0.3)
    b.plot(steps, [int(r["sf_targets"]) for r in rows], label="SF representatives")
    b.plot(steps, [int(r["ff_targets"]) for r in rows], color="tab:red", label="FF patches")
    b.set_xlabel("decision step")
    b.set_ylabel("representatives / patches detected")
    b.legend()
    b.grid(alpha=0.3)
    fig.suptitle(f"Fig. 7 ({world}): number of frontiers per decision step")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


COLOURS = {"sf-greedy": "tab:cyan", "sf-tour": "tab:blue", "ff-greedy": "tab:orange", "ff-tour": "tab:red",
           "oracle": "black"}


def coverage(root, world, out):
    fig, ax = plt.subplots(figsize=(8, 4.5))
    labelled = set()
    for path in sorted(glob.glob(os.path.join(root, f"{world}_*_*", "trajectory.csv"))):
        name = os.path.basename(os.path.dirname(path))
        parts = name[len(world) + 1:].rsplit("_", 1)
        if len(parts) != 2 or parts[0] not in COLOURS:
            continue
        config = parts[0]
        rows = read_csv(path)
        ax.plot([float(r["distance_m"]) for r in rows], [100 * float(r["coverage"]) for r in rows],
                color=COLOURS[config], alpha=0.7, lw=1.5 if config == "oracle" else 1,
                label=None if config in labelled else config)
        labelled.add(config)
    ax.axhline(95, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("coverage of the observable surface (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"{world}: coverage against distance, every mission")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    for d in sorted(glob.glob(os.path.join(root, "fig67_*"))):
        world = os.path.basename(d)[len("fig67_"):]
        rows = read_csv(os.path.join(d, "steps.csv"))
        if not rows:
            continue
        fig6(rows, world, os.path.join(root, f"fig6_{world}.png"))
        fig7(rows, world, os.path.join(root, f"fig7_{world}.png"))
        print(f"Fig. 6 and 7 of {world} in {root}")
    table = os.path.join(root, "table_i.json")
    if os.path.exists(table):
        import json
        with open(table) as f:
            worlds = sorted({row["world"] for row in json.load(f)["rows"]})
        for world in worlds:
            coverage(root, world, os.path.join(root, f"coverage_{world}.png"))
            print(f"coverage plot of {world} in {root}")


if __name__ == "__main__":
    main()
