"""Load a map, detect its surface frontiers and plot them over the map's top view (matplotlib, Agg).

    PYTHONPATH=build/python python3 examples/python/frontiers_plot.py [MAP.bt] [--out frontiers.png]

Without MAP: ../shared/data/maps/geb079.bt when it is there, else a small room made in Python.
"""

import argparse
import os
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import surfront  # noqa: E402


def demo_room():
    """A 6 x 4 m room open at one end, mapped in Python: floor, walls, a table."""
    res = 0.1
    idx = np.stack(np.meshgrid(np.arange(60), np.arange(40), np.arange(20), indexing="ij"), -1).reshape(-1, 3)
    x, y, z = idx.T
    occ = (z == 0) | (x == 0) | (y == 0) | (y == 39) | ((x > 20) & (x < 30) & (y > 10) & (y < 20) & (z == 7))
    free = ~occ & (x < 45)
    c = (idx + 0.5) * res
    return surfront.Map.from_points(c[occ], c[free], res)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("map", nargs="?")
    ap.add_argument("--out", default="frontiers.png")
    a = ap.parse_args()
    default = pathlib.Path(os.environ.get("SURFRONT_DATA_DIR", pathlib.Path(__file__).resolve().parents[3]
                                          / "shared" / "data")) / "maps" / "geb079.bt"
    if a.map:
        m = surfront.load_map(a.map)
    elif default.exists():
        m = surfront.load_map(default)
    else:
        m = demo_room()
    f = m.frontiers(method="sf")
    print(f"map: {m.counts['occupied_voxels']} occupied, {m.counts['free_voxels']} free voxels at {m.resolution} m")
    print(f"surface frontiers: {len(f)} representatives; stages (ms): "
          + ", ".join(f"{k} {v:.1f}" for k, v in f.stages.items()))

    occ = m.occupied()
    fig, ax = plt.subplots(figsize=(10, 6))
    ax.scatter(occ[:, 0], occ[:, 1], s=0.3, c="0.55", linewidths=0, label="occupied voxels")
    fv = f.voxels("frontier")
    ax.scatter(fv[:, 0], fv[:, 1], s=0.6, c="tab:red", linewidths=0, label="frontier voxels")
    ax.scatter(f.p[:, 0], f.p[:, 1], s=3, c="tab:blue", linewidths=0, label="representatives")
    ax.quiver(f.p[:, 0], f.p[:, 1], f.s[:, 0], f.s[:, 1], color="tab:blue", angles="xy", scale_units="xy",
              scale=1 / 0.3, width=0.0015)  # s, 0.3 m long: toward the unknown
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", markerscale=6)
    ax.set_title(f"surface frontiers: {len(f)} representatives")
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
