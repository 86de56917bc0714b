#!/usr/bin/env python3
"""Plots of bench/sf_vs_ff's CSV files, after the paper's Fig. 6 (time) and Fig. 7 (count).

    plot_sf_vs_ff.py DIR    reads DIR/sf_vs_ff_steps.csv and DIR/sf_vs_ff_maps.csv, writes
                            DIR/sf_vs_ff_steps.png and DIR/sf_vs_ff_maps.png

Per step: the surface pipeline's stages stacked, the free-space baseline's beside them; below, the
frontier counts of both (surface frontier voxels and representatives, free-space frontier voxels and
patches) and the free and exposed voxel counts that drive them.
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SF_COLOURS = ["#1b9e77", "#66a61e", "#e6ab02", "#a6761d", "#7570b3", "#e7298a", "#666666"]
FF_COLOURS = ["#d95f02", "#fdb462"]


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def stage_columns(rows, prefix):
    return [c for c in rows[0].keys() if c.startswith(prefix) and c.endswith("_ms") and c != prefix + "total_ms"]


def bars(ax, rows, labels):
    sf_cols, ff_cols = stage_columns(rows, "sf_"), stage_columns(rows, "ff_")
    x = list(range(len(rows)))
    w = 0.38
    bottom = [0.0] * len(rows)
    for i, c in enumerate(sf_cols):
        v = [float(r[c]) for r in rows]
        ax.bar([xi - w / 2 for xi in x], v, w, bottom=bottom, color=SF_COLOURS[i % len(SF_COLOURS)],
               label="sf " + c[3:-3])
        bottom = [b + vi for b, vi in zip(bottom, v)]
    bottom = [0.0] * len(rows)
    for i, c in enumerate(ff_cols):
        v = [float(r[c]) for r in rows]
        ax.bar([xi + w / 2 for xi in x], v, w, bottom=bottom, color=FF_COLOURS[i % len(FF_COLOURS)],
               label="ff " + c[3:-3], hatch="//")
        bottom = [b + vi for b, vi in zip(bottom, v)]
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=0)
    ax.set_ylabel("detection time (ms)")
    ax.legend(fontsize=7, ncol=3)


def counts(ax, rows, labels):
    x = list(range(len(rows)))
    for key, style, name in [("sf_frontier_voxels", "o-", "sf frontier voxels"),
                             ("sf_representatives", "o--", "sf representatives"),
                             ("ff_frontier_voxels", "s-", "ff frontier voxels"),
                             ("ff_patches", "s--", "ff patches"),
                             ("free_voxels", "^:", "free voxels (ff input)"),
                             ("exposed_voxels", "v:", "exposed voxels (sf input)")]:
        ax.plot(x, [float(r[key]) for r in rows], style, label=name, ms=4)
    ax.set_yscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels(labels)
    ax.set_ylabel("count")
    ax.legend(fontsize=7, ncol=2)


def main():
    folder = sys.argv[1] if len(sys.argv) > 1 else "out/sf_vs_ff"
    steps = read(os.path.join(folder, "sf_vs_ff_steps.csv"))
    seqs = [s for s in ("region", "free_only") if any(r["sequence"] == s for r in steps)]
    fig, axes = plt.subplots(2, len(seqs), figsize=(7 * len(seqs), 8), squeeze=False)
    titles = {"region": "growing known region of %s", "free_only": "%s plus free space only"}
    for j, s in enumerate(seqs):
        rows = [r for r in steps if r["sequence"] == s]
        labels = [r["step"] for r in rows]
        bars(axes[0][j], rows, labels)
        axes[0][j].set_title(titles[s] % rows[0]["map"])
        counts(axes[1][j], rows, labels)
        axes[1][j].set_xlabel("step")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "sf_vs_ff_steps.png"), dpi=90)
    maps = read(os.path.join(folder, "sf_vs_ff_maps.csv"))
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5))
    labels = [r["map"].replace(".bt", "") for r in maps]
    bars(axes[0], maps, labels)
    axes[0].set_title("detection time per real map")
    counts(axes[1], maps, labels)
    axes[1].set_title("counts per real map")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "sf_vs_ff_maps.png"), dpi=90)
    print(f"wrote {folder}/sf_vs_ff_steps.png and {folder}/sf_vs_ff_maps.png")


if __name__ == "__main__":
    main()
