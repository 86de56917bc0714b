"""Run an exploration mission in a simulated world and plot coverage against distance (Agg backend).

    PYTHONPATH=build/python python3 examples/python/mission_coverage.py [--world tiny] [--out coverage.png]
"""

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import surfront  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--world", default="tiny", help="office, workshop, tiny or a world file")
    ap.add_argument("--methods", default="sf,ff")
    ap.add_argument("--out", default="coverage.png")
    a = ap.parse_args()
    fig, ax = plt.subplots(figsize=(7, 4))
    for method in a.methods.split(","):
        mission = surfront.explore(world=a.world, method=method, seed=1,
                                   progress=lambda s: print(f"  {method} step {s['step']:3d} "
                                                            f"coverage {100 * s['coverage']:5.1f}%"))
        s = mission.summary
        print(f"{method}: coverage {100 * s['coverage']:.1f}% after {s['distance_m']:.1f} m, {s['steps']} steps, "
              f"termination {s['termination']}; final map {mission.final_map.counts['occupied_voxels']} occupied")
        ax.plot(mission.distance, 100 * mission.coverage, label=method)
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("coverage (%)")
    ax.set_title(f"world {a.world}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
