"""Cast a million rays with surfront and compare them with a numpy reference on a small map.

    PYTHONPATH=build/python python3 examples/python/rays_vs_numpy.py [--rays 1000000]

The map is a closed box room (occupied shell, free inside), so OcTree::castRay's answer for a ray from
inside has a closed form: the wall voxel through which the ray leaves the free interior. numpy
computes that by slab intersection; surfront.Map.cast_rays runs OctoMap's DDA on every ray.
"""

import argparse
import time

import numpy as np

import surfront


def box_room(n=(40, 30, 20), res=0.1):
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    shell = np.any((idx == 0) | (idx == np.array(n) - 1), axis=1)
    c = (idx + 0.5) * res
    return surfront.Map.from_points(c[shell], c[~shell], res), np.array(n), res


def numpy_reference(o, d, n, res):
    """The centre of the first wall voxel each ray from inside the interior enters."""
    lo, hi = res * 1.0, res * (n - 1)  # the free interior [1, n-1) voxels, metres
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d > 0, (hi - o) / d, np.where(d < 0, (lo - o) / d, np.inf))
    axis = np.argmin(t, axis=1)
    texit = t[np.arange(len(o)), axis]
    p = o + texit[:, None] * d
    cell = np.floor(p / res).astype(np.int64)
    # the axis the ray leaves through: step into the wall on that axis
    ax_rows = np.arange(len(o))
    cell[ax_rows, axis] = np.where(d[ax_rows, axis] > 0, n[axis] - 1, 0)
    return (cell + 0.5) * res


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rays", type=int, default=1_000_000)
    a = ap.parse_args()
    m, n, res = box_room()
    rng = np.random.default_rng(1)
    o = rng.uniform(res * 1.5, res * (n - 1.5), size=(a.rays, 3)).astype(np.float32)
    d = rng.normal(size=(a.rays, 3)).astype(np.float32)

    t0 = time.perf_counter()
    hit, end = m.cast_rays(o, d)
    t_sf = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = numpy_reference(o.astype(np.float64), d.astype(np.float64), n, res)
    t_np = time.perf_counter() - t0

    same = np.all(np.abs(end - ref) < 1e-4, axis=1)
    print(f"{a.rays} rays: surfront {t_sf * 1e3:.0f} ms ({a.rays / t_sf / 1e6:.1f} M rays/s), "
          f"numpy reference {t_np * 1e3:.0f} ms")
    print(f"all hit: {bool(hit.all())}; end cells equal to the reference: {same.mean() * 100:.4f}% "
          f"({(~same).sum()} differ: rays through a voxel edge or corner, where the tie is OctoMap's to break)")
    assert hit.all()
    assert same.mean() > 0.999


if __name__ == "__main__":
    main()
