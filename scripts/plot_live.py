#!/usr/bin/python3
"""Plots what each scan of `surfront live` cost: update time against the voxels the scan changed,
and insertion and update time scan by scan.

    scripts/plot_live.py DIR/updates.jsonl OUT.png [--title TEXT]

DIR/updates.jsonl is what `surfront live --out DIR` writes (docs/cli.md). The left panel shows
whether an update's cost follows the change (a scan that changes few voxels is cheap however large
the map has grown); the right one the cost over the replay, with the map growing.
"""
import argparse
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("updates", help="updates.jsonl written by surfront live")
    ap.add_argument("out", help="PNG to write")
    ap.add_argument("--title", default="", help="figure title")
    a = ap.parse_args()
    try:
        with open(a.updates, encoding="utf-8") as f:
            rows = [json.loads(line) for line in f if line.strip()]
    except (OSError, ValueError) as e:
        sys.exit(f"plot_live.py: {a.updates}: {e}")
    if not rows:
        sys.exit(f"plot_live.py: {a.updates}: no scans")
    changed = [r["changed_voxels"] for r in rows]
    update = [r["update_ms"] for r in rows]
    insert = [r["insert_ms"] for r in rows]
    scan = [r["scan"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax1.scatter(changed, update, s=6, alpha=0.6)
    ax1.set_xlabel("voxels changed by the scan")
    ax1.set_ylabel("sync + frontier update (ms)")
    ax1.set_title("cost of an update against its change")
    ax1.grid(alpha=0.3)
    ax2.plot(scan, insert, lw=0.8, label="insertion")
    ax2.plot(scan, update, lw=0.8, label="sync + frontier update")
    ax2.set_xlabel("scan")
    ax2.set_ylabel("ms")
    ax2.set_title("cost per scan over the replay")
    ax2.grid(alpha=0.3)
    ax2.legend()
    mean = sum(update) / len(update)
    fig.suptitle(a.title or f"{len(rows)} scans; mean update {mean:.2f} ms")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
